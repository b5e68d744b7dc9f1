"""flashtex.demo: the bundled default job writes a valid GLB, and --preview a still and a relight."""

from __future__ import annotations

import numpy as np
import trimesh
from gltf_check import assert_valid
from PIL import Image, ImageSequence

from flashtex.demo import run_demo
from flashtex.mesh.triangle_mesh import Mesh


def test_demo_writes_a_glb_and_its_preview(tmp_path):
    m = trimesh.creation.icosphere(subdivisions=2)
    mesh = Mesh(m.vertices.astype("float32") * 0.8, m.faces.astype("int64"), name="ball")
    lines: list[str] = []
    out = run_demo(
        str(tmp_path / "ball.glb"), mesh, iterations=3, resolution=64, texture_size=512,
        log=lines.append, preview=str(tmp_path / "ball"),
    )  # fmt: skip
    assert_valid(tmp_path / "ball.glb")
    assert len(out["losses"]) == 3 and any("wrote" in line for line in lines)
    still = np.asarray(Image.open(tmp_path / "ball.png"))
    assert still.shape == (2 * 256, 4 * 256, 3)
    assert still[:256].max() > 0 and still[256:].max() > 0  # references above, relit result below
    gif = Image.open(tmp_path / "ball_relight.gif")
    frames = [np.asarray(f.convert("RGB"), dtype=np.float32) for f in ImageSequence.Iterator(gif)]
    assert len(frames) == 24 and np.abs(frames[0] - frames[6]).max() > 10  # the light turns


def test_demo_refuses_a_device_it_cannot_use(tmp_path, capsys):
    from flashtex.cli import main

    assert main(["demo", "-o", str(tmp_path / "x.glb"), "--device", "no-such-device"]) == 2
    assert "--device 'no-such-device' cannot be used here" in capsys.readouterr().err
    assert not (tmp_path / "x.glb").exists()
