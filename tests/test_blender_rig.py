"""The rig's cameras line up in Blender: Blender imports rig.glb (its own glTF importer) and
renders the mesh's coverage through each camera; it must match the pack's own render at that
view (silhouette IoU >= 0.99).

Needs ``.venv-blender`` (``bash scripts/setup_blender.sh``, which ``.ci/run`` runs); without it
the test is skipped, or fails where ``FLASHTEX_REQUIRE_BLENDER=1`` (CI) says it must run.
"""

from __future__ import annotations

import math
import os
import subprocess
from dataclasses import replace

import numpy as np
import pytest
import torch
from comfy_server import REPO
from PIL import Image
from rigs import TO_WORLD, artist_cameras

from flashtex.light.builtin import default_light
from flashtex.mesh.load import load_mesh
from flashtex.mesh.vase import vase_mesh
from flashtex.render.cameras import turned_by_pixels
from flashtex.render.gbuffer import RenderMesh, surface
from flashtex.render.view_kit import write_view_kit
from flashtex.texture.gltf import plain_glb_bytes

BLENDER_PYTHON = REPO / ".venv-blender" / "bin" / "python"
SIZE = 160


def iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / max(1, (a | b).sum()))


@pytest.fixture(scope="module")
def blender():
    if not BLENDER_PYTHON.exists():
        if os.environ.get("FLASHTEX_REQUIRE_BLENDER") == "1":
            pytest.fail(
                "FLASHTEX_REQUIRE_BLENDER=1 but .venv-blender is missing: run scripts/setup_blender.sh"
            )
        pytest.skip("Blender as a module is not installed (bash scripts/setup_blender.sh)")
    return BLENDER_PYTHON


def test_blender_sees_the_rig_through_its_cameras_as_the_pack_does(blender, tmp_path):
    # The vase (a handle on one side: nothing symmetric hides a wrong turn) in a file whose frame
    # is scaled, turned and moved; six cameras of an artist's own (rolled, off centre, any fov).
    source = tmp_path / "vase.glb"
    source.write_bytes(plain_glb_bytes(replace(vase_mesh(), to_world=TO_WORLD)))
    mesh = load_mesh(source)
    cams = artist_cameras()
    kit = write_view_kit(mesh, cams, tmp_path / "kit", default_light(), SIZE)
    out = tmp_path / "blender"
    run = subprocess.run(
        [str(blender), str(REPO / "tests" / "blender" / "render_rig_masks.py"), kit.rig, str(SIZE), str(out)],
        capture_output=True, text=True, timeout=540, check=False,
    )  # fmt: skip
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    rm = RenderMesh.from_mesh(mesh)
    ours = surface(rm, cams, SIZE, SIZE).mask.numpy()
    # The check can fail: the cameras turned by half a degree on their own centres (a few pixels).
    turn_px = cams.focal_px(SIZE)[:, None] * math.tan(math.radians(0.5)) * torch.tensor([[1.0, 0.0]])
    turned = turned_by_pixels(cams, turn_px, SIZE)
    off = surface(rm, turned, SIZE, SIZE).mask.numpy()
    for i in range(len(cams)):
        theirs = np.asarray(Image.open(out / f"view_{i}.png").convert("L")) > 127
        assert theirs.sum() > 500, f"view_{i}: Blender saw almost nothing"
        print(f"view_{i}: IoU {iou(theirs, ours[i]):.4f}, cameras off by 0.5 deg {iou(theirs, off[i]):.4f}")
        assert iou(theirs, ours[i]) >= 0.99, (i, iou(theirs, ours[i]))
        assert iou(theirs, off[i]) < 0.99, (i, iou(theirs, off[i]))
