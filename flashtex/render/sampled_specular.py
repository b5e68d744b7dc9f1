"""Specular light with the mesh in the way, by sampling the GGX lobe: what the split sum lacks on metal.

The split sum (:func:`flashtex.render.shading.shade`) takes a metal's whole reflection from one
lookup of the environment along the mirror direction. A metal next to other parts reflects those
parts, not the sky behind them: on the metal asset of the Blender benchmark that is most of the
error, while the lobe's shape, which the split sum also approximates, is worth little
(docs/design.md, "Metals").

So the split sum keeps the open sky, noise-free, and K samples of the GGX normals visible from v
(Heitz 2018) estimate only what the mesh changes: a control variate. With ``h_k`` the sampled
half vectors, ``l_k = reflect(-v, h_k)``, ``g = G2(v, l) / G1(v) = (1 + Lambda(v)) / (1 +
Lambda(v) + Lambda(l))`` (0 below the horizon), ``w = (1 - v.h)^5`` and ``X_k`` what arrives
along ``l_k`` minus the open sky there (:func:`mesh_blocking`: ``(1 - V) (M - sky)``, V the way
to the sky free, M the blocking part's radiance)::

    CA = 1/K sum_k g_k (1 - w_k) X_k,   CB = 1/K sum_k g_k w_k X_k
    specular(f0) = S (f0 A + B) + f0 CA + CB          S, A, B: the split sum's

At ``X = const`` these are unbiased estimates of ``X (A, B)`` (the FG table integrates exactly
these terms). Where nothing blocks a pixel's lobe ``X = 0``: the split sum exactly, no noise; the
noise is confined to the pixels that see the mesh in their reflection. The sky in ``X`` is the
environment prefiltered at ``r / 2`` (filtered importance sampling, Krivanek and Colbert 2008:
each sample stands for a part of the lobe).

Sample points: a K-point Hammersley set per point, moved by an R2 offset of the point's index
(Roberts 2018) and by one random shift per step (:func:`sample_points`): each sample is uniform
over the steps, so the estimate is unbiased over a run, and the only random numbers are the two
of the shift, drawn from the run's generator.

Conventions: world space (+Y up), unit vectors; points, normals, view directions (P, 3); samples
(P, K, ...); radiance linear float32.
"""

from __future__ import annotations

from collections.abc import Callable

import torch

from ..core.checks import check_broadcast_inputs, check_range, check_shape
from ..light.ggx import fg_lookup, ggx_alpha, ggx_sample_visible, hammersley, orthonormal_frame, smith_lambda
from ..light.prefiltered import MIN_ROUGHNESS
from .shading import DIELECTRIC_F0, MIN_N_DOT_V, dot, specular_energy

DEFAULT_SAMPLES = 8
FILTER_SCALE = 0.5  # the samples' sky is prefiltered at half the roughness
# Roberts' R2 sequence, 1 / phi_2 and 1 / phi_2^2, as 32-bit fixed point: i * c mod 2^32 is exact in
# int64 on every device (MPS has no float64) for the index range a step shades.
_R2 = (3242174889, 2447445414)

Blocking = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]


def sample_points(count: int, samples: int, shift: torch.Tensor) -> torch.Tensor:
    """(count, samples, 2) numbers in [0, 1): point i's Hammersley set moved by R2's i-th point
    and by ``shift`` (2,) (one per step, uniform in [0, 1)^2), modulo 1.

    Example:
        >>> xi = sample_points(3, 4, torch.tensor([0.25, 0.5]))
        >>> xi.shape, bool(((xi >= 0) & (xi < 1)).all())
        (torch.Size([3, 4, 2]), True)
    """
    check_range("samples", samples, 1, 256)
    device, dtype = shift.device, shift.dtype
    base = hammersley(samples, dtype=dtype, device=device)  # (K, 2)
    i = torch.arange(count, device=device, dtype=torch.int64)
    offset = torch.stack([(i * c) % (1 << 32) for c in _R2], -1).to(dtype) / float(1 << 32)
    return torch.remainder(base[None] + offset[:, None] + shift, 1.0)


def shade_sampled(
    normal: torch.Tensor,
    view_dir: torch.Tensor,
    albedo: torch.Tensor,
    metallic: torch.Tensor,
    roughness: torch.Tensor,
    light,
    xi: torch.Tensor,
    blocking: Blocking,
) -> torch.Tensor:
    """Outgoing radiance of a glTF metallic-roughness surface, the mesh in the way of its specular.

    The formula is in the module docstring. Differentiable with respect to the materials and the
    normals; the sample directions move with roughness (the sampling is reparameterised).

    Args:
        normal, view_dir: (P, 3) unit world shading normals and directions towards the camera.
        albedo: (P, 3) linear base colour; metallic, roughness: (P, 1), roughness clamped to
            [0.08, 1] as :func:`~flashtex.render.shading.shade`.
        light: the environment, with ``diffuse(n)`` and ``specular(r, roughness)``; for shadows
            in the diffuse term, one seen through shadow ratios whose specular is the open sky
            (:meth:`flashtex.render.occlusion.OccludedLight.diffuse_only`).
        xi: (P, K, 2) numbers in [0, 1) (:func:`sample_points`).
        blocking: what the mesh changes along the sampled directions, ``(P, K, 3) directions,
            (P, K, 1) filter roughness -> (P, K, 3)`` (:func:`mesh_blocking`); a function that
            returns 0 gives :func:`~flashtex.render.shading.shade`.

    Returns:
        (P, 3) linear HDR radiance.
    """
    check_broadcast_inputs(
        normal=(normal, 3), view_dir=(view_dir, 3), albedo=(albedo, 3), metallic=(metallic, 1),
        roughness=(roughness, 1),
    )  # fmt: skip
    check_shape("xi", xi, (normal.shape[0], "K", 2))
    k = xi.shape[1]
    n_dot_v = dot(normal, view_dir).clamp(min=MIN_N_DOT_V)  # (P, 1)
    k_r = roughness.clamp(MIN_ROUGHNESS, 1.0)
    alpha = ggx_alpha(k_r)
    a, b = fg_lookup(n_dot_v, k_r)
    t, bt = orthonormal_frame(normal)
    frame = torch.stack([t, bt, normal], -2)  # (P, 3, 3): rows are the local axes
    v_local = (frame @ view_dir[..., None])[..., 0]
    v_local = torch.cat([v_local[:, :2], v_local[:, 2:].clamp(min=MIN_N_DOT_V)], -1)
    h = ggx_sample_visible(v_local[:, None].expand(-1, k, -1), xi, alpha) @ frame  # (P, K, 3)
    v = view_dir[:, None]
    v_dot_h = dot(v, h).clamp(0.0, 1.0)
    l_dir = 2.0 * v_dot_h * h - v
    n_dot_l = dot(normal[:, None], l_dir)
    lam_v = smith_lambda(n_dot_v, alpha)[:, None]
    lam_l = smith_lambda(n_dot_l.clamp(min=MIN_N_DOT_V), alpha[:, None])
    g = torch.where(n_dot_l > 0, (1.0 + lam_v) / (1.0 + lam_v + lam_l), torch.zeros_like(n_dot_l))
    w = (1.0 - v_dot_h) ** 5
    filter_roughness = (k_r * FILTER_SCALE).clamp(min=MIN_ROUGHNESS)[:, None].expand(-1, k, -1)
    change = blocking(l_dir, filter_roughness)
    sky = light.specular(2.0 * n_dot_v * normal - view_dir, k_r)
    spec_a = sky * a + (g * (1.0 - w) * change).mean(1)
    spec_b = sky * b + (g * w * change).mean(1)
    irradiance = light.diffuse(normal)
    fss_d, fms_d = specular_energy(DIELECTRIC_F0, a, b)
    _, fms_m = specular_energy(albedo, a, b)
    dielectric = DIELECTRIC_F0 * spec_a + spec_b + irradiance * (fms_d + albedo * (1.0 - fss_d - fms_d))
    metal = albedo * spec_a + spec_b + irradiance * fms_m
    return dielectric + metallic * (metal - dielectric)


class ViewRadiance:
    """The radiance of mesh points as N views see them (reference images), for the light a part
    sends to its neighbours.

    A point takes the mean linear colour of the views whose depth at its pixel matches its own
    (it is seen there, not hidden behind something), and ``fallback`` where no view sees it.

    Args:
        cameras: the N views; depth: (N, H, W) their depth (0 or less where no surface);
        radiance: (N, H, W, 3) linear colour; fallback: (3,) linear.
        tolerance: how far (in depth units) a point may lie from the surface a view sees.
    """

    def __init__(self, cameras, depth: torch.Tensor, radiance: torch.Tensor, fallback: torch.Tensor,
                 tolerance: float = 0.03) -> None:  # fmt: skip
        check_shape("depth", depth, (len(cameras), "H", "W"))
        check_shape("radiance", radiance, (len(cameras), depth.shape[1], depth.shape[2], 3))
        self.cameras, self.depth, self.radiance = cameras, depth, radiance
        self.fallback, self.tolerance = fallback.to(radiance), float(tolerance)

    def __call__(self, points: torch.Tensor) -> torch.Tensor:
        """(..., 3) world points -> (..., 3) linear radiance."""
        n, h, w = self.depth.shape
        flat = points.reshape(-1, 3)
        xy, z = self.cameras.project(flat, h, w)  # (N, M, 2), (N, M)
        col, row = xy[..., 0].floor().long(), xy[..., 1].floor().long()
        inside = (col >= 0) & (col < w) & (row >= 0) & (row < h)
        pix = (torch.arange(n, device=flat.device)[:, None] * h + row.clamp(0, h - 1)) * w + col.clamp(
            0, w - 1
        )
        seen_depth = self.depth.reshape(-1)[pix]
        seen = inside & (seen_depth > 0) & ((seen_depth - z).abs() < self.tolerance)
        colour = self.radiance.reshape(-1, 3)[pix]  # (N, M, 3)
        weight = seen[..., None].to(colour.dtype)
        count = weight.sum(0)
        mean = (colour * weight).sum(0) / count.clamp(min=1.0)
        out = torch.where(count > 0, mean, self.fallback.expand_as(mean))
        return out.reshape(points.shape)


def mesh_blocking(light, shadows, points: torch.Tensor, normals: torch.Tensor, mesh_radiance) -> Blocking:
    """What the mesh changes along sampled directions, ``(1 - V) (M - sky)``: V how free the way
    to the sky is (:meth:`flashtex.render.occlusion.ShadowMaps.along`), M the radiance of the mesh
    point that blocks it, ``mesh_radiance(points (..., 3)) -> (..., 3)`` (a :class:`ViewRadiance`:
    one bounce of light between parts), sky the environment's prefiltered specular.

    Args:
        light: the environment (its ``specular``); shadows: the mesh's
            :class:`~flashtex.render.occlusion.ShadowMaps`; points, normals: (P, 3) the shaded
            points, in the order of the samples' first axis.
    """

    def blocking(dirs: torch.Tensor, roughness: torch.Tensor) -> torch.Tensor:
        with torch.no_grad():
            free, hit = shadows.along(points, normals, dirs)
            blocked = mesh_radiance(hit)
        sky = light.specular(dirs.reshape(-1, 3), roughness.reshape(-1, 1)).reshape(dirs.shape)
        return (1.0 - free[..., None]) * (blocked - sky)

    return blocking


class SampledSpecular:
    """The specular of a run's forward model with the mesh in the way: :func:`shade_sampled` with
    the sky, what blocks it and the radiance of the blocking parts fixed for the run.

    Args:
        light: the environment (an :class:`~flashtex.light.prefiltered.EnvironmentLight`).
        blocker: anything with ``along(points, normals, dirs) -> (free, hit)``: the mesh's
            :class:`~flashtex.render.occlusion.ShadowMaps` (any device) or, exact on the CPU,
            :class:`~flashtex.render.raster_embree.RayBlocker` (:func:`blocker_for` picks).
        mesh_radiance: the radiance of blocking points, ``(..., 3) -> (..., 3)`` (a
            :class:`ViewRadiance` of the reference views).
        samples: K lobe samples a pixel a step, in [1, 256].
    """

    def __init__(self, light, blocker, mesh_radiance, samples: int = DEFAULT_SAMPLES) -> None:
        check_range("samples", samples, 1, 256)
        self.light, self.blocker, self.mesh_radiance, self.samples = (
            light,
            blocker,
            mesh_radiance,
            int(samples),
        )

    def shade(
        self,
        points: torch.Tensor,
        surface_normal: torch.Tensor,
        normal: torch.Tensor,
        view_dir: torch.Tensor,
        material: dict[str, torch.Tensor],
        light,
        shift: torch.Tensor,
    ) -> torch.Tensor:
        """(P, 3) linear radiance of P shaded points.

        Args:
            points, surface_normal: (P, 3) the points and their normals before any normal map
                (where rays start and what the horizon is); normal: (P, 3) the shading normals.
            view_dir: (P, 3) towards the camera; material: the field's outputs for the points.
            light: the diffuse light (the environment, or an
                :class:`~flashtex.render.occlusion.OccludedLight`, whose specular ratios are
                left out: the samples find the mesh in the lobe themselves).
            shift: (2,) the step's random shift in [0, 1) (:func:`sample_points`), or (S, 2):
                S independent estimates, each from ``samples / S`` of the samples (at least one).

        Returns:
            (P, 3), or (S, P, 3) for S shifts.
        """
        blocking = mesh_blocking(self.light, self.blocker, points, surface_normal, self.mesh_radiance)
        diffuse_light = light.diffuse_only() if hasattr(light, "diffuse_only") else light
        m = material
        shifts = shift.to(points).reshape(-1, 2)
        each = max(1, self.samples // len(shifts))
        out = torch.stack([
            shade_sampled(
                normal, view_dir, m["albedo"], m["metallic"], m["roughness"], diffuse_light,
                sample_points(points.shape[0], each, s), blocking,
            )
            for s in shifts
        ])  # fmt: skip
        return out if shift.dim() == 2 else out[0]


def blocker_for(mesh, shadows_factory: Callable[[], object]):
    """The exact :class:`~flashtex.render.raster_embree.RayBlocker` for a mesh on the CPU when
    Embree is installed, else the shadow maps ``shadows_factory()`` makes (any device)."""
    from .raster import available_backends

    if mesh.device.type == "cpu" and "embree" in available_backends():
        from .raster_embree import RayBlocker

        radius = float((mesh.v_pos - mesh.v_pos.mean(0)).norm(dim=-1).amax())
        return RayBlocker(mesh.v_pos, mesh.t_pos_idx, offset=1e-3 * max(radius, 1e-6))
    return shadows_factory()
