"""Camera rigs: the reference cameras as files other tools read and write (glTF cameras, JSON).

A rig is what leaves the pack so that Blender, three.js, a paint tool or another graph can make
views that line up, and what comes back with views made at cameras of the artist's own.

Conventions:

* **Frame.** A rig is in the mesh file's frame: its units and placement in glTF axes (+Y up,
  front +Z), the frame :attr:`flashtex.mesh.triangle_mesh.Mesh.to_world` maps normalised space
  to and ExportGLB writes the textured result in. So the rig's cameras line up with the original
  asset in the artist's scene and with the pack's GLB.
* **Camera.** glTF's: the camera looks down its local -Z with +Y up and +X right (OpenGL's
  camera space, as :mod:`flashtex.render.cameras`). ``camera_to_world`` is a (4, 4) float64
  rigid transform (rotation and translation, no scale), row-major, column vectors
  (``world = M @ [x, y, z, 1]``). ``yfov_deg`` is the vertical field of view; ``aspect`` is
  width / height; ``width`` and ``height`` are the pixel size the views were made at (0: not
  given).
* **cameras.json**::

      {"format": "flashtex-cameras", "version": 1, "frame": "file (glTF axes, +Y up)",
       "cameras": [{"name": "view_0", "camera_to_world": [[4 rows of 4]], "yfov_deg": 30.0,
                    "aspect": 1.0, "width": 512, "height": 512}, ...]}

  Only ``camera_to_world`` and ``yfov_deg`` are required of each camera.
* **Order.** A rig GLB's cameras are taken in the natural order of their node names (``view_2``
  before ``view_10``; Blender's ``Camera``, ``Camera.001``, ...), the order the views of a sheet
  are cut in (row-major); cameras.json keeps its list order.
"""

from __future__ import annotations

import json
import math
import os
import re
from dataclasses import dataclass

import numpy as np
import torch

from ..core.checks import check_shape
from ..mesh.glb import MAGIC, split_glb
from ..mesh.gltf_doc import GltfDoc
from ..mesh.gltf_nodes import check_tree, node_children, node_numbers, scene_roots
from ..mesh.triangle_mesh import MeshError
from .cameras import Cameras

FORMAT = "flashtex-cameras"
RIG_EXTENSIONS = (".json", ".glb", ".gltf")
SQUARE_TOLERANCE = 0.01  # the aspect a view or a rig may differ from square (a rounding pixel)


class RigError(ValueError):
    """A rig file that cannot be read, or views that do not fit their rig; the message has the numbers."""


@dataclass(frozen=True)
class RigCamera:
    """One camera of a rig (module docstring: frame and axes)."""

    name: str
    camera_to_world: np.ndarray  # (4, 4) float64, rigid
    yfov_deg: float
    aspect: float = 1.0
    width: int = 0
    height: int = 0

    def as_json(self) -> dict:
        return {
            "name": self.name,
            "camera_to_world": [[float(x) for x in row] for row in self.camera_to_world],
            "yfov_deg": float(self.yfov_deg),
            "aspect": float(self.aspect),
            "width": int(self.width),
            "height": int(self.height),
        }


def _similarity(to_world: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
    """``(rotation (3, 3), scale, translation (3,))`` of a mesh's ``to_world``: a uniform scale,
    a rotation (an up-axis turn) and a move, which is all normalisation makes."""
    check_shape("to_world", to_world, (4, 4))
    linear = np.asarray(to_world, np.float64)[:3, :3]
    scale = float(np.cbrt(np.linalg.det(linear)))
    if not scale > 0:
        raise RigError("the mesh's to_world mirrors or collapses it; a rig needs a proper rotation")
    rotation = linear / scale
    if np.abs(rotation @ rotation.T - np.eye(3)).max() > 1e-5:
        raise RigError("the mesh's to_world is not a uniform scale and rotation; a rig cannot follow it")
    return rotation, scale, np.asarray(to_world, np.float64)[:3, 3]


def rig_from_cameras(
    cameras: Cameras,
    to_world: np.ndarray,
    width: int,
    height: int | None = None,
    names: list[str] | None = None,
) -> list[RigCamera]:
    """The rig of ``cameras`` (normalised space) in the frame ``to_world`` maps it to.

    Args:
        cameras: N cameras (:mod:`flashtex.render.cameras`), any device.
        to_world: (4, 4) the mesh's normalised -> file transform (``Mesh.to_world``).
        width, height: the views' pixel size (height: ``width``).
        names: one per camera (default ``view_0``, ``view_1``, ...).

    Example:
        >>> from flashtex.render.cameras import orbit_cameras
        >>> rig = rig_from_cameras(orbit_cameras([0.0], [0.0]), np.diag([2.0, 2.0, 2.0, 1.0]), 512)
        >>> rig[0].name, rig[0].camera_to_world[:3, 3].round(6).tolist(), rig[0].yfov_deg
        ('view_0', [0.0, 0.0, 10.0], 30.0)
    """
    height = width if height is None else height
    rotation, scale, move = _similarity(to_world)
    w2c = cameras.world_to_cam.detach().to("cpu", torch.float64).numpy()
    fov = cameras.fov_deg.detach().to("cpu", torch.float64).numpy()
    names = names or [f"view_{i}" for i in range(len(cameras))]
    if len(names) != len(cameras):
        raise ValueError(f"got {len(names)} names for {len(cameras)} cameras")
    rig = []
    for i in range(len(cameras)):
        c2w = np.linalg.inv(w2c[i])
        m = np.eye(4)
        u, _, vt = np.linalg.svd(rotation @ c2w[:3, :3])  # the nearest rotation: float32 in, exact out
        m[:3, :3] = u @ vt
        m[:3, 3] = scale * rotation @ c2w[:3, 3] + move
        rig.append(RigCamera(names[i], m, float(fov[i]), width / height, int(width), int(height)))
    return rig


def cameras_from_rig(rig: list[RigCamera], to_world: np.ndarray) -> Cameras:
    """The rig's cameras in the normalised space of the mesh whose ``to_world`` is given: the
    inverse of :func:`rig_from_cameras`. Azimuth and elevation are those of each camera's centre
    (the camera need not look at the origin). float32, on the CPU."""
    if not rig:
        raise RigError("the rig has no cameras")
    rotation, scale, move = _similarity(to_world)
    w2c, eyes = [], []
    for cam in rig:
        c2w = np.asarray(cam.camera_to_world, np.float64)
        m = np.eye(4)
        m[:3, :3] = rotation.T @ c2w[:3, :3]
        m[:3, 3] = rotation.T @ (c2w[:3, 3] - move) / scale
        w2c.append(np.linalg.inv(m))
        eyes.append(m[:3, 3])
    eye = torch.tensor(np.array(eyes), dtype=torch.float32)
    dist = eye.norm(dim=-1).clamp(min=1e-12)
    elevation = torch.rad2deg(torch.asin((eye[:, 1] / dist).clamp(-1, 1)))
    azimuth = torch.rad2deg(torch.atan2(eye[:, 0], eye[:, 2]))
    fov = torch.tensor([c.yfov_deg for c in rig], dtype=torch.float32)
    return Cameras(eye, torch.tensor(np.array(w2c), dtype=torch.float32), fov, azimuth, elevation)


def cameras_document(rig: list[RigCamera]) -> dict:
    """The cameras.json document of a rig (module docstring)."""
    return {
        "format": FORMAT,
        "version": 1,
        "frame": "file (glTF axes, +Y up, the mesh file's units)",
        "cameras": [c.as_json() for c in rig],
    }


def read_rig(path: str | os.PathLike) -> list[RigCamera]:
    """The cameras of a rig file: cameras.json, or a GLB / glTF (its perspective cameras).

    Raises:
        RigError: unreadable, no cameras, a camera that is not perspective or has a bad transform.
    """
    path = os.fspath(path)
    name = os.path.basename(path)
    try:
        data = open(path, "rb").read()
    except OSError as exc:
        raise RigError(f"cannot read the rig {name}: {exc.strerror or exc}") from exc
    if path.lower().endswith(".json"):
        return _rig_from_json(data, name)
    if path.lower().endswith((".glb", ".gltf")):
        doc = _gltf_doc(data, name)
        try:
            return _rig_from_gltf(doc, name)
        except MeshError as exc:  # the glTF reader's words: the JSON path and the fix
            raise RigError(str(exc)) from exc
    raise RigError(f"{name} is not a rig: give cameras.json or a .glb / .gltf with cameras")


def _rig_from_json(data: bytes, name: str) -> list[RigCamera]:
    try:
        doc = json.loads(data.decode("utf-8-sig"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise RigError(f"{name} is not JSON: {exc}") from exc
    cams = doc.get("cameras") if isinstance(doc, dict) else None
    if not isinstance(cams, list) or not cams:
        raise RigError(f'{name} has no "cameras" list (the format python -m flashtex views writes)')
    rig = []
    for i, c in enumerate(cams):
        where = f"{name} camera {i}"
        if not isinstance(c, dict) or "camera_to_world" not in c or "yfov_deg" not in c:
            raise RigError(f"{where} needs camera_to_world (4 x 4) and yfov_deg")
        try:
            m = np.asarray(c["camera_to_world"], np.float64)
            fov, aspect = float(c["yfov_deg"]), float(c.get("aspect", 1.0))
            size = int(c.get("width", 0)), int(c.get("height", 0))
        except (TypeError, ValueError) as exc:
            raise RigError(f"{where}: {exc}") from exc
        rig.append(_camera(str(c.get("name", f"view_{i}")), m, fov, aspect, *size, where))
    return rig


def _camera(
    name: str, m: np.ndarray, fov: float, aspect: float, width: int, height: int, where: str
) -> RigCamera:
    if m.shape != (4, 4) or not np.isfinite(m).all():
        raise RigError(f"{where}: camera_to_world must be 4 x 4 finite numbers")
    if not (0 < fov < 180 and 0 < aspect < 100 and math.isfinite(fov) and math.isfinite(aspect)):
        raise RigError(f"{where}: yfov_deg {fov:g} must be in (0, 180) and aspect {aspect:g} > 0")
    return RigCamera(name, _rigid(m, where), fov, aspect, max(0, width), max(0, height))


def _rigid(m: np.ndarray, where: str) -> np.ndarray:
    """``m`` with any scale taken out of its rotation (a camera under a scaled parent node)."""
    out = np.eye(4)
    linear = m[:3, :3]
    norms = np.linalg.norm(linear, axis=0)
    if (norms < 1e-12).any() or np.linalg.det(linear) <= 0:
        raise RigError(f"{where}: the camera's transform collapses or mirrors it")
    rotation = linear / norms
    u, _, vt = np.linalg.svd(rotation)
    if np.abs(rotation - u @ vt).max() > 1e-3:
        raise RigError(f"{where}: the camera's transform is sheared (scale it uniformly)")
    out[:3, :3], out[:3, 3] = u @ vt, m[:3, 3]
    return out


def _gltf_doc(data: bytes, name: str) -> GltfDoc:
    try:
        text = split_glb(data, name)[0] if data[:4] == MAGIC else data
        return GltfDoc(name, json.loads(text.decode("utf-8-sig")))
    except (UnicodeDecodeError, ValueError) as exc:  # MeshError is a ValueError
        raise RigError(f"{name} is not a glTF file: {exc}") from exc


def _node_matrix(doc: GltfDoc, node: dict, path: str) -> np.ndarray:
    """(4, 4) float64 local transform of a node (its ``matrix``, or T * R * S), checked."""
    if "matrix" in node:
        return np.asarray(node_numbers(doc, node, "matrix", 16, path)).reshape(4, 4).T  # column-major
    t = node_numbers(doc, node, "translation", 3, path) if "translation" in node else [0.0, 0.0, 0.0]
    x, y, z, w = node_numbers(doc, node, "rotation", 4, path) if "rotation" in node else [0.0, 0.0, 0.0, 1.0]
    s = node_numbers(doc, node, "scale", 3, path) if "scale" in node else [1.0, 1.0, 1.0]
    r = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = r * np.asarray(s)[None, :], t
    return m


def _natural(name: str) -> list:
    return [int(p) if p.isdigit() else p.lower() for p in re.split(r"(\d+)", name)]


def _rig_from_gltf(doc: GltfDoc, name: str) -> list[RigCamera]:
    """The perspective cameras of the default scene's node tree, read with the glTF reader's
    checked lookups (:mod:`flashtex.mesh.gltf_nodes`): a malformed file is refused naming the
    JSON path."""
    nodes, cameras = doc.items("nodes"), doc.items("cameras")
    tree = [{"children": node_children(doc, n, len(nodes), f"nodes[{i}]")} for i, n in enumerate(nodes)]
    check_tree(doc, tree)
    found: list[RigCamera] = []
    stack = [(i, np.eye(4)) for i in scene_roots(doc, tree)]
    while stack:
        index, parent = stack.pop()
        node, path = nodes[index], f"nodes[{index}]"
        world = parent @ _node_matrix(doc, node, path)
        if "camera" in node:
            label = str(node.get("name") or f"node {index}")
            c = doc.index(node, "camera", "cameras", path)
            kind = doc.get(cameras[c], "type", str, f"cameras[{c}]")
            if kind != "perspective":
                raise RigError(f"{name}: camera {label!r} is {kind}; a rig takes perspective ones")
            p = doc.get(cameras[c], "perspective", dict, f"cameras[{c}]")
            fov = math.degrees(doc.get(p, "yfov", (int, float), f"cameras[{c}].perspective"))
            aspect = doc.get(p, "aspectRatio", (int, float), f"cameras[{c}].perspective", default=1.0)
            found.append(_camera(label, world, fov, float(aspect), 0, 0, f"{name} camera {label!r}"))
        stack += [(child, world) for child in tree[index]["children"]]
    if not found:
        raise RigError(
            f"{name} has no cameras; export the scene's cameras with it (Blender: Include > Cameras)"
        )
    return sorted(found, key=lambda c: _natural(c.name))


def check_views_fit(
    rig: list[RigCamera], count: int, height: int, width: int, source: str = "the rig"
) -> None:
    """Refuse views that do not fit the rig they are said to be made at.

    Args:
        rig: the cameras, in view order.
        count, height, width: how many views there are and their pixel size.

    Raises:
        RigError: another number of views than cameras, views of another aspect than a camera's,
            or views that are not square (stage 2 trains on square views). The message gives
            the numbers and the fix.
    """
    if count != len(rig):
        raise RigError(f"{count} views for the {len(rig)} cameras of {source}; cut the sheet into {len(rig)} "
                       "tiles (rows x cols) or give the rig of these views")  # fmt: skip
    if abs(width / height - 1.0) > SQUARE_TOLERANCE:
        raise RigError(f"the views are {width} x {height}; the pack trains on square views: render them "
                       "square (Blender: Output > Resolution X = Y) through square cameras")  # fmt: skip
    for cam in rig:
        if abs(cam.aspect - width / height) > SQUARE_TOLERANCE * max(1.0, cam.aspect):
            raise RigError(f"camera {cam.name!r} of {source} has aspect {cam.aspect:.3f} but the views are "
                           f"{width} x {height} ({width / height:.3f}); render at the rig's size "
                           "or give the rig these views were made with")  # fmt: skip
        if cam.width and cam.height and abs(cam.width / cam.height - width / height) > SQUARE_TOLERANCE:
            raise RigError(f"camera {cam.name!r} of {source} is {cam.width} x {cam.height} but the views are "
                           f"{width} x {height}")  # fmt: skip
