"""Which pixels a reconstruction step shades: a random share of the reference views, in tiles.

A step of the reconstruction need not shade every pixel of every reference view: NeRF trainers
fit a random subset a step and still converge on every pixel. :class:`PixelTiles` cuts each view's
*window* (the box round what the view covers, widened by what the jitters can move) into square
tiles on a grid moved by a random offset each step, and keeps a random ``fraction`` of all the
views' tiles. Every pixel of a window lies in exactly one tile of the grid, whatever the offset,
so each is shaded with the same probability and the loss is the full loss in expectation.
Tiles (rather than scattered pixels) keep SSIM's windows whole.

The visibility behind the tiles:

* With no orbit jitter (exact references, the reference-images workflow) the cameras only move
  within a pixel, so the pixel jitter is drawn from a fixed 4 x 4 grid of shifts per view, as a
  quadrature of the pixel's area, and each view's visibility at a shift is rasterised once, the
  first time it is drawn, and kept (the windows only: 16 bytes a pixel, 16 shifts).
* With orbit jitter every step rasterises its jittered views, as the full-image path does.

Conventions: views (N, H, W) as :mod:`flashtex.render.cameras` (origin top-left, rows down); a
tile batch is (K, T, T) images, each with the index of the view it was cut from. Indices are made
on the CPU from the run's generator (:mod:`flashtex.core.draws`) and moved to the mesh's device:
nothing is read back from the device per step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from ..core import draws
from ..core.checks import check_range
from ..render.cameras import Cameras, jittered, turned_by_pixels
from ..render.gbuffer import RenderMesh, Surface, surface, surface_from_visibility
from ..render.raster import rasterize
from ..render.visibility import Visibility

SHIFTS_PER_AXIS = 4  # the pixel jitter's quadrature: 4 x 4 sub-pixel positions


def tile_size(resolution: int) -> int:
    """Tile side in pixels for views ``resolution`` pixels square: an eighth of it, in [16, 128].

    Example:
        >>> tile_size(512), tile_size(256), tile_size(64)
        (64, 32, 16)
    """
    return max(16, min(128, resolution // 8))


@dataclass(frozen=True)
class TileBatch:
    """One step's tiles.

    Attributes:
        surf: the tiles' :class:`~flashtex.render.gbuffer.Surface`, (K, T, T, C).
        views: (K,) int64 the view each tile was cut from.
        pixels: (K, T, T) int64 flat index of each tile pixel in the (N, H, W) views, and
            ``N * H * W`` (one past the end) where the tile reaches outside its view's window.
    """

    surf: Surface
    views: torch.Tensor
    pixels: torch.Tensor

    def gather(self, images: torch.Tensor) -> torch.Tensor:
        """(K, T, T, C) the tile pixels of (N, H, W, C) ``images``; 0 outside the windows."""
        flat = images.reshape(-1, images.shape[-1])
        flat = torch.cat([flat, flat.new_zeros(1, flat.shape[-1])])
        return flat[self.pixels]

    def put(self, canvas: torch.Tensor, tiles: torch.Tensor) -> None:
        """Write (K, T, T, C) ``tiles`` into (N * H * W + 1, C) ``canvas`` (its last row takes what
        lies outside the windows)."""
        canvas.index_copy_(0, self.pixels.reshape(-1), tiles.reshape(-1, tiles.shape[-1]))


class PixelTiles:
    """A random ``fraction`` of the N reference views' pixels a step, in tiles (module docstring).

    Args:
        mesh: the mesh, on the device the run happens on.
        cameras: the N reference cameras (unjittered).
        resolution: the views' size in pixels (square).
        fraction: the share of the tiles shaded a step, in (0, 1].
        jitter_deg, pixel_jitter: the reconstruction's jitters
            (:func:`flashtex.stage2.reconstruction_cameras.jittered`).
        backend: the rasteriser.
        tile: tile side in pixels (default :func:`tile_size`).
    """

    def __init__(
        self,
        mesh: RenderMesh,
        cameras: Cameras,
        resolution: int,
        fraction: float,
        jitter_deg: float,
        pixel_jitter: float,
        backend: str = "auto",
        tile: int | None = None,
    ) -> None:
        check_range("fraction", fraction, 1e-3, 1.0)
        self.mesh, self.cameras, self.res = mesh, cameras.to("cpu"), int(resolution)
        self.fraction = float(fraction)
        self.jitter_deg, self.pixel_jitter = float(jitter_deg), float(pixel_jitter)
        self.backend = backend
        self.tile = int(tile or tile_size(self.res))
        with torch.no_grad():
            mask = surface(mesh, self.cameras, self.res, self.res, backend).mask.cpu()
        # Read once: how far the jitters can move the image. An orbit of 1 degree moves a point of
        # the unit-size mesh seen from 5 units by up to 0.65 % of the image: allow 3 sigma.
        margin = 2 + math.ceil(self.pixel_jitter / 2) + math.ceil(0.034 * self.jitter_deg * self.res)
        self.windows = [self._window(m, margin) for m in mask]  # (y0, x0, h, w) per view
        sizes = [h * w for _, _, h, w in self.windows]
        self.offsets = [sum(sizes[:n]) for n in range(len(sizes))]
        t = self.tile
        self.grid = [(math.ceil(h / t) + 1, math.ceil(w / t) + 1) for _, _, h, w in self.windows]
        self.candidates = sum(a * b for a, b in self.grid)
        self.count = max(1, round(self.fraction * self.candidates))
        # The same numbers as CPU index tensors, made once: draw() picks rows of them by view.
        self._window_rows = torch.tensor(self.windows, device="cpu")  # (N, 4) y0, x0, h, w
        self._offset_rows = torch.tensor(self.offsets, device="cpu")  # (N,)
        counts = torch.tensor([a * b for a, b in self.grid], device="cpu")
        self._grid_starts = torch.cumsum(counts, 0) - counts  # (N,) first candidate of each view
        self._per_row = torch.tensor([b for _, b in self.grid], device="cpu")  # (N,) tiles a row
        self._cached: dict[tuple[int, int], tuple[torch.Tensor, torch.Tensor]] = {}

    def _window(self, mask: torch.Tensor, margin: int) -> tuple[int, int, int, int]:
        rows, cols = mask.any(1).nonzero().squeeze(1), mask.any(0).nonzero().squeeze(1)
        if len(rows) == 0:
            return 0, 0, 1, 1
        y0, y1 = max(0, int(rows[0]) - margin), min(self.res, int(rows[-1]) + 1 + margin)
        x0, x1 = max(0, int(cols[0]) - margin), min(self.res, int(cols[-1]) + 1 + margin)
        return y0, x0, y1 - y0, x1 - x0

    @property
    def cached(self) -> bool:
        """Whether the views' visibility is kept per shift (no orbit jitter) or made each step."""
        return self.jitter_deg == 0

    def draw(self, generator: torch.Generator) -> TileBatch:
        """This step's tiles: the views' visibility at this step's jitter, cut into tiles."""
        faces, barys, eyes = self._visibility(generator)
        t, device = self.tile, self.mesh.device
        offset = torch.randint(0, t, (2,), generator=generator, device="cpu")
        chosen = torch.randperm(self.candidates, generator=generator, device="cpu")[: self.count]
        views = torch.searchsorted(self._grid_starts, chosen, right=True) - 1
        k = chosen - self._grid_starts[views]
        y0, x0, h, w = (c[:, None, None] for c in self._window_rows[views].unbind(1))  # (K, 1, 1)
        per_row = self._per_row[views][:, None, None]
        local = torch.arange(t, device="cpu")
        ys = y0 - offset[0] + (k[:, None, None] // per_row) * t + local[None, :, None]  # (K, T, 1)
        xs = x0 - offset[1] + (k[:, None, None] % per_row) * t + local[None, None, :]  # (K, 1, T)
        ly, lx = ys - y0, xs - x0
        inside = (ly >= 0) & (ly < h) & (lx >= 0) & (lx < w)
        offsets = self._offset_rows[views][:, None, None]
        outside = faces.shape[0]  # one past the end: a background pixel appended below
        in_window = torch.where(inside, offsets + ly * w + lx, outside)
        n = len(self.windows)
        pixels = torch.where(inside, (views[:, None, None] * self.res + ys) * self.res + xs, n * self.res**2)
        in_window, pixels = in_window.to(device), pixels.to(device)
        face = torch.cat([faces, faces.new_full((1,), -1)])[in_window]
        bary = torch.cat([barys, barys.new_zeros(1, 3)])[in_window]
        vis = Visibility(face.long(), bary, torch.zeros_like(bary[..., 0]))
        views_d = views.to(device)
        surf = surface_from_visibility(self.mesh, vis, eyes[views_d])
        return TileBatch(surf, views_d, pixels)

    def _visibility(self, generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """The windows' faces (S,) int32 and barycentrics (S, 3), one view after another, and the
        cameras' centres (N, 3), at this step's jitter."""
        if not self.cached:
            cams = jittered(self.cameras, self.jitter_deg, generator, self.pixel_jitter, self.res)
            vis = self._rasterize(cams)
            parts = [self._crop(vis.face[n], vis.bary[n], n) for n in range(len(self.windows))]
            eyes = cams.eye.to(self.mesh.device)
        else:
            shifts = [draws.integer(generator, SHIFTS_PER_AXIS**2) for _ in self.windows]
            parts = [self._at_shift(n, s) for n, s in enumerate(shifts)]
            eyes = self.cameras.eye.to(self.mesh.device)  # turning a camera keeps its centre
        return torch.cat([f for f, _ in parts]), torch.cat([b for _, b in parts]), eyes

    def _rasterize(self, cameras: Cameras) -> Visibility:
        m, r = self.mesh, self.res
        return rasterize(m.v_pos, m.t_pos_idx, cameras.to(m.device), r, r, self.backend, validate=False)

    def _crop(self, face: torch.Tensor, bary: torch.Tensor, view: int) -> tuple[torch.Tensor, torch.Tensor]:
        y0, x0, h, w = self.windows[view]
        return (
            face[y0 : y0 + h, x0 : x0 + w].reshape(-1).to(torch.int32),
            bary[y0 : y0 + h, x0 : x0 + w].reshape(-1, 3),
        )

    def _at_shift(self, view: int, shift: int) -> tuple[torch.Tensor, torch.Tensor]:
        """View ``view``'s window visibility at sub-pixel shift ``shift``, rasterised when first drawn."""
        key = (view, shift)
        if key not in self._cached:
            k = SHIFTS_PER_AXIS
            sub = torch.tensor([[(shift % k + 0.5) / k - 0.5, (shift // k + 0.5) / k - 0.5]], device="cpu")
            cam = turned_by_pixels(self.cameras[view], sub * self.pixel_jitter, self.res)
            vis = self._rasterize(cam)
            self._cached[key] = self._crop(vis.face[0], vis.bary[0], view)
        return self._cached[key]
