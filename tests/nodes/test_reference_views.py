"""ExportViews and LoadReferenceViews in a real server: the cameras out as a kit, views back in
with their masks and their own rig, through SDSOptimize to a GLB."""

from __future__ import annotations

import json

import numpy as np
import torch
import trimesh
from gltf_check import assert_valid
from graphs import bake_uv, export_glb, hash_grid, load_mesh, node
from meshes import write_glb_with_normals
from PIL import Image
from rigs import TO_WORLD, artist_cameras

from flashtex.light.builtin import default_light
from flashtex.mesh.load import load_mesh as load_file
from flashtex.render.gbuffer import RenderMesh, render_views, surface
from flashtex.render.rig import read_rig, rig_from_cameras
from flashtex.render.sheet import combine_grid
from flashtex.render.view_kit import cameras_json
from flashtex.texture.procedural import ProceduralField

RES = 64


def optimize(mesh: list, texture: list, views: list, masks: list | None, cameras: list, **overrides) -> dict:
    inputs = {"mesh": mesh, "texture": texture, "reference_views": views, "views": cameras,
              "iterations": 3, "resolution": RES, "seed": 0, **overrides}  # fmt: skip
    if masks is not None:
        inputs["reference_masks"] = masks
    return node("FlashTexSDSOptimizeV2", **inputs)


def loader(sheet: str, rows: int, cols: int, rig: str = "views input", **links) -> dict:
    return node("FlashTexLoadReferenceViews", sheet=sheet, rows=rows, cols=cols, rig=rig, **links)


def test_export_views_writes_the_kit_into_the_output_folder(comfy):
    g = {
        "1": load_mesh("built-in: vase"),
        "2": node("FlashTexExportViews", mesh=["1", 0], resolution=RES, filename_prefix="flashtex/kit"),
    }
    result = comfy.run(g)
    assert result.ok, result.error_text()
    entry = result.outputs["2"]["3d"][0]
    folder = comfy.output_dir / entry["subfolder"]
    assert entry["filename"] == "rig.glb" and folder.parent == comfy.output_dir / "flashtex"
    assert_valid(folder / "rig.glb")
    assert len(read_rig(folder / "rig.glb")) == 4 and len(read_rig(folder / "cameras.json")) == 4
    template = np.asarray(Image.open(folder / "template_sheet.png"))
    assert template.shape == (2 * RES, 2 * RES, 4) and 0 < (template[..., 3] > 0).mean() < 0.6


def test_a_sheet_made_at_an_artists_rig_trains_through_its_cameras_to_a_glb(comfy, tmp_path):
    # Six views of a striped ball made at cameras of the artist's own, in the file's frame, on a
    # transparent background: the sheet, the rig (cameras.json) and the mesh all go up.
    source = write_glb_with_normals(
        trimesh.creation.icosphere(subdivisions=2), tmp_path / "orb.glb", TO_WORLD
    )
    mesh = load_file(source)
    rm, cams = RenderMesh.from_mesh(mesh), artist_cameras()
    views = render_views(rm, ProceduralField("stripes", 4.0), cams, default_light(), RES)
    alpha = surface(rm, cams, RES, RES).mask.float()[..., None]
    sheet = combine_grid(torch.cat([views, alpha], -1), 2, 3)[0].numpy()
    Image.fromarray((sheet * 255).round().astype(np.uint8), "RGBA").save(tmp_path / "orb_sheet.png")
    (tmp_path / "orb_rig.json").write_text(cameras_json(rig_from_cameras(cams, mesh.to_world, RES)))
    mesh_name = comfy.upload(source)
    sheet_name = comfy.upload(tmp_path / "orb_sheet.png", subfolder="")
    rig_name = comfy.upload(tmp_path / "orb_rig.json")
    g = {
        "1": load_mesh(mesh_name),
        "2": loader(sheet_name, 2, 3, rig_name, mesh=["1", 0]),
        "3": hash_grid(seed=1),
        "4": optimize(["1", 0], ["3", 0], ["2", 0], ["2", 1], ["2", 2]),
        "5": bake_uv(["4", 1], ["4", 0]),
        "6": export_glb(["5", 0], "flashtex/own_rig"),
    }
    result = comfy.run(g)
    assert result.ok, result.error_text()
    assert_valid(comfy.saved_glb(result, "6"))
    # The same sheet cut 2 x 2, or told FlashTex's four cameras: refused, with the numbers.
    g["2"] = loader(sheet_name, 3, 3, rig_name, mesh=["1", 0])
    result = comfy.run(g)
    assert not result.ok
    assert "does not split into 3 x 3" in result.error["exception_message"]
    g["2"] = loader(sheet_name, 2, 3, mesh=["1", 0])
    result = comfy.run(g)
    assert (
        "FlashTex LoadReferenceViews: the 2 x 3 sheet hold 6 views but there are 4 cameras"
        in (result.error["exception_message"])
    )
    g["2"] = loader(sheet_name, 1, 6, rig_name)  # no mesh to place the rig
    result = comfy.run(g)
    assert "connect the mesh" in result.error["exception_message"]
    assert comfy.alive()


def test_the_loader_passes_sample_views_through_and_knows_the_built_in_sheet(comfy, tmp_path):
    g = {
        "1": load_mesh("built-in: vase"),
        "2": loader("built-in: vase views", 2, 2),
        "3": hash_grid(seed=1),
        "4": optimize(["1", 0], ["3", 0], ["2", 0], ["2", 1], ["2", 2]),
        "5": node("PreviewImage", images=["2", 0]),
    }
    result = comfy.run(g)
    assert result.ok, result.error_text()
    assert len(result.outputs["5"]["images"]) == 4
    g["2"] = loader("none: sample_views", 2, 2)
    result = comfy.run(g)
    assert "sheet is none but sample_views is not connected" in result.error["exception_message"]
    bad = tmp_path / "bad_rig.json"
    bad.write_text(json.dumps({"cameras": []}))
    g["2"] = loader("built-in: vase views", 2, 2, comfy.upload(bad), mesh=["1", 0])
    result = comfy.run(g)
    assert 'bad_rig.json has no "cameras" list' in result.error["exception_message"]
    # A file that is not there fails validation, before anything runs.
    g["2"] = loader("nowhere.png", 2, 2)
    result = comfy.run(g)
    assert not result.ok and "'nowhere.png' is not in the input folder" in result.error_text()
