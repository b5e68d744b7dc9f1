"""The fidelity benchmarks' cases and metrics: meshes with known materials, held-out cameras,
the back-projection baseline, and masked PSNR / SSIM / map errors.

Used by ``bench_fidelity.py`` (the pack's own renderer as ground truth), ``blender_fidelity.py``
(Blender Cycles as ground truth) and ``bench_fill.py``; imports none of them.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import torch
import trimesh

from flashtex.core.color import linear_to_display, srgb_to_linear
from flashtex.mesh.normalize import normalize_mesh
from flashtex.mesh.normals import crease_normals
from flashtex.mesh.triangle_mesh import Mesh
from flashtex.mesh.vase import vase_mesh
from flashtex.mesh.weld import weld_vertices
from flashtex.render.cameras import Cameras, orbit_cameras
from flashtex.render.raster import rasterize
from flashtex.texture.bake import TextureMaps, fill_gutters, surface_points
from flashtex.texture.procedural import ProceduralField
from flashtex.texture.uv_raster import rasterize_uv


def concatenate_parts(parts: list[trimesh.Trimesh]) -> tuple[np.ndarray, np.ndarray]:
    """The parts' vertices one after another, and their faces re-indexed into them."""
    v = np.concatenate([p.vertices for p in parts])
    offsets = np.cumsum([0] + [len(p.vertices) for p in parts[:-1]])
    f = np.concatenate([p.faces + o for p, o in zip(parts, offsets, strict=True)])
    return v, f


def welded_mesh(parts: list[trimesh.Trimesh], name: str) -> Mesh:
    """The parts as one welded, normalised mesh."""
    v, f, _, _ = weld_vertices(*concatenate_parts(parts))
    v, to_world = normalize_mesh(v)
    return Mesh(v, f, None, to_world, name)


def benchmark_cases() -> list[tuple[Mesh, ProceduralField]]:
    """Concave and self-occluding shapes with thin parts, each with its own known material."""
    chain = []
    for k in range(3):
        t = trimesh.creation.torus(0.5, 0.12, major_sections=48, minor_sections=16)
        if k % 2:
            t.apply_transform(trimesh.transformations.rotation_matrix(math.pi / 2, [1, 0, 0]))
        t.apply_translation([0.75 * (k - 1), 0, 0])
        chain.append(t)
    cap = trimesh.creation.icosphere(3, radius=0.6)
    keep = cap.vertices[cap.faces].mean(axis=1)[:, 2] > 0.1  # an open dome: a thin shell
    cap = trimesh.Trimesh(cap.vertices, cap.faces[keep], process=False)
    stem = trimesh.creation.cylinder(0.12, 1.0, sections=32)
    stem.apply_translation([0, 0, -0.3])
    mushroom = [stem, cap]
    mush = welded_mesh(mushroom, "mushroom")
    mush = Mesh(
        mush.v_pos @ np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], np.float32).T,
        mush.t_pos_idx,
        None,
        mush.to_world,
        "mushroom",
    )  # stand it up (+Z -> +Y)
    return [
        (vase_mesh(), ProceduralField("stripes", 5.0, roughness=0.35, metallic=0.0)),
        (welded_mesh(chain, "chain"), ProceduralField("checker", 3.0, roughness=0.5, metallic=0.7)),
        (mush, ProceduralField("position", roughness=0.6, metallic=0.2)),
    ]


def back_project(mesh: Mesh, refs: torch.Tensor, cams, res: int, tex: int) -> TextureMaps:
    """Texel colour from the reference view that sees its surface point most head-on."""
    raster = rasterize_uv(mesh.v_uv, mesh.t_pos_idx, tex)
    pts = torch.from_numpy(surface_points(mesh.v_pos, mesh.t_pos_idx, raster.face, raster.bary))
    tri = mesh.v_pos[mesh.t_pos_idx[raster.face]]
    fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    fn = torch.from_numpy(fn / np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-12)).float()
    vis = rasterize(torch.from_numpy(mesh.v_pos), torch.from_numpy(mesh.t_pos_idx), cams, res, res)
    best = torch.full((len(pts),), -1.0)
    colour = torch.zeros(len(pts), 3)
    xy, depth = cams.project(pts, res, res)
    for k in range(len(cams)):
        j, i = xy[k, :, 0].floor().long(), xy[k, :, 1].floor().long()
        inside = (j >= 0) & (j < res) & (i >= 0) & (i < res)
        j, i = j.clamp(0, res - 1), i.clamp(0, res - 1)
        seen = inside & (vis.face[k, i, j] >= 0) & ((vis.depth[k, i, j] - depth[k]).abs() < 2e-2)
        view = torch.nn.functional.normalize(cams.eye[k] - pts, dim=-1)
        facing = (fn * view).sum(-1).abs()
        take = seen & (facing > best)
        best = torch.where(take, facing, best)
        colour[take] = refs[k, i[take], j[take]]
    values = torch.zeros(tex * tex, 3)
    ok = best >= 0
    values[torch.from_numpy(raster.texel)[ok]] = torch.from_numpy(srgb_to_linear(colour[ok].numpy())).float()
    mask = torch.zeros(tex * tex, dtype=torch.bool)
    mask[torch.from_numpy(raster.texel)[ok]] = True
    albedo = fill_gutters(values.view(tex, tex, 3), mask.view(tex, tex)).numpy()
    flat = np.zeros((tex, tex, 3), np.float32)
    flat[..., 2] = 1.0
    return TextureMaps(
        albedo,
        np.full((tex, tex, 1), 0.5, np.float32),
        np.zeros((tex, tex, 1), np.float32),
        flat,
        raster.mask(),
    )


def psnr_ssim(a: torch.Tensor, b: torch.Tensor, mask: torch.Tensor) -> tuple[float, float]:
    import kornia

    mse = ((a - b) ** 2)[mask].mean().item()
    psnr = 10 * math.log10(1.0 / max(mse, 1e-12))
    m = mask[..., None].float()
    s = kornia.metrics.ssim((a * m).permute(0, 3, 1, 2), (b * m).permute(0, 3, 1, 2), 11)
    w = mask[:, None].float().expand_as(s)
    return psnr, float((s * w).sum() / w.sum())


def hard_surface_mesh() -> Mesh:
    """Boxes and cylinders with sharp edges (a machined part), each part its own vertices, the
    normals split at the edges."""
    base = trimesh.creation.box([1.6, 0.5, 1.0])
    post = trimesh.creation.cylinder(0.28, 0.9, sections=24)
    post.apply_transform(trimesh.transformations.rotation_matrix(math.pi / 2, [1, 0, 0]))
    post.apply_translation([-0.35, 0.65, 0.0])
    block = trimesh.creation.box([0.5, 0.4, 0.6])
    block.apply_translation([0.45, 0.45, 0.1])
    v, f = concatenate_parts([base, post, block])
    v, to_world = normalize_mesh(v)
    # Hard edges in the normals too (a box's corner vertices are shared): split at 30 degrees,
    # as LoadMesh does for a file without normals. Smooth corner normals would shade the boxes
    # as blobs, which no hard-surface asset looks like.
    vmapping, f, v_nrm = crease_normals(v, f, 30.0)
    return Mesh(v[vmapping].astype(np.float32), f, None, to_world, "hard-surface", v_nrm=v_nrm)


def chain_mesh() -> Mesh:
    """Three interlocked rings (the chain of :func:`benchmark_cases`)."""
    return benchmark_cases()[1][0]


class LinkMaterials:
    """One material per link of :func:`chain_mesh` (links centred on x = -0.55, 0, 0.55 in
    normalised space): red metal, white paint, red metal, roughness 0.4. Unlike the checker,
    whose cell walls cut through the links' insides, what no view sees here is the material of
    the surface round it, as on real multi-part assets."""

    def __call__(self, p: torch.Tensor) -> dict[str, torch.Tensor]:
        # The middle link ends at |x| = 0.2731, the outer ones start at 0.2744.
        metal = (p[:, :1].abs() > 0.2737).to(p.dtype)
        albedo = metal * p.new_tensor([0.8, 0.1, 0.1]) + (1 - metal) * p.new_tensor([0.9, 0.9, 0.8])
        normal = torch.zeros_like(p)
        normal[:, 2] = 1.0
        rough = 0.4 * torch.ones_like(metal)
        return {"albedo": albedo, "roughness": rough, "metallic": 0.9 * metal, "normal": normal}


# Measured linear base colours of glTF metals (metallic 1), beyond the paper's albedo cap of 0.8.
COPPER = (0.955, 0.638, 0.538)
GOLD = (1.0, 0.766, 0.336)
ALUMINIUM = (0.913, 0.922, 0.924)


def metal_parts() -> list[tuple[trimesh.Trimesh, tuple[float, float, float], float, float]]:
    """The parts of the metal asset: ``(mesh, base colour, roughness, metallic)`` each, on a painted
    base (y up): a flat copper block, a gold sphere, an aluminium cylinder (flat cap, curved side),
    a red plastic block and a white ceramic cylinder."""
    base = trimesh.creation.box([2.0, 0.3, 1.2])
    copper = trimesh.creation.box([0.55, 0.55, 0.55])
    copper.apply_translation([-0.6, 0.15 + 0.275, -0.05])
    gold = trimesh.creation.icosphere(3, radius=0.3)
    gold.apply_translation([0.05, 0.15 + 0.3, 0.2])
    alu = trimesh.creation.cylinder(0.22, 0.7, sections=32)
    alu.apply_transform(trimesh.transformations.rotation_matrix(-math.pi / 2, [1, 0, 0]))
    alu.apply_translation([0.65, 0.15 + 0.35, -0.25])
    red = trimesh.creation.box([0.35, 0.3, 0.35])
    red.apply_translation([0.65, 0.15 + 0.15, 0.33])
    white = trimesh.creation.cylinder(0.12, 0.45, sections=24)
    white.apply_transform(trimesh.transformations.rotation_matrix(-math.pi / 2, [1, 0, 0]))
    white.apply_translation([-0.05, 0.15 + 0.225, -0.35])
    return [
        (base, (0.22, 0.32, 0.5), 0.6, 0.0),
        (copper, COPPER, 0.3, 1.0),
        (gold, GOLD, 0.2, 1.0),
        (alu, ALUMINIUM, 0.45, 1.0),
        (red, (0.7, 0.12, 0.1), 0.5, 0.0),
        (white, (0.8, 0.78, 0.74), 0.35, 0.0),
    ]


class PartMaterials:
    """A material per part, found by the part's bounding box (parts are tested in reverse
    order, so a part standing on the base wins on their shared contact face).

    Args:
        boxes: (K, 2, 3) each part's bounding box in the space the points come in.
        albedo: (K, 3); roughness, metallic: (K,).
    """

    def __init__(self, boxes: np.ndarray, albedo, roughness, metallic) -> None:
        self.boxes = torch.as_tensor(np.asarray(boxes), dtype=torch.float32)
        self.albedo = torch.tensor(albedo, dtype=torch.float32)
        self.roughness = torch.tensor(roughness, dtype=torch.float32)
        self.metallic = torch.tensor(metallic, dtype=torch.float32)

    def part_of(self, p: torch.Tensor) -> torch.Tensor:
        """(P,) int64 the part of each point (0, the first part, where no box holds it)."""
        part = torch.zeros(p.shape[0], dtype=torch.long, device=p.device)
        boxes = self.boxes.to(p)
        pad = 1e-4
        for k in range(1, len(boxes)):
            inside = ((p >= boxes[k, 0] - pad) & (p <= boxes[k, 1] + pad)).all(-1)
            part = torch.where(inside, torch.full_like(part, k), part)
        return part

    def __call__(self, p: torch.Tensor) -> dict[str, torch.Tensor]:
        k = self.part_of(p).cpu()
        normal = torch.zeros_like(p)
        normal[:, 2] = 1.0
        return {
            "albedo": self.albedo[k].to(p),
            "roughness": self.roughness[k, None].to(p),
            "metallic": self.metallic[k, None].to(p),
            "normal": normal,
        }


def metal_mesh() -> tuple[Mesh, PartMaterials]:
    """The metal asset (:func:`metal_parts`) normalised, its normals split at 30 degrees, and its
    materials in the normalised space."""
    parts = metal_parts()
    v, f = concatenate_parts([p[0] for p in parts])
    v, to_world = normalize_mesh(v)
    vmapping, f, v_nrm = crease_normals(v, f, 30.0)
    sizes = np.cumsum([0] + [len(p[0].vertices) for p in parts])
    boxes = np.stack([[v[a:b].min(0), v[a:b].max(0)] for a, b in zip(sizes[:-1], sizes[1:], strict=True)])
    materials = PartMaterials(boxes, [p[1] for p in parts], [p[2] for p in parts], [p[3] for p in parts])
    mesh = Mesh(v[vmapping].astype(np.float32), f, None, to_world, "metals", v_nrm=v_nrm)
    return mesh, materials


def assets() -> list[tuple[Mesh, ProceduralField]]:
    """The assets in normalised space (``to_world`` = identity), where the cameras are; the chain
    with part-wise materials (``chain-links``) and the metal asset (``metals``) run only when
    asked for by name."""
    cases = [
        (hard_surface_mesh(), ProceduralField("checker", 2.5, roughness=0.45, metallic=0.0)),
        (vase_mesh(), ProceduralField("stripes", 5.0, roughness=0.35, metallic=0.0)),
        (chain_mesh(), ProceduralField("checker", 3.0, roughness=0.4, metallic=0.9)),
        (replace(chain_mesh(), name="chain-links"), LinkMaterials()),
        metal_mesh(),
    ]
    return [(replace(mesh, to_world=np.eye(4)), truth) for mesh, truth in cases]


def held_out_cameras(n: int, high_deg: float) -> Cameras:
    """``n`` cameras round the mesh between the reference views' azimuths, at elevation
    ``high_deg`` and -10 degrees in turn (distance 5, fov 30 degrees)."""
    az = [22.5 + 360.0 / n * k for k in range(n)]
    el = [high_deg if k % 2 == 0 else -10.0 for k in range(n)]
    return orbit_cameras(az, el, 5.0, 30.0)


def display(rgba: np.ndarray) -> torch.Tensor:
    return linear_to_display(torch.from_numpy(np.ascontiguousarray(rgba[..., :3])))


def masked_psnr(
    a: np.ndarray, b: np.ndarray, truth_alpha: np.ndarray, region: torch.Tensor | None = None
) -> float:
    """PSNR in display sRGB over the pixels the truth covers fully (and lie in ``region``, (N, H, W))."""
    mask = torch.from_numpy(truth_alpha >= 0.999)
    if region is not None:
        mask = mask & region
    mse = ((display(a) - display(b)) ** 2)[mask].mean().item()
    return 10 * math.log10(1.0 / max(mse, 1e-12))


def metal_pixels(mesh: Mesh, truth, cameras: Cameras, res: int) -> torch.Tensor:
    """(N, res, res) bool: the pixels whose surface has a true metallic above 0.5 (the pack's
    rasteriser, the cameras Cycles renders with)."""
    from flashtex.render.gbuffer import RenderMesh, surface

    surf = surface(RenderMesh.from_mesh(mesh), cameras, res, res)
    out = torch.zeros(surf.mask.shape, dtype=torch.bool)
    out[surf.mask] = truth(surf.points[surf.mask])["metallic"][:, 0] > 0.5
    return out


def metallic_errors(ours: TextureMaps, truth: TextureMaps) -> tuple[float, float]:
    """Mean |metallic error| over covered texels of true metal (metallic > 0.5) and of the rest."""
    m = truth.coverage.astype(bool) & ours.coverage.astype(bool)
    metal = truth.metallic[..., 0] > 0.5
    err = np.abs(ours.metallic[..., 0] - truth.metallic[..., 0])
    return float(err[m & metal].mean()) if (m & metal).any() else float("nan"), float(err[m & ~metal].mean())


def map_errors(ours: TextureMaps, truth: TextureMaps) -> tuple[float, float, float, float]:
    """Mean |error| of albedo, roughness, metallic over covered texels, and the mean metallic."""
    m = truth.coverage.astype(bool) & ours.coverage.astype(bool)
    return tuple(
        float(np.abs(getattr(ours, k)[m] - getattr(truth, k)[m]).mean())
        for k in ("albedo", "roughness", "metallic")
    ) + (float(ours.metallic[m].mean()),)
