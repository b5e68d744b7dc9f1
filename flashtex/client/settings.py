"""Per-job widget settings: a jobs file's ``Node.input`` columns and ``texture --set Node.input=value``.

A setting names a node of the workflow and one of its inputs. The node is found by its id
(``12.iterations``), its title (``"Positive prompt".text``, case ignored) or its class, with or
without the pack's ``FlashTex`` prefix (``LoadMesh.up_axis``, ``SDSOptimize.iterations``); every
node that matches gets the value. Values are checked against the server's ``/object_info`` (the
input exists, the type, the range, a combo's options) before anything is queued, with one error
for each bad cell. An empty cell keeps the workflow's value.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from .node_defs import InputDef, input_def
from .workflow import UPLOADED_INPUTS

Setting = tuple[str, str, Any]  # (node id, input name, value)
_TRUE, _FALSE = ("true", "yes", "1", "on"), ("false", "no", "0", "off")


def split_key(key: str) -> tuple[str, str] | None:
    """``"LoadMesh.up_axis"`` -> ``("LoadMesh", "up_axis")``; None for a key without a dot.

    >>> split_key("Positive prompt.text"), split_key("seed")
    (('Positive prompt', 'text'), None)
    """
    node, dot, name = key.strip().rpartition(".")
    return (node.strip(), name.strip()) if dot and node.strip() and name.strip() else None


def _names(node_id: str, node: dict) -> set[str]:
    title = str((node.get("_meta") or {}).get("title") or "").strip().casefold()
    kind = str(node.get("class_type", "")).casefold()
    names = {node_id.casefold(), title, kind}
    for prefix in ("flashtex ", "flashtex"):
        names |= {n[len(prefix) :] for n in (title, kind) if n.startswith(prefix)}
    return names - {""}


def matching_nodes(graph: dict, ref: str) -> list[str]:
    """Ids of the workflow's nodes that ``ref`` names (id, title or class, FlashTex prefix optional)."""
    want = ref.strip().casefold()
    return [nid for nid, node in graph.items() if isinstance(node, dict) and want in _names(str(nid), node)]


def coerce(value: Any, inp: InputDef) -> Any:
    """``value`` (a CSV cell's text, or a JSON value) as the input ``inp`` (its ``/object_info``
    spec read by :func:`flashtex.client.node_defs.normalise_input`) takes it.

    Raises:
        ValueError: the wrong type, outside ``min``..``max``, or not one of a combo's options.

    >>> from flashtex.client.node_defs import normalise_input
    >>> coerce("12", normalise_input("n", ["INT", {"min": 1, "max": 100}]))
    12
    >>> coerce("+Z", normalise_input("a", [["+Y", "+Z"], {}]))
    '+Z'
    """
    kind, opts = inp.type, inp.opts
    options = list(inp.choices) if inp.choices is not None else None
    text = value.strip() if isinstance(value, str) else value
    if options is not None:
        if text not in options:
            shown = ", ".join(map(str, options[:8])) + (", ..." if len(options) > 8 else "")
            raise ValueError(f"{value!r} is not one of its options ({shown})")
        return text
    if kind == "BOOLEAN":
        if isinstance(text, bool):
            return text
        if str(text).lower() in _TRUE + _FALSE:
            return str(text).lower() in _TRUE
        raise ValueError(f"{value!r} is not true or false")
    if kind in ("INT", "FLOAT"):
        try:
            if isinstance(text, bool):
                raise ValueError
            number = int(text) if kind == "INT" and not isinstance(text, float) else float(text)
        except (TypeError, ValueError):
            raise ValueError(
                f"{value!r} is not {'a whole number' if kind == 'INT' else 'a number'}"
            ) from None
        if "min" in opts and number < opts["min"]:
            raise ValueError(f"{number} is below its minimum {opts['min']}")
        if "max" in opts and number > opts["max"]:
            raise ValueError(f"{number} is above its maximum {opts['max']}")
        return number
    if kind == "STRING":
        return value if isinstance(value, str) else str(value)
    raise ValueError(f"it takes a {kind} connection, not a value")


def resolve_settings(
    graph: dict, object_info: dict, cells: Sequence[tuple[str, Any]]
) -> tuple[tuple[Setting, ...], list[str]]:
    """The settings the cells ask for, checked; and one error per bad cell.

    Args:
        graph: the API-format workflow.
        object_info: the server's ``GET /object_info``.
        cells: ``(column, value)`` pairs, such as ``("SDSOptimize.iterations", "200")``.

    Returns:
        ``(settings, errors)``: ``(node id, input, value)`` triples for the good cells (empty cells
        are skipped), and messages naming each bad cell's column and what is wrong.
    """
    settings: list[Setting] = []
    errors: list[str] = []
    for column, value in cells:
        if value is None or (isinstance(value, str) and not value.strip()):
            continue
        key = split_key(column)
        if key is None:
            errors.append(f"column {column!r}: name a node and an input, as Node.input")
            continue
        ref, name = key
        nodes = matching_nodes(graph, ref)
        if not nodes:
            errors.append(f"column {column!r}: the workflow has no node with the id, title or class {ref!r}")
            continue
        for nid in nodes:
            node = graph[nid]
            inp = input_def(object_info, node.get("class_type", ""), name)
            where = f"column {column!r} (node {nid} {node.get('class_type')})"
            if inp is None:
                errors.append(f"{where}: the node has no input {name!r}")
                break
            column = UPLOADED_INPUTS.get((node.get("class_type"), name))
            if column is not None:
                option = "the mesh argument" if column == "mesh" else f"--{column}"
                errors.append(
                    f"{where}: {name!r} takes a file the job uploads; give it in the {column!r} column "
                    f"(texture: {option}), not as a setting"
                )
                break
            if isinstance(node.get("inputs", {}).get(name), list):
                errors.append(f"{where}: {name!r} is connected to another node in the workflow")
                break
            try:
                settings.append((nid, name, coerce(value, inp)))
            except ValueError as exc:
                errors.append(f"{where}: {exc}")
                break
    return tuple(settings), errors


def apply_settings(graph: dict, settings: Sequence[Setting]) -> dict:
    """Set each ``(node id, input, value)`` in ``graph`` (a job's patched copy); returns it."""
    for nid, name, value in settings:
        graph[nid]["inputs"][name] = value
    return graph
