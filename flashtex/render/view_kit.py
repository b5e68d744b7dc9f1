"""A view kit: everything an artist needs to make reference views elsewhere that line up.

:func:`write_view_kit` writes into one folder:

* ``rig.glb``: the mesh in its file's frame (:mod:`flashtex.render.rig`), with its own
  textures when the file had them, and one glTF perspective camera per view, ``view_0``,
  ``view_1``, ... Blender, three.js and other glTF viewers import the cameras.
* ``cameras.json``: the same cameras (camera-to-world, vertical fov, aspect, pixel size).
* ``light_sheet.png``: the LightControlNet conditioning sheet (linear values stored as they are,
  as the ControlNet reads them), ``depth_sheet.png`` and ``normal_sheet.png`` (the stock
  ControlNets' conditions: inverse depth; camera-space normals 0.5 n + 0.5), and each view's
  ``view_<i>_light.png``, ``view_<i>_depth.png``, ``view_<i>_normal.png``: paint-over guides.
* ``template_sheet.png``: the empty sheet, RGBA: mid grey where each view sees the mesh,
  transparent elsewhere. Paint over it and save with alpha: the alpha is the views' mask.
* ``README.txt``: what the files are and how the views come back.

Sheets tile the views row-major, ``rows`` rows (:func:`flashtex.render.sheet.combine_grid`).
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass

import torch

from ..core.paths import write_file_atomic
from ..mesh.triangle_mesh import Mesh
from ..texture.bake import maps_from_mesh
from ..texture.gltf import glb_bytes, plain_glb_bytes
from .cameras import Cameras
from .condition import render_light_condition
from .gbuffer import RenderMesh, surface
from .rig import cameras_document, rig_from_cameras
from .sheet import combine_grid

TEMPLATE_GREY = 0.5


@dataclass(frozen=True)
class ViewKit:
    """What :func:`write_view_kit` wrote: the folder, and the files in it by role."""

    folder: str
    rig: str
    cameras: str
    sheets: dict[str, str]


def sheet_rows(count: int) -> int:
    """Rows of a sheet of ``count`` views: 2 when they fill two rows of at least 2, else 1.

    >>> sheet_rows(4), sheet_rows(6), sheet_rows(3), sheet_rows(1)
    (2, 2, 1, 1)
    """
    return 2 if count >= 4 and count % 2 == 0 else 1


def _png(path: str, image: torch.Tensor) -> None:
    """Write (H, W, C) float in [0, 1] (C = 1, 3 or 4) as an 8-bit PNG, values as they are."""
    from PIL import Image

    array = (image.clamp(0, 1) * 255).round().to(torch.uint8).cpu().numpy()
    mode = {1: "L", 3: "RGB", 4: "RGBA"}[array.shape[-1]]
    Image.fromarray(array[..., 0] if mode == "L" else array, mode).save(path)


def rig_glb_bytes(mesh: Mesh, rig: list) -> bytes:
    """A GLB of ``mesh`` (its own textures when it has them) and the rig's cameras."""
    cameras = [c.as_json() for c in rig]
    if mesh.texture is not None and mesh.v_uv is not None:
        return glb_bytes(maps_from_mesh(mesh), cameras=cameras)
    return plain_glb_bytes(mesh, cameras=cameras)


def write_view_kit(
    mesh: Mesh,
    cameras: Cameras,
    folder: str | os.PathLike,
    light,
    resolution: int = 512,
    device: torch.device | str = "cpu",
    backend: str = "auto",
) -> ViewKit:
    """Write the view kit of ``cameras`` (normalised space) around ``mesh`` into ``folder``.

    Args:
        mesh: the loaded mesh (normalised, with ``to_world`` to its file's frame).
        cameras: the N views.
        folder: created if missing; the kit's files in it are replaced.
        light: the environment the LightControlNet sheet is lit by, on ``device``.
        resolution: pixels a view side, in [64, 4096].
        device, backend: where and how the condition images are rendered.

    Returns:
        The paths written.
    """
    if not 64 <= resolution <= 4096:
        raise ValueError(f"resolution must be in [64, 4096] pixels. Got {resolution}")
    folder = os.fspath(folder)
    os.makedirs(folder, exist_ok=True)
    rig = rig_from_cameras(cameras, mesh.to_world, resolution)
    rig_path, cameras_path = os.path.join(folder, "rig.glb"), os.path.join(folder, "cameras.json")
    write_file_atomic(rig_path, rig_glb_bytes(mesh, rig))
    write_file_atomic(cameras_path, cameras_json(rig).encode())
    rm = RenderMesh.from_mesh(mesh, device)
    cams = cameras.to(rm.device)
    rows = sheet_rows(len(cameras))
    cols = len(cameras) // rows
    sheets = {}
    for mode in ("light", "depth", "normal"):
        images = render_light_condition(rm, cams, light, resolution, resolution, mode, backend=backend)
        for i, image in enumerate(images):
            _png(os.path.join(folder, f"view_{i}_{mode}.png"), image)
        sheets[mode] = os.path.join(folder, f"{mode}_sheet.png")
        _png(sheets[mode], combine_grid(images, rows, cols)[0])
    with torch.no_grad():
        mask = surface(rm, cams, resolution, resolution, backend).mask.float()[..., None]
    template = torch.cat([mask.expand(-1, -1, -1, 3) * TEMPLATE_GREY, mask], -1)
    sheets["template"] = os.path.join(folder, "template_sheet.png")
    _png(sheets["template"], combine_grid(template, rows, cols)[0])
    write_file_atomic(os.path.join(folder, "README.txt"), _readme(mesh, rig, rows, cols, resolution).encode())
    return ViewKit(folder, rig_path, cameras_path, sheets)


def cameras_json(rig: list) -> str:
    """cameras.json's text: the document of :func:`flashtex.render.rig.cameras_document`, one
    matrix row a line."""
    doc = cameras_document(rig)
    for cam in doc["cameras"]:
        cam["camera_to_world"] = [[round(x, 12) + 0.0 for x in row] for row in cam["camera_to_world"]]
    text = json.dumps(doc, indent=2)
    # One matrix row a line: collapse the innermost lists json.dumps spreads over lines.
    return (
        re.sub(r"\[\s+([-0-9.e+, \n]+?)\s+\]", lambda m: "[" + " ".join(m.group(1).split()) + "]", text)
        + "\n"
    )


def _readme(mesh: Mesh, rig: list, rows: int, cols: int, resolution: int) -> str:
    lines = [
        f"FlashTex view kit for {mesh.name}: {len(rig)} views of {resolution} x {resolution}, "
        f"a sheet of {rows} row(s) x {cols}.",
        "",
        "rig.glb        the mesh where its file puts it, and one camera per view (view_0, view_1, ...).",
        "               Blender: File > Import > glTF; each camera renders one view (Resolution "
        f"{resolution} x {resolution},",
        "               Film > Transparent, View Transform Standard, the world lit by the HDRI you give",
        "               FlashTex EnvironmentLight).",
        "cameras.json   the same cameras: camera_to_world (glTF axes, +Y up), yfov_deg, aspect, size.",
        "*_sheet.png    the views tiled row by row: light (LightControlNet), depth, normal;",
        "               template_sheet.png is the empty sheet: paint over the grey, keep the alpha.",
        "view_<i>_*.png each view's condition images, for paint-over.",
        "",
        "Back in ComfyUI: put your sheet (PNG; alpha marks what counts) in input/, pick it in",
        "FlashTex LoadReferenceViews (rows x cols as above) and run the reference-images workflow.",
        "Other cameras: put their rig (this cameras.json, or a glTF with cameras) in input/ and pick it",
        "as LoadReferenceViews' rig.",
        "",
        "views (row-major): " + ", ".join(c.name for c in rig),
    ]
    return "\n".join(lines) + "\n"
