"""The ground truth for :mod:`flashtex.render.shading`: glTF's BRDF and its Monte Carlo integral.

:func:`brdf_ggx` is glTF 2.0's reference BRDF (specification, appendix B) with the GGX terms of
:mod:`flashtex.light.ggx`; :func:`shade_monte_carlo` integrates it against an environment light by
brute force. Tests and benchmarks use them to measure the split sum; no run does.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import torch

from ..core.checks import check_broadcast_inputs, check_choice
from ..light.ggx import (
    fg_lookup,
    fresnel_schlick,
    ggx_alpha,
    ggx_d,
    ggx_sample_visible,
    hammersley,
    orthonormal_frame,
    smith_g,
    smith_lambda,
)
from ..light.latlong import dir_to_latlong_uv, latlong_solid_angle, latlong_to_dir, latlong_uv_to_dir
from ..light.prefiltered import MIN_ROUGHNESS, EnvironmentLight
from .shading import (
    DIELECTRIC_F0,
    DIFFUSE_WEIGHTS,
    MIN_N_DOT_V,
    dot,
    reflect,
    safe_normalize,
    specular_energy,
)


def brdf_ggx(
    n: torch.Tensor,
    v: torch.Tensor,
    l: torch.Tensor,  # noqa: E741 (the usual name of the light direction)
    albedo: torch.Tensor,
    metallic: torch.Tensor,
    roughness: torch.Tensor,
    multiple_scattering: bool = True,
    diffuse_weight: str = "fresnel",
) -> torch.Tensor:
    """The BRDF that :func:`shade` integrates: glTF 2.0's, plus the multiple-scattering lobe.

    Single scattering (glTF 2.0 appendix B; ``spec = D G / (4 n.l n.v)``, ``F(f0)`` Schlick at v.h)::

        f_ss = (1 - k_m) [(1 - F(0.04)) k_c / pi + F(0.04) spec] + k_m F(k_c) spec

    The dielectric's diffuse is weighted by ``1 - F(v.h)`` per direction, as glTF's
    ``fresnel_mix`` says (``diffuse_weight="fresnel"``). :func:`shade`, like the glTF Sample Viewer,
    three.js and Cycles, gives it instead what the specular layer leaves over at v,
    ``1 - FssEss(0.04) - FmsEms(0.04)`` (``diffuse_weight="energy"``, energy conserving); the two
    agree near normal incidence and part at grazing angles, where ``1 - F(v.h)`` averages ~0.94
    over the diffuse lobe but a smooth specular layer reflects up to 60%. With
    ``multiple_scattering`` the lobe of :func:`shade` is added, with
    ``(A, B) = fg_lookup(n.v, k_r)`` and ``FssEss``, ``FmsEms`` of :func:`specular_energy`::

        f_ms = [(1 - k_m) FmsEms(0.04) (1 - k_c) + k_m FmsEms(k_c)] / pi

    (Fdez-Aguera 2019: the multiply-scattered energy leaves like a Lambert lobe; for a dielectric
    it replaces the share ``k_c FmsEms`` that the diffuse layer gives up to it). ``f_ms`` depends
    on v, not l: the sum is not reciprocal; ``f_ss`` is.

    Args:
        n, v, l: (..., 3) unit world normal, view direction (towards the camera) and light
            direction (towards the light).
        albedo, metallic, roughness: as in :func:`shade` (roughness clamped to [0.08, 1]).
        multiple_scattering: add ``f_ms``.
        diffuse_weight: ``"fresnel"`` or ``"energy"`` (above).

    Returns:
        (..., 3) BRDF value in 1/sr; 0 where ``n.l <= 0`` or ``n.v <= 0``.

    Raises:
        ValueError: wrong shapes (as :func:`shade`) or an unknown ``diffuse_weight``.
    """
    check_broadcast_inputs(
        n=(n, 3), v=(v, 3), l=(l, 3), albedo=(albedo, 3), metallic=(metallic, 1), roughness=(roughness, 1)
    )
    check_choice("diffuse_weight", diffuse_weight, DIFFUSE_WEIGHTS)
    n_dot_l, n_dot_v = dot(n, l), dot(n, v)
    h = safe_normalize(v + l)
    k_r = roughness.clamp(MIN_ROUGHNESS, 1.0)
    alpha = ggx_alpha(k_r)
    nl, nv = n_dot_l.clamp(min=1e-8), n_dot_v.clamp(min=1e-8)
    spec = ggx_d(dot(n, h).clamp(0.0, 1.0), alpha) * smith_g(nv, nl, alpha) / (4.0 * nl * nv)
    v_dot_h = dot(v, h).clamp(0.0, 1.0)
    f_d = fresnel_schlick(torch.full_like(v_dot_h, DIELECTRIC_F0), v_dot_h)
    metal = fresnel_schlick(albedo, v_dot_h) * spec
    a, b = fg_lookup(n_dot_v.clamp(min=MIN_N_DOT_V), k_r)
    fss_d, fms_d = specular_energy(DIELECTRIC_F0, a, b)
    weight = 1.0 - f_d if diffuse_weight == "fresnel" else 1.0 - fss_d - fms_d
    dielectric = weight * albedo / math.pi + f_d * spec
    if multiple_scattering:
        dielectric = dielectric + fms_d * (1.0 - albedo) / math.pi
        metal = metal + specular_energy(albedo, a, b)[1] / math.pi
    value = dielectric + metallic * (metal - dielectric)
    return torch.where((n_dot_l > 0) & (n_dot_v > 0), value, torch.zeros_like(value))


def shade_monte_carlo(
    normal: torch.Tensor,
    view_dir: torch.Tensor,
    albedo: torch.Tensor,
    metallic: torch.Tensor,
    roughness: torch.Tensor,
    light: EnvironmentLight,
    samples: int = 4096,
    seed: int = 0,
    chunk: int = 64,
    env_height: int = 128,
    diffuse_weight: str = "fresnel",
    incoming: Callable[[torch.Tensor, torch.Tensor], torch.Tensor] | None = None,
) -> torch.Tensor:
    """Ground truth for :func:`shade`: a Monte Carlo integral of ``brdf_ggx * light.radiance * n.l``
    (glTF's BRDF with the diffuse weighted by ``1 - F(v.h)`` per sample, plus the multiple-scattering
    lobe of :func:`brdf_ggx`).

    Three sampling strategies, combined with the balance heuristic (Veach 1995),
    ``sum_i f(l_i) L(l_i) n.l_i / sum_k S_k p_k(l_i)``: a quarter of the S samples follow the cosine
    lobe, a quarter the GGX normals visible from v (:func:`flashtex.light.ggx.ggx_sample_visible`),
    half the light itself (piecewise constant over ``light.radiance`` on a ``2 env_height x
    env_height`` lat-long grid, so a small sun is found). Cosine and GGX use one Hammersley set
    per point with its own random shift (Cranley-Patterson rotation); everything is
    deterministic for a seed. Slow (S radiance lookups per point): for tests and benchmarks.

    Args:
        normal, view_dir, albedo, metallic, roughness, light: as in :func:`shade` (only
            ``light.radiance`` is used).
        samples: S >= 4 light directions per point.
        seed: seeds the shifts and the light samples (own generator; the global RNG is untouched).
        chunk: points integrated at once (memory ~ chunk * S * 150 bytes).
        env_height: rows of the grid the light samples are drawn from.
        diffuse_weight: the dielectric's diffuse weighting of :func:`brdf_ggx`: ``"fresnel"``
            (glTF's ``1 - F(v.h)`` per sample) or ``"energy"`` (what :func:`shade` uses).
        incoming: the radiance arriving along each sample instead of ``light.radiance``:
            ``incoming(index, dirs)`` with ``index`` (P,) int64 the points' positions in the
            flattened inputs and ``dirs`` (P, S, 3) -> (P, S, 3) linear; e.g. a ray caster that
            returns the sky where a ray escapes and the mesh where it hits (shadows and
            interreflection). The light is still sampled where ``light.radiance`` is bright.

    Returns:
        (..., 3) linear radiance (the broadcast shape), without gradients.
    """
    check_broadcast_inputs(
        normal=(normal, 3),
        view_dir=(view_dir, 3),
        albedo=(albedo, 3),
        metallic=(metallic, 1),
        roughness=(roughness, 1),
    )
    if samples < 4:
        raise ValueError(f"samples must be >= 4. Got {samples}")
    check_choice("diffuse_weight", diffuse_weight, DIFFUSE_WEIGHTS)
    inputs = (normal, view_dir, albedo, metallic, roughness)
    lead = torch.broadcast_shapes(*(x.shape[:-1] for x in inputs))
    flat = [x.expand(*lead, x.shape[-1]).reshape(-1, x.shape[-1]) for x in inputs]
    n_brdf = samples // 4
    n_env = samples - 2 * n_brdf
    base = hammersley(n_brdf, dtype=normal.dtype).to(normal.device)
    gen = torch.Generator().manual_seed(int(seed))
    out = []
    with torch.no_grad():
        env = _EnvSampler(light, env_height, normal.dtype, normal.device)
        for start in range(0, flat[0].shape[0], chunk):
            n, v, alb, met, rough = (x[start : start + chunk, None] for x in flat)  # (P, 1, C)
            count = n.shape[0]
            shift = torch.rand(count, 1, 2, generator=gen, dtype=n.dtype).to(n.device)
            xi = torch.remainder(base + shift, 1.0)  # (P, S/4, 2)
            t, b = orthonormal_frame(n)
            frame = torch.stack([t, b, n], dim=-2)[:, 0]  # (P, 3, 3): rows are the local axes
            # 1: cosine-weighted hemisphere.
            radius, phi = torch.sqrt(xi[..., 0]), 2.0 * math.pi * xi[..., 1]
            local = torch.stack(
                [radius * torch.cos(phi), radius * torch.sin(phi), torch.sqrt(1.0 - xi[..., 0])], -1
            )
            l_cos = local @ frame
            # 2: visible GGX normals, mirrored about them.
            alpha = ggx_alpha(rough.clamp(MIN_ROUGHNESS, 1.0))[..., 0]  # (P, 1)
            v_local = torch.einsum("pij,pkj->pki", frame, v)  # (P, 1, 3)
            h = ggx_sample_visible(v_local.expand(-1, n_brdf, -1), xi, alpha) @ frame
            l_ggx = reflect(-v, h)
            # 3: the light.
            l_env = env.sample(count, n_env, gen)
            lights = torch.cat([l_cos, l_ggx, l_env], dim=1)  # (P, S, 3)

            n_dot_l, n_dot_v = dot(n, lights), dot(n, v).clamp(min=1e-8)
            h = safe_normalize(v + lights)
            p_cos = n_dot_l.clamp(min=0.0) / math.pi
            g1_v = 1.0 / (1.0 + smith_lambda(n_dot_v, alpha[..., None]))
            p_ggx = g1_v * ggx_d(dot(n, h).clamp(0.0, 1.0), alpha[..., None]) / (4.0 * n_dot_v)
            p_all = n_brdf * (p_cos + p_ggx) + n_env * env.pdf(lights)
            f = brdf_ggx(n, v, lights, alb, met, rough, diffuse_weight=diffuse_weight)
            weight = n_dot_l.clamp(min=0.0) / p_all.clamp(min=1e-30)
            if incoming is None:
                arriving = light.radiance(lights)
            else:
                arriving = incoming(torch.arange(start, start + count, device=n.device), lights)
            out.append((f * arriving * weight).sum(dim=1))
    return torch.cat(out).reshape(*lead, 3)


class _EnvSampler:
    """Directions drawn in proportion to a light's radiance, piecewise constant over the texels of
    a lat-long grid (uniform in solid angle within a texel), and the pdf of any direction."""

    def __init__(self, light: EnvironmentLight, height: int, dtype: torch.dtype, device: torch.device):
        self.height, self.width = height, 2 * height
        radiance = light.radiance(latlong_to_dir(height, 2 * height, device, dtype)).mean(-1)
        omega = latlong_solid_angle(height, 2 * height, device, dtype)
        # A small floor keeps every texel reachable (the balance heuristic needs no more).
        mass = (radiance + 1e-3 * radiance.mean() + 1e-12) * omega
        self.prob = (mass / mass.sum()).reshape(-1)
        self.cdf = torch.cumsum(self.prob, dim=0)
        self.density = (self.prob.reshape(height, -1) / omega).reshape(-1)  # per steradian

    def sample(self, points: int, count: int, gen: torch.Generator) -> torch.Tensor:
        """(points, count, 3) directions: stratified along the texels' cumulative distribution
        (one random offset per point), uniform within each texel."""
        dtype, device = self.prob.dtype, self.prob.device
        offset = torch.rand(points, 1, generator=gen, dtype=dtype).to(device)
        u = (torch.arange(count, dtype=dtype, device=device) + offset) / count
        idx = torch.searchsorted(self.cdf, u.contiguous()).clamp(max=len(self.prob) - 1)
        row, col = idx // self.width, idx % self.width
        xi = torch.rand(points, count, 2, generator=gen, dtype=dtype).to(device)
        cos0 = torch.cos(row * (math.pi / self.height))
        cos1 = torch.cos((row + 1) * (math.pi / self.height))
        cos_theta = cos0 + xi[..., 0] * (cos1 - cos0)  # uniform in solid angle within the texel
        v = torch.acos(cos_theta.clamp(-1.0, 1.0)) / math.pi
        return latlong_uv_to_dir(torch.stack([(col + xi[..., 1]) / self.width, v], dim=-1))

    def pdf(self, dirs: torch.Tensor) -> torch.Tensor:
        uv = dir_to_latlong_uv(dirs)
        col = (uv[..., 0] * self.width).long().clamp(0, self.width - 1)
        row = (uv[..., 1] * self.height).long().clamp(0, self.height - 1)
        return self.density[row * self.width + col][..., None]
