"""flashtex.render.turntable.render_turntable: frames of a turning light and/or an orbiting camera."""

import numpy as np
import pytest
import torch
from meshes import box_with_uv

from flashtex.light.builtin import studio_environment
from flashtex.light.prefiltered import EnvironmentLight
from flashtex.mesh.normalize import normalize_mesh
from flashtex.mesh.triangle_mesh import Mesh
from flashtex.render.gbuffer import RenderMesh
from flashtex.render.turntable import ORBITS, render_turntable
from flashtex.texture.procedural import ProceduralField

SIZE = 16  # pixels per side: every render here takes milliseconds


@pytest.fixture(scope="module")
def box() -> RenderMesh:
    """The 2 x 1 x 0.5 UV box of tests/meshes.py: its silhouette changes as the camera orbits."""
    tm = box_with_uv()
    v, to_world = normalize_mesh(np.asarray(tm.vertices))
    mesh = Mesh(v, np.asarray(tm.faces, np.int64), np.asarray(tm.visual.uv, np.float32), to_world, "box")
    return RenderMesh.from_mesh(mesh)


@pytest.fixture(scope="module")
def studio() -> EnvironmentLight:
    return EnvironmentLight(studio_environment(16))


@pytest.fixture(scope="module")
def uniform() -> EnvironmentLight:
    """The same light from every direction: turning it changes nothing."""
    return EnvironmentLight(torch.full((8, 16, 3), 0.6))


class SpyLight:
    """Records the angles the turntable turns the light by."""

    def __init__(self, light: EnvironmentLight) -> None:
        self.light, self.angles = light, []

    def rotated(self, angle_deg: float) -> EnvironmentLight:
        self.angles.append(angle_deg)
        return self.light.rotated(angle_deg)


def turn(mesh, light, **kw) -> torch.Tensor:
    kw = {"field": ProceduralField("checker", roughness=0.3), "size": SIZE, "supersample": 1, **kw}
    return render_turntable(mesh, light, **kw)


@pytest.mark.parametrize("orbit", ORBITS)
def test_frame_count_shape_dtype_and_range(box, studio, orbit):
    frames = turn(box, studio, frames=3, orbit=orbit, size=12, supersample=2)
    assert frames.shape == (3, 12, 12, 3) and frames.dtype == torch.float32
    assert float(frames.min()) >= 0.0 and float(frames.max()) <= 1.0
    assert float(frames.max()) > 0.2  # the box is lit, not black
    assert bool((frames[:, 0, 0] == 0).all())  # the corner is background: black


def test_a_turning_light_changes_the_frames_but_not_the_silhouette(box, studio):
    frames = turn(box, studio, frames=4, orbit="light")
    masks = frames.sum(-1) > 0
    assert all(torch.equal(masks[0], m) for m in masks[1:])  # object and camera stay put
    for k in range(1, 4):
        assert float((frames[k] - frames[0]).abs().max()) > 0.05, k


def test_a_light_that_looks_the_same_every_way_gives_still_frames(box, uniform):
    frames = turn(box, uniform, frames=4, orbit="light")
    for k in range(1, 4):
        torch.testing.assert_close(frames[k], frames[0], atol=1e-5, rtol=0)


def test_an_orbiting_camera_changes_the_silhouette(box, uniform):
    masks = turn(box, uniform, frames=4, orbit="camera", elevation_deg=0.0).sum(-1) > 0
    # Seen from the front (azimuth 0) and the side (90) a 2 x 1 x 0.5 box covers different pixels;
    # half a turn shows the back, whose outline mirrors the front's.
    assert int((masks[0] ^ masks[1]).sum()) > 10
    torch.testing.assert_close(masks[2].float(), masks[0].flip(1).float(), atol=0, rtol=0)


@pytest.mark.parametrize(
    "orbit, angles",
    [("light", [0.0, 90.0, 180.0, 270.0]), ("camera", [0.0] * 4), ("both", [0.0, -90.0, -180.0, -270.0])],
)
def test_the_light_turns_a_full_turn_in_equal_steps(box, studio, orbit, angles):
    spy = SpyLight(studio)
    turn(box, spy, frames=4, orbit=orbit)
    assert spy.angles == angles


def test_every_orbit_starts_from_the_same_view(box, studio):
    first = [turn(box, studio, frames=2, orbit=orbit, azimuth_deg=30.0)[0] for orbit in ORBITS]
    for other in first[1:]:
        torch.testing.assert_close(other, first[0], atol=1e-6, rtol=0)


def test_frames_are_the_angles_of_a_full_turn(box, studio):
    # Frame 2 of 4 and frame 1 of 2 are both half a turn.
    torch.testing.assert_close(
        turn(box, studio, frames=4, orbit="both")[2], turn(box, studio, frames=2, orbit="both")[1]
    )


def test_exposure_scales_before_the_display_transfer(box, studio):
    assert float(turn(box, studio, frames=1, exposure=0.0).max()) == 0.0
    dim, bright = turn(box, studio, frames=1, exposure=0.5), turn(box, studio, frames=1, exposure=2.0)
    lit = dim.sum(-1) > 0
    assert bool((bright[lit] >= dim[lit]).all()) and float((bright - dim)[lit].mean()) > 0.05


def test_on_frame_counts_the_frames(box, studio):
    calls = []
    turn(box, studio, frames=3, on_frame=lambda k, n: calls.append((k, n)))
    assert calls == [(1, 3), (2, 3), (3, 3)]


def test_one_frame_is_the_start_view(box, studio):
    assert turn(box, studio, frames=1, orbit="both").shape == (1, SIZE, SIZE, 3)


def test_errors(box, studio):
    with pytest.raises(ValueError, match=r"orbit must be one of \['light', 'camera', 'both'\]. Got 'spin'"):
        turn(box, studio, orbit="spin")
    with pytest.raises(ValueError, match="frames must be >= 1. Got 0"):
        turn(box, studio, frames=0)
    with pytest.raises(ValueError, match="give exactly one of field"):
        render_turntable(box, studio, size=SIZE)
    with pytest.raises(ValueError, match="give exactly one of field"):
        turn(box, studio, maps=object())
