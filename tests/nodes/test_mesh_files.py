"""The mesh corpus (tests/mesh_corpus.py) through a real ComfyUI server, as an artist uploads it.

Each valid file goes LoadMesh -> ProceduralTexture -> BakeUV -> ExportGLB; its GLB must pass the
Khronos validator and keep the file's true surface area (0.5 %). Each broken file must end with
LoadMesh's error naming the file and the cause, and the next prompt must still run.
"""

from __future__ import annotations

import importlib.util
import re
import uuid

import numpy as np
import pytest
import trimesh
from gltf_check import validate
from graphs import export_glb, load_mesh, node
from graphs import mesh_to_glb as graph
from mesh_corpus import CORPUS, QUADRANTS, triangle_area


def glb_area(path) -> float:
    scene = trimesh.load(path, force="scene", process=False)
    return sum(triangle_area(g.vertices, g.faces) for g in scene.dump())


@pytest.fixture(scope="module")
def uploaded(comfy, tmp_path_factory):
    """name -> the combo value LoadMesh takes, every file the corpus writes uploaded to input/3d."""
    d = tmp_path_factory.mktemp("corpus")
    names = {}
    for entry in CORPUS:
        if entry.needs is None or importlib.util.find_spec(entry.needs):
            entry.write(d)
            names[entry.name] = f"3d/{entry.name}"
    for path in sorted(d.iterdir()):
        if path.is_file():
            name = comfy.upload_mesh(path)
            if path.suffix == ".zip":  # unpacked into its folder, the mesh inside it selected
                names[path.name] = name
            else:
                assert name == f"3d/{path.name}"
    return names


def test_valid_files_export_valid_glbs_with_their_surface(comfy, uploaded):
    exported = {}
    for entry in (c for c in CORPUS if c.area is not None and c.name in uploaded):
        result = comfy.run(graph(uploaded[entry.name], f"flashtex/corpus_{entry.name.replace('.', '_')}"))
        assert result.ok, f"{entry.name}: {result.error_text()}"
        exported[entry.name] = comfy.saved_glb(result, "4")
    reports = validate(*exported.values())
    table = []
    for (name, path), report in zip(exported.items(), reports, strict=True):
        expected = next(c.area for c in CORPUS if c.name == name)
        area = glb_area(path)
        table.append((name, report["numErrors"], area / expected))
    bad = [row for row in table if row[1] != 0 or abs(row[2] - 1) > 0.005]
    assert not bad, bad
    assert len(table) >= 12


def test_broken_files_name_the_file_and_cause_and_the_server_goes_on(comfy, uploaded):
    for entry in (c for c in CORPUS if c.error is not None and c.name in uploaded):
        result = comfy.run(graph(uploaded[entry.name], f"flashtex/corpus_bad_{uuid.uuid4().hex[:6]}"))
        assert not result.ok, entry.name
        text = result.error["exception_message"]
        assert text.startswith("FlashTex LoadMesh: "), text
        assert entry.name in text and re.search(entry.error, text), text
        assert "Traceback" not in text and comfy.alive()
    result = comfy.run(graph("built-in: vase", f"flashtex/after_corpus_{uuid.uuid4().hex[:6]}"))
    assert result.ok, result.error_text()


def test_a_mirrored_instance_exports_facing_out(comfy, uploaded):
    result = comfy.run(graph(uploaded["mirrored_no_normals.glb"], "flashtex/corpus_mirror_check"))
    assert result.ok, result.error_text()
    scene = trimesh.load(comfy.saved_glb(result, "4"), force="scene", process=False)
    mesh = scene.to_geometry()
    for side in (mesh.vertices[:, 0] > 0, mesh.vertices[:, 0] < 0):
        faces = mesh.faces[side[mesh.faces].all(1)]
        t = mesh.vertices[faces]
        centre = mesh.vertices[side].mean(0)
        outward = np.einsum("fc,fc->f", np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), t.mean(1) - centre)
        assert (outward > 0).all()


@pytest.mark.parametrize("entry", [c for c in CORPUS if c.colour is not None], ids=lambda c: c.name)
def test_a_file_texture_keeps_the_uvs_its_base_colour_reads_through_mesh_material(comfy, uploaded, entry):
    # LoadMesh -> MeshMaterial -> ExportGLB: the GLB's one UV set and its base colour show every
    # face the quadrant the file's texCoord and KHR_texture_transform point at.
    graph_ = {
        "1": load_mesh(uploaded[entry.name]),
        "2": node("FlashTexMeshMaterial", mesh=["1", 0], max_resolution=64),
        "3": export_glb(["2", 0], f"flashtex/corpus_uv_{entry.name.replace('.', '_')}"),
    }
    result = comfy.run(graph_)
    assert result.ok, result.error_text()
    geometry = trimesh.load(comfy.saved_glb(result, "3"), force="mesh", process=False)
    image = np.asarray(geometry.visual.material.baseColorTexture.convert("RGB"))
    uv = np.c_[geometry.visual.uv[:, 0], 1.0 - geometry.visual.uv[:, 1]]  # trimesh keeps v up
    c = uv[geometry.faces].mean(1) % 1.0
    h, w = image.shape[:2]
    seen = image[(c[:, 1] * h).astype(int).clip(0, h - 1), (c[:, 0] * w).astype(int).clip(0, w - 1)]
    assert (np.abs(seen.astype(int) - QUADRANTS[entry.colour]) <= 2).all(), np.unique(seen, axis=0)
    kept = "TEXCOORD_1" if "texcoord_1" in entry.name else "TEXCOORD_0"
    assert f"UVs: the file's {kept}" in comfy.log_tail(400)


def test_a_file_where_only_some_parts_have_uvs_is_unwrapped_whole_and_the_log_says_so(comfy, uploaded):
    result = comfy.run(graph(uploaded["partial_uvs.glb"], "flashtex/corpus_partial_uvs_log"))
    assert result.ok, result.error_text()
    log = comfy.log_tail(400)
    said = "partial_uvs.glb: 24 triangles; UVs: none kept: 1 of 2 parts have UVs in the file"
    assert said in log, log[-2000:]
    assert "FlashTex BakeUV: baking 512^2 on one UV set: a new xatlas layout" in log
