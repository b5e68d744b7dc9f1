"""Device follows the data: stage 2 makes no tensor on a device of its own choosing, reads
(almost) nothing back from the device per step, and gives the same run wherever it runs.

Three checks, each able to fail:

* Leak audit: one reconstruction step (with and without occlusion), one SDS step, one bake and
  one light-condition render
  run on CPU inputs inside ``torch.device("meta")``, which makes every tensor created without an
  explicit device a meta tensor: the first op that meets a real tensor raises. A planted factory
  call without a device trips the same harness.
* Host-sync budget: a ``TorchFunctionMode`` counts ``.item/.tolist/.cpu/.numpy`` and tensor
  ``__bool__/__int__/__float__/__index__`` calls by call site. The per-iteration count (the
  difference between a 20- and a 10-iteration run, so once-per-run set-up cancels out) may only
  come from the rasteriser's chunking and the progress preview.
* A run on a second device (CUDA, where present) agrees with the CPU run; with no second
  device that check is reported as skipped.
"""

from __future__ import annotations

import os
import sys
from collections import Counter

import numpy as np
import pytest
import torch
import trimesh
from guidance_stand_in import PoolGuidance
from torch.overrides import TorchFunctionMode

import flashtex
from flashtex.light.builtin import studio_environment
from flashtex.light.prefiltered import EnvironmentLight
from flashtex.mesh.normalize import normalize_mesh
from flashtex.mesh.triangle_mesh import Mesh
from flashtex.render.cameras import canonical_cameras
from flashtex.render.condition import render_light_condition
from flashtex.render.gbuffer import RenderMesh, render_views
from flashtex.stage2.config import OptimizeConfig
from flashtex.stage2.context import StepContext
from flashtex.stage2.reconstruction import ReconstructionTerm
from flashtex.stage2.regularisers import AlbedoSmoothnessTerm
from flashtex.stage2.sds import SDSConfig, SDSTerm
from flashtex.stage2.train import train_texture
from flashtex.texture.bake import bake_field, ensure_uv
from flashtex.texture.hashgrid import HashGridConfig, HashGridField
from flashtex.texture.procedural import ProceduralField

RES = 32


@pytest.fixture(scope="module")
def scene():
    tm = trimesh.creation.torus(1.0, 0.4, major_sections=24, minor_sections=12)
    v, to_world = normalize_mesh(np.asarray(tm.vertices))
    mesh = ensure_uv(Mesh(v, np.asarray(tm.faces, dtype=np.int64), None, to_world, "torus"), resolution=512)
    rm = RenderMesh.from_mesh(mesh)
    light = EnvironmentLight(studio_environment(32))
    cams = canonical_cameras()
    refs = render_views(rm, ProceduralField("checker", 2.0, roughness=0.4), cams, light, RES)
    return mesh, rm, light, cams, refs


def small_field() -> HashGridField:
    return HashGridField(HashGridConfig(levels=4, log2_table_size=10, hidden=16, seed=5))


def stage2_step(scene, kind: str, field: HashGridField) -> torch.Tensor:
    """The gradient of one step's loss (reconstruction + regulariser, or SDS) on ``field``."""
    mesh, rm, light, cams, refs = scene
    field.zero_grad(set_to_none=True)
    tiled = "tiled" in kind  # random tiles: at cached sub-pixel shifts, or rasterised each step
    config = OptimizeConfig(
        resolution=RES, occlusion="occluded" in kind, pixel_fraction=0.25 if tiled else 1.0,
        jitter_deg=1.0 if "orbit" in kind else 0.0 if tiled else OptimizeConfig.jitter_deg,
        specular="sampled" if "sampled" in kind else "split_sum",
    )  # fmt: skip
    ctx = StepContext(60, field, rm, config, torch.Generator().manual_seed(1))
    if kind.startswith("recon"):
        terms = [ReconstructionTerm.from_config(refs, cams, light, config), AlbedoSmoothnessTerm(rm)]
    else:
        terms = [SDSTerm(PoolGuidance(), light, SDSConfig(batch_size=2, canonical_every=0))]
    sum(t(ctx) for t in terms).backward()
    return torch.cat([p.grad.flatten() for p in field.parameters() if p.grad is not None])


def bake(scene) -> np.ndarray:
    return bake_field(scene[0], ProceduralField("checker", 3.0, roughness=0.3), 512).albedo


def condition_render(scene) -> torch.Tensor:
    _, rm, light, cams, _ = scene
    return render_light_condition(rm, cams[:2], light, RES, RES, supersample=2)


WORK = {
    "reconstruction step": lambda s, f: stage2_step(s, "recon", f),
    # Occlusion builds its shadow maps and sphere directions on the first step.
    "occluded reconstruction step": lambda s, f: stage2_step(s, "recon, occluded", f),
    "tiled occluded reconstruction step": lambda s, f: stage2_step(s, "recon, tiled, occluded", f),
    "tiled reconstruction step with orbit jitter": lambda s, f: stage2_step(s, "recon, tiled, orbit", f),
    # The sampled specular builds its blocker (rays or shadow maps) and the views' radiance.
    "tiled occluded reconstruction step, sampled specular": lambda s, f: stage2_step(
        s, "recon, tiled, occluded, sampled", f
    ),
    "SDS step": lambda s, f: stage2_step(s, "sds", f),
    "bake": lambda s, f: bake(s),
    "light-condition render": lambda s, f: condition_render(s),
}


@pytest.mark.parametrize("name", list(WORK))
def test_no_tensor_is_made_on_a_device_of_its_own(scene, name):
    field = small_field()  # an input, made by the caller (as the scene's mesh, light and views)
    expected = WORK[name](scene, field)  # on the CPU, as usual (also fills the FG-table cache)
    with torch.device("meta"):  # a tensor made without a device is now a meta tensor
        got = WORK[name](scene, field)
    assert isinstance(got, np.ndarray) or got.device.type == "cpu"
    np.testing.assert_array_equal(np.asarray(got), np.asarray(expected))


def test_the_audit_catches_a_tensor_made_without_a_device(scene):
    def planted(s):
        return condition_render(s) + torch.zeros(3)  # the defect the audit is there to find

    planted(scene)  # harmless on the CPU...
    with torch.device("meta"), pytest.raises(RuntimeError, match="meta"):
        planted(scene)  # ...caught here


SYNC_NAMES = {"item", "tolist", "cpu", "numpy", "__bool__", "__int__", "__float__", "__index__"}
TORCH_DIR = os.path.dirname(torch.__file__)
OPTIM_DIR = os.path.join(TORCH_DIR, "optim")
PACK_DIR = os.path.dirname(flashtex.__file__)


class HostSyncs(TorchFunctionMode):
    """Counts reads from tensors into Python by call site (``file.py:function``, the first frame
    outside torch). On CUDA only reads of CUDA tensors count. On the CPU every read counts (there
    it cannot tell a read that would wait for a GPU from one that would not), except those of
    :mod:`flashtex.core.draws`, which reads CPU-generator draws by design, and those of torch.optim:
    Adam keeps its step counters on the CPU (unless ``capturable``) on every device."""

    def __init__(self, device: torch.device) -> None:
        super().__init__()
        self.device = device
        self.sites: Counter = Counter()

    def __torch_function__(self, func, types, args=(), kwargs=None):
        name = getattr(func, "__name__", "")
        if name in SYNC_NAMES and args and isinstance(args[0], torch.Tensor):
            if sys._getframe(1).f_code.co_filename.startswith(OPTIM_DIR):
                return func(*args, **(kwargs or {}))
            site = self._site()
            if self.device.type != "cpu":
                if args[0].device.type == self.device.type:
                    self.sites[site] += 1
            elif not site.startswith("flashtex/core/draws.py"):
                self.sites[site] += 1
        return func(*args, **(kwargs or {}))

    @staticmethod
    def _site() -> str:
        frame = sys._getframe(2)
        while frame is not None and frame.f_code.co_filename.startswith(TORCH_DIR):
            frame = frame.f_back
        path = frame.f_code.co_filename
        if path.startswith(PACK_DIR):
            path = "flashtex/" + os.path.relpath(path, PACK_DIR)
        else:
            path = os.path.basename(path)
        return f"{path}:{frame.f_code.co_name}"


def syncs_of_a_run(
    scene, device: torch.device, iterations: int, pixel_fraction: float = 1.0, specular: str = "split_sum"
) -> Counter:
    mesh, rm, light, cams, refs = scene
    rm, light = rm.to(device), light.to(device)
    counter = HostSyncs(device)
    sampled = specular == "sampled"  # with shadows and exact views, as the reference-images workflow
    config = OptimizeConfig(
        iterations=iterations, resolution=RES, pixel_fraction=pixel_fraction, specular=specular,
        occlusion=sampled, jitter_deg=0.0 if sampled else OptimizeConfig.jitter_deg,
    )  # fmt: skip
    with counter:
        train_texture(
            rm, small_field(), refs, cams, light, config,
            warmup=2, guidance=PoolGuidance(), sds=SDSConfig(batch_size=4), device=device,
            on_step=lambda step, total, preview: None,
        )  # fmt: skip
    return counter.sites


# Per step: the rasteriser reads its candidate count and chunk bounds once per view (2 x 4 views
# at every step, reconstruction and SDS alike); the progress preview is copied to the CPU every
# 10th step. Nothing else may read back per step.
PER_STEP_SITES = {"flashtex/render/raster_torch.py:_raster_view", "flashtex/stage2/train.py:_preview"}
PER_STEP_BUDGET = 2 * 4 + 0.1
# Once a run, the unseen fill's pairing (flashtex.stage2.fill.unseen_pairs): a render at the 4 views
# (2 x 4), its sampler's weights and a few counts.
FILL_SETUP = 2 * 4 + 4
# Once a run, random tiles (flashtex.stage2.pixel_tiles): the windows (a render at the 4 views and
# 4 bounds each) and each view's visibility at up to 16 sub-pixel shifts, rasterised when first
# drawn (2 reads a view).
TILES_SETUP = 2 * 4 + 4 * 4 + 2 * 4 * 16
# Once a run, the sampled specular and the shadows it needs: a render at the 4 views (2 x 4), the
# views' mean radiance, the shadow ratios' coverage and the blocker's size.
SAMPLED_SETUP = 2 * 4 + 2 * 4 + 4
# Exact rays (Embree) run on the CPU only: their two array hand-overs a step wait for nothing,
# and on a GPU the shadow maps answer instead (the "shadow maps" case: no read at all).
RAYS_ON_THE_CPU = "flashtex/render/raster_embree.py:along"


@pytest.mark.parametrize(
    "pixel_fraction, specular",
    [(1.0, "split_sum"), (0.25, "split_sum"), (0.25, "sampled"), (0.25, "sampled, shadow maps")],
    ids=["every pixel", "random tiles", "sampled specular", "sampled specular, shadow maps"],
)
def test_host_reads_per_step_stay_within_the_budget(scene, device, pixel_fraction, specular, monkeypatch):
    if specular.endswith("shadow maps"):
        import flashtex.stage2.reconstruction as reconstruction

        monkeypatch.setattr(reconstruction, "blocker_for", lambda mesh, maps: maps())
        specular = "sampled"
    short = syncs_of_a_run(scene, device, 10, pixel_fraction, specular)
    long = syncs_of_a_run(scene, device, 20, pixel_fraction, specular)
    per_step = {site: (long[site] - short[site]) / 10 for site in long | short}
    per_step = {site: n for site, n in per_step.items() if n}
    rays = per_step.pop(RAYS_ON_THE_CPU, 0)
    assert rays <= 2 and (rays == 0 or device.type == "cpu"), rays
    assert set(per_step) <= PER_STEP_SITES, per_step
    assert sum(per_step.values()) <= PER_STEP_BUDGET, per_step
    # The set-up reads once per run (mesh check, sampler weights, loss record, the fill's
    # pairing), not per step.
    tiles = TILES_SETUP if pixel_fraction < 1 else 0
    sampled = SAMPLED_SETUP + 10 * rays if specular == "sampled" else 0
    assert sum(short.values()) <= 10 * PER_STEP_BUDGET + 10 + FILL_SETUP + tiles + sampled, short


def test_the_budget_catches_a_per_step_read(scene, monkeypatch):
    original = AlbedoSmoothnessTerm.__call__

    def planted(self, ctx):
        value = original(self, ctx)
        float(value.detach())  # the defect: a loss read back at every step
        return value

    monkeypatch.setattr(AlbedoSmoothnessTerm, "__call__", planted)
    with pytest.raises(AssertionError, match="test_device.py:planted"):
        test_host_reads_per_step_stay_within_the_budget(
            scene, torch.device("cpu"), 1.0, "split_sum", monkeypatch
        )


def test_a_run_on_the_device_matches_the_cpu_run(scene, device):
    if device.type == "cpu":
        pytest.skip("no second device to compare the CPU run with (CUDA not available)")
    mesh, rm, light, cams, refs = scene
    runs = {}
    for dev in (torch.device("cpu"), device):
        result = train_texture(
            mesh, small_field(), refs, cams, light, OptimizeConfig(iterations=6, resolution=RES, seed=2),
            warmup=2, guidance=PoolGuidance(), sds=SDSConfig(batch_size=2), device=dev,
        )  # fmt: skip
        assert next(result.field.parameters()).device.type == dev.type
        runs[dev.type] = result
    cpu, other = runs["cpu"], runs[device.type]
    for a, b in zip(cpu.losses, other.losses, strict=True):
        assert a.keys() == b.keys()
        for k in a:
            assert b[k] == pytest.approx(a[k], rel=1e-3, abs=1e-5), (k, a, b)


def test_devices_resolve_and_fields_are_copied_not_moved():
    import flashtex.core.devices
    from flashtex.texture.field import field_on

    assert flashtex.core.devices.concrete("cpu") == torch.device("cpu")
    if torch.cuda.is_available():
        assert flashtex.core.devices.concrete("cuda") == torch.empty(0, device="cuda").device
    field = small_field()
    assert field_on(field, "cpu") is field  # already there: no copy
    moved = field_on(field, "meta")  # elsewhere: a copy there, the input stays put (ComfyUI's cache)
    assert moved is not field and next(moved.parameters()).is_meta
    assert next(field.parameters()).device.type == "cpu"
