"""UV unwrapping with xatlas, run in a child process so a native crash cannot take the caller down.

The mesh is first cut into spatially compact parts of at most ``faces_per_part`` triangles
(recursive median splits of the face centroids along the longest axis). xatlas charts each part
separately and packs all of them into one atlas. Besides surviving inputs on which whole-mesh
xatlas segfaults (e.g. ``trimesh.creation.icosphere(subdivisions=6)``), this is much faster on
large, evenly tessellated meshes, where xatlas's chart growing scales worse than linearly
(a 100k-face torus: 65 s whole, 5 s in parts of 8k faces on 2 cores). The cuts become chart
seams, which xatlas makes anyway at far more places.
"""

from __future__ import annotations

import io
import logging
import os
import subprocess
import sys

import numpy as np

from .triangle_mesh import Mesh
from .weld import weld_indices

_log = logging.getLogger("flashtex")
_WORKER = os.path.join(os.path.dirname(os.path.abspath(__file__)), "_xatlas_worker.py")


class UnwrapError(RuntimeError):
    """xatlas failed (crashed or timed out) on every attempt."""


def split_faces(centroids: np.ndarray, faces_per_part: int) -> np.ndarray:
    """Give each face a part id by recursive median splits along the longest axis.

    Args:
        centroids: (F, 3) float face centroids.
        faces_per_part: the largest part size, >= 1.

    Returns:
        (F,) int64 part id per face, ids in [0, number of parts).
    """
    part = np.zeros(len(centroids), dtype=np.int64)
    stack, next_id = [np.arange(len(centroids))], 0
    while stack:
        idx = stack.pop()
        if len(idx) <= faces_per_part:
            part[idx] = next_id
            next_id += 1
            continue
        c = centroids[idx]
        axis = int(np.argmax(c.max(axis=0) - c.min(axis=0)))
        order = idx[np.argsort(c[:, axis], kind="stable")]
        half = len(order) // 2
        stack += [order[half:], order[:half]]
    return part


def unwrap_uv(
    mesh: Mesh,
    resolution: int = 2048,
    padding: int = 4,
    faces_per_part: int = 8000,
    timeout_s: float = 600.0,
) -> Mesh:
    """Make a UV atlas for ``mesh`` with xatlas in a child process.

    Args:
        mesh: the mesh; its ``v_uv`` is ignored and replaced.
        resolution: texture size the charts are packed for (texels), 64..8192.
        padding: texels kept free between charts at that resolution (room for gutter fill).
        faces_per_part: cut the mesh into parts of at most this many faces before charting;
            0 charts the whole mesh in one piece. A failed attempt is retried with smaller parts.
        timeout_s: give up on one xatlas attempt after this many seconds.

    xatlas sees the mesh welded by position, so a hard edge (one position, two normals) or an
    old UV seam does not cut a chart; each output vertex is then one (chart vertex, input
    vertex) pair, which keeps the input's normals and colours (``v_nrm``, ``v_color``).

    Returns:
        A new :class:`Mesh` with vertices split at chart seams and ``v_uv`` (V', 2) in [0, 1]
        (glTF convention: origin top-left), same ``to_world``, normals and vertex colours.

    Raises:
        UnwrapError: when xatlas crashed or timed out, even after retrying with smaller parts.
    """
    centroids = mesh.v_pos[mesh.t_pos_idx].mean(axis=1)
    keep, t_welded = weld_indices(mesh.v_pos, mesh.t_pos_idx)
    errors = []
    for size in _attempt_sizes(faces_per_part, mesh.num_faces):
        part = split_faces(centroids, size)
        try:
            _, t_chart, v_uv = _run_worker(mesh.v_pos[keep], t_welded, part, resolution, padding, timeout_s)
        except UnwrapError as exc:
            errors.append(f"parts of {size} faces: {exc}")
            _log.warning("xatlas on %s, parts of %d faces: %s; retrying smaller", mesh.name, size, exc)
            continue
        # Faces come back in input order: corner (f, k) is chart vertex t_chart[f, k] and input
        # vertex t_pos_idx[f, k]; one output vertex per distinct pair.
        pairs = np.stack([t_chart.reshape(-1), mesh.t_pos_idx.reshape(-1)], axis=1)
        unique, inverse = np.unique(pairs, axis=0, return_inverse=True)
        vmapping, t_pos_idx = unique[:, 1], inverse.reshape(-1, 3).astype(np.int64)
        return mesh.with_uv(mesh.v_pos[vmapping], t_pos_idx, v_uv[unique[:, 0]], vmapping)
    raise UnwrapError("xatlas failed on every attempt (" + "; ".join(errors) + ")")


def _attempt_sizes(faces_per_part: int, num_faces: int) -> list[int]:
    first = faces_per_part if faces_per_part > 0 else num_faces
    sizes = [first, min(first, 8000) // 4, 500]
    return [s for i, s in enumerate(sizes) if s > 0 and (i == 0 or s < sizes[i - 1])]


def _run_worker(
    v_pos: np.ndarray,
    t_pos_idx: np.ndarray,
    part: np.ndarray,
    resolution: int,
    padding: int,
    timeout_s: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    request = io.BytesIO()
    np.savez(
        request,
        v_pos=v_pos.astype(np.float32),
        t_pos_idx=t_pos_idx.astype(np.uint32),
        part=part,
        padding=np.int64(padding),
        resolution=np.int64(resolution),
    )
    try:
        proc = subprocess.run(
            [sys.executable, _WORKER],
            input=request.getvalue(),
            capture_output=True,
            timeout=timeout_s,
            check=False,
        )
    except subprocess.TimeoutExpired as exc:
        raise UnwrapError(f"timed out after {timeout_s:.0f} s") from exc
    if proc.returncode != 0:
        how = f"crashed with signal {-proc.returncode}" if proc.returncode < 0 else "failed"
        tail = proc.stderr.decode(errors="replace").strip().splitlines()[-1:] or [""]
        raise UnwrapError(f"{how} (exit code {proc.returncode}) {tail[0]}".strip())
    reply = np.load(io.BytesIO(proc.stdout))
    return reply["vmapping"], reply["t_pos_idx"], reply["v_uv"]
