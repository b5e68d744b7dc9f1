"""The value ranges a texture field's outputs are squeezed into: the paper's, or glTF's own.

A hash-grid field (:mod:`flashtex.texture.hashgrid`) ends in a sigmoid remapped onto one range per
channel. FlashTex keeps albedo in [0.03, 0.8] and metallic in [0, 0.9]: a text prompt's texture
never needs pure black, pure white or a perfect conductor, and the margins keep the sigmoid off
its flat ends. A real metal does need them: glTF allows base colour up to 1 and metallic 1, and
copper (0.955, 0.638, 0.538) or aluminium (0.913, 0.922, 0.924) lie above 0.8. glTF's ranges
are a preset, the reference-images workflow's: alone they fit the Blender benchmark's metals
better and let its dielectrics drift metallic; with one material a part
(``OptimizeConfig.lambda_parts``) both are recovered (docs/benchmarks.md, "Metals").

Roughness keeps its lower end at 0.08 in both presets: the shading clamps there
(:data:`flashtex.light.prefiltered.MIN_ROUGHNESS`), so a lower value would only lose the gradient.

Everything that clamps a material to the field's ranges asks the field for them
(:func:`ranges_of`): the albedo initialisation from a file's colours and the metallic prior.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..core.checks import check_choice


@dataclass(frozen=True)
class FieldRanges:
    """Closed ranges ``(low, high)`` of albedo (each channel), metallic and roughness, each
    within [0, 1] with ``low < high``.

    Raises:
        ValueError: a range outside [0, 1], empty or reversed.

    Example:
        >>> FieldRanges((0.0, 1.0), (0.0, 1.0), (0.08, 1.0)).metallic
        (0.0, 1.0)
        >>> FieldRanges((0.5, 0.2), (0.0, 1.0), (0.08, 1.0))
        Traceback (most recent call last):
        ...
        ValueError: the albedo range must be (low, high) with 0 <= low < high <= 1. Got (0.5, 0.2)
    """

    albedo: tuple[float, float]
    metallic: tuple[float, float]
    roughness: tuple[float, float]

    def __post_init__(self) -> None:
        for name in ("albedo", "metallic", "roughness"):
            value = getattr(self, name)
            ok = len(value) == 2 and 0.0 <= float(value[0]) < float(value[1]) <= 1.0
            if not ok:
                raise ValueError(
                    f"the {name} range must be (low, high) with 0 <= low < high <= 1. Got {tuple(value)}"
                )
            object.__setattr__(self, name, (float(value[0]), float(value[1])))


PAPER_RANGES = FieldRanges(albedo=(0.03, 0.8), metallic=(0.0, 0.9), roughness=(0.08, 0.9))
"""FlashTex's ranges (the official code's): what the text workflows use."""

GLTF_RANGES = FieldRanges(albedo=(0.0, 1.0), metallic=(0.0, 1.0), roughness=(0.08, 1.0))
"""glTF's full ranges (roughness from the shading's 0.08): what a real metal needs (the
reference-images workflow's)."""

RANGE_PRESETS = {"paper": PAPER_RANGES, "gltf": GLTF_RANGES}


def preset_ranges(name: str) -> FieldRanges:
    """The :class:`FieldRanges` of a preset name, ``"paper"`` or ``"gltf"``.

    Raises:
        ValueError: another name.
    """
    check_choice("ranges", name, tuple(RANGE_PRESETS))
    return RANGE_PRESETS[name]


def ranges_of(field) -> FieldRanges:
    """The ranges a field's outputs keep to: its own ``ranges`` when it has them (a hash grid),
    else glTF's (a procedural or baked material may hold any valid value)."""
    ranges = getattr(field, "ranges", None)
    return ranges if isinstance(ranges, FieldRanges) else GLTF_RANGES
