"""How much of an environment light each surface point sees: the shadowing a split-sum light lacks.

The split sum (:func:`flashtex.render.shading.shade`) lights every point with the whole environment, as
if nothing else of the mesh were in the way. A path tracer (Blender Cycles) or a photo is not like
that: a block standing on a base darkens the base around it and hides the light in the lower half
of its own faces, and the environment reflected in a face is partly the mesh itself. Fitting a
texture to such references with an unshadowed model paints the shadows into the albedo, which is
wrong under any other light.

This module measures the missing factor, once, for fixed points, and applies it as a multiplier:

* :class:`ShadowMaps` renders the mesh's depth from D directions spread over the sphere
  (:func:`sphere_directions`) with :func:`flashtex.render.raster.rasterize` (nvdiffrast, Embree or torch,
  as present), and tells for any point and direction whether the way to the sky is free: shadow
  mapping with a normal offset, a slope-scaled bias and 2 x 2 percentage-closer filtering.
* :func:`occlusion_factors` turns that visibility into per-point ratios, shadowed over unshadowed:
  for the diffuse term, over the cosine lobe; for the specular term, over the GGX lobe about the
  reflected view direction at a few roughness levels. Blocked directions see the mesh instead of
  the sky; its radiance is taken as one constant (``indirect``, e.g. the mean radiance of the
  references), a one-bounce estimate of the light the mesh sends back.
* :class:`OccludedLight` wraps an :class:`~flashtex.light.prefiltered.EnvironmentLight` with those ratios,
  so :func:`~flashtex.render.shading.shade` shades with shadows unchanged: ``diffuse(n)`` and
  ``specular(r, roughness)`` come back multiplied.

The ratios are exact integrals over the D directions; the absolute values still come from the
light's own noise-free prefilters, which is why coarse directions are enough (256 by default: an
18 degree spacing; lobes narrower than that are widened to it).

Conventions: world space as :mod:`flashtex.render.cameras` (+Y up); points (P, 3), normals (P, 3) unit,
pointing out of the surface towards the viewer; visibilities and ratios float32 in [0, 1] (ratios
may pass 1 where ``indirect`` is brighter than the sky it hides). Everything runs on the device
of the mesh given to :class:`ShadowMaps`.
"""

from __future__ import annotations

import copy
import math

import torch
import torch.nn.functional as F

from ..core.checks import check_range, check_same_device, check_shape
from ..light.ggx import ggx_alpha
from ..light.latlong import dir_to_latlong_uv, latlong_to_dir
from .cameras import Cameras, look_at
from .gbuffer import RenderMesh, Surface, surface
from .raster import available_backends, rasterize

# Roughness levels the specular ratio is measured at; shading interpolates between them.
SPECULAR_LEVELS = (0.25, 0.5, 0.75, 1.0)
DEFAULT_DIRECTIONS = 256
DEFAULT_MAP_SIZE = 256
NEAREST_TABLE_HEIGHT = 128


def sphere_directions(
    count: int, device: torch.device | str = "cpu", dtype: torch.dtype = torch.float32
) -> torch.Tensor:
    """(count, 3) unit directions spread evenly over the sphere (a Fibonacci lattice), each standing
    for ``4 pi / count`` steradians.

    Example:
        >>> d = sphere_directions(64)
        >>> d.shape, bool(torch.allclose(d.norm(dim=-1), torch.ones(64))), abs(float(d.mean(0).norm())) < 0.05
        (torch.Size([64, 3]), True, True)
    """
    check_range("count", count, 1, 1 << 16)
    # The lattice in float64 (float32 on MPS, which has no float64), then cast: the directions of
    # every device and dtype agree to the last bit of float32.
    work = torch.float32 if torch.device(device).type == "mps" else torch.float64
    k = torch.arange(count, device=device, dtype=work) + 0.5
    y = 1.0 - 2.0 * k / count
    r = torch.sqrt((1.0 - y * y).clamp(min=0.0))
    phi = math.pi * (3.0 - math.sqrt(5.0)) * k
    d = torch.stack([r * torch.cos(phi), y, r * torch.sin(phi)], -1)
    return d.to(device=device, dtype=dtype)


class ShadowMaps:
    """Depth maps of a mesh seen from far along each of D directions, to test what blocks the sky.

    Each map is a pinhole view from ``centre + 20 R d`` (R the bounding radius) whose field of
    view just holds the mesh, so its depth at a pixel is the distance to the surface nearest the
    sky in direction ``d``. A point is lit from ``d`` when it is not deeper than that surface.

    Args:
        mesh: the mesh; the maps are made on its device.
        directions: (D, 3) unit directions towards the sky (default :func:`sphere_directions`).
        size: pixels per side of each map, in [16, 4096]; the test resolves ``2 R / size``.
        backend: the rasteriser (:func:`flashtex.render.raster.rasterize`).
        chunk: maps rasterised at once.
    """

    def __init__(
        self,
        mesh: RenderMesh,
        directions: torch.Tensor | None = None,
        size: int = DEFAULT_MAP_SIZE,
        backend: str = "auto",
        chunk: int = 16,
    ) -> None:
        check_range("size", size, 16, 4096)
        v = mesh.v_pos
        if directions is None:
            directions = sphere_directions(DEFAULT_DIRECTIONS, v.device, v.dtype)
        check_shape("directions", directions, ("D", 3))
        check_same_device("directions", directions, "the mesh", v)
        lo, hi = v.amin(0), v.amax(0)
        self.centre = 0.5 * (lo + hi)
        radius = (v - self.centre).norm(dim=-1).amax().clamp(min=1e-6)
        distance = 20.0 * radius
        self.size = int(size)
        self.directions = F.normalize(directions.to(v.dtype), dim=-1)
        eye = self.centre + self.directions * distance
        fov = torch.rad2deg(2.0 * torch.asin(radius * 1.02 / distance)).expand(len(eye)).clone()
        zero = torch.zeros_like(fov)
        self.cameras = Cameras(eye, look_at(eye, self.centre[None]), fov, zero, zero)
        self.texel = float(2.0 * radius * 1.02 / size)  # world size of a map pixel at the mesh
        if backend == "auto" and v.device.type == "cpu" and "embree" in available_backends():
            backend = "embree"  # many small views: Embree beats the torch rasteriser 6x here
        depths = []
        for start in range(0, len(eye), chunk):
            vis = rasterize(
                v, mesh.t_pos_idx, self.cameras[start : start + chunk], size, size, backend, validate=False
            )
            depths.append(torch.where(vis.mask(), vis.depth, torch.full_like(vis.depth, math.inf)))
        self.depth = torch.cat(depths)  # (D, S, S), inf where the sky is seen
        # The nearest of the D directions to any direction, by a lat-long table of 1.4 degree cells.
        cells = latlong_to_dir(NEAREST_TABLE_HEIGHT, 2 * NEAREST_TABLE_HEIGHT, v.device, v.dtype)
        self._nearest = (cells.reshape(-1, 3) @ self.directions.T).argmax(-1)  # (Ht * 2 Ht,)

    def visibility(self, points: torch.Tensor, normals: torch.Tensor) -> torch.Tensor:
        """(P, D) float32 in [0, 1]: how free the way from each point to the sky along each
        direction is (filtered: fractional near a shadow's edge); 0 below the point's horizon.

        Args:
            points: (P, 3) surface points; normals: (P, 3) their unit normals (outwards).
        """
        check_shape("points", points, ("P", 3))
        check_shape("normals", normals, (points.shape[0], 3))
        d = self.directions
        cos = normals @ d.T  # (P, D)
        # Normal offset plus a slope-scaled depth bias: a surface must not shadow itself.
        lifted = points + normals * self.texel
        xy, depth = self.cameras.project(lifted, self.size, self.size)  # (D, P, 2), (D, P)
        sin = (1.0 - cos.T.clamp(0.0, 1.0) ** 2).sqrt()
        bias = self.texel * (1.0 + 2.0 * sin / cos.T.clamp(min=0.2))
        every_map = torch.arange(len(self.directions), device=depth.device)[:, None]
        lit = self._filtered_test(xy, depth - bias, every_map)
        return (lit.T * (cos > 0)).to(torch.float32)

    def nearest(self, dirs: torch.Tensor) -> torch.Tensor:
        """(...) int64: which of the D directions lies nearest each of ``dirs`` (..., 3) (within a
        table cell of 1.4 degrees, at most half the directions' spacing off)."""
        uv = dir_to_latlong_uv(dirs)
        h = NEAREST_TABLE_HEIGHT
        col = (uv[..., 0] * 2 * h).long().clamp(0, 2 * h - 1)
        row = (uv[..., 1] * h).long().clamp(0, h - 1)
        return self._nearest[row * 2 * h + col]

    def along(
        self, points: torch.Tensor, normals: torch.Tensor, dirs: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """How free the way from each point along each of its K directions is, and what blocks it.

        Each direction is tested in the map of the nearest of the D directions (so to about half
        their spacing, 9 degrees at 256), with the bias and filtering of :meth:`visibility`.

        Args:
            points: (P, 3) surface points; normals: (P, 3) their unit normals (outwards);
            dirs: (P, K, 3) unit directions from each point.

        Returns:
            ``(free, hit)``: (P, K) float32 in [0, 1] (0 below the point's horizon) and (P, K, 3)
            the surface the map sees nearest the sky along the direction there: the blocking
            point (the point itself where the map sees sky).
        """
        check_shape("points", points, ("P", 3))
        check_shape("normals", normals, (points.shape[0], 3))
        check_shape("dirs", dirs, (points.shape[0], "K", 3))
        p, k = dirs.shape[:2]
        idx = self.nearest(dirs).reshape(-1)  # (P K,)
        d = self.directions[idx]
        n = normals[:, None].expand(-1, k, -1).reshape(-1, 3)
        cos = (n * d).sum(-1)
        lifted = (points + normals * self.texel)[:, None].expand(-1, k, -1).reshape(-1, 1, 3)
        cams = self.cameras[idx]
        xy, depth = cams.project(lifted, self.size, self.size)  # (P K, 1, 2), (P K, 1)
        xy, depth = xy[:, 0], depth[:, 0]
        sin = (1.0 - cos.clamp(0.0, 1.0) ** 2).sqrt()
        bias = self.texel * (1.0 + 2.0 * sin / cos.clamp(min=0.2))
        free = (
            self._filtered_test(xy, depth - bias, idx) * (cos > 0) * ((n * dirs.reshape(-1, 3)).sum(-1) > 0)
        )
        # The blocking surface: the map's depth at the nearest texel, back along the map's ray.
        s = self.size
        col = xy[:, 0].floor().long().clamp(0, s - 1)
        row = xy[:, 1].floor().long().clamp(0, s - 1)
        z = self.depth.reshape(-1)[(idx * s + row) * s + col]
        z = torch.where(torch.isfinite(z), z, depth)
        f = cams.focal_px(s)
        cam_point = torch.stack([(xy[:, 0] - 0.5 * s) * z / f, -(xy[:, 1] - 0.5 * s) * z / f, -z], -1)
        rot, trans = cams.world_to_cam[:, :3, :3], cams.world_to_cam[:, :3, 3]
        hit = ((cam_point - trans)[:, None, :] @ rot)[:, 0]  # R^T (x - t), rows as vectors
        return free.reshape(p, k).to(torch.float32), hit.reshape(p, k, 3)

    def _filtered_test(self, xy: torch.Tensor, depth: torch.Tensor, maps: torch.Tensor) -> torch.Tensor:
        """Bilinear mix of the four nearest texels' tests ``depth <= map``: ``xy`` (..., 2) and
        ``depth`` (...) in the maps ``maps`` (int64, broadcasting against ``depth``)."""
        s = self.size
        g = xy - 0.5
        x0, y0 = g[..., 0].floor(), g[..., 1].floor()
        fx, fy = g[..., 0] - x0, g[..., 1] - y0
        flat = self.depth.reshape(-1)
        out = torch.zeros_like(depth)
        for dx, dy, w in (
            (0, 0, (1 - fx) * (1 - fy)),
            (1, 0, fx * (1 - fy)),
            (0, 1, (1 - fx) * fy),
            (1, 1, fx * fy),
        ):
            x, y = (x0 + dx).long(), (y0 + dy).long()
            inside = (x >= 0) & (x < s) & (y >= 0) & (y < s)
            sky = flat[(maps * s + y.clamp(0, s - 1)) * s + x.clamp(0, s - 1)]
            out = out + w * ((depth <= sky) | ~inside).to(depth.dtype)
        return out


def occlusion_factors(
    shadows: ShadowMaps,
    points: torch.Tensor,
    normals: torch.Tensor,
    view_dirs: torch.Tensor,
    light,
    indirect: torch.Tensor | None = None,
    chunk: int = 8192,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Shadowed over unshadowed light, per point: ``(diffuse (P, 3), specular (P, L, 3))``.

    With ``V`` the visibility (:meth:`ShadowMaps.visibility`), ``S(d)`` the sky's radiance from
    direction d (``light.specular(d, r_s)``, blurred to the directions' spacing) and ``I`` the
    ``indirect`` radiance that blocked directions see instead::

        ratio = sum_d w(d) (V S(d) + (1 - V) I) / sum_d w(d) S(d)

    with ``w = max(0, n.d)`` for the diffuse ratio, and for the specular ratio at each roughness
    of :data:`SPECULAR_LEVELS` the GGX lobe about ``r = reflect(-v, n)`` as the split sum's
    prefilter weighs it, ``D(r.h) max(0, r.d)`` on the upper hemisphere of n (``h`` the half
    vector of r and d, alpha widened to the directions' spacing). A point with no light in a
    lobe keeps ratio 1.

    Args:
        shadows: the mesh's :class:`ShadowMaps`.
        points, normals, view_dirs: (P, 3) each; normals and view directions unit, towards the
            viewer.
        light: an :class:`~flashtex.light.prefiltered.EnvironmentLight` (its ``specular`` is used).
        indirect: (3,) linear radiance of the mesh as blocked directions see it; default 0 (pure
            shadowing).
        chunk: points at once (memory ~ chunk * D * 64 bytes).
    """
    check_shape("points", points, ("P", 3))
    check_shape("normals", normals, (points.shape[0], 3))
    check_shape("view_dirs", view_dirs, (points.shape[0], 3))
    d = shadows.directions
    spacing = math.sqrt(4.0 * math.pi / d.shape[0])  # radians between neighbouring directions
    sky = light.specular(d, min(1.0, math.sqrt(spacing)))  # (D, 3): roughness^2 = alpha ~ spacing
    indirect = sky.new_zeros(3) if indirect is None else indirect.to(sky)
    levels = torch.tensor(SPECULAR_LEVELS, dtype=d.dtype, device=d.device)
    alphas = (ggx_alpha(levels) ** 2 + spacing**2).sqrt()  # (L,)
    a2 = (alphas * alphas)[None, :, None]  # (1, L, 1)
    diffuse, specular = [], []
    for start in range(0, points.shape[0], chunk):
        p, n, v = (x[start : start + chunk] for x in (points, normals, view_dirs))
        vis = shadows.visibility(p, n)  # (P, D)
        cos = (n @ d.T).clamp(min=0.0)
        r = F.normalize(2.0 * (n * v).sum(-1, keepdim=True) * n - v, dim=-1)
        r_d = r @ d.T  # (P, D)
        # (r.h)^2 of the half vector h of r and d is (1 + r.d) / 2: GGX's D without forming h.
        r_h2 = ((1.0 + r_d) * 0.5).clamp(0.0, 1.0)[:, None]
        lobes = a2 / (math.pi * (r_h2 * (a2 - 1.0) + 1.0) ** 2)  # (P, L, D)
        lobes = lobes * (r_d.clamp(min=0.0) * (cos > 0))[:, None]
        weights = torch.cat([cos[:, None], lobes], 1)  # (P, 1 + L, D)
        # One product gives both sums: the sky seen through the gaps and how much is blocked.
        seen = weights @ torch.cat([vis[..., None] * sky, (1.0 - vis)[..., None]], -1)  # (P, 1 + L, 4)
        shadowed = seen[..., :3] + seen[..., 3:] * indirect
        open_sky = weights @ sky
        ratio = torch.where(open_sky > 1e-12, shadowed / open_sky.clamp(min=1e-12), torch.ones_like(open_sky))
        diffuse.append(ratio[:, 0])
        specular.append(ratio[:, 1:])
    return torch.cat(diffuse), torch.cat(specular)


class OccludedLight:
    """An environment light seen through per-point shadowing ratios (:func:`occlusion_factors`).

    ``diffuse(n)`` and ``specular(r, roughness)`` are the wrapped light's times the ratios
    (the specular one interpolated linearly in roughness between :data:`SPECULAR_LEVELS`,
    clamped at the ends), so :func:`flashtex.render.shading.shade` shades with shadows. The queries
    must be for the points the ratios were made for, in their order: directions (P, 3),
    roughness (P, 1).

    Args:
        light: the :class:`~flashtex.light.prefiltered.EnvironmentLight`.
        diffuse: (P, 3) ratios; specular: (P, L, 3) ratios at the L levels.
    """

    def __init__(self, light, diffuse: torch.Tensor, specular: torch.Tensor) -> None:
        check_shape("specular", specular, (diffuse.shape[0], len(SPECULAR_LEVELS), 3))
        self.light, self.diffuse_ratio, self.specular_ratio = light, diffuse, specular
        self.specular_shadows = True

    def radiance(self, dirs: torch.Tensor) -> torch.Tensor:
        return self.light.radiance(dirs)

    def diffuse_only(self) -> OccludedLight:
        """This light with shadows in ``diffuse`` only; ``specular`` is the open sky's (for
        :func:`flashtex.render.sampled_specular.shade_sampled`, which finds the mesh in the way of
        the specular lobe itself)."""
        out = copy.copy(self)
        out.specular_shadows = False
        return out

    def diffuse(self, normals: torch.Tensor) -> torch.Tensor:
        return self.light.diffuse(normals) * self.diffuse_ratio

    def specular(self, dirs: torch.Tensor, roughness: torch.Tensor) -> torch.Tensor:
        """(P, 3) the light's prefiltered specular times the ratio at ``roughness`` (P, 1)."""
        if not self.specular_shadows:
            return self.light.specular(dirs, roughness)
        first, step, last = (
            SPECULAR_LEVELS[0],
            SPECULAR_LEVELS[1] - SPECULAR_LEVELS[0],
            len(SPECULAR_LEVELS) - 1,
        )
        k = ((roughness - first) / step).clamp(0.0, float(last))
        lower = k.floor().clamp(max=last - 1)
        idx = torch.cat([lower, lower + 1], -1).long()[..., None].expand(-1, -1, 3)  # (P, 2, 3)
        pair = torch.gather(self.specular_ratio, 1, idx)
        ratio = pair[:, 0] + (pair[:, 1] - pair[:, 0]) * (k - lower)
        return self.light.specular(dirs, roughness) * ratio


class ViewOcclusion:
    """The ratios of :func:`occlusion_factors` for every pixel of N fixed views, found again for
    the points of nearby views (the jittered reference cameras of a training step).

    Made once: the views' surfaces, the :class:`ShadowMaps`, the ratios per covered pixel, kept as
    (N, H, W, 3 + 3 L) maps (1 where no surface). :meth:`light_for` projects each point of a
    surface of the same N views (jittered or not) into its unjittered view and takes the ratios of
    the nearest pixel there.

    Args:
        mesh: the mesh, on the device everything runs on.
        cameras: the N views (as the references were made).
        size: their render size in pixels (square).
        light: the references' :class:`~flashtex.light.prefiltered.EnvironmentLight`, on the mesh's device.
        indirect: (3,) linear radiance blocked directions see (:func:`occlusion_factors`).
        shadows: the mesh's :class:`ShadowMaps` (default: made here, with their defaults).
        backend: the rasteriser.
        surf: the views' :class:`~flashtex.render.gbuffer.Surface` at ``size`` when the caller has it
            already (default: rendered here).
    """

    def __init__(
        self,
        mesh: RenderMesh,
        cameras: Cameras,
        size: int,
        light,
        indirect: torch.Tensor | None = None,
        shadows: ShadowMaps | None = None,
        backend: str = "auto",
        surf: Surface | None = None,
    ) -> None:
        self.cameras, self.size, self.light = cameras.to(mesh.device), int(size), light
        with torch.no_grad():
            if surf is None:
                surf = surface(mesh, self.cameras, self.size, self.size, backend)
            shadows = shadows if shadows is not None else ShadowMaps(mesh, backend=backend)
            self.shadows = shadows
            m = surf.mask
            kd, ks = occlusion_factors(
                shadows, surf.points[m], surf.normals[m], surf.view_dirs[m], light, indirect
            )
            maps = kd.new_ones(*m.shape, 3 + ks.shape[1] * 3)
            maps[m] = torch.cat([kd, ks.flatten(1)], 1)
        self.maps = maps  # (N, H, W, 3 + 3 L)
        self.indirect = kd.new_zeros(3) if indirect is None else indirect.to(kd)

    def light_for(
        self, points: torch.Tensor, mask: torch.Tensor, views: torch.Tensor | None = None
    ) -> OccludedLight:
        """The :class:`OccludedLight` for the covered pixels of a surface of the same N views.

        Args:
            points: (B, H, W, 3) the surface's world points; mask: (B, H, W) bool, its coverage.
            views: (B,) int64 which of the N views each image was cut from (tiles of the views,
                any size); default: the images are the N views, in order.

        Returns:
            The light with ratios for the ``mask`` pixels, in ``points[mask]`` order.
        """
        b, h, w = mask.shape
        if views is None:
            check_shape("points", points, (len(self.cameras), h, w, 3))
            views = torch.arange(b, device=points.device)
        check_shape("points", points, (b, h, w, 3))
        check_shape("views", views, (b,))
        s = self.size
        covered = mask.reshape(-1).nonzero().squeeze(1)  # (M,) one read of the count, as points[mask]
        of_point = views[covered // (h * w)]  # the view of each covered pixel
        xy, _ = self.cameras[of_point].project(points.reshape(-1, 3)[covered][:, None, :], s, s)  # (M, 1, 2)
        col = xy[:, 0, 0].floor().long().clamp(0, s - 1)
        row = xy[:, 0, 1].floor().long().clamp(0, s - 1)
        flat = self.maps.reshape(-1, self.maps.shape[-1])
        f = flat[(of_point * s + row) * s + col]  # (M, 3 + 3 L)
        return OccludedLight(self.light, f[:, :3], f[:, 3:].reshape(f.shape[0], -1, 3))
