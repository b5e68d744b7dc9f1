"""Reference-only stage 2 through the real server: LoadMesh -> ... -> SDSOptimize -> BakeUV -> ExportGLB."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import trimesh
from gltf_check import assert_valid
from graphs import bake_uv, export_glb, hash_grid, load_mesh, sds_optimize, speed_up
from meshes import write_painted_box


@pytest.fixture(scope="module")
def sphere_file(comfy, tmp_path_factory):
    path = tmp_path_factory.mktemp("opt") / "ball.obj"
    trimesh.creation.icosphere(subdivisions=3).export(path)
    return comfy.upload(path)


def graph(mesh_file: str, iterations: int, prefix: str) -> dict:
    return {
        "1": load_mesh(mesh_file),
        "2": {
            "class_type": "FlashTexRenderLightCondition",
            "inputs": {"mesh": ["1", 0], "mode": "light", "tile_size": 64, "grid_rows": 2, "supersample": 1},
        },
        "3": {"class_type": "FlashTexGridSplit", "inputs": {"image": ["2", 0], "rows": 2, "cols": 2}},
        "4": hash_grid(seed=1),
        "5": sds_optimize(
            ["1", 0], ["4", 0], ["3", 0], iterations=iterations, views=["2", 1], light=["2", 2]
        ),
        "6": bake_uv(["5", 1], ["5", 0]),
        "7": export_glb(["6", 0], prefix),
    }


def trained_glb(comfy, g: dict) -> bytes:
    """Run ``g`` (a :func:`graph`), check the GLB it wrote and return its bytes."""
    result = comfy.run(g)
    assert result.ok, result.error_text()
    glb = comfy.saved_glb(result, "7")
    assert_valid(glb)
    return glb.read_bytes()


def test_reference_only_graph_writes_a_valid_glb(comfy, sphere_file):
    result = comfy.run(graph(sphere_file, 6, "flashtex/opt"))
    assert result.ok, result.error_text()
    assert_valid(comfy.saved_glb(result, "7"))


def test_wrong_texture_and_reference_count_are_node_errors(comfy, sphere_file):
    g = graph(sphere_file, 2, "flashtex/bad")
    g["4"] = {
        "class_type": "FlashTexProceduralTexture",
        "inputs": {"pattern": "checker", "frequency": 4.0, "roughness": 0.5, "metallic": 0.0, "bump": 0.0},
    }
    result = comfy.run(g)
    message = result.error["exception_message"]
    assert "FlashTex SDSOptimize (legacy): texture must be a trainable field" in message
    g = graph(sphere_file, 2, "flashtex/bad2")
    g["3"]["inputs"].update(rows=1, cols=2)
    result = comfy.run(g)
    assert "got 2 reference views for 4 cameras" in result.error["exception_message"]


def test_interrupt_stops_the_optimisation_and_the_server_goes_on(comfy, sphere_file):
    # Sent once SDSOptimize (node 5) has reported 3 steps; it must stop within a step or two
    # (the step under way, and one whose progress message was already in flight), not 5000.
    result, at, last = comfy.interrupt_at(graph(sphere_file, 5000, "flashtex/long"), "5", 3)
    assert not result.ok and result.error["node_id"] == "5", result.error
    assert last - at <= 2, (at, last)
    assert comfy.alive()
    after = comfy.run(graph(sphere_file, 3, "flashtex/after"))
    assert after.ok, after.error_text()


def test_hash_grid_texture_starts_from_the_mesh_texture(comfy, tmp_path):
    write_painted_box(tmp_path / "painted.glb")
    name = comfy.upload(tmp_path / "painted.glb")
    g = {
        "1": load_mesh(name),
        "2": hash_grid(init_mesh=["1", 0], init_steps=80),
        "3": bake_uv(["1", 0], ["2", 0]),
        "4": export_glb(["3", 0], "flashtex/init"),
        "5": {"class_type": "PreviewImage", "inputs": {"images": ["4", 1]}},
    }
    result = comfy.run(g)
    assert result.ok, result.error_text()
    baked = comfy.images(result, "5")[0] * 255.0
    # The box keeps its UVs, so the baked base colour has the file's red left half and blue right half.
    left, right = baked[:, 40:120].reshape(-1, 3).mean(0), baked[:, 300:480].reshape(-1, 3).mean(0)
    assert left[0] > left[2] + 40 and right[2] > right[0] + 40, (left, right)
    # A mesh without colours is a clear error.
    trimesh.creation.box().export(tmp_path / "plain.stl")
    g["1"]["inputs"]["mesh_file"] = comfy.upload(tmp_path / "plain.stl")
    result = comfy.run(g)
    assert (
        "FlashTex HashGridTexture: init_mesh has no texture or vertex colours"
        in result.error["exception_message"]
    )


def block_on_slab(comfy, tmp_path) -> str:
    """A block standing on a slab, uploaded: it shadows the slab, and no canonical view sees the
    slab's underside."""
    slab = trimesh.creation.box([1.8, 0.2, 1.8])
    slab.apply_translation([0.0, -0.5, 0.0])
    block = trimesh.creation.box([0.4, 0.9, 0.4])
    block.apply_translation([0.0, 0.05, 0.0])
    path = tmp_path / "block_on_slab.obj"
    trimesh.util.concatenate([slab, block]).export(path)
    return comfy.upload(path)


def test_occlusion_is_wired_through_the_node(comfy, tmp_path):
    """With occlusion on, the reconstruction's renders are shadowed, so the trained texture
    differs from the one trained without it (same seed, same references)."""
    mesh = block_on_slab(comfy, tmp_path)
    albedo = {}
    for on in (False, True):
        g = graph(mesh, 4, f"flashtex/occlusion_{on}")
        g["5"]["inputs"]["occlusion"] = on
        albedo[on] = trained_glb(comfy, g)
    assert albedo[True] != albedo[False]


def test_pixel_jitter_is_wired_through_the_node(comfy, sphere_file):
    """With the orbit jitter off, the views only move within their pixels when pixel_jitter is
    on: the trained textures differ; an out-of-range value is refused by the server."""
    glbs = {}
    for pixel_jitter in (0.0, 1.0):
        g = graph(sphere_file, 4, f"flashtex/pixel_jitter_{pixel_jitter:g}")
        g["5"]["inputs"].update(jitter_deg=0.0, pixel_jitter=pixel_jitter)
        glbs[pixel_jitter] = trained_glb(comfy, g)
    assert glbs[0.0] != glbs[1.0]
    g = graph(sphere_file, 2, "flashtex/pixel_jitter_bad")
    g["5"]["inputs"]["pixel_jitter"] = 9.0
    result = comfy.run(g)
    assert not result.ok and "pixel_jitter" in result.error_text()


def test_unseen_fill_is_wired_through_the_node(comfy, tmp_path):
    """No view sees the slab's underside: the fill paints it, so the textures with and without
    the fill differ; a negative weight is refused by the server."""
    mesh = block_on_slab(comfy, tmp_path)
    glbs = {}
    for weight in (0.0, 10.0):
        g = graph(mesh, 4, f"flashtex/fill_{weight:g}")
        g["5"]["inputs"]["lambda_fill"] = weight
        glbs[weight] = trained_glb(comfy, g)
    assert glbs[0.0] != glbs[10.0]
    g = graph(mesh, 2, "flashtex/fill_bad")
    g["5"]["inputs"]["lambda_fill"] = -1.0
    result = comfy.run(g)
    assert not result.ok and "lambda_fill" in result.error_text()


def test_pixels_per_step_reaches_the_run_and_older_graphs_still_validate(comfy):
    """The shipped reference-images graph, made fast: without the pixels_per_step widget (a graph
    saved before it existed) it validates and runs with the CPU's share, a quarter; 'all' shades
    every pixel. The server log's plan line tells which ran."""
    path = Path(__file__).resolve().parents[2] / "workflows" / "api" / "flashtex_reference_images.json"
    for choice, share in ((None, "25%"), ("all", "100%")):
        g = speed_up(json.loads(path.read_text()))
        settings = next(n for n in g.values() if n["class_type"] == "FlashTexStage2Settings")
        assert settings["inputs"].pop("pixels_per_step") == "auto"  # what the workflow ships
        if choice:
            settings["inputs"]["pixels_per_step"] = choice
        result = comfy.run(g, timeout_s=300)
        assert result.ok, result.error_text()
        plans = [line for line in comfy.log_tail(200).splitlines() if "reference pixels a step" in line]
        assert plans and plans[-1].endswith(f"{share} of the reference pixels a step"), plans[-1:]
    settings["inputs"]["pixels_per_step"] = "most"
    result = comfy.run(g)
    assert not result.ok and "pixels_per_step" in result.error_text()
