"""Memory the heavy steps will need, estimated before they allocate, and the refusal when it
cannot fit.

Each estimate is linear in what the step scales with (pixels, texels, faces) with a cost per unit
measured on this library's own code paths (``bench/bench_budget.py`` measures them again and
prints measured beside assumed). Costs are peaks, rounded up, float32 throughout:

* one rendered view (raster buffers, G-buffer, shading; with a texture field evaluated at each
  pixel, its inputs and outputs too), per pixel at the supersampled size;
* each kept image (RGB float32 and the copy made when frames or tiles are joined), per pixel;
* a bake, per texel of the square maps (texel table, field samples, gutter fill, maps);
* loading a mesh file, per triangle (trimesh's arrays, welding, normalisation);
* a stage-2 step, per pixel of the reference views rendered with gradients.

Sizes are bytes (int). Messages name quantities, never node widgets: callers say what to lower.
"""

from __future__ import annotations

import math
import re

CONDITION_BYTES_PER_PIXEL = 120
SHADED_BYTES_PER_PIXEL = 320
IMAGE_BYTES_PER_PIXEL = 48
BAKE_BYTES_PER_TEXEL = 280
LOAD_BYTES_PER_FACE = 1200
TRAIN_BYTES_PER_PIXEL = 2048


class MemoryBudgetError(ValueError):
    """A request that would need more memory than is free; the message says how much of each."""


def condition_bytes(views: int, tile: int, supersample: int = 1) -> int:
    """Peak bytes of rendering ``views`` conditioning images of ``tile`` squared one at a time
    and joining them into a sheet.

    Example:
        >>> condition_bytes(4, 512) // 2**20
        78
    """
    return CONDITION_BYTES_PER_PIXEL * (tile * supersample) ** 2 + IMAGE_BYTES_PER_PIXEL * views * tile**2


def turntable_bytes(frames: int, size: int, supersample: int = 2) -> int:
    """Peak bytes of rendering a turntable of ``frames`` textured frames of ``size`` squared
    (the field evaluated at every supersampled pixel once) and keeping them all.

    Example:
        >>> turntable_bytes(24, 512) // 2**20
        608
    """
    return SHADED_BYTES_PER_PIXEL * (size * supersample) ** 2 + IMAGE_BYTES_PER_PIXEL * frames * size**2


def images_bytes(count: int, height: int, width: int) -> int:
    """Bytes of ``count`` RGB float32 images: what a render hands on (ComfyUI's IMAGE).

    Example:
        >>> images_bytes(24, 512, 512) // 2**20
        72
    """
    return 12 * count * height * width


def bake_bytes(resolution: int) -> int:
    """Peak bytes of baking ``resolution`` x ``resolution`` material maps.

    Example:
        >>> bake_bytes(2048) // 2**30
        1
    """
    return BAKE_BYTES_PER_TEXEL * resolution * resolution


def mesh_load_bytes(num_faces: int) -> int:
    """Peak bytes of loading a mesh of ``num_faces`` triangles.

    Example:
        >>> mesh_load_bytes(1_000_000) // 2**20
        1144
    """
    return LOAD_BYTES_PER_FACE * num_faces


def train_bytes(views: int, resolution: int) -> int:
    """Peak bytes of a stage-2 step that renders ``views`` reference views of ``resolution``
    squared with gradients (the field's and the diffusion model's own memory not included).

    Example:
        >>> train_bytes(4, 512) // 2**30
        2
    """
    return TRAIN_BYTES_PER_PIXEL * views * resolution * resolution


def occlusion_bytes(views: int, resolution: int, directions: int = 256, map_size: int = 256) -> int:
    """Bytes the reconstruction's shadowing adds (:class:`flashtex.render.occlusion.ViewOcclusion`): its
    depth maps, the ratio maps of the views (15 floats a pixel) and one chunk of 8192 points
    against every direction (about 64 bytes a pair).

    Example:
        >>> occlusion_bytes(4, 512) // 2**20
        252
    """
    return 4 * directions * map_size**2 + 60 * views * resolution**2 + 64 * 8192 * directions


def format_bytes(n: float) -> str:
    """``n`` bytes in binary units with 3 significant figures.

    Example:
        >>> format_bytes(3 * 2**30), format_bytes(512), format_bytes(2.5 * 2**40)
        ('3 GiB', '512 B', '2.5 TiB')
    """
    units = ("B", "KiB", "MiB", "GiB", "TiB", "PiB")
    k = min(int(math.log(max(n, 1), 1024)), len(units) - 1)
    return f"{int(n)} B" if k == 0 else f"{n / 1024**k:.3g} {units[k]}"


def parse_bytes(text: str) -> int:
    """A size such as ``"16GiB"``, ``"512 MB"``, ``"2e9"`` in bytes (K/M/G/T: powers of 1024).

    Raises:
        ValueError: not a positive finite size.

    Example:
        >>> parse_bytes("16GiB"), parse_bytes("512 M"), parse_bytes("1000")
        (17179869184, 536870912, 1000)
    """
    match = re.fullmatch(r"\s*([0-9.eE+]+)\s*([kKmMgGtT]?)(i?[bB])?\s*", text)
    value = float(match.group(1)) if match and _is_number(match.group(1)) else math.nan
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"a memory size must be a positive number and a unit, e.g. 16GiB. Got {text!r}")
    return int(value * 1024 ** "_KMGT".index(match.group(2).upper() or "_"))


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def check_fits(task: str, need: int, free: int, memory: str, lower: str) -> None:
    """Refuse ``task`` when its estimated ``need`` exceeds the ``free`` bytes of ``memory``.

    Args:
        task: what was asked, e.g. ``"5000 views at 2048x2048"``.
        need, free: bytes.
        memory: which memory, e.g. ``"RAM"`` or ``"memory on cuda:0"``.
        lower: what the caller can lower, e.g. ``"the number of views or the tile size"``.

    Raises:
        MemoryBudgetError: ``need > free``.

    Example:
        >>> check_fits("a bake at 1024x1024", bake_bytes(1024), 2**30, "RAM", "the resolution")
    """
    if need > free:
        raise MemoryBudgetError(
            f"{task} needs about {format_bytes(need)} of {memory}, but {format_bytes(free)} is free; "
            f"lower {lower}"
        )
