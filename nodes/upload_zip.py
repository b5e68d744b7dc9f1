"""``POST /flashtex/upload_zip``: an asset zip unpacked into ``input/3d/<stem>_<digest>/``.

Multipart field ``file`` (the zip). Reply ``{"name": "3d/<folder>/<mesh>", "meshes": [...],
"files": n}``, ``name`` being what LoadMesh's ``mesh_file`` takes; or status 400 with
``{"error": ...}`` in the pack's words, and nothing written. The checks and the unpacking are
:func:`flashtex.mesh.asset_zip.unpack_asset_zip`'s.
"""

from __future__ import annotations

import asyncio
import os
import uuid

import folder_paths
from aiohttp import web
from server import PromptServer

from ..flashtex.mesh.asset_zip import ZipLimits, unpack_asset_zip
from ..flashtex.mesh.triangle_mesh import MeshError

SUBFOLDER = "3d"


def _error(text: str) -> web.Response:
    return web.json_response({"error": f"FlashTex upload: {text}"}, status=400)


async def upload_zip(request: web.Request) -> web.Response:
    try:
        reader = await request.multipart()
        field = await reader.next()
        while field is not None and field.name != "file":
            field = await reader.next()
    except (ValueError, AssertionError, web.HTTPException):
        field = None
    if field is None or not field.filename:
        return _error('send the zip as the multipart field "file"')
    name = os.path.basename(field.filename.replace("\\", "/"))
    if not name.lower().endswith(".zip"):
        return _error(f"{name!r} is not a .zip file; upload meshes with the upload button")
    root = os.path.join(folder_paths.get_input_directory(), SUBFOLDER)
    os.makedirs(root, exist_ok=True)
    # The upload is spooled inside input/3d (hidden) and removed: the pack writes nowhere else.
    spool = os.path.join(root, f".flashtex-upload-{uuid.uuid4().hex[:12]}.zip")
    try:
        size, limit = 0, ZipLimits().max_bytes
        with open(spool, "wb") as f:
            while chunk := await field.read_chunk(1 << 20):
                size += len(chunk)
                if size > limit:
                    return _error(
                        f"{name!r} is larger than {limit >> 20} MiB; unpack it and upload its files"
                    )
                f.write(chunk)
        unpacked = await asyncio.to_thread(unpack_asset_zip, spool, root, name)
    except MeshError as exc:
        return _error(str(exc))
    finally:
        if os.path.exists(spool):
            os.remove(spool)
    meshes = [f"{SUBFOLDER}/{m}" for m in unpacked.meshes]
    return web.json_response({"name": meshes[0], "meshes": meshes, "files": unpacked.files})


def register() -> None:
    """Add the route to ComfyUI's server (once, when the pack loads)."""
    PromptServer.instance.routes.post("/flashtex/upload_zip")(upload_zip)
