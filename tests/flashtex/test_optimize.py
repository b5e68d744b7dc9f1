import numpy as np
import pytest
import torch
import torch.nn.functional as F
import trimesh

from flashtex.core.color import linear_to_display
from flashtex.light.builtin import studio_environment
from flashtex.light.prefiltered import EnvironmentLight
from flashtex.mesh.normalize import normalize_mesh
from flashtex.mesh.triangle_mesh import Mesh
from flashtex.render.cameras import canonical_cameras, orbit_cameras
from flashtex.render.gbuffer import RenderMesh, material_from_field, render_views, shade_surface, surface
from flashtex.stage2.config import OptimizeConfig
from flashtex.stage2.loop import optimize_field
from flashtex.stage2.reconstruction import ReconstructionTerm, jittered
from flashtex.stage2.regularisers import AlbedoSmoothnessTerm
from flashtex.stage2.schedule import Schedule
from flashtex.texture.bake import ensure_uv
from flashtex.texture.hashgrid import HashGridConfig, HashGridField
from flashtex.texture.procedural import ProceduralField


@pytest.fixture(scope="module")
def setup():
    tm = trimesh.creation.torus(1.0, 0.4, major_sections=32, minor_sections=16)
    v, to_world = normalize_mesh(np.asarray(tm.vertices))
    mesh = ensure_uv(Mesh(v, np.asarray(tm.faces, dtype=np.int64), None, to_world, "torus"), resolution=512)
    rm = RenderMesh.from_mesh(mesh)
    light = EnvironmentLight(studio_environment(64))
    cams = canonical_cameras()
    refs = render_views(rm, ProceduralField("checker", 2.0, roughness=0.4), cams, light, 64)
    return rm, light, cams, refs


def run(setup, iterations=12, seed=0, device="cpu", field=None):
    rm, light, cams, refs = setup
    rm, light = rm.to(device), light.to(device)
    field = field or HashGridField(HashGridConfig(levels=8, log2_table_size=14, seed=seed))
    cfg = OptimizeConfig(iterations=iterations, resolution=64, seed=seed)
    return field, optimize_field(
        field, rm, [ReconstructionTerm(refs, cams, light), AlbedoSmoothnessTerm(rm)], cfg
    )


def test_loop_lowers_the_reconstruction_loss_and_leaves_the_input_alone(setup, device):
    field = HashGridField(HashGridConfig(levels=8, log2_table_size=14, seed=0))
    before = {k: v.clone() for k, v in field.state_dict().items()}  # taken before the run
    field, result = run(setup, iterations=25, device=device, field=field)
    recon = [r["recon"] for r in result.losses]
    assert np.mean(recon[-5:]) < 0.5 * np.mean(recon[:3])
    assert all(torch.equal(before[k], v) for k, v in field.state_dict().items())
    assert next(field.parameters()).device.type == "cpu"  # the input stays where it was
    trained = result.field.encoding.table
    assert trained.device.type == device.type and not torch.equal(trained.cpu(), field.encoding.table)


def test_deterministic_for_a_seed(setup, device):
    _, a = run(setup, iterations=4, seed=3, device=device)
    _, b = run(setup, iterations=4, seed=3, device=device)
    assert [r["recon"] for r in a.losses] == [r["recon"] for r in b.losses]
    p = torch.rand(50, 3) * 2 - 1
    assert torch.equal(a.field(p)["albedo"], b.field(p)["albedo"])


def test_schedule_alternates_after_warmup():
    s = Schedule(warmup=2, alternate=True)
    assert [s.active("recon", i) for i in range(6)] == [True, True, False, True, False, True]
    assert [s.active("sds", i) for i in range(6)] == [False, False, True, False, True, False]
    assert all(s.active("reg", i) for i in range(6))
    assert all(Schedule().active("recon", i) for i in range(100))


def test_on_step_can_stop_the_loop(setup):
    class Stop(Exception):
        pass

    seen = []

    def on_step(step, total, losses):
        seen.append(step)
        if step == 2:
            raise Stop

    rm, light, cams, refs = setup
    with pytest.raises(Stop):
        optimize_field(
            HashGridField(HashGridConfig(levels=4, log2_table_size=12)),
            rm,
            [ReconstructionTerm(refs, cams, light)],
            OptimizeConfig(iterations=50, resolution=32),
            on_step=on_step,
        )
    assert seen == [1, 2]


def test_reference_count_must_match_cameras(setup):
    rm, light, cams, refs = setup
    with pytest.raises(ValueError, match="got 3 reference views for 4 cameras"):
        ReconstructionTerm(refs[:3], cams, light)


def test_pixel_jitter_fits_whole_pixels_not_their_centres():
    """References that integrate each pixel (as cameras and path tracers do), fitted from fixed
    views: sampling only the pixel centres overfits them, a shift within the pixel per step
    fits the surface between them, which held-out views then see."""
    tm = trimesh.creation.torus(1.0, 0.4, major_sections=32, minor_sections=16)
    v, to_world = normalize_mesh(np.asarray(tm.vertices))
    rm = RenderMesh.from_mesh(Mesh(v, np.asarray(tm.faces, dtype=np.int64), None, to_world, "torus"))
    light = EnvironmentLight(studio_environment(64))
    truth = ProceduralField("checker", 6.0, roughness=0.4)
    res, sub = 32, 4

    def area_render(field, cams):  # 4x4 samples per pixel, averaged
        with torch.no_grad():
            surf = surface(rm, cams, res * sub, res * sub)
            img = linear_to_display(shade_surface(surf, material_from_field(field, surf), light))
            cover = F.avg_pool2d(surf.mask[:, None].float(), sub)[:, 0]
            return F.avg_pool2d(img.permute(0, 3, 1, 2), sub).permute(0, 2, 3, 1), cover > 0.999

    cams = canonical_cameras()
    refs, _ = area_render(truth, cams)
    held = orbit_cameras([20.0, 160.0, -50.0, 100.0], [10.0, -5.0, 25.0, 5.0])
    gt, mask = area_render(truth, held)
    psnr = {}
    for pixel_jitter in (0.0, 1.0):
        cfg = OptimizeConfig(iterations=60, resolution=res)
        field = HashGridField(HashGridConfig(levels=8, log2_table_size=14, seed=0))
        recon = ReconstructionTerm(refs, cams, light, jitter_deg=0.0, pixel_jitter=pixel_jitter)
        result = optimize_field(field, rm, [recon, AlbedoSmoothnessTerm(rm)], cfg)
        out, _ = area_render(result.field, held)
        psnr[pixel_jitter] = -10 * np.log10(((out - gt) ** 2)[mask].mean().item())
    assert psnr[1.0] > psnr[0.0] + 0.8, psnr  # measured: 22.8 against 20.9 dB


def test_pixel_jitter_is_checked():
    with pytest.raises(ValueError, match="pixel_jitter"):
        OptimizeConfig(pixel_jitter=-1.0).validate()


def test_pixel_jitter_stays_within_its_box():
    cams = canonical_cameras()
    gen = torch.Generator().manual_seed(0)
    centre = cams.project(torch.zeros(1, 3), 128, 128)[0][:, 0]
    shifts = torch.stack(
        [
            jittered(cams, 0.0, gen, 1.0, 128).project(torch.zeros(1, 3), 128, 128)[0][:, 0] - centre
            for _ in range(64)
        ]
    )
    assert float(shifts.abs().max()) <= 0.5 + 1e-4
    assert float(shifts.std()) > 0.2  # U(-0.5, 0.5) has a standard deviation of 0.29
    torch.testing.assert_close(jittered(cams, 0.0, gen).world_to_cam, cams.world_to_cam)
