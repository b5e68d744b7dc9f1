"""Why the fit explains metal as a coloured dielectric: the loss landscape per part, and fits.

The metal asset of the Blender benchmark (``fidelity_cases.metal_mesh``), Cycles' references at the
4 canonical views under the studio HDRI (cached in ``bench/out/blender-cache`` like the fidelity
bench's). Two questions:

``--landscape``: the reconstruction's loss (the reference-images workflow's forward model: split
sum and shadows, every pixel, no jitter, SSIM included) on the pixels of each part, for the true
material, the material a fit ends at, and the straight path between them, one part moved at a
time with the others at their truth. Also the truth with each part's metallic moved alone.

Fits (default): ``train_texture`` on the references under each variant named by ``--variants``
(the names of :data:`VARIANTS`), then each part's mean albedo, roughness and metallic over
random surface points, the final reconstruction loss, and the metallic error on metal and
dielectric parts. ``parts`` and ``part-specular`` are diagnostics that know the truth's parts
(one constant material a part; a free albedo with one metallic and roughness a part); the
``*parts*`` variants with ``lambda_parts`` are the library's own, which finds the parts itself
(:mod:`flashtex.stage2.part_materials`).

    .venv/bin/python bench/bench_metal_fit.py [--resolution 256] [--iterations 150] [--variants base,gltf]
    .venv/bin/python bench/bench_metal_fit.py --landscape [--variants base]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from blender_fidelity import blender_render, write_exr  # noqa: E402
from fidelity_cases import display, metal_mesh  # noqa: E402

from flashtex.light.builtin import load_environment, studio_environment  # noqa: E402
from flashtex.light.prefiltered import EnvironmentLight  # noqa: E402
from flashtex.mesh.load import load_mesh  # noqa: E402
from flashtex.mesh.surface_points import SurfaceSampler  # noqa: E402
from flashtex.render.cameras import canonical_cameras  # noqa: E402
from flashtex.render.gbuffer import RenderMesh  # noqa: E402
from flashtex.stage2.config import OptimizeConfig, compose_recipe  # noqa: E402
from flashtex.stage2.context import StepContext  # noqa: E402
from flashtex.stage2.reconstruction import ReconstructionTerm  # noqa: E402
from flashtex.stage2.train import train_texture  # noqa: E402
from flashtex.texture.bake import BakedMesh, bake_field, ensure_uv  # noqa: E402
from flashtex.texture.gltf import write_glb  # noqa: E402
from flashtex.texture.hashgrid import HashGridConfig, HashGridField  # noqa: E402

PARTS = ("base", "copper", "gold", "aluminium", "red", "white")

# name: (HashGridConfig overrides, OptimizeConfig overrides)
VARIANTS: dict[str, tuple[dict, dict]] = {
    "base": ({}, {}),
    "gltf": ({"ranges": "gltf"}, {}),
    "gltf-no-priors": ({"ranges": "gltf"}, {"lambda_metallic_binary": 0.0}),
    "gltf-no-ssim": ({"ranges": "gltf"}, {"ssim_weight": 0.0}),
    "gltf-no-reg": ({"ranges": "gltf"}, {"lambda_reg": 0.0}),
    "base-no-priors": ({}, {"lambda_metallic_binary": 0.0}),
    "coarse": ({"levels": 8}, {}),
    "parts": ({"parts": True}, {"lr": 0.05}),
    "parts-gltf": ({"ranges": "gltf"}, {"lambda_parts": 100.0}),
    "sampled": ({"ranges": "gltf"}, {"specular": "sampled", "ssim_weight": 0.2}),
    "sampled-no-ssim": ({"ranges": "gltf"}, {"specular": "sampled", "ssim_weight": 0.0}),
    "sampled-parts": ({"ranges": "gltf"}, {"specular": "sampled", "lambda_parts": 100.0, "ssim_weight": 0.2}),
    "sampled-parts-no-ssim": (
        {"ranges": "gltf"},
        {"specular": "sampled", "lambda_parts": 100.0, "ssim_weight": 0.0},
    ),
    "parts-paper": ({}, {"lambda_parts": 100.0}),
    "part-specular": ({"part_specular": True}, {}),
    "gltf-part-specular": ({"part_specular": True, "ranges": "gltf"}, {}),
    "parts-no-ssim": ({"parts": True}, {"lr": 0.05, "ssim_weight": 0.0}),
    "gltf-coarse": ({"ranges": "gltf", "levels": 8}, {}),
}


def references(res: int, samples: int, work: Path):
    """(mesh, truth, refs (4, res, res, 4) linear RGBA from Cycles, light) of the metal asset."""
    mesh, truth = metal_mesh()
    mesh = ensure_uv(replace(mesh, to_world=np.eye(4)), "auto", 1024)  # normalised space, as the cameras
    env = studio_environment().numpy()
    hdri = work / "studio.exr"
    write_exr(hdri, env)
    light = EnvironmentLight(load_environment(hdri))
    glb = Path(write_glb(BakedMesh(mesh, bake_field(mesh, truth, 1024)), work / "metals_truth.glb"))
    refs = blender_render([(glb, hdri, canonical_cameras(), res, "refs")], samples, work)["refs"]
    return load_mesh(glb), truth, refs, light


def part_means(field, mesh, truth, points: int = 65536) -> dict[str, np.ndarray]:
    """Each part's mean albedo (3), roughness, metallic of ``field`` over random surface points."""
    rm = RenderMesh.from_mesh(mesh)
    sampler = SurfaceSampler(rm.v_pos, rm.t_pos_idx)
    p = sampler.points(*sampler.sample(points, torch.Generator().manual_seed(1)))
    with torch.no_grad():
        out = field(p)
    k = truth.part_of(p)
    rows = {}
    for i, name in enumerate(PARTS):
        sel = k == i
        rows[name] = np.concatenate(
            [out[c][sel].mean(0).numpy() for c in ("albedo", "roughness", "metallic")]
        )
    return rows


class Blend:
    """The material ``a`` with part ``part`` moved ``t`` of the way to ``b`` (fields of points)."""

    def __init__(self, a, b, part_of, part: int, t: float, keys=("albedo", "roughness", "metallic")):
        self.a, self.b, self.part_of, self.part, self.t, self.keys = a, b, part_of, part, t, keys

    def __call__(self, p):
        out = dict(self.a(p))
        if self.t == 0:
            return out
        moved = (self.part_of(p) == self.part)[:, None].to(p)
        other = self.b(p)
        for k in self.keys:
            out[k] = out[k] + moved * self.t * (other[k] - out[k])
        return out


class Constant:
    """Part-wise constant material from :func:`part_means` rows (normal flat)."""

    def __init__(self, rows: dict, part_of) -> None:
        table = torch.tensor(np.stack([rows[n] for n in PARTS]), dtype=torch.float32)
        self.table, self.part_of = table, part_of

    def __call__(self, p):
        row = self.table[self.part_of(p)].to(p)
        normal = torch.zeros_like(p)
        normal[:, 2] = 1
        return {"albedo": row[:, :3], "roughness": row[:, 3:4], "metallic": row[:, 4:5], "normal": normal}


def part_losses(field, mesh, truth, refs_display, light, res: int) -> list[float]:
    """The deterministic reconstruction loss on each part's pixels (L2 only, x1000) and the whole
    (L2 + SSIM, as the term)."""
    rm = RenderMesh.from_mesh(mesh)
    config = compose_recipe("cpu", resolution=res, occlusion=True, jitter_deg=0.0, pixel_jitter=0.0,
                            pixel_fraction=1.0)  # fmt: skip
    term = ReconstructionTerm.from_config(refs_display, canonical_cameras(), light, config)
    ctx = StepContext(0, field, rm, config, torch.Generator().manual_seed(0))
    with torch.no_grad():
        whole = float(term(ctx))
        image = term.last_render
        target = term.target(res)
        from flashtex.render.gbuffer import surface

        surf = surface(rm, canonical_cameras(), res, res)
        k = torch.full(surf.mask.shape, -1, dtype=torch.long)
        k[surf.mask] = truth.part_of(surf.points[surf.mask])
        err = ((image - target) ** 2).mean(-1)
        out = [1000 * float(err[k == i].mean()) for i in range(len(PARTS))]
    return out + [whole]


class PartField(torch.nn.Module):
    """One material a part (the truth's parts: an oracle segmentation), glTF ranges, from logits."""

    def __init__(self, part_of, parts: int = len(PARTS)) -> None:
        super().__init__()
        self.part_of, self.logits = part_of, torch.nn.Parameter(torch.zeros(parts, 5))
        from flashtex.texture.ranges import GLTF_RANGES

        self.ranges = GLTF_RANGES

    def forward(self, p):
        s = torch.sigmoid(self.logits)[self.part_of(p)]
        normal = torch.zeros_like(p)
        normal[:, 2] = 1
        rough = 0.08 + 0.92 * s[:, 3:4]
        return {"albedo": s[:, :3], "roughness": rough, "metallic": s[:, 4:5], "normal": normal}


class PartSpecularField(torch.nn.Module):
    """A hash grid's albedo and normal, and one metallic and roughness a part (oracle parts)."""

    def __init__(self, part_of, grid: HashGridConfig, parts: int = len(PARTS)) -> None:
        super().__init__()
        self.grid, self.part = HashGridField(grid), PartField(part_of, parts)
        self.ranges = self.grid.ranges

    def forward(self, p):
        out, part = dict(self.grid(p)), self.part(p)
        low, high = self.ranges.metallic
        out["metallic"] = low + (high - low) * part["metallic"]
        out["roughness"] = part["roughness"]
        return out


def fit(mesh, truth, refs_display, light, args, name: str):
    grid, recipe = dict(VARIANTS[name][0]), VARIANTS[name][1]
    config = OptimizeConfig(iterations=args.iterations, resolution=args.resolution, occlusion=True,
                            jitter_deg=0.0, **recipe)  # fmt: skip
    t0 = time.perf_counter()
    if grid.pop("parts", False):
        field = PartField(truth.part_of)
    elif grid.pop("part_specular", False):
        field = PartSpecularField(truth.part_of, HashGridConfig(**grid))
    else:
        field = HashGridField(HashGridConfig(**grid))
    result = train_texture(mesh, field, refs_display, canonical_cameras(), light, config,
                           warmup=args.iterations)  # fmt: skip
    seconds = time.perf_counter() - t0
    return result, seconds


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--resolution", type=int, default=256)
    ap.add_argument("--iterations", type=int, default=150)
    ap.add_argument("--samples", type=int, default=32, help="Cycles samples per pixel")
    ap.add_argument("--variants", default="base,gltf")
    ap.add_argument("--landscape", action="store_true")
    args = ap.parse_args()
    torch.set_num_threads(2)
    work = Path(tempfile.mkdtemp(prefix="flashtex-metal-fit-"))
    mesh, truth, refs, light = references(args.resolution, args.samples, work)
    refs_display = display(refs).float()
    truth_rows = part_means(truth, mesh, truth)
    report = {"truth": {k: v.tolist() for k, v in truth_rows.items()}, "fits": {}}
    print("part        albedo (linear)          rough  metal")
    for name in args.variants.split(","):
        result, seconds = fit(mesh, truth, refs_display, light, args, name)
        rows = part_means(result.field, mesh, truth)
        last = result.losses[-10:]
        recon = float(np.mean([x.get("recon", np.nan) for x in last]))
        metal_err = np.mean([abs(rows[p][4] - truth_rows[p][4]) for p in ("copper", "gold", "aluminium")])
        diel_err = np.mean([abs(rows[p][4] - truth_rows[p][4]) for p in ("base", "red", "white")])
        print(f"\n[{name}] {seconds:.0f} s, recon loss (last 10) {recon:.3f}, mean |metallic error| "
              f"metal {metal_err:.3f} dielectric {diel_err:.3f}")  # fmt: skip
        for p in PARTS:
            r, t = rows[p], truth_rows[p]
            print(f"  {p:10s} {r[0]:.3f} {r[1]:.3f} {r[2]:.3f} ({t[0]:.2f} {t[1]:.2f} {t[2]:.2f})  "
                  f"{r[3]:.3f} ({t[3]:.2f})  {r[4]:.3f} ({t[4]:.2f})")  # fmt: skip
        fitted = part_losses(result.field, mesh, truth, refs_display, light, args.resolution)
        at_truth = part_losses(truth, mesh, truth, refs_display, light, args.resolution)
        print("  loss on each part's pixels (L2 x1000), whole (L2 + SSIM):  " + "  ".join(PARTS))
        print("  the fit   " + " ".join(f"{x:8.3f}" for x in fitted))
        print("  the truth " + " ".join(f"{x:8.3f}" for x in at_truth))
        report["fits"][name] = {
            "fitted_losses": fitted,
            "truth_losses": at_truth,
            "rows": {k: v.tolist() for k, v in rows.items()},
            "recon": recon,
            "seconds": seconds,
            "grid": grid_of(name),
            "recipe": VARIANTS[name][1],
        }
        if args.landscape:
            landscape(rows, truth_rows, mesh, truth, refs_display, light, args.resolution, report, name)
    out = Path(__file__).resolve().parent / "out"
    out.mkdir(exist_ok=True)
    (out / f"metal_fit_{int(time.time())}.json").write_text(json.dumps(report, indent=1))


def grid_of(name: str) -> dict:
    grid = dict(VARIANTS[name][0])
    if grid.pop("parts", False):
        return {"parts": True}
    return {"part_specular": grid.pop("part_specular", False), **asdict(HashGridConfig(**grid))}


def landscape(rows, truth_rows, mesh, truth, refs_display, light, res, report, name) -> None:
    """Print the per-part losses along truth -> fit, one part moved at a time."""
    true_c, fit_c = Constant(truth_rows, truth.part_of), Constant(rows, truth.part_of)
    print(f"\n  landscape ({name}): L2 x1000 on each part's pixels; t = 0 truth, 1 the fit's part means")
    print("  moved      t     " + " ".join(f"{p:>9s}" for p in PARTS) + "   whole")
    report.setdefault("landscape", {})[name] = {}
    for i, part in enumerate(PARTS):
        for t in (0.0, 0.25, 0.5, 0.75, 1.0):
            if t == 0 and i > 0:
                continue
            moved = Blend(true_c, fit_c, truth.part_of, i, t)
            losses = part_losses(moved, mesh, truth, refs_display, light, res)
            cells = " ".join(f"{x:9.3f}" for x in losses[:-1])
            print(f"  {part:10s} {t:4.2f}  {cells}  {losses[-1]:.3f}")
            report["landscape"][name][f"{part}@{t}"] = losses
    print("  the truth with one metal's metallic set to m (albedo and roughness true)")
    for i, part in ((1, "copper"), (2, "gold"), (3, "aluminium")):
        for m in (0.0, 0.5, 0.9, 1.0):
            moved = {k: v.copy() for k, v in truth_rows.items()}
            moved[part][4] = m
            losses = part_losses(Constant(moved, truth.part_of), mesh, truth, refs_display, light, res)
            print(f"  {part:10s} m={m:3.1f} " + f"{losses[i]:9.3f}  whole {losses[-1]:.3f}")
            report["landscape"][name][f"{part}:m={m}"] = losses


if __name__ == "__main__":
    main()
