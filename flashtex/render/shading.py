"""The PBR shading model: glTF 2.0's metallic-roughness BRDF under an environment light (split sum).

Materials follow the metallic-roughness model of glTF:

* base colour ``k_c`` (``albedo``), linear RGB in [0, 1]; metallic ``k_m`` in [0, 1];
  perceptual roughness ``k_r`` in [0, 1] with GGX ``alpha = k_r^2``, clamped to
  :data:`flashtex.light.prefiltered.MIN_ROUGHNESS` (0.08) like the prefiltered light.

The BRDF (:func:`flashtex.render.shading_reference.brdf_ggx`) is glTF 2.0's reference BRDF
(specification, appendix B) with the GGX
distribution D, height-correlated Smith G and Schlick Fresnel of :mod:`flashtex.light.ggx`::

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

import torch

from ..core.checks import check_broadcast_inputs
from ..light.ggx import (
    fg_lookup,
)
from ..light.prefiltered import MIN_ROUGHNESS, EnvironmentLight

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
    Fresnel (exact for the table of :func:`flashtex.light.ggx.fg_table`); ``Ess = A + B`` is that albedo
    at f0 = 1, ``Ems = 1 - Ess`` the energy the single-scattering model loses between facets, and
    ``F_avg = f0 + (1 - f0) / 21`` the cosine-weighted mean of Schlick's Fresnel::

        FmsEms = Ems FssEss F_avg / (1 - F_avg Ems)

    (the geometric series of further bounces). For f0 = 1, ``FssEss + FmsEms = 1``: a white metal
    reflects all the light at any roughness.

    Args:
        f0: reflectance at normal incidence, a float or (..., C) in [0, 1].
        a, b: (..., 1) from :func:`flashtex.light.ggx.fg_lookup`.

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
            :class:`flashtex.light.prefiltered.EnvironmentLight`.

    Returns:
        (..., 3) linear HDR radiance (the broadcast shape). n.v is clamped to >= 1e-4 for the FG
        table, so back-facing or zero normals (background pixels) give finite values and gradients.

    Raises:
        ValueError: a last axis of the wrong size, or leading shapes that do not broadcast.

    Example:
        >>> from flashtex.light.prefiltered import EnvironmentLight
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
    diffuse layer should give up (3-16% in the measurements of docs/design.md). Only
    :func:`flashtex.render.condition.condition_image` uses it: LightControlNet expects exactly these images.
    Arguments, shapes, clamps and errors as :func:`shade`.

    Example:
        >>> from flashtex.light.prefiltered import EnvironmentLight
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


def perturb_normal(normal: torch.Tensor, tangent: torch.Tensor, ts_normal: torch.Tensor) -> torch.Tensor:
    """Apply a tangent-space normal (normal map) to shading normals, glTF / :mod:`flashtex.mesh.tangents`.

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
