"""Split a multi-view sheet into tiles and put tiles back into a sheet.

Images are ComfyUI's ``(B, H, W, C)`` float32. Tiles are taken row-major: for a 2 x 2 grid the
order is top-left, top-right, bottom-left, bottom-right, which is the order of the canonical
views in :mod:`flashtex.render.cameras` (front, back, left-raised, right-raised).
"""

from __future__ import annotations

import torch

from ..core.checks import check_shape


def split_grid(sheet: torch.Tensor, rows: int = 2, cols: int = 2) -> torch.Tensor:
    """(B, H, W, C) sheets -> (B * rows * cols, H / rows, W / cols, C) tiles, row-major per sheet.

    Raises:
        ValueError: H not divisible by ``rows`` or W by ``cols`` (the message gives the nearest
            sizes that work), or rows/cols < 1.

    Example:
        A 2x2 sheet of 512^2 views (the reference grid) gives 4 views, top-left first:

        >>> sheet = torch.zeros(1, 1024, 1024, 3)
        >>> sheet[:, :512, 512:] = 1.0  # the top-right tile
        >>> views = split_grid(sheet)
        >>> views.shape, [float(v.mean()) for v in views]
        (torch.Size([4, 512, 512, 3]), [0.0, 1.0, 0.0, 0.0])
        >>> bool((combine_grid(views) == sheet).all())
        True
    """
    check_shape("sheet", sheet, ("B", "H", "W", "C"))
    if rows < 1 or cols < 1:
        raise ValueError(f"rows and cols must be >= 1. Got {rows} x {cols}")
    b, h, w, c = sheet.shape
    if h % rows or w % cols:
        raise ValueError(
            f"a {h}x{w} (HxW) image does not split into {rows} x {cols} equal tiles; resize it to "
            f"{h // rows * rows}x{w // cols * cols} or {-(-h // rows) * rows}x{-(-w // cols) * cols} first"
        )
    th, tw = h // rows, w // cols
    tiles = sheet.reshape(b, rows, th, cols, tw, c).permute(0, 1, 3, 2, 4, 5)
    return tiles.reshape(b * rows * cols, th, tw, c)


def combine_grid(tiles: torch.Tensor, rows: int = 2, cols: int = 2) -> torch.Tensor:
    """Inverse of :func:`split_grid`: (B * rows * cols, h, w, C) -> (B, rows * h, cols * w, C).

    Raises:
        ValueError: the batch is not a multiple of ``rows * cols``.
    """
    check_shape("tiles", tiles, ("B", "H", "W", "C"))
    if rows < 1 or cols < 1:
        raise ValueError(f"rows and cols must be >= 1. Got {rows} x {cols}")
    n, th, tw, c = tiles.shape
    if n % (rows * cols):
        raise ValueError(
            f"a {rows} x {cols} grid needs a batch that is a multiple of {rows * cols} images. Got {n}"
        )
    b = n // (rows * cols)
    sheet = tiles.reshape(b, rows, cols, th, tw, c).permute(0, 1, 3, 2, 4, 5)
    return sheet.reshape(b, rows * th, cols * tw, c)
