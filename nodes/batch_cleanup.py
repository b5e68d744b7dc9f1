"""``POST /flashtex/cleanup``: a batch run removes the files it left on this server, only those.

Body ``{"files": ["input:3d/<name>", "input:3d/<zip folder>/", "output:flashtex/batch/<name>",
...]}``; reply ``{"removed", "missing", "refused"}`` (each a list of the entries). Which files may
go is decided by :func:`flashtex.core.batch_files.remove_batch_file`: nothing outside ``input/3d``
and ``output/flashtex/batch`` is ever touched, and a folder only when the pack unpacked it.
"""

from __future__ import annotations

import folder_paths
from aiohttp import web
from server import PromptServer

from ..flashtex.core.batch_files import remove_batch_file
from ..flashtex.core.paths import PathError


async def cleanup(request: web.Request) -> web.Response:
    try:
        body = await request.json()
        files = body["files"]
        assert isinstance(files, list) and all(isinstance(f, str) for f in files)
    except (ValueError, KeyError, TypeError, AssertionError):
        return web.json_response(
            {"error": 'give {"files": ["input:3d/...", "output:flashtex/batch/..."]}'}, status=400
        )
    roots = {"input": folder_paths.get_input_directory(), "output": folder_paths.get_output_directory()}
    reply: dict[str, list[str]] = {"removed": [], "missing": [], "refused": []}
    for entry in files:
        try:
            reply["removed" if remove_batch_file(entry, roots) else "missing"].append(entry)
        except PathError:
            reply["refused"].append(entry)
    return web.json_response(reply)


def register() -> None:
    """Add the route to ComfyUI's server (once, when the pack loads)."""
    PromptServer.instance.routes.post("/flashtex/cleanup")(cleanup)
