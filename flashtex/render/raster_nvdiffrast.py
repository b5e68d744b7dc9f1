"""The nvdiffrast backend: NVIDIA's CUDA rasteriser, used when ``nvdiffrast.torch`` imports.

Never required (it builds against one CUDA version); triangles crossing the near plane are clipped.
"""

from __future__ import annotations

import torch

from .cameras import Cameras
from .visibility import NEAR_DEPTH, Visibility


def _import_nvdiffrast():
    try:
        import nvdiffrast.torch as dr
    except Exception:  # ImportError, or a broken CUDA extension build: then it is just absent
        return None
    return dr


_NVDIFFRAST_CONTEXTS: dict = {}


def _rasterize_nvdiffrast(
    v_pos: torch.Tensor, t_pos_idx: torch.Tensor, cameras: Cameras, height: int, width: int
) -> Visibility:
    """nvdiffrast's CUDA rasteriser with OpenGL clip coordinates built from the cameras.

    nvdiffrast returns (u, v, z/w, triangle_id + 1) per pixel with image row 0 at the bottom
    (clip y = -1); ``u`` weights vertex 0, ``v`` vertex 1 and ``1 - u - v`` vertex 2.
    """
    dr = _import_nvdiffrast()
    device = v_pos.device
    ctx = _NVDIFFRAST_CONTEXTS.get(device)
    if ctx is None:
        ctx = _NVDIFFRAST_CONTEXTS.setdefault(device, dr.RasterizeCudaContext(device=device))
    cams = cameras.to(device, torch.float32)
    n = len(cams)
    homo = torch.cat([v_pos, torch.ones_like(v_pos[:, :1])], dim=1)
    v_cam = torch.einsum("nij,vj->nvi", cams.world_to_cam, homo)  # (N, V, 4)
    d = -v_cam[..., 2]
    # Near and far planes per camera around the mesh (near clipped at NEAR_DEPTH).
    near = (0.9 * d.amin(dim=1)).clamp(min=NEAR_DEPTH)
    far = torch.maximum(1.1 * d.amax(dim=1), near * 2.0)
    tan_half = torch.tan(torch.deg2rad(cams.fov_deg) * 0.5)
    proj = torch.zeros(n, 4, 4, dtype=torch.float32, device=device)
    proj[:, 0, 0] = 1.0 / (tan_half * (width / height))
    proj[:, 1, 1] = 1.0 / tan_half
    proj[:, 2, 2] = -(far + near) / (far - near)
    proj[:, 2, 3] = -2.0 * far * near / (far - near)
    proj[:, 3, 2] = -1.0
    clip = torch.einsum("nij,nvj->nvi", proj, v_cam).contiguous()
    tri = t_pos_idx.to(torch.int32).contiguous()
    rast, _ = dr.rasterize(ctx, clip, tri, resolution=[height, width])
    rast = rast.flip(1)  # row 0 at the top
    face = rast[..., 3].round().to(torch.int64) - 1
    on = face >= 0
    u, v = rast[..., 0], rast[..., 1]
    bary = torch.stack([u, v, 1.0 - u - v], dim=-1).clamp(0.0, 1.0)
    bary = bary / bary.sum(dim=-1, keepdim=True).clamp(min=1e-12)
    bary = torch.where(on[..., None], bary, 0.0)
    # Perspective-correct barycentrics interpolate camera depth exactly (it is affine on a face).
    corner_d = torch.gather(d, 1, t_pos_idx[face.clamp(min=0)].reshape(n, -1)).reshape(n, height, width, 3)
    depth = torch.where(on, (bary * corner_d).sum(dim=-1), 0.0)
    return Visibility(face, bary.to(torch.float32), depth.to(torch.float32))
