"""Where the pack's render of metal goes wrong: its error against Cycles, one term made exact at a time.

The metal asset of the Blender benchmark (``fidelity_cases.metal_mesh``: copper, gold and aluminium
beside painted parts) with its true material, at the 4 reference views under the studio HDRI.
Cycles renders the ground truth (multiscatter GGX, the glTF importer's default). The pack renders
the same material with, in turn:

1. ``split sum``: :func:`flashtex.render.shading.shade`, nothing of the mesh in the way;
2. ``split sum + shadow ratios``: what stage 2 trains with today (``occlusion`` on: the ratios of
   :mod:`flashtex.render.occlusion`, blocked directions seeing the mean radiance of the views);
3. ``sampled specular``: the forward model of ``OptimizeConfig.specular="sampled"``, with exact
   rays (Embree, what the CPU uses) and with the shadow maps (what a GPU uses), averaged over many
   draws (what its mean converges to);
4. ``Monte Carlo``: the same BRDF integrated by brute force against the same environment
   (:func:`flashtex.render.shading_reference.shade_monte_carlo`): the split sum made exact;
5. ``+ visibility``: rays cast against the mesh (Embree), a blocked ray sees black: shadows and
   specular occlusion made exact;
6. ``+ one bounce``: a blocked ray sees the surface it hits, that point's own split-sum radiance
   towards it (true material, unshadowed): one bounce of interreflection.

Each row gives masked PSNR (display sRGB, pixels Cycles covers fully) on the metal parts and on
the rest, and the mean of the pack's over Cycles' linear radiance on metal (its bias).

    .venv/bin/python bench/bench_metal_error.py [--resolution 256] [--samples 128] [--cycles-samples 32]

Needs Blender (``bash scripts/setup_blender.sh``) and Embree (``embreex``, the ``embree`` extra).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from blender_fidelity import blender_render, write_exr  # noqa: E402
from fidelity_cases import display, metal_mesh  # noqa: E402

from flashtex.light.builtin import load_environment, studio_environment  # noqa: E402
from flashtex.light.prefiltered import EnvironmentLight  # noqa: E402
from flashtex.render.cameras import canonical_cameras  # noqa: E402
from flashtex.render.gbuffer import RenderMesh, surface  # noqa: E402
from flashtex.render.occlusion import ViewOcclusion  # noqa: E402
from flashtex.render.raster_embree import MeshRaycaster  # noqa: E402
from flashtex.render.sampled_specular import SampledSpecular, ViewRadiance, blocker_for  # noqa: E402
from flashtex.render.shading import shade  # noqa: E402
from flashtex.render.shading_reference import shade_monte_carlo  # noqa: E402
from flashtex.render.visibility import Visibility, interpolate  # noqa: E402
from flashtex.texture.bake import BakedMesh, bake_field, ensure_uv  # noqa: E402
from flashtex.texture.gltf import write_glb  # noqa: E402

RAY_OFFSET = 2e-3  # lift off the surface, in normalised units (the mesh spans [-1, 1])


def psnr(a: torch.Tensor, b: torch.Tensor, mask: torch.Tensor) -> float:
    mse = ((display(a.numpy()) - display(b.numpy())) ** 2)[mask].mean().item()
    return 10 * math.log10(1.0 / max(mse, 1e-12))


class RayIncoming:
    """``incoming`` for :func:`shade_monte_carlo`: the sky where a ray from the point escapes, and
    black (``bounce=False``) or the hit point's split-sum radiance towards the ray (``True``)."""

    def __init__(self, mesh: RenderMesh, truth, light, points, normals, bounce: bool) -> None:
        self.mesh, self.truth, self.light, self.bounce = mesh, truth, light, bounce
        self.caster = MeshRaycaster.cached(mesh.v_pos, mesh.t_pos_idx)
        self.origins = points + normals * RAY_OFFSET

    def __call__(self, index: torch.Tensor, dirs: torch.Tensor) -> torch.Tensor:
        p, s = dirs.shape[:2]
        origins = self.origins[index][:, None].expand(p, s, 3).reshape(-1, 3)
        flat = dirs.reshape(-1, 3)
        face, bary, hit = self.caster.intersect(origins.double().numpy(), flat.double().numpy())
        out = self.light.radiance(flat)
        blocked = torch.from_numpy(face >= 0)
        out[blocked] = 0.0
        if self.bounce and bool(blocked.any()):
            f = torch.from_numpy(face[face >= 0])
            b = torch.from_numpy(bary[face >= 0]).float()
            vis = Visibility(f[None, None], b[None, None], torch.zeros(1, 1, len(f)))
            n = torch.nn.functional.normalize(
                interpolate(self.mesh.v_nrm, self.mesh.t_pos_idx, vis)[0, 0], dim=-1
            )
            towards = -flat[blocked]
            n = torch.where((n * towards).sum(-1, keepdim=True) < 0, -n, n)
            m = self.truth(torch.from_numpy(hit[face >= 0]).float())
            out[blocked] = shade(n, towards, m["albedo"], m["metallic"], m["roughness"], self.light)
        return out.reshape(p, s, 3)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--resolution", type=int, default=256)
    ap.add_argument("--samples", type=int, default=128, help="Monte Carlo samples per pixel")
    ap.add_argument("--cycles-samples", type=int, default=32)
    ap.add_argument("--sampled-draws", type=int, default=32, help="draws averaged for row 3")
    ap.add_argument("--lobe-samples", type=int, default=8, help="row 3: lobe samples a pixel a draw")
    ap.add_argument("--rows", default="all", help="'sampled': only the pack's own models, no Monte Carlo")
    args = ap.parse_args()
    torch.manual_seed(0)
    res = args.resolution
    work = Path(tempfile.mkdtemp(prefix="flashtex-metal-"))
    hdri = work / "studio.exr"
    write_exr(hdri, studio_environment().numpy())
    light = EnvironmentLight(load_environment(hdri))
    mesh, truth = metal_mesh()
    mesh = ensure_uv(replace(mesh, to_world=np.eye(4)), "auto", 1024)  # the GLB in normalised space
    glb = Path(write_glb(BakedMesh(mesh, bake_field(mesh, truth, 1024)), work / "metals_truth.glb"))
    cams = canonical_cameras()
    t0 = time.perf_counter()
    cycles = torch.from_numpy(
        blender_render([(glb, hdri, cams, res, "refs")], args.cycles_samples, work)["refs"]
    )
    print(f"Cycles: {time.perf_counter() - t0:.0f} s", flush=True)
    rm = RenderMesh.from_mesh(mesh)
    surf = surface(rm, cams, res, res)
    full = torch.from_numpy(cycles[..., 3].numpy() >= 0.999) & surf.mask
    m = surf.mask
    pts, nrm, view = surf.points[m], surf.normals[m], surf.view_dirs[m]
    mat = truth(pts)
    metal_px = torch.zeros_like(m)
    metal_px[m] = mat["metallic"][:, 0] > 0.5
    regions = {"metal": full & metal_px, "rest": full & ~metal_px}
    indirect = cycles[..., :3][full].mean(0).float()
    shadows = ViewOcclusion(rm, cams, res, light, indirect, surf=surf)
    occluded = shadows.light_for(surf.points, m)
    args_m = (mat["albedo"], mat["metallic"], mat["roughness"])

    rows = []

    def row(name: str, rgb: torch.Tensor, seconds: float) -> None:
        image = torch.zeros(*m.shape, 3)
        image[m] = rgb.float()
        r = {"model": name, "seconds": round(seconds, 1)}
        for part, region in regions.items():
            r[part] = psnr(image, cycles[..., :3], region)
        r["metal_bias"] = float(image[regions["metal"]].mean() / cycles[..., :3][regions["metal"]].mean())
        rows.append(r)
        print(r, flush=True)

    t = time.perf_counter()
    row("split sum", shade(nrm, view, *args_m, light), time.perf_counter() - t)
    t = time.perf_counter()
    row(
        "split sum + shadow ratios (stage 2 today)",
        shade(nrm, view, *args_m, occluded),
        time.perf_counter() - t,
    )
    views = ViewRadiance(cams, surf.vis.depth, cycles[..., :3].float(), indirect)
    diffuse_lit = occluded.diffuse_only()
    draws = args.sampled_draws
    for label, blocker in (
        ("rays", blocker_for(rm, lambda: shadows.shadows)),
        ("shadow maps", shadows.shadows),
    ):
        t = time.perf_counter()
        specular = SampledSpecular(light, blocker, views, args.lobe_samples)
        mean = 0
        for i in range(draws):
            shift = torch.tensor([(i + 0.5) / draws, (i * 0.6180339887) % 1.0])
            mean = mean + specular.shade(pts, nrm, nrm, view, mat, diffuse_lit, shift) / draws
        row(f"sampled specular, {label} (mean of {draws})", mean, time.perf_counter() - t)
    for name, incoming in (
        ()
        if args.rows == "sampled"
        else (
            ("Monte Carlo (split sum exact)", None),
            ("+ visibility (occlusion exact)", RayIncoming(rm, truth, light, pts, nrm, bounce=False)),
            ("+ one bounce (interreflection)", RayIncoming(rm, truth, light, pts, nrm, bounce=True)),
        )
    ):
        t = time.perf_counter()
        rgb = shade_monte_carlo(
            nrm,
            view,
            *args_m,
            light,
            samples=args.samples,
            diffuse_weight="energy",
            incoming=incoming,
            chunk=256,
        )
        row(name, rgb, time.perf_counter() - t)
    print(
        f"\nthe pack's render of the true material against Cycles ({args.cycles_samples} spp), 4 reference "
        f"views at {res}^2, masked PSNR (dB, display sRGB); Monte Carlo {args.samples} samples a pixel"
    )
    print(f"{'model':44s} {'metal':>6s} {'rest':>6s} {'metal bias':>10s} {'seconds':>8s}")
    for r in rows:
        print(
            f"{r['model']:44s} {r['metal']:6.2f} {r['rest']:6.2f} {r['metal_bias']:10.3f} {r['seconds']:8.1f}"
        )
    out = Path(__file__).resolve().parent / "out"
    out.mkdir(exist_ok=True)
    (out / f"metal_error_{int(time.time())}.json").write_text(
        json.dumps({"args": vars(args), "rows": rows}, indent=1)
    )


if __name__ == "__main__":
    main()
