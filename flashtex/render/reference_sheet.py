"""Reference views from a sheet: cut into views, with their masks and the cameras they were made at.

A sheet is one image of N views tiled row-major (:func:`flashtex.render.sheet.split_grid`), as
ComfyUI's samplers paint them and as an artist paints over the kit's template
(:mod:`flashtex.render.view_kit`). Its alpha, when it has one, is each view's mask: 1 where the
view shows the object, 0 where it shows nothing to fit (a transparent render background, a
photo's cut-out background).

Images: sheets (H, W, 3 or 4) float32 in [0, 1], colour display sRGB, alpha linear; views (N,
H / rows, W / cols, 3) and masks (N, H / rows, W / cols) float32, ComfyUI's IMAGE and MASK
layouts (origin top-left).
"""

from __future__ import annotations

import functools
import os

import numpy as np
import torch

from ..mesh.triangle_mesh import Mesh
from .cameras import Cameras, canonical_cameras
from .rig import RigCamera, cameras_from_rig, check_views_fit
from .sheet import split_grid

SAMPLE_SHEET = "reference_sheet.png"  # the name the built-in sample sheet goes by


def load_sheet(path: str | os.PathLike) -> np.ndarray:
    """(H, W, 3 or 4) float32 in [0, 1] of an image file (PNG, JPEG, WebP): RGBA when it has
    alpha (or a transparent palette colour), else RGB; 16-bit PNGs keep their precision.

    Raises:
        ValueError: a file that is not an image.
    """
    from PIL import Image, ImageOps, UnidentifiedImageError

    try:
        with Image.open(path) as im:
            im = ImageOps.exif_transpose(im)
            if im.mode in ("I;16", "I;16B", "I;16L", "I"):
                return np.repeat(np.asarray(im, np.float32)[..., None] / 65535.0, 3, axis=-1)
            alpha = "A" in im.getbands() or "transparency" in im.info
            return np.asarray(im.convert("RGBA" if alpha else "RGB"), np.float32) / 255.0
    except (UnidentifiedImageError, OSError) as exc:
        raise ValueError(f"{os.path.basename(os.fspath(path))} is not an image this can read: {exc}") from exc


def views_from_sheet(sheet: np.ndarray, rows: int, cols: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Cut an RGB or RGBA sheet into views and masks.

    Args:
        sheet: (H, W, 3 or 4) float32 in [0, 1] (display sRGB colour; alpha linear).
        rows, cols: the sheet's grid, row-major.

    Returns:
        ``(views, masks)``: (rows cols, H / rows, W / cols, 3) and (rows cols, H / rows, W / cols)
        float32, the mask the alpha (1 where the sheet has none).

    Raises:
        ValueError: a sheet that the grid does not divide.
    """
    image = torch.as_tensor(np.ascontiguousarray(sheet), dtype=torch.float32)
    if image.ndim != 3 or image.shape[-1] not in (3, 4):
        raise ValueError(f"a sheet must be (H, W, 3 or 4). Got {tuple(image.shape)}")
    tiles = split_grid(image[None], rows, cols)
    if tiles.shape[-1] == 4:
        return tiles[..., :3].contiguous(), tiles[..., 3].contiguous()
    return tiles, torch.ones(tiles.shape[:-1])


@functools.lru_cache(maxsize=1)
def sample_sheet(resolution: int = 512) -> np.ndarray:
    """The built-in sample sheet: the textured sample vase
    (:func:`flashtex.texture.samples.textured_vase`) at FlashTex's four views under the built-in
    studio light, ``resolution`` a view, 2 x 2, RGBA (alpha: the vase's coverage). Made once a
    process (a few seconds on a CPU)."""
    from ..core.color import linear_to_display
    from ..light.builtin import default_light
    from ..texture.bake import maps_from_mesh
    from ..texture.samples import textured_vase
    from .gbuffer import RenderMesh, material_from_maps, shade_surface, surface
    from .sheet import combine_grid

    vase = textured_vase()
    mesh, baked = RenderMesh.from_mesh(vase), maps_from_mesh(vase)
    cams = canonical_cameras()
    with torch.no_grad():
        surf = surface(mesh, cams, resolution, resolution)
        rgb = linear_to_display(shade_surface(surf, material_from_maps(baked.maps, surf), default_light()))
    rgba = torch.cat([rgb, surf.mask[..., None].float()], -1)
    return combine_grid(rgba, 2, 2)[0].numpy()


def reference_views(
    sheet: np.ndarray,
    rows: int,
    cols: int,
    rig: list[RigCamera] | None = None,
    mesh: Mesh | None = None,
    cameras: Cameras | None = None,
    source: str = "the rig",
) -> tuple[torch.Tensor, torch.Tensor, Cameras]:
    """The views, masks and cameras of a sheet: :func:`views_from_sheet`, then :func:`fit_cameras`.

    Args:
        sheet: (H, W, 3 or 4) the sheet.
        rows, cols: its grid.
        rig, mesh, cameras, source: as :func:`fit_cameras`.

    Raises:
        ValueError: a grid that does not divide the sheet, and what :func:`fit_cameras` refuses.
    """
    views, masks = views_from_sheet(sheet, rows, cols)
    cams = fit_cameras(masks.shape, rig, mesh, cameras, source, f"the {rows} x {cols} sheet")
    if not bool((masks > 0.5).any()):
        raise ValueError(
            "the sheet's alpha is 0 everywhere, so no view shows anything to fit; save it with alpha 1 "
            "where the object is"
        )
    return views, masks, cams


def fit_cameras(
    shape: tuple[int, int, int],
    rig: list[RigCamera] | None = None,
    mesh: Mesh | None = None,
    cameras: Cameras | None = None,
    source: str = "the rig",
    views: str = "the views",
) -> Cameras:
    """The cameras of N views of ``shape`` (N, H, W), checked against them.

    Args:
        rig: the cameras the views were made at, in the mesh file's frame
            (:func:`flashtex.render.rig.read_rig`); then ``mesh`` places them. None: ``cameras``.
        mesh: the mesh the views show (its ``to_world``), needed with ``rig``.
        cameras: the views' cameras in normalised space when there is no rig (default: FlashTex's
            four).
        source, views: how messages name the rig and the views.

    Raises:
        ValueError: views that do not fit the rig (:func:`flashtex.render.rig.check_views_fit`),
            or more or fewer views than cameras.
    """
    n, h, w = shape
    if rig is not None:
        if mesh is None:
            raise ValueError("a rig's cameras are placed by the mesh they were made around; connect the mesh")
        check_views_fit(rig, n, h, w, source)
        return cameras_from_rig(rig, mesh.to_world)
    cameras = cameras if cameras is not None else canonical_cameras()
    if len(cameras) != n:
        raise ValueError(
            f"{views} hold {n} views but there are {len(cameras)} cameras; give {len(cameras)} views "
            "(rows x cols of the sheet), or the views' own cameras"
        )
    return cameras
