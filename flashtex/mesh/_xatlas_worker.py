"""Child-process entry point for xatlas (run as a script: numpy and xatlas only).

xatlas can segfault on some inputs; running it here means a crash kills this child, not the
process that asked (the ComfyUI server). Protocol: an ``.npz`` on stdin with ``v_pos (V, 3)
float32``, ``t_pos_idx (F, 3) uint32``, ``part (F,) int64`` (a part id per face), ``padding`` and
``resolution``; an ``.npz`` on stdout with ``vmapping (V',) int64`` (source vertex of each output
vertex), ``t_pos_idx (F, 3) int64`` (output vertices per face, faces in input order) and
``v_uv (V', 2) float32`` in [0, 1], xatlas convention (origin top-left).
"""

import io
import os
import sys

import numpy as np


def main() -> None:
    data = np.load(io.BytesIO(sys.stdin.buffer.read()))
    # Keep native prints away from the binary reply on stdout.
    reply = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)
    import xatlas

    v_pos = np.ascontiguousarray(data["v_pos"], dtype=np.float32)
    t_pos_idx = np.ascontiguousarray(data["t_pos_idx"], dtype=np.uint32)
    part = data["part"]
    atlas = xatlas.Atlas()
    groups = [np.flatnonzero(part == p) for p in np.unique(part)]
    sub_vertices = []
    for face_ids in groups:
        used, local = np.unique(t_pos_idx[face_ids], return_inverse=True)
        sub_vertices.append(used)
        atlas.add_mesh(v_pos[used], local.reshape(-1, 3).astype(np.uint32))
    pack = xatlas.PackOptions()
    pack.padding = int(data["padding"])
    pack.resolution = int(data["resolution"])
    pack.bilinear = True
    atlas.generate(pack_options=pack)
    vmapping, out_t_pos_idx, v_uv = [], np.zeros((len(t_pos_idx), 3), np.int64), []
    offset = 0
    for i, (face_ids, used) in enumerate(zip(groups, sub_vertices, strict=True)):
        vmap, idx, uv = atlas[i]
        vmapping.append(used[vmap.astype(np.int64)])
        out_t_pos_idx[face_ids] = idx.astype(np.int64) + offset
        v_uv.append(uv.astype(np.float32))
        offset += len(vmap)
    out = io.BytesIO()
    np.savez(out, vmapping=np.concatenate(vmapping), t_pos_idx=out_t_pos_idx, v_uv=np.concatenate(v_uv))
    reply.write(out.getvalue())
    reply.flush()


if __name__ == "__main__":
    main()
