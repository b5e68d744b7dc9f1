"""The JSON of one glTF file, with typed lookups whose errors name the file, the JSON path
(``meshes[0].primitives[1].indices``) and the fix."""

from __future__ import annotations

from typing import Any

import numpy as np

from .triangle_mesh import MeshError


def is_int(x: Any) -> bool:
    """A JSON integer (``true`` is not one)."""
    return isinstance(x, int) and not isinstance(x, bool)


def is_number(x: Any) -> bool:
    """A finite JSON number."""
    return isinstance(x, (int, float)) and not isinstance(x, bool) and bool(np.isfinite(x))


def is_numbers(x: Any, n: int) -> bool:
    """A JSON array of ``n`` finite numbers."""
    return isinstance(x, list) and len(x) == n and all(is_number(v) for v in x)


class GltfDoc:
    """The parsed JSON of one file, with typed lookups that fail with the JSON path."""

    def __init__(self, name: str, doc: Any):
        self.name = name
        if not isinstance(doc, dict):
            raise self.error("", f"the top level is {type(doc).__name__}, not a JSON object", "re-export it")
        self.doc = doc

    def error(self, path: str, what: str, fix: str) -> MeshError:
        where = f" at {path}" if path else ""
        return MeshError(f"{self.name!r} is not a valid glTF 2.0 file: {what}{where}; {fix}")

    def get(
        self,
        obj: dict,
        key: str,
        kind: type | tuple,
        path: str,
        default: Any = ...,
        fix: str = "re-export it",
    ) -> Any:
        if key not in obj:
            if default is ...:
                raise self.error(path, f"{key!r} is missing", fix)
            return default
        value = obj[key]
        ok = isinstance(value, kind) and not (kind in (int, (int, float)) and isinstance(value, bool))
        if not ok:
            want = kind.__name__ if isinstance(kind, type) else " or ".join(k.__name__ for k in kind)
            raise self.error(
                f"{path}.{key}" if path else key,
                f"expected {_kind_word(want)}, found {json_type(value)}",
                fix,
            )
        return value

    def items(self, key: str) -> list:
        """A top-level array (``meshes``, ``accessors``, ...), [] when absent."""
        value = self.doc.get(key, [])
        if isinstance(value, dict) and key in ("meshes", "accessors", "buffers", "bufferViews", "nodes"):
            raise version_one(self.name)
        if not isinstance(value, list):
            raise self.error(key, f"expected an array, found {json_type(value)}", "re-export it")
        for i, item in enumerate(value):
            if not isinstance(item, dict):
                raise self.error(
                    f"{key}[{i}]", f"expected an object, found {json_type(item)}", "re-export it"
                )
        return value

    def index(self, obj: dict, key: str, collection: str, path: str, default: Any = ...) -> Any:
        i = self.get(obj, key, int, path, default)
        if i is default and default is not ...:
            return default
        n = len(self.items(collection))
        if not 0 <= i < n:
            raise self.error(
                f"{path}.{key}", f"{collection} index {i} is out of range ({n} {collection})", "re-export it"
            )
        return i


def _kind_word(name: str) -> str:
    return {
        "dict": "an object",
        "list": "an array",
        "int": "an integer",
        "str": "a string",
        "float": "a number",
    }.get(name, name)


def json_type(value: Any) -> str:
    names = {
        dict: "an object",
        list: "an array",
        str: "a string",
        bool: "a boolean",
        int: "an integer",
        float: "a number",
    }
    return "null" if value is None else names.get(type(value), type(value).__name__)


def version_one(name: str) -> MeshError:
    return MeshError(
        f"{name!r} is glTF 1.0, and only glTF 2.0 is read; convert it with gltf-pipeline "
        "(npx gltf-pipeline -i old.gltf -o new.glb) or re-export it from your 3D tool as glTF 2.0"
    )
