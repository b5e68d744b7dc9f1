"""The timed stages' log lines: the library writes them, and the benches' reader finds them."""

import logging

import trimesh

from flashtex.core.stage_times import STAGE_MESSAGES, find_stages
from flashtex.light.builtin import studio_environment
from flashtex.light.prefiltered import EnvironmentLight
from flashtex.mesh.triangle_mesh import Mesh
from flashtex.render.cameras import canonical_cameras
from flashtex.render.gbuffer import RenderMesh, render_views
from flashtex.stage2.config import OptimizeConfig
from flashtex.stage2.train import train_texture
from flashtex.texture.hashgrid import HashGridConfig, HashGridField
from flashtex.texture.procedural import ProceduralField


def test_each_message_reads_back_with_its_seconds_in_order():
    fields = {"shadows": (4, 24.84), "part fit": (12, 11, 3, 20.04), "field start": (26.66,)}
    text = "\n".join(f"INFO flashtex: {STAGE_MESSAGES[name] % values}" for name, values in fields.items())
    found = find_stages("noise 1.0 s\n" + text)
    assert [(s.name, s.seconds) for s in found] == [("shadows", 24.8), ("part fit", 20.0),
                                                    ("field start", 26.7)]  # fmt: skip
    assert found[1].line == ("parts: 12, 11 seen by the views, 3 from a metal start; "
                             "one material each fitted in 20.0 s")  # fmt: skip
    assert find_stages("shadows at many reference views measured in 2.0 s") == []


def test_a_run_with_shadows_and_parts_logs_every_timed_stage(caplog):
    ball = trimesh.creation.icosphere(subdivisions=2, radius=0.6)
    mesh = Mesh(ball.vertices.astype("float32"), ball.faces.astype("int64"))
    cams, light = canonical_cameras(), EnvironmentLight(studio_environment())
    refs = render_views(RenderMesh.from_mesh(mesh), ProceduralField("stripes"), cams, light, 64)
    config = OptimizeConfig(iterations=2, resolution=64, occlusion=True, lambda_parts=100.0)
    with caplog.at_level(logging.INFO, logger="flashtex"):
        field = HashGridField(HashGridConfig(levels=2, log2_table_size=8))
        train_texture(mesh, field, refs, cams, light, config)
    assert [s.name for s in find_stages(caplog.text)] == list(STAGE_MESSAGES)
    assert all(s.seconds >= 0 for s in find_stages(caplog.text))
