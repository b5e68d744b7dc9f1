"""Hostile numbers and sizes through the real server: NaN and infinity in every FLOAT input of
every pack node, overflowing angles in Views' strings, requests too big for memory, and a refused
path reported once. Each refusal names the input; the server then runs the next prompt.

NaN travels as the JSON token ``NaN`` (ComfyUI's parser takes it, and its own range check lets
it through); infinity is caught by ComfyUI's range check at validation; both must name the input.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
import trimesh
from comfy_server import PromptResult
from graphs import hash_grid, load_mesh, node, sds_optimize
from hostile import HOSTILE, queue_json, refused_inputs

PACK_PREFIX = "FlashTex"
# Nodes whose FLOAT inputs are tested with the tiny diffusion models in test_sds_nodes.py.
# Their hostile numbers are tried in tests/nodes/test_sds_nodes.py, which has the models.
TESTED_WITH_MODELS = {"FlashTexLightControlNetApply", "FlashTexSDSGuidance"}


@pytest.fixture(scope="module")
def ball(comfy, tmp_path_factory):
    path = tmp_path_factory.mktemp("hostile") / "ball.glb"
    trimesh.creation.icosphere(subdivisions=2).export(path)
    return comfy.upload(path)


def base_graph(mesh_file: str) -> dict:
    """Every pack node with a FLOAT input (but LightControlNetApply), small, wired to outputs."""
    turntable = {"orbit": "light", "frames": 1, "size": 64, "elevation_deg": 15.0, "exposure": 1.0}
    return {
        "1": load_mesh(mesh_file),
        "2": node(
            "FlashTexEnvironmentLight", environment="built-in: studio", rotation_deg=0.0, intensity=1.0
        ),
        "3": node(
            "FlashTexViews",
            azimuths_deg="0, 180, -75, 75",
            elevations_deg="0, 0, 15, 15",
            distance=5.0,
            fov_deg=30.0,
        ),
        "4": node(
            "FlashTexProceduralTexture",
            pattern="checker",
            frequency=4.0,
            roughness=0.5,
            metallic=0.0,
            bump=0.0,
        ),
        "5": hash_grid(levels=4, log2_table_size=12, hidden=16, init_steps=5),
        "6": node("FlashTexRenderTurntable", mesh=["1", 0], texture=["4", 0], light=["2", 0], **turntable),
        "7": node("PreviewImage", images=["6", 0]),
        "8": node(
            "FlashTexRenderLightCondition",
            mesh=["1", 0],
            mode="light",
            tile_size=64,
            grid_rows=2,
            supersample=1,
            views=["3", 0],
        ),
        "9": node("FlashTexGridSplit", image=["8", 0], rows=2, cols=2),
        "10": sds_optimize(["1", 0], ["5", 0], ["9", 0], iterations=1, resolution=64, views=["8", 1]),
        "11": node("FlashTexRenderTurntable", mesh=["10", 1], texture=["10", 0], **turntable),
        "12": node("PreviewImage", images=["11", 0]),
        "13": node(
            "FlashTexStage2Settings",
            lr=0.01,
            lambda_recon=1000.0,
            lambda_reg=10.0,
            lambda_metallic_binary=10.0,
            lambda_roughness_smooth=100.0,
            lambda_bump=10.0,
            lambda_fill=10.0,
            occlusion=False,
            jitter_deg=1.0,
            pixel_jitter=1.0,
            warmup=50,
        ),
        "14": node(
            "FlashTexSDSOptimizeV2",
            mesh=["1", 0],
            texture=["5", 0],
            reference_views=["9", 0],
            views=["8", 1],
            settings=["13", 0],
            iterations=1,
            resolution=64,
            seed=0,
        ),
        "15": node("FlashTexRenderTurntable", mesh=["14", 1], texture=["14", 0], **turntable),
        "16": node("PreviewImage", images=["15", 0]),
    }


def export_graph(loader: dict, prefix: str) -> dict:
    """``loader`` -> a procedural texture baked and exported: the smallest graph with an output."""
    texture = {"pattern": "position", "frequency": 4.0, "roughness": 0.5, "metallic": 0.0, "bump": 0.0}
    bake = {"resolution": 512, "unwrap": "auto", "unwrap_part_faces": 8000}
    return {
        "1": loader,
        "2": node("FlashTexProceduralTexture", **texture),
        "3": node("FlashTexBakeUV", mesh=["1", 0], texture=["2", 0], **bake),
        "4": node("FlashTexExportGLB", baked=["3", 0], filename_prefix=prefix),
    }


def float_inputs(info: dict) -> list[tuple[str, str]]:
    pairs = []
    for class_type, spec in sorted(info.items()):
        if not class_type.startswith(PACK_PREFIX):
            continue
        for group in ("required", "optional"):
            for name, (kind, *_) in spec["input"].get(group, {}).items():
                if kind == "FLOAT":
                    pairs.append((class_type, name))
    return pairs


@pytest.fixture(scope="module")
def ready(comfy, ball):
    graph = base_graph(ball)
    result = comfy.run(graph)
    assert result.ok, result.error_text() + comfy.log_tail(60)
    return graph


def test_every_pack_float_input_is_covered(comfy, ready):
    covered = {n["class_type"] for n in ready.values()} | TESTED_WITH_MODELS
    missing = {c for c, _ in float_inputs(comfy.object_info())} - covered
    assert not missing, f"pack nodes with FLOAT inputs missing from the hostile-number tests: {missing}"


def test_float_inputs_refuse_nan_and_infinity_naming_the_input(comfy, ready):
    targets = {n["class_type"]: i for i, n in ready.items()}
    tried, pairs = 0, float_inputs(comfy.object_info())
    for k, (class_type, name) in enumerate(pairs):
        if class_type in TESTED_WITH_MODELS:
            continue
        node_id = targets[class_type]
        for value in HOSTILE:
            graph = json.loads(json.dumps(ready))
            graph[node_id]["inputs"][name] = value
            answer, result = queue_json(comfy, graph)
            refused = refused_inputs(answer, result, node_id)
            assert refused == [name], (class_type, name, value, answer, result)
            tried += 1
        if k + 1 == len(pairs) or pairs[k + 1][0] != class_type:
            assert comfy.run(ready).ok  # the server goes on after each node's refusals
    assert tried >= 3 * 20


def test_nan_over_a_link_is_refused_at_execution(comfy, ready):
    graph = json.loads(json.dumps(ready))
    graph["20"] = node("PrimitiveFloat", value=math.nan)
    graph["6"]["inputs"]["exposure"] = ["20", 0]
    answer, result = queue_json(comfy, graph)
    assert refused_inputs(answer, result, "6") == ["exposure"]
    assert (
        "FlashTex RenderTurntable: exposure must be a finite number in [0.01, 100]. Got nan"
        in (result.error["exception_message"])
    )


@pytest.mark.parametrize("text", ["nan", "inf", "1e308", "-1e309", "0, 180, nan, 75"])
@pytest.mark.parametrize("which", ["azimuths_deg", "elevations_deg"])
def test_views_angle_strings_refuse_non_finite_and_huge_numbers(comfy, ready, which, text):
    graph = json.loads(json.dumps(ready))
    graph["3"]["inputs"][which] = text
    result = comfy.run(graph)
    assert refused_inputs({}, result, "3") == [which], result.error
    assert f"FlashTex Views: {which} must be finite numbers in [" in result.error["exception_message"]


def test_refusals_leave_earlier_results_and_the_server_runs_on(comfy, ready):
    graph = json.loads(json.dumps(ready))
    graph["6"]["inputs"]["elevation_deg"] = math.nan
    answer, result = queue_json(comfy, graph)
    assert refused_inputs(answer, result, "6") == ["elevation_deg"]
    again = comfy.run(ready)
    assert again.ok and again.outputs["7"]["images"], again.error_text()


def peak_rss_mib(pid: int) -> float:
    """The process's peak resident memory (``VmHWM``) in MiB."""
    status = Path(f"/proc/{pid}/status").read_text()
    return int(status.split("VmHWM:")[1].split()[0]) / 1024


def refused(comfy, graph: dict) -> tuple[PromptResult, float]:
    """Run ``graph``, and how far the server's peak memory rose meanwhile, in MiB (the peak is
    reset first): a refusal before the work allocates nothing much; the work itself would need
    gigabytes. A memory check, not a clock, so a loaded machine cannot fail it."""
    Path(f"/proc/{comfy.pid}/clear_refs").write_text("5")  # reset VmHWM to the current RSS
    before = peak_rss_mib(comfy.pid)
    answer, result = queue_json(comfy, graph)
    assert not answer.get("node_errors") and result is not None, answer
    return result, peak_rss_mib(comfy.pid) - before


# Far below what any of the refused jobs would allocate (from 2.5 GB to over 100 GB).
NOTHING_MUCH_MIB = 256


BUDGET = "needs about"


def test_5000_views_at_tile_2048_are_refused_by_the_budget(comfy, ready):
    graph = json.loads(json.dumps(ready))
    graph["3"]["inputs"].update(
        azimuths_deg=", ".join(str(i % 360) for i in range(5000)), elevations_deg="10"
    )
    graph["8"]["inputs"].update(tile_size=2048, grid_rows=8)
    result, grown = refused(comfy, graph)
    assert result.error["node_id"] == "8", result.error
    message = result.error["exception_message"]
    assert message.startswith("FlashTex RenderLightCondition: 5000 views at 2048x2048"), message
    assert BUDGET in message and "is free; lower the number of views, tile_size or supersample" in message
    assert grown < NOTHING_MUCH_MIB, grown
    assert comfy.run(ready).ok


def test_360_frame_turntable_at_2048_is_refused_by_the_budget(comfy, ready):
    graph = json.loads(json.dumps(ready))
    graph["6"]["inputs"].update(frames=360, size=2048)
    result, grown = refused(comfy, graph)
    message = result.error["exception_message"]
    assert message.startswith("FlashTex RenderTurntable: 360 frames at 2048x2048 needs about"), message
    assert "lower frames or size" in message
    assert grown < NOTHING_MUCH_MIB, grown
    assert comfy.run(ready).ok


def test_a_large_mesh_under_a_50_million_face_limit_is_refused_by_the_budget(comfy):
    # A binary STL of 50 million (degenerate) triangles: 2.5 GB long, sparse on disk, copied
    # into input/ as a user does with files over the upload limit.
    path = comfy.input_dir / "huge.stl"
    faces = 50_000_000
    with open(path, "wb") as f:
        f.write(b"\0" * 80 + faces.to_bytes(4, "little"))
        f.truncate(84 + 50 * faces)
    graph = export_graph(load_mesh(path.name, max_faces=50_000_000), "flashtex/huge")
    try:
        result, grown = refused(comfy, graph)
        message = result.error["exception_message"]
        assert message.startswith("FlashTex LoadMesh: loading 50000000 triangles needs about"), message
        assert "of RAM" in message and "decimate" in message
        assert grown < NOTHING_MUCH_MIB, grown
        graph["1"]["inputs"]["max_faces"] = 1000  # the face limit is still checked first, as quickly
        result, grown = refused(comfy, graph)
        assert "has 50000000 triangles, over the limit of 1000" in result.error["exception_message"]
        assert grown < NOTHING_MUCH_MIB, grown
    finally:
        path.unlink()


def test_a_path_outside_input_is_one_error_on_mesh_file(comfy):
    result = comfy.run(export_graph(load_mesh("../../etc/passwd"), "flashtex/outside"))
    assert result.status_code == 400
    errors = result.error["node_errors"]["1"]["errors"]
    assert [e["extra_info"]["input_name"] for e in errors] == ["mesh_file"], errors
