"""The PBR shading model: glTF 2.0's metallic-roughness BRDF under an environment light (split sum).

Materials follow the metallic-roughness model of glTF:

* base colour ``k_c`` (``albedo``), linear RGB in [0, 1]; metallic ``k_m`` in [0, 1];
  perceptual roughness ``k_r`` in [0, 1] with GGX ``alpha = k_r^2``, clamped to
  :data:`flashtex.envlight.MIN_ROUGHNESS` (0.08) like the prefiltered light.

The BRDF (:func:`brdf_ggx`) is glTF 2.0's reference BRDF (specification, appendix B) with the GGX
distribution D, height-correlated Smith G and Schlick Fresnel of :mod:`flashtex.ggx`::

    specular  = D G / (4 n.l n.v)                      (no Fresnel)
    F(f0)     = f0 + (1 - f0) (1 - v.h)^5
    dielectric = (1 - F(0.04)) k_c / pi + F(0.04) specular     glTF fresnel_mix(ior 1.5)
    metal      = F(k_c) specular                                glTF conductor_fresnel
    brdf       = mix(dielectric, metal, k_m) + multiple scattering (below)

:func:`shade` integrates it against the light in the manner of the Khronos glTF Sample Viewer
(split-sum IBL, Karis 2013, with the multiple-scattering energy of Fdez-Aguera 2019); the maths is
in its docstring. :func:`shade_condition` is FlashTex's own shading (nvdiffrec's split sum, no
``1 - F`` split), kept unchanged for LightControlNet's conditioning images, which were rendered
with it: it is not the user's material as a glTF viewer shows it.

All directions are world space (right-handed, +Y up), unit length, and the view direction points
from the surface towards the camera. Everything is differentiable with respect to the material
tensors and the normals; all tensors broadcast over leading dimensions ``...``.
"""

from __future__ import annotations

import math

import torch

from .checks import check_broadcast_inputs, check_choice
from .envlight import MIN_ROUGHNESS, EnvironmentLight
from .ggx import (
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
from .latlong import dir_to_latlong_uv, latlong_solid_angle, latlong_to_dir, latlong_uv_to_dir

MIN_N_DOT_V = 1e-4
DIELECTRIC_F0 = 0.04
DIFFUSE_WEIGHTS = ("fresnel", "energy")


def safe_normalize(x: torch.Tensor, eps: float = 1e-20) -> torch.Tensor:
    """``x / |x|`` over the last axis, (..., C) -> (..., C).

    The squared length is clamped to ``eps`` before the square root: the gradient of ``|x|`` is
    ``x / |x|``, 0 / 0 = NaN at x = 0 (background pixels, degenerate normals), and one NaN poisons
    a whole optimisation step. A zero vector stays zero, with finite gradients.
    """
    return x * torch.rsqrt((x * x).sum(-1, keepdim=True).clamp(min=eps))


def dot(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """(..., C) . (..., C) -> (..., 1)."""
    return (a * b).sum(-1, keepdim=True)


def reflect(x: torch.Tensor, n: torch.Tensor) -> torch.Tensor:
    """Mirror ``x`` (..., 3) about the plane with unit normal ``n``: ``x - 2 (x.n) n``.
    ``reflect(-v, n)`` is the mirror direction of a view vector ``v`` pointing away from the surface."""
    return x - 2.0 * dot(x, n) * n


def material_colours(albedo: torch.Tensor, metallic: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``(spec_col, diff_col)``: F0 ``0.04 (1 - k_m) + k_c k_m`` and ``k_c (1 - k_m)``, (..., 3) each."""
    return DIELECTRIC_F0 * (1.0 - metallic) + albedo * metallic, albedo * (1.0 - metallic)


def specular_energy(
    f0: torch.Tensor | float, a: torch.Tensor, b: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Single- and multiple-scattering energy of the GGX lobe, ``(FssEss, FmsEms)`` (Fdez-Aguera 2019).

    ``FssEss = f0 A + B`` is the directional albedo of the single-scattering lobe with Schlick
    Fresnel (exact for the table of :func:`flashtex.ggx.fg_table`); ``Ess = A + B`` is that albedo
    at f0 = 1, ``Ems = 1 - Ess`` the energy the single-scattering model loses between facets, and
    ``F_avg = f0 + (1 - f0) / 21`` the cosine-weighted mean of Schlick's Fresnel::

        FmsEms = Ems FssEss F_avg / (1 - F_avg Ems)

    (the geometric series of further bounces). For f0 = 1, ``FssEss + FmsEms = 1``: a white metal
    reflects all the light at any roughness.

    Args:
        f0: reflectance at normal incidence, a float or (..., C) in [0, 1].
        a, b: (..., 1) from :func:`flashtex.ggx.fg_lookup`.

    Returns:
        ``(FssEss, FmsEms)``, each of the broadcast shape of ``f0``, ``a`` and ``b``.
    """
    fss_ess = f0 * a + b
    e_ms = 1.0 - (a + b)
    f_avg = f0 + (1.0 - f0) / 21.0
    return fss_ess, e_ms * fss_ess * f_avg / (1.0 - f_avg * e_ms)


def shade(
    normal: torch.Tensor,
    view_dir: torch.Tensor,
    albedo: torch.Tensor,
    metallic: torch.Tensor,
    roughness: torch.Tensor,
    light: EnvironmentLight,
) -> torch.Tensor:
    """Outgoing radiance of a glTF metallic-roughness surface under an environment light.

    glTF 2.0's reference BRDF (module docstring) integrated with split-sum image-based lighting as
    the Khronos glTF Sample Viewer does (``getIBLRadianceGGX``, ``getIBLRadianceLambertian``), with
    the multiple-scattering energy term of Fdez-Aguera 2019 (:func:`specular_energy`)::

        (A, B) = fg_lookup(n.v, k_r),  S = light.specular(reflect(-v, n), k_r),  I = light.diffuse(n)
        FssEss(f0), FmsEms(f0)            as in specular_energy
        dielectric = S FssEss(0.04) + I (FmsEms(0.04) + k_c (1 - FssEss(0.04) - FmsEms(0.04)))
        metal      = S FssEss(k_c)  + I FmsEms(k_c)
        colour     = mix(dielectric, metal, k_m) = dielectric + k_m (metal - dielectric)

    ``I = light.diffuse(n)`` is irradiance / pi (the cosine-weighted mean radiance), so a Lambert
    surface of albedo ``k_c`` alone would be ``k_c I``. The diffuse layer of the dielectric gets
    the energy the specular layer does not reflect, ``1 - FssEss - FmsEms`` (the Sample Viewer's
    ``k_D``, written as Fdez-Aguera's energy balance); the multiply-scattered specular energy
    ``FmsEms`` is lit by the irradiance (it is spread over the hemisphere), which is what restores
    the energy rough metals lose in the single-scattering model. Fresnel inside ``FssEss`` is
    Schlick's exactly (``f0 A + B``, as the table integrates it): the Sample Viewer's
    roughness-dependent ``k_S = f0 + (max(1 - k_r, f0) - f0)(1 - n.v)^5`` in place of ``f0`` would
    brighten grazing reflections above the BRDF's own integral (by 0.12 at n.v = 0.3, k_r = 0.1).

    This is the shading of the user's material (renders, optimisation, previews); LightControlNet's
    conditioning images use :func:`shade_condition`, the shading it was trained with.

    Args:
        normal: (..., 3) unit world shading normals.
        view_dir: (..., 3) unit world vectors from the surface point towards the camera.
        albedo: (..., 3) linear base colour in [0, 1].
        metallic: (..., 1) in [0, 1].
        roughness: (..., 1) perceptual roughness in [0, 1]; clamped to [0.08, 1] (no gradient
            below 0.08).
        light: anything with ``diffuse(n)`` and ``specular(r, roughness)`` as
            :class:`flashtex.envlight.EnvironmentLight`.

    Returns:
        (..., 3) linear HDR radiance (the broadcast shape). n.v is clamped to >= 1e-4 for the FG
        table, so back-facing or zero normals (background pixels) give finite values and gradients.

    Raises:
        ValueError: a last axis of the wrong size, or leading shapes that do not broadcast.

    Example:
        >>> from flashtex.envlight import EnvironmentLight
        >>> light = EnvironmentLight(torch.ones(16, 32, 3))
        >>> n = torch.tensor([[0.0, 0.0, 1.0]])
        >>> white_metal = shade(n, n, torch.ones(1, 3), torch.ones(1, 1), torch.ones(1, 1), light)
        >>> white_metal.round(decimals=3)  # a white furnace: all the light comes back
        tensor([[1., 1., 1.]])
    """
    a, b, specular, irradiance = _split_sum_terms(normal, view_dir, albedo, metallic, roughness, light)
    fss_d, fms_d = specular_energy(DIELECTRIC_F0, a, b)
    fss_m, fms_m = specular_energy(albedo, a, b)
    dielectric = specular * fss_d + irradiance * (fms_d + albedo * (1.0 - fss_d - fms_d))
    metal = specular * fss_m + irradiance * fms_m
    return dielectric + metallic * (metal - dielectric)


def shade_condition(
    normal: torch.Tensor,
    view_dir: torch.Tensor,
    albedo: torch.Tensor,
    metallic: torch.Tensor,
    roughness: torch.Tensor,
    light: EnvironmentLight,
) -> torch.Tensor:
    """FlashTex's own shading, which LightControlNet's conditioning images were rendered with.

    The split sum of the official FlashTex code (nvdiffrec's): Lambert diffuse plus GGX specular,
    added with no energy split, single scattering only::

        spec_col = 0.04 (1 - k_m) + k_c k_m,  diff_col = k_c (1 - k_m),  (A, B) = fg_lookup(n.v, k_r)
        colour = light.diffuse(n) diff_col + light.specular(reflect(-v, n), k_r) (spec_col A + B)

    Dielectrics come out brighter than glTF's BRDF (:func:`shade`) by the Fresnel share their
    diffuse layer should give up (3-16% in the measurements of design.md). Only
    :func:`flashtex.render.condition_image` uses it: LightControlNet expects exactly these images.
    Arguments, shapes, clamps and errors as :func:`shade`.

    Example:
        >>> from flashtex.envlight import EnvironmentLight
        >>> light = EnvironmentLight(torch.ones(16, 32, 3))
        >>> n = torch.tensor([[0.0, 0.0, 1.0]])
        >>> shade_condition(n, n, torch.ones(1, 3), torch.zeros(1, 1), torch.ones(1, 1), light).shape
        torch.Size([1, 3])
    """
    a, b, specular, irradiance = _split_sum_terms(normal, view_dir, albedo, metallic, roughness, light)
    spec_col, diff_col = material_colours(albedo, metallic)
    return irradiance * diff_col + specular * (spec_col * a + b)


def _split_sum_terms(normal, view_dir, albedo, metallic, roughness, light) -> tuple[torch.Tensor, ...]:
    """Checked inputs -> ``(A, B)`` of the FG table at (n.v, roughness), the prefiltered specular
    along ``reflect(-v, n)`` and the diffuse irradiance term ``light.diffuse(n)``."""
    check_broadcast_inputs(
        normal=(normal, 3),
        view_dir=(view_dir, 3),
        albedo=(albedo, 3),
        metallic=(metallic, 1),
        roughness=(roughness, 1),
    )
    n_dot_v = dot(normal, view_dir)
    r = 2.0 * n_dot_v * normal - view_dir  # reflect(-v, n)
    k_r = roughness.clamp(MIN_ROUGHNESS, 1.0)
    a, b = fg_lookup(n_dot_v.clamp(min=MIN_N_DOT_V), k_r)
    return a, b, light.specular(r, k_r), light.diffuse(normal)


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
) -> torch.Tensor:
    """Ground truth for :func:`shade`: a Monte Carlo integral of ``brdf_ggx * light.radiance * n.l``
    (glTF's BRDF with the diffuse weighted by ``1 - F(v.h)`` per sample, plus the multiple-scattering
    lobe of :func:`brdf_ggx`).

    Three sampling strategies, combined with the balance heuristic (Veach 1995),
    ``sum_i f(l_i) L(l_i) n.l_i / sum_k S_k p_k(l_i)``: a quarter of the S samples follow the cosine
    lobe, a quarter the GGX normals visible from v (:func:`flashtex.ggx.ggx_sample_visible`),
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
            out.append((f * light.radiance(lights) * weight).sum(dim=1))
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


def perturb_normal(normal: torch.Tensor, tangent: torch.Tensor, ts_normal: torch.Tensor) -> torch.Tensor:
    """Apply a tangent-space normal (normal map) to shading normals, glTF / :mod:`flashtex.tangents`.

    Args:
        normal: (..., 3) world shading normals (interpolated; unit or nearly).
        tangent: (..., 4) world tangents: xyz along +u, w = +1 or -1 the handedness.
        ts_normal: (..., 3) tangent-space normals in [-1, 1] (decoded, not 0.5 n + 0.5);
            (0, 0, 1) leaves the normal unchanged.

    Returns:
        (..., 3) unit ``normalize(x T + y B + z N)`` with ``B = cross(N, T.xyz) * w``; zero where
        all three are zero (background pixels).
    """
    check_broadcast_inputs(normal=(normal, 3), tangent=(tangent, 4), ts_normal=(ts_normal, 3))
    t = tangent[..., :3]
    normal, t = torch.broadcast_tensors(normal, t)
    b = torch.linalg.cross(normal, t, dim=-1) * tangent[..., 3:]
    return safe_normalize(ts_normal[..., 0:1] * t + ts_normal[..., 1:2] * b + ts_normal[..., 2:3] * normal)
