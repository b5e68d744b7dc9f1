"""The surface each pixel of a camera sees (a G-buffer), and PBR renders of a material on it.

Everything here composes :mod:`flashtex.render.raster` (visibility), :mod:`flashtex.render.shading` and a
material source. A user's material is shaded with glTF's BRDF (:func:`flashtex.render.shading.shade`, as
glTF viewers show it); the light-conditioning images keep FlashTex's own shading
(:func:`flashtex.render.shading.shade_condition`), the one LightControlNet was trained on.

Images are ``(N, H, W, 3)`` float32, one per camera, linear, with a black background; the camera
convention is :mod:`flashtex.render.cameras`'.

Device: everything runs where the :class:`RenderMesh` is (``RenderMesh.from_mesh(mesh, device)``
or ``.to(device)``); cameras are moved there, and the light must be there too (``light.to``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields

import torch
import torch.nn.functional as F

from ..core.checks import check_same_device, check_shape
from ..core.color import linear_to_display
from ..core.devices import concrete
from ..mesh.normals import mesh_normals
from ..mesh.tangents import vertex_tangents
from ..mesh.triangle_mesh import Mesh
from .cameras import Cameras
from .raster import rasterize
from .shading import perturb_normal, shade
from .visibility import Visibility, check_mesh, interpolate

MAX_RENDER_SIZE = 4096  # pixels per side of one view's render, supersampling included


@dataclass(frozen=True)
class RenderMesh:
    """A mesh as torch tensors for rendering, with vertex normals and (with UVs) tangents.

    The geometry is checked once, when the mesh is made (:func:`flashtex.render.visibility.check_mesh`), so
    rendering it never reads values back from the device; :meth:`to` moves it without a check.

    Attributes:
        v_pos: (V, 3) float32 normalised positions; t_pos_idx: (F, 3) int64.
        v_nrm: (V, 3) float32 unit vertex normals (:func:`flashtex.mesh.normals.mesh_normals`: the
            file's or crease-split ones of a loaded mesh, hard edges kept).
        v_uv: (V, 2) float32 glTF UVs or None; v_tan: (V, 4) float32 tangents or None.
        All on one device.

    Raises:
        TypeError, ValueError: as :func:`flashtex.render.visibility.check_mesh`, or attributes whose shapes
            or devices do not match the positions.
    """

    v_pos: torch.Tensor
    t_pos_idx: torch.Tensor
    v_nrm: torch.Tensor
    v_uv: torch.Tensor | None = None
    v_tan: torch.Tensor | None = None

    def __post_init__(self) -> None:
        check_mesh(self.v_pos, self.t_pos_idx)
        n = self.v_pos.shape[0]
        for name, width in (("v_nrm", 3), ("v_uv", 2), ("v_tan", 4)):
            t = getattr(self, name)
            if t is None:
                continue
            check_shape(name, t, (n, width))
            check_same_device(name, t, "v_pos", self.v_pos)

    @property
    def device(self) -> torch.device:
        return self.v_pos.device

    def to(self, device: torch.device | str) -> RenderMesh:
        """This mesh with its tensors on ``device`` (``self`` when already there); no new check."""
        device = concrete(device)
        if device == self.device:
            return self
        out = object.__new__(RenderMesh)
        for f in fields(RenderMesh):
            t = getattr(self, f.name)
            object.__setattr__(out, f.name, None if t is None else t.to(device))
        return out

    @staticmethod
    def from_mesh(mesh: Mesh, device: torch.device | str = "cpu") -> RenderMesh:
        """Tensors of ``mesh`` on ``device``: its normals (``mesh_normals``), tangents with UVs."""
        n = mesh_normals(mesh)
        uv = tan = None
        if mesh.v_uv is not None:
            uv = torch.from_numpy(mesh.v_uv.astype("float32"))
            tan = torch.from_numpy(vertex_tangents(mesh.v_pos, n, mesh.v_uv, mesh.t_pos_idx))
        cpu = RenderMesh(
            torch.from_numpy(mesh.v_pos.astype("float32")),
            torch.from_numpy(mesh.t_pos_idx.astype("int64")),
            torch.from_numpy(n),
            uv,
            tan,
        )
        return cpu.to(device)


@dataclass(frozen=True)
class Surface:
    """What each pixel sees. All (N, H, W, C) float32; zeros where ``mask`` is False.

    Attributes:
        vis: the raw visibility; mask: (N, H, W) bool.
        points: world positions; normals: unit shading normals, turned towards the camera;
        view_dirs: unit vectors from the point to the camera; uv, tangents: when the mesh has UVs.
    """

    vis: Visibility
    mask: torch.Tensor
    points: torch.Tensor
    normals: torch.Tensor
    view_dirs: torch.Tensor
    uv: torch.Tensor | None
    tangents: torch.Tensor | None

    def to(self, device: torch.device | str) -> Surface:
        """This surface with every tensor on ``device``."""

        def move(t):
            return None if t is None else t.to(device)

        vis = Visibility(*(move(getattr(self.vis, f.name)) for f in fields(Visibility)))
        return Surface(vis, *(move(getattr(self, f.name)) for f in fields(Surface)[1:]))


def surface(mesh: RenderMesh, cameras: Cameras, height: int, width: int, backend: str = "auto") -> Surface:
    """Rasterise ``mesh`` and interpolate its attributes for every pixel of every camera.

    Runs on the mesh's device (the cameras are moved there); the mesh was checked when it was
    made, so nothing is read back from the device here beyond the rasteriser's chunking.
    """
    cameras = cameras.to(mesh.device)
    vis = rasterize(mesh.v_pos, mesh.t_pos_idx, cameras, height, width, backend=backend, validate=False)
    return surface_from_visibility(mesh, vis, cameras.eye)


def surface_from_visibility(mesh: RenderMesh, vis: Visibility, eye: torch.Tensor) -> Surface:
    """The :class:`Surface` of a rasterised batch: ``vis`` (B, H, W) of any B images (views, or
    tiles cut from views), each seen from the camera centre ``eye`` (B, 3), on the mesh's device."""
    mask = vis.mask()
    points = interpolate(mesh.v_pos, mesh.t_pos_idx, vis)
    normals = F.normalize(interpolate(mesh.v_nrm, mesh.t_pos_idx, vis), dim=-1, eps=1e-12)
    view = F.normalize(eye[:, None, None, :] - points, dim=-1, eps=1e-12)
    # Two-sided shading: open meshes show their inside, which must not render black.
    facing = (normals * view).sum(-1, keepdim=True) < 0
    normals = torch.where(facing, -normals, normals)
    uv = tangents = None
    if mesh.v_uv is not None:
        uv = interpolate(mesh.v_uv, mesh.t_pos_idx, vis)
        tangents = interpolate(mesh.v_tan, mesh.t_pos_idx, vis)
        # A flipped normal flips the frame's handedness too, so B = cross(N, T) w stays put.
        tangents = torch.cat(
            [tangents[..., :3], torch.where(facing, -tangents[..., 3:], tangents[..., 3:])], -1
        )
    m = mask[..., None]
    return Surface(vis, mask, points * m, normals * m, view * m, uv, tangents)


def shade_surface(surf: Surface, material: dict[str, torch.Tensor], light) -> torch.Tensor:
    """Shade per-pixel materials (N, H, W, C each: albedo 3, metallic 1, roughness 1, optional
    tangent-space ``normal`` 3) under ``light``; background black. Returns (N, H, W, 3) linear."""
    n = surf.normals
    if "normal" in material and surf.tangents is not None:
        n = perturb_normal(n, surf.tangents, material["normal"])
    rgb = shade(n, surf.view_dirs, material["albedo"], material["metallic"], material["roughness"], light)
    return rgb * surf.mask[..., None]


def material_from_field(field: Callable, surf: Surface, chunk: int = 1 << 18) -> dict[str, torch.Tensor]:
    """Evaluate a material field (:mod:`flashtex.texture.field`) at the visible points; (N, H, W, C) maps."""
    idx = surf.mask.reshape(-1).nonzero().squeeze(1)
    pts = surf.points.reshape(-1, 3)[idx]
    parts: dict[str, list[torch.Tensor]] = {}
    for start in range(0, len(pts), chunk):
        for k, v in field(pts[start : start + chunk]).items():
            parts.setdefault(k, []).append(v.float())
    out = {}
    for k, vs in parts.items():
        flat = surf.points.new_zeros(surf.mask.numel(), vs[0].shape[1], dtype=torch.float32)
        flat[idx] = torch.cat(vs)
        out[k] = flat.reshape(*surf.mask.shape, -1)
    return out


def material_from_maps(maps, surf: Surface) -> dict[str, torch.Tensor]:
    """Bilinear lookup of baked :class:`~flashtex.texture.bake.TextureMaps` at each pixel's UV."""
    if surf.uv is None:
        raise ValueError("the mesh has no UVs, so baked maps cannot be looked up")
    keys = ("albedo", "metallic", "roughness", "normal")
    stack = torch.cat([torch.from_numpy(getattr(maps, k)) for k in keys], dim=-1).to(surf.uv.device)
    grid = surf.uv * 2.0 - 1.0  # grid_sample: -1 = left/top edge, matching glTF UVs (top-left origin)
    n = grid.shape[0]
    tex = stack.permute(2, 0, 1)[None].expand(n, -1, -1, -1)
    sampled = F.grid_sample(tex, grid, mode="bilinear", padding_mode="border", align_corners=False)
    sampled = sampled.permute(0, 2, 3, 1)
    out, c = {}, 0
    for k, width in zip(keys, (3, 1, 1, 3), strict=True):
        out[k] = sampled[..., c : c + width]
        c += width
    out["normal"] = F.normalize(out["normal"], dim=-1, eps=1e-12)
    return out


def render_views(mesh: RenderMesh, field: Callable, cameras: Cameras, light, resolution: int) -> torch.Tensor:
    """(N, R, R, 3) display-sRGB renders of ``field`` on ``mesh`` at the N ``cameras`` under
    ``light``, black background, no gradient: reference views of a known material (the demo's and
    the benchmarks' stand-ins for stage-1 images, and FlashTex RenderViews')."""
    with torch.no_grad():
        surf = surface(mesh, cameras, resolution, resolution)
        return linear_to_display(shade_surface(surf, material_from_field(field, surf), light))
