"""A batch whose jobs bring their own views: ``reference``, ``cameras`` and ``environment`` columns,
through the shipped API reference-images workflow on a real ComfyUI server."""

from __future__ import annotations

import json

import numpy as np
import requests
import torch
import trimesh
from meshes import write_glb_with_normals
from PIL import Image
from rigs import TO_WORLD

from flashtex.cli import main
from flashtex.core.color import linear_to_display
from flashtex.light.builtin import default_light, studio_environment
from flashtex.mesh.load import load_mesh
from flashtex.render.cameras import canonical_cameras
from flashtex.render.gbuffer import RenderMesh, material_from_maps, render_views, shade_surface, surface
from flashtex.render.sheet import combine_grid
from flashtex.render.view_kit import write_view_kit
from flashtex.texture.bake import maps_from_mesh
from flashtex.texture.procedural import ProceduralField

REPO_WORKFLOW = "workflows/api/flashtex_reference_images.json"
RES = 96
# Toy sizes for the shipped graph, as a pipeline would set them per row.
FAST = {
    "SDSOptimize.iterations": 60,
    "SDSOptimize.resolution": RES,
    "HashGridTexture.init_steps": 1,
    "HashGridTexture.log2_table_size": 14,
    "HashGridTexture.levels": 8,
    "Stage2Settings.occlusion": "false",
    "BakeUV.resolution": 512,
    "RenderTurntable.frames": 1,
    "RenderTurntable.size": 64,
    "RenderViews.tile_size": 64,
}


def sheet_of(mesh_path, material) -> tuple[np.ndarray, torch.Tensor]:
    """A 2x2 RGBA sheet of ``material`` on the mesh at FlashTex's views (alpha: coverage), and its views."""
    rm = RenderMesh.from_mesh(load_mesh(mesh_path))
    views = render_views(rm, material, canonical_cameras(), default_light(), RES)
    mask = surface(rm, canonical_cameras(), RES, RES).mask.float()[..., None]
    rgba = torch.cat([views, mask], -1)
    return (combine_grid(rgba, 2, 2)[0].numpy() * 255).round().astype(np.uint8), views


def glb_views(glb) -> tuple[torch.Tensor, torch.Tensor]:
    """The GLB's own maps rendered at FlashTex's views (display sRGB), and where it covers."""
    mesh = load_mesh(glb)
    rm = RenderMesh.from_mesh(mesh)
    surf = surface(rm, canonical_cameras(), RES, RES)
    rgb = shade_surface(surf, material_from_maps(maps_from_mesh(mesh).maps, surf), default_light())
    return linear_to_display(rgb), surf.mask


def psnr(a, b, mask) -> float:
    return float(10 * torch.log10(1.0 / ((a - b) ** 2)[mask].mean()))


def test_a_batch_keeps_each_texture_with_its_own_sheet_and_uploads_its_rig_and_light(comfy, tmp_path, capsys):
    import OpenImageIO as oiio

    ball = write_glb_with_normals(trimesh.creation.icosphere(subdivisions=3), tmp_path / "ball.glb", TO_WORLD)
    trimesh.creation.icosphere(subdivisions=3).export(tmp_path / "orb.obj")
    sheets = {}
    for name, mesh, material in (
        ("stripes", ball, ProceduralField("stripes", 5.0, roughness=0.4)),
        ("checker", tmp_path / "orb.obj", ProceduralField("checker", 3.0, roughness=0.4)),
    ):
        pixels, views = sheet_of(mesh, material)
        Image.fromarray(pixels, "RGBA").save(tmp_path / f"{name}.png")
        sheets[name] = views
    # The ball's rig from the views command's library call: its cameras in the file's frame.
    write_view_kit(load_mesh(ball), canonical_cameras(), tmp_path / "kit", default_light(), RES)
    env = tmp_path / "studio.hdr"
    out = oiio.ImageOutput.create(str(env))
    pixels = studio_environment(32).numpy().astype(np.float32)
    out.open(str(env), oiio.ImageSpec(pixels.shape[1], pixels.shape[0], 3, oiio.FLOAT))
    out.write_image(pixels)
    out.close()
    # The shipped graph cuts a job's sheet 2 x 2 and, without one, takes the sample views.
    graph = json.loads(open(REPO_WORKFLOW).read())
    loader = graph["6"]
    assert (
        loader["class_type"] == "FlashTexLoadReferenceViews"
        and loader["inputs"]["sheet"] == "none: sample_views"
    )
    assert (loader["inputs"]["rows"], loader["inputs"]["cols"]) == (2, 2)
    header = ["mesh", "reference", "cameras", "environment", *FAST]
    rows = [
        ["ball.glb", "stripes.png", "kit/cameras.json", "studio.hdr", *FAST.values()],
        ["orb.obj", "checker.png", "", "", *FAST.values()],
        ["orb.obj", "missing.png", "", "", *FAST.values()],
    ]
    (tmp_path / "jobs.csv").write_text("\n".join(",".join(map(str, r)) for r in [header, *rows]) + "\n")
    before = set(requests.get(comfy.url + "/history", timeout=30).json())
    result = tmp_path / "out"
    rc = main(["queue", str(tmp_path / "jobs.csv"), "--workflow", REPO_WORKFLOW, "--server", comfy.url,
               "--out", str(result), "--name", "{stem}"])  # fmt: skip
    err = capsys.readouterr().err
    assert rc == 1, err  # the missing sheet is a bad row; the others ran
    assert "line 4" in err and "reference 'missing.png' not found" in err
    # Each job's files went up content-addressed and into the nodes that take them.
    history = requests.get(comfy.url + "/history", timeout=30).json()
    prompts = [e["prompt"][2] for pid, e in history.items() if pid not in before]
    assert len(prompts) == 2
    by_mesh = {p["1"]["inputs"]["mesh_file"].split("/")[-1].split("_")[0]: p for p in prompts}
    assert by_mesh["ball"]["6"]["inputs"]["sheet"].startswith("3d/stripes_")
    assert by_mesh["ball"]["6"]["inputs"]["rig"].startswith("3d/cameras_")
    assert by_mesh["ball"]["4"]["inputs"]["environment"].startswith("3d/studio_")
    assert by_mesh["orb"]["6"]["inputs"]["sheet"].startswith("3d/checker_")
    assert by_mesh["orb"]["4"]["inputs"]["environment"] == "built-in: studio"
    manifest = json.loads((result / "manifest.json").read_text())
    left = [f for job in manifest["jobs"].values() for f in job.get("server_files", [])]
    assert any(f.startswith("input:3d/stripes_") for f in left) and any(
        f.startswith("input:3d/studio_") for f in left
    )
    # Each texture is closer to its own sheet than to the other's.
    scores = {}
    for stem, own, other in (("ball", "stripes", "checker"), ("orb", "checker", "stripes")):
        rendered, mask = glb_views(result / f"{stem}.glb")
        scores[stem] = psnr(rendered, sheets[own], mask), psnr(rendered, sheets[other], mask)
        assert scores[stem][0] > scores[stem][1] + 3.0, scores
    assert min(s[0] for s in scores.values()) > 18.0, scores


def test_a_job_file_meant_for_a_node_the_workflow_lacks_is_refused_before_queueing(comfy, tmp_path, capsys):
    from graphs import model_free_workflow

    (tmp_path / "ball.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    Image.new("RGB", (64, 64)).save(tmp_path / "sheet.png")
    (tmp_path / "jobs.csv").write_text("mesh,reference\nball.obj,sheet.png\n")
    (tmp_path / "wf.json").write_text(json.dumps(model_free_workflow()))
    rc = main(["queue", str(tmp_path / "jobs.csv"), "--workflow", str(tmp_path / "wf.json"),
               "--server", comfy.url, "--out", str(tmp_path / "out")])  # fmt: skip
    err = capsys.readouterr().err
    assert rc == 1
    assert "has a reference file but the workflow has no FlashTexLoadReferenceViews node" in err
    # A setting aimed at an uploaded input names the column to use instead.
    rc = main(["texture", str(tmp_path / "ball.obj"), "", "-o", str(tmp_path / "x.glb"),
               "--server", comfy.url, "--workflow", REPO_WORKFLOW,
               "--set", "LoadReferenceViews.sheet=sheet.png"])  # fmt: skip
    assert rc == 2
    assert (
        "'sheet' takes a file the job uploads; give it in the 'reference' column (texture: --reference)"
        in (capsys.readouterr().err)
    )
