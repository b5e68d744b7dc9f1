"""Check ComfyUI workflow files against a real server's ``GET /object_info``.

Two formats:

* API format (what ``POST /prompt`` takes): ``{node_id: {"class_type": ..., "inputs": {...}}}``,
  a link is ``[source_node_id, output_index]``. :func:`check_api_workflow`.
* UI format (what the frontend saves, litegraph schema 0.4): ``nodes`` with ``inputs``,
  ``outputs`` and ``widgets_values``, and ``links`` as
  ``[link_id, from_node, from_slot, to_node, to_slot, type]``. :func:`check_ui_workflow`.

Both return a list of problems (empty = fine), each naming the node. The UI check follows how the
ComfyUI frontend (1.32) builds a node from its definition and maps ``widgets_values`` onto it:

* widgets are made for the widget-type inputs (INT, FLOAT, STRING, BOOLEAN, COMBO, ...; not for
  ``forceInput`` ones) in ``input_order``: required, then optional. A widget input that is linked
  keeps its widget and its value in ``widgets_values``;
* an INT input with ``control_after_generate`` or named ``seed``/``noise_seed`` gets a second
  value right after it ("fixed", "increment", "decrement", "randomize"); a COMBO with
  ``control_after_generate`` gets that and a filter string;
* a required combo with ``image_upload``/``video_upload``/``animated_image_upload`` gets an
  ``upload`` button (and an ``upload`` input socket of type IMAGEUPLOAD) whose value ("image") is
  saved last. V3 ``file_upload`` combos (upload=io.UploadType.model) get no extra value;
* a few core nodes' extensions add widgets of their own (Load3D, Preview3D, SaveGLB, ...):
  :data:`EXTENSION_LAYOUTS`. Audio nodes (``audio_upload``) are not modelled;
* V3 combos appear as ``["COMBO", {"options": [...]}]``, V1 combos as ``[[...options], {...}]``.

File pickers (combos with an upload flag, or combo inputs named ``*_file``/``*_name``, such as
``ckpt_name`` or ``clip_name1``) list what the server has; a value the server does not have that
looks like a file name (has an extension: ``sampler_name = "eulerx"`` is still an error) is a file
the artist must provide. It is reported as a problem unless ``artist_files`` lets it through
(a collection of allowed values, or ``True`` for any); :func:`needed_files` lists them.
"""

from __future__ import annotations

from collections.abc import Collection, Iterator
from dataclasses import dataclass
from typing import Any

from flashtex.client.node_defs import (  # noqa: F401 - the checker's names for them
    ANY,
    BUTTON_UPLOAD_FLAGS,
    COMBO_CONTROL_VALUES,
    CONTROL_VALUES,
    EXTENSION_LAYOUTS,
    EXTENSION_SOCKETS,
    EXTENSION_WIDGET_TYPES,
    FILE_INPUT_NAME,
    FILE_VALUE,
    FRONTEND_ONLY_TYPES,
    NOTE_TYPES,
    SEED_NAMES,
    UPLOAD_FLAGS,
    VAE_APPROX_NAMES,
    WIDGET_TYPES,
    InputDef,
    WidgetSlot,
    extra_sockets,
    node_inputs,
    output_types,
    widget_slots,
)


@dataclass(frozen=True)
class NeededFile:
    """A file-picker value the server does not have: the artist must provide that file."""

    node_id: str
    class_type: str
    input: str
    value: Any


def types_match(output_type: Any, input_type: Any) -> bool:
    """ComfyUI's rule (comfy_execution/validation.py): equal, either is "*", or the comma-joined
    type sets ("INT,FLOAT") overlap. COMBO inputs take COMBO outputs (or V1 option lists)."""
    if isinstance(output_type, list):
        output_type = "COMBO"
    if isinstance(input_type, list):
        input_type = "COMBO"
    if output_type == input_type or ANY in (output_type, input_type):
        return True
    if not isinstance(output_type, str) or not isinstance(input_type, str):
        return False
    received = {t.strip() for t in output_type.split(",")}
    wanted = {t.strip() for t in input_type.split(",")}
    return ANY in received or ANY in wanted or bool(received & wanted)


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def check_value(inp: InputDef, value: Any, artist_files: Collection[str] | bool = ()) -> str | None:
    """Why ``value`` is not a legal widget value for ``inp`` (None when it is)."""
    if isinstance(value, dict) and "__value__" in value:  # API format's wrapped list values
        value = value["__value__"]
    kind = inp.type
    if kind == "COMBO":
        if inp.opts.get("multiselect") and isinstance(value, list):
            bad = [v for v in value if v not in (inp.choices or ())]
            return f"{bad!r} not among the options" if bad else None
        if inp.opts.get("remote") and not inp.choices:
            return None if isinstance(value, str) else f"{value!r} is not a string"
        if value in (inp.choices or ()):
            return None
        if inp.is_artist_file(value):
            if artist_files is True or (not isinstance(artist_files, bool) and value in artist_files):
                return None
            return f"file {value!r} is not on the server (a file the artist must provide)"
        shown = list(inp.choices or ())
        listing = shown if len(shown) <= 12 else f"{len(shown)} options"
        return f"{value!r} is not one of {listing}"
    if kind == "INT":
        if not isinstance(value, int) or isinstance(value, bool):
            return f"{value!r} is not an integer"
    elif kind == "FLOAT":
        if not _is_number(value):
            return f"{value!r} is not a number"
    elif kind == "BOOLEAN":
        return None if isinstance(value, bool) else f"{value!r} is not a boolean"
    elif kind in ("STRING", "MARKDOWN", "TEXTAREA", "COLOR"):
        return None if isinstance(value, str) else f"{value!r} is not a string"
    elif kind in EXTENSION_WIDGET_TYPES:
        return None
    else:
        return f"{inp.type} input takes a link, not the value {value!r}"
    low, high = inp.opts.get("min"), inp.opts.get("max")
    if _is_number(low) and value < low:
        return f"{value!r} is below the minimum {low}"
    if _is_number(high) and value > high:
        return f"{value!r} is above the maximum {high}"
    return None


def is_api_workflow(data: Any) -> bool:
    """Whether ``data`` looks like an API-format prompt (node id -> class_type + inputs)."""
    return (
        isinstance(data, dict)
        and bool(data)
        and all(isinstance(v, dict) and "class_type" in v and "inputs" in v for v in data.values())
    )


def is_ui_workflow(data: Any) -> bool:
    """Whether ``data`` looks like a frontend (litegraph) workflow."""
    return isinstance(data, dict) and isinstance(data.get("nodes"), list) and "links" in data


def _is_link(value: Any) -> bool:
    return isinstance(value, list) and len(value) == 2 and not isinstance(value[0], (dict, list))


def _output_cycle(edges: dict[str, set[str]]) -> list[str] | None:
    """One cycle in a node -> upstream graph, or None."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(n: str) -> list[str] | None:
        state[n] = 1
        stack.append(n)
        for m in sorted(edges.get(n, ())):
            if state.get(m) == 1:
                return stack[stack.index(m) :] + [m]
            if m not in state and (found := visit(m)):
                return found
        stack.pop()
        state[n] = 2
        return None

    for n in sorted(edges):
        if n not in state and (found := visit(n)):
            return found
    return None


def check_api_workflow(
    graph: dict, object_info: dict, artist_files: Collection[str] | bool = ()
) -> list[str]:
    """Problems of an API-format workflow (empty = fine): unknown node types, missing required
    inputs, unknown inputs, links to absent nodes or outputs, link type mismatches, illegal widget
    values (combo option, INT/FLOAT range, BOOLEAN/STRING type), cycles, no output node."""
    if not isinstance(graph, dict) or not graph:
        return ["not an API workflow: expected a non-empty object of node id -> node"]
    problems: list[str] = []
    edges: dict[str, set[str]] = {}
    has_output = False
    for node_id, node in graph.items():
        where = f"node {node_id}"
        if not isinstance(node, dict) or not isinstance(node.get("inputs"), dict):
            problems.append(f"{where}: expected {{'class_type': ..., 'inputs': {{...}}}}")
            continue
        class_type = node.get("class_type")
        where = f"node {node_id} ({class_type})"
        info = object_info.get(class_type) if isinstance(class_type, str) else None
        if info is None:
            problems.append(f"{where}: unknown node type (not in /object_info)")
            continue
        has_output = has_output or bool(info.get("output_node"))
        inputs = node_inputs(info)
        hidden = set((info.get("input") or {}).get("hidden") or {})
        for name, inp in inputs.items():
            if not inp.optional and name not in node["inputs"]:
                problems.append(f"{where}: required input {name!r} is missing")
        for name, value in node["inputs"].items():
            inp = inputs.get(name)
            if inp is None:
                if name not in hidden and name not in EXTENSION_SOCKETS.get(class_type, {}):
                    problems.append(f"{where}: unknown input {name!r}")
                continue
            if isinstance(value, list):
                problems += _check_api_link(graph, object_info, where, inp, value)
                if _is_link(value):
                    edges.setdefault(str(node_id), set()).add(str(value[0]))
                continue
            if (why := check_value(inp, value, artist_files)) is not None:
                problems.append(f"{where}: input {name!r}: {why}")
    if (cycle := _output_cycle(edges)) is not None:
        problems.append(f"links form a cycle: {' <- '.join(cycle)}")
    if not has_output:
        problems.append("no output node (SaveImage, PreviewImage, ...): ComfyUI refuses the prompt")
    return problems


def _check_api_link(graph: dict, object_info: dict, where: str, inp: InputDef, value: list) -> list[str]:
    name = inp.name
    if not _is_link(value) or not isinstance(value[1], int) or isinstance(value[1], bool):
        return [f"{where}: input {name!r}: {value!r} is not a link [node_id, output_index]"]
    source_id, index = value
    if not isinstance(source_id, str):
        return [f"{where}: input {name!r}: link node id {source_id!r} must be a string"]
    source = graph.get(source_id)
    if not isinstance(source, dict):
        return [f"{where}: input {name!r}: links to node {source_id!r}, which is not in the workflow"]
    source_info = object_info.get(source.get("class_type"))
    if source_info is None:
        return []  # reported for the source node itself
    outs = output_types(source_info)
    if not 0 <= index < len(outs):
        return [
            f"{where}: input {name!r}: node {source_id} ({source['class_type']}) has no output {index} "
            f"(it has {len(outs)})"
        ]
    if not types_match(outs[index], inp.type):
        return [
            f"{where}: input {name!r} takes {inp.type} but node {source_id} ({source['class_type']}) "
            f"output {index} is {outs[index]}"
        ]
    return []


def _ui_links(workflow: dict, problems: list[str]) -> dict[int, tuple]:
    links: dict[int, tuple] = {}
    for link in workflow.get("links") or []:
        if not isinstance(link, list) or len(link) != 6 or not isinstance(link[0], int):
            problems.append(f"link {link!r}: expected [id, from_node, from_slot, to_node, to_slot, type]")
            continue
        if link[0] in links:
            problems.append(f"link {link[0]}: duplicate link id")
        links[link[0]] = tuple(link)
    return links


def _check_ui_node_fields(node: dict, where: str) -> Iterator[str]:
    """The node fields the frontend's schema (zComfyNode) requires."""
    for key, kind in (("pos", "vector"), ("size", "vector"), ("flags", dict), ("properties", dict)):
        value = node.get(key)
        if kind == "vector":
            if not (isinstance(value, list) and len(value) == 2 and all(_is_number(v) for v in value)):
                yield f"{where}: {key!r} must be [x, y] numbers, got {value!r}"
        elif not isinstance(value, kind):
            yield f"{where}: {key!r} must be an object, got {value!r}"
    for key in ("order", "mode"):
        if not _is_number(node.get(key)):
            yield f"{where}: {key!r} must be a number, got {node.get(key)!r}"


def check_ui_workflow(
    workflow: dict, object_info: dict, artist_files: Collection[str] | bool = ()
) -> list[str]:
    """Problems of a frontend (litegraph 0.4) workflow (empty = fine): schema fields, unknown node
    types, link consistency (both ends, slots, ids) and types, required inputs neither linked nor
    set, sockets the definition does not have, ``widgets_values`` count and legality (see the
    module docstring for the frontend's widget order), Note text, no output node."""
    if not is_ui_workflow(workflow):
        return ["not a UI workflow: expected 'nodes' and 'links'"]
    problems: list[str] = []
    for key in ("last_node_id", "last_link_id", "version"):
        if not _is_number(workflow.get(key)):
            problems.append(f"top level: {key!r} must be a number, got {workflow.get(key)!r}")
    nodes: dict[Any, dict] = {}
    for node in workflow["nodes"]:
        if not isinstance(node, dict) or "id" not in node or not isinstance(node.get("type"), str):
            problems.append(f"node {node!r:.80}: expected an object with 'id' and 'type'")
            continue
        if node["id"] in nodes:
            problems.append(f"node {node['id']}: duplicate node id")
        nodes[node["id"]] = node
    links = _ui_links(workflow, problems)
    ids = [i for i in nodes if _is_number(i)]
    if ids and _is_number(workflow.get("last_node_id")) and max(ids) > workflow["last_node_id"]:
        problems.append(f"top level: last_node_id {workflow['last_node_id']} < highest node id {max(ids)}")
    if links and _is_number(workflow.get("last_link_id")) and max(links) > workflow["last_link_id"]:
        problems.append(f"top level: last_link_id {workflow['last_link_id']} < highest link id {max(links)}")
    subgraphs = {s.get("id") for s in (workflow.get("definitions") or {}).get("subgraphs") or []}

    has_output = False
    for node in nodes.values():
        where = f"node {node['id']} ({node['type']})"
        problems += _check_ui_node_fields(node, where)
        if node["type"] in subgraphs:
            problems.append(f"{where}: subgraph nodes are not checked here; flatten the subgraph")
            continue
        if node["type"] in FRONTEND_ONLY_TYPES:
            problems += _check_frontend_only_node(node, where)
            continue
        info = object_info.get(node["type"])
        if info is None:
            problems.append(
                f"{where}: unknown node type (not in /object_info): the frontend reports it missing"
            )
            continue
        if node.get("mode", 0) == 0 and info.get("output_node"):
            has_output = True
        problems += _check_ui_node(node, info, where, artist_files)

    for link_id, (_, src, src_slot, dst, dst_slot, link_type) in links.items():
        problems += _check_ui_link(nodes, object_info, link_id, src, src_slot, dst, dst_slot, link_type)
    # Every socket's link ids must exist.
    for node in nodes.values():
        for slot in node.get("inputs") or []:
            if isinstance(slot, dict) and slot.get("link") is not None and slot["link"] not in links:
                problems.append(
                    f"node {node['id']} input {slot.get('name')!r}: link {slot['link']} not in links"
                )
        for slot in node.get("outputs") or []:
            for link_id in (slot.get("links") or []) if isinstance(slot, dict) else []:
                if link_id not in links:
                    problems.append(
                        f"node {node['id']} output {slot.get('name')!r}: link {link_id} not in links"
                    )
    if not has_output:
        problems.append("no output node (SaveImage, PreviewImage, ...): the workflow cannot be queued")
    return problems


def _check_frontend_only_node(node: dict, where: str) -> list[str]:
    if node["type"] in NOTE_TYPES:
        values = node.get("widgets_values")
        if not (isinstance(values, list) and len(values) == 1 and isinstance(values[0], str)):
            return [f"{where}: widgets_values must be [text], got {values!r}"]
    return []


def _check_ui_node(node: dict, info: dict, where: str, artist_files: Collection[str] | bool) -> list[str]:
    problems: list[str] = []
    inputs = node_inputs(info)
    sockets = node.get("inputs") or []
    extra = extra_sockets(info)
    linked: set[str] = set()
    for slot in sockets:
        if not isinstance(slot, dict) or not isinstance(slot.get("name"), str):
            problems.append(f"{where}: input socket {slot!r} has no name")
            continue
        name = slot["name"]
        inp = inputs.get(name)
        expected = inp.type if inp is not None else extra.get(name)
        if expected is None:
            problems.append(f"{where}: input socket {name!r} is not an input of {node['type']}")
            continue
        if slot.get("type") != expected:
            problems.append(
                f"{where}: input socket {name!r} has type {slot.get('type')!r}, expected {expected!r}"
            )
        if slot.get("link") is not None:
            if inp is None:
                problems.append(f"{where}: input socket {name!r} is the frontend's own; it takes no link")
            linked.add(name)
    names = [s.get("name") for s in sockets if isinstance(s, dict)]
    if len(set(names)) != len(names):
        problems.append(f"{where}: duplicate input socket names {names}")
    outs = output_types(info)
    serial_outs = node.get("outputs") or []
    if len(serial_outs) != len(outs):
        problems.append(f"{where}: {len(serial_outs)} outputs, the node has {len(outs)}")
    for k, (slot, kind) in enumerate(zip(serial_outs, outs, strict=False)):
        if isinstance(slot, dict) and slot.get("type") != kind:
            problems.append(f"{where}: output {k} has type {slot.get('type')!r}, expected {kind!r}")

    slots = widget_slots(info)
    values = node.get("widgets_values", [])
    if not isinstance(values, list):
        problems.append(f"{where}: widgets_values must be a list, got {type(values).__name__}")
        return problems
    if len(values) != len(slots):
        expected = [s.input.name if s.kind == "value" else f"<{s.kind} of {s.input.name}>" for s in slots]
        problems.append(f"{where}: {len(values)} widgets_values, expected {len(slots)}: {expected}")
    have_value = set()
    for slot, value in zip(slots, values, strict=False):
        name = slot.input.name
        if slot.kind == "value":
            have_value.add(name)
            if name in linked:
                continue  # the link's value is used; the stored one is ignored
            if (why := check_value(slot.input, value, artist_files)) is not None:
                problems.append(f"{where}: widget {name!r}: {why}")
        elif slot.kind == "control":
            allowed = COMBO_CONTROL_VALUES if slot.input.type == "COMBO" else CONTROL_VALUES
            if value not in allowed:
                problems.append(
                    f"{where}: the control_after_generate value after {name!r} must be one of "
                    f"{list(allowed)}, got {value!r}"
                )
        elif slot.kind == "filter" and not isinstance(value, str):
            problems.append(f"{where}: the control filter after {name!r} must be a string, got {value!r}")
    for name, inp in inputs.items():
        if inp.optional or name in linked or node.get("mode", 0) != 0:
            continue  # muted (2) and bypassed (4) nodes do not run
        if inp.type in EXTENSION_WIDGET_TYPES:
            continue  # the extension's widget (in EXTENSION_LAYOUTS) provides it
        if not inp.is_widget:
            problems.append(f"{where}: required input {name!r} is not linked")
        elif name not in have_value:
            problems.append(f"{where}: required widget {name!r} has no value")
    return problems


def _ui_output_type(nodes: dict, object_info: dict, node: dict, slot: int) -> Any:
    if node["type"] in FRONTEND_ONLY_TYPES:
        outs = node.get("outputs") or []
        return outs[slot].get("type", ANY) if slot < len(outs) and isinstance(outs[slot], dict) else ANY
    info = object_info.get(node["type"])
    outs = output_types(info) if info else []
    return outs[slot] if slot < len(outs) else None


def _check_ui_link(
    nodes: dict,
    object_info: dict,
    link_id: int,
    src: Any,
    src_slot: Any,
    dst: Any,
    dst_slot: Any,
    link_type: Any,
) -> list[str]:
    where = f"link {link_id}"
    source, target = nodes.get(src), nodes.get(dst)
    if source is None or target is None:
        end, missing = ("source", src) if source is None else ("target", dst)
        return [f"{where}: {end} node {missing} not in nodes"]
    if not isinstance(src_slot, int) or not isinstance(dst_slot, int):
        return [f"{where}: slots must be integers"]
    problems = []
    outs, ins = source.get("outputs") or [], target.get("inputs") or []
    if not 0 <= src_slot < len(outs):
        problems.append(f"{where}: node {src} ({source['type']}) has no output slot {src_slot}")
    elif link_id not in (outs[src_slot].get("links") or []):
        problems.append(f"{where}: node {src} output {src_slot} does not list it in 'links'")
    if not 0 <= dst_slot < len(ins):
        problems.append(f"{where}: node {dst} ({target['type']}) has no input slot {dst_slot}")
        return problems
    if ins[dst_slot].get("link") != link_id:
        problems.append(
            f"{where}: node {dst} input {dst_slot} has link {ins[dst_slot].get('link')!r}, not {link_id}"
        )
    out_type = _ui_output_type(nodes, object_info, source, src_slot)
    if out_type is None:
        return problems
    if not types_match(out_type, link_type):
        problems.append(f"{where}: link type {link_type!r} but the output is {out_type}")
    if target["type"] in FRONTEND_ONLY_TYPES:
        return problems
    info = object_info.get(target["type"])
    inp = node_inputs(info).get(ins[dst_slot].get("name")) if info else None
    if inp is not None and not types_match(out_type, inp.type):
        problems.append(
            f"{where}: node {src} ({source['type']}) output {src_slot} is {out_type} but node {dst} "
            f"({target['type']}) input {inp.name!r} takes {inp.type}"
        )
    return problems


def needed_files(workflow: dict, object_info: dict) -> list[NeededFile]:
    """File-picker values (either format) that the server does not list: files the artist must
    provide (upload a mesh, put a checkpoint in models/)."""
    found: list[NeededFile] = []
    if is_ui_workflow(workflow):
        for node in workflow["nodes"]:
            info = object_info.get(node.get("type")) if isinstance(node, dict) else None
            if info is None or not isinstance(node.get("widgets_values"), list):
                continue
            for slot, value in zip(widget_slots(info), node["widgets_values"], strict=False):
                if (
                    slot.kind == "value"
                    and slot.input.is_artist_file(value)
                    and value not in slot.input.choices
                ):
                    found.append(NeededFile(str(node["id"]), node["type"], slot.input.name, value))
    elif is_api_workflow(workflow):
        for node_id, node in workflow.items():
            info = object_info.get(node["class_type"])
            if info is None:
                continue
            for name, inp in node_inputs(info).items():
                value = node["inputs"].get(name)
                if inp.is_artist_file(value) and value not in inp.choices:
                    found.append(NeededFile(str(node_id), node["class_type"], name, value))
    return found


def _resolve_source(nodes: dict, links: dict, link_id: Any) -> tuple[dict, int] | None:
    """The node and output slot a link comes from, following Reroute nodes upstream."""
    seen = set()
    while link_id in links and link_id not in seen:
        seen.add(link_id)
        _, src, src_slot, *_ = links[link_id]
        source = nodes.get(src)
        if source is None:
            return None
        if source["type"] != "Reroute":
            return source, src_slot
        ins = source.get("inputs") or []
        link_id = ins[0].get("link") if ins and isinstance(ins[0], dict) else None
    return None


def compare_ui_api(ui: dict, api: dict, object_info: dict) -> list[str]:
    """Where an API workflow differs from what the frontend's "Export (API)" (graphToPrompt) makes
    of a UI workflow: the same node ids and class types, widget values and links. Muted and
    bypassed nodes (mode 2, 4) are left out of the expected prompt and links from them are not
    compared; PrimitiveNode values are taken from the target widget, as the frontend does."""
    if not is_ui_workflow(ui) or not is_api_workflow(api):
        return ["expected a UI workflow and an API workflow"]
    nodes = {n["id"]: n for n in ui["nodes"] if isinstance(n, dict) and "id" in n}
    links = {link[0]: link for link in ui.get("links") or [] if isinstance(link, list) and len(link) == 6}
    expected: dict[str, tuple[str, dict]] = {}
    unchecked: dict[str, set[str]] = {}
    for node in nodes.values():
        info = object_info.get(node.get("type"))
        if node.get("type") in FRONTEND_ONLY_TYPES or info is None or node.get("mode", 0) != 0:
            continue
        node_id = str(node["id"])
        inputs: dict[str, Any] = {}
        link_of = {s.get("name"): s.get("link") for s in node.get("inputs") or [] if isinstance(s, dict)}
        values = node.get("widgets_values") if isinstance(node.get("widgets_values"), list) else []
        for slot, value in zip(widget_slots(info), values, strict=False):
            if slot.kind == "value" and value is not None:
                inputs[slot.input.name] = value
        for name, link_id in link_of.items():
            if link_id is None or name not in node_inputs(info):
                continue
            resolved = _resolve_source(nodes, links, link_id)
            if resolved is None:
                continue
            source, slot_index = resolved
            if source["type"] == "PrimitiveNode":
                continue  # the primitive writes its value into this node's widget
            if source.get("mode", 0) != 0:
                unchecked.setdefault(node_id, set()).add(name)
                inputs.pop(name, None)
                continue
            inputs[name] = [str(source["id"]), slot_index]
        expected[node_id] = (node["type"], inputs)

    problems: list[str] = []
    for node_id in sorted(set(expected) - set(api), key=str):
        problems.append(
            f"node {node_id} ({expected[node_id][0]}) is in the UI workflow but not in the API one"
        )
    for node_id in sorted(set(api) - set(expected), key=str):
        problems.append(f"node {node_id} ({api[node_id].get('class_type')}) is in the API workflow only")
    for node_id in sorted(set(expected) & set(api), key=str):
        class_type, inputs = expected[node_id]
        if api[node_id].get("class_type") != class_type:
            problems.append(
                f"node {node_id}: UI type {class_type}, API class_type {api[node_id].get('class_type')}"
            )
            continue
        skip = unchecked.get(node_id, set()) | set(EXTENSION_SOCKETS.get(class_type, {}))
        got = {k: v for k, v in api[node_id]["inputs"].items() if k not in skip}
        for name in sorted(set(inputs) | set(got)):
            if name not in got:
                problems.append(
                    f"node {node_id} ({class_type}): input {name!r} = {inputs[name]!r} missing in API"
                )
            elif name not in inputs:
                problems.append(
                    f"node {node_id} ({class_type}): API input {name!r} not set in the UI workflow"
                )
            elif got[name] != inputs[name]:
                problems.append(
                    f"node {node_id} ({class_type}): input {name!r}: UI {inputs[name]!r}, API {got[name]!r}"
                )
    return problems
