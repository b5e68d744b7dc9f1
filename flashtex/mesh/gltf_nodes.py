"""A glTF file's node tree: the default scene's hierarchy checked (no cycles, no node twice) and
``EXT_mesh_gpu_instancing`` expanded into child nodes."""

from __future__ import annotations

from typing import Any

import numpy as np

from .gltf_buffers import Accessors
from .gltf_doc import GltfDoc, is_numbers, json_type


def scene_nodes(
    doc: GltfDoc, accessors: Accessors, meshes: list[list[dict] | None]
) -> tuple[list[dict], list[int]]:
    """The node hierarchy (transforms checked, instancing expanded) and the scene's roots."""
    source = doc.items("nodes")
    nodes: list[dict] = []
    for i, node in enumerate(source):
        path = f"nodes[{i}]"
        plain: dict[str, Any] = {}
        if "name" in node:
            plain["name"] = str(node["name"])
        if "matrix" in node:
            plain["matrix"] = node_numbers(doc, node, "matrix", 16, path)
        for key, width in (("translation", 3), ("rotation", 4), ("scale", 3)):
            if key in node:
                plain[key] = node_numbers(doc, node, key, width, path)
        plain["children"] = node_children(doc, node, len(source), path)
        mesh = doc.index(node, "mesh", "meshes", path, default=None)
        if mesh is not None and meshes[mesh] is not None:
            plain["mesh"] = mesh
        nodes.append(plain)
    check_tree(doc, nodes)
    for i, node in enumerate(source):
        ext = (
            node.get("extensions", {}).get("EXT_mesh_gpu_instancing")
            if isinstance(node.get("extensions"), dict)
            else None
        )
        if ext is not None and "mesh" in nodes[i]:
            _expand_instances(doc, accessors, nodes, i, ext)
    if doc.items("scenes") or nodes:
        roots = scene_roots(doc, nodes[: len(source)])
    else:  # meshes without nodes: each once, where it was modelled
        roots = []
        for m, prims in enumerate(meshes):
            if prims is not None:
                nodes.append({"mesh": m, "children": []})
                roots.append(len(nodes) - 1)
    for node in nodes:
        if not node["children"]:
            del node["children"]
    return nodes, list(roots)


def node_children(doc: GltfDoc, node: dict, count: int, path: str) -> list[int]:
    """A node's ``children``, each checked to be one of the file's ``count`` node indices."""
    children = doc.get(node, "children", list, path, default=[])
    for c, child in enumerate(children):
        if not isinstance(child, int) or isinstance(child, bool) or not 0 <= child < count:
            raise doc.error(
                f"{path}.children[{c}]", f"{child!r} is not a node index (there are {count})", "re-export it"
            )
    return list(children)


def scene_roots(doc: GltfDoc, nodes: list[dict]) -> list[int]:
    """The default scene's root nodes, checked; without scenes, every node that is nobody's
    child. ``nodes``: the file's nodes, each with its checked ``children``."""
    scenes = doc.items("scenes")
    if not scenes:
        children = {c for n in nodes for c in n["children"]}
        return [i for i in range(len(nodes)) if i not in children]
    s = doc.index(doc.doc, "scene", "scenes", "", default=0)
    roots = doc.get(scenes[s], "nodes", list, f"scenes[{s}]", default=[])
    for r, root in enumerate(roots):
        if not isinstance(root, int) or isinstance(root, bool) or not 0 <= root < len(nodes):
            raise doc.error(f"scenes[{s}].nodes[{r}]", f"{root!r} is not a node index", "re-export it")
    return list(roots)


def node_numbers(doc: GltfDoc, node: dict, key: str, width: int, path: str) -> list[float]:
    """``node[key]`` as ``width`` finite floats (``matrix``, ``translation``, ...), or the error
    naming ``path``."""
    value = node[key]
    if not is_numbers(value, width):
        raise doc.error(
            f"{path}.{key}", f"expected {width} finite numbers, found {json_type(value)}", "re-export it"
        )
    return [float(x) for x in value]


def check_tree(doc: GltfDoc, nodes: list[dict]) -> None:
    """Refuse a node hierarchy (each node's checked ``children`` list) with a node of two
    parents, its own child, or a cycle."""
    parent: dict[int, int] = {}
    for i, node in enumerate(nodes):
        for c in node["children"]:
            if c in parent or c == i:
                raise doc.error(
                    f"nodes[{i}].children", f"node {c} has two parents (or is its own child)", "re-export it"
                )
            parent[c] = i
    for start in parent:
        seen, n = set(), start
        while n in parent:
            if n in seen:
                raise doc.error(f"nodes[{start}]", "the node hierarchy has a cycle", "re-export it")
            seen.add(n)
            n = parent[n]


def _expand_instances(doc: GltfDoc, accessors: Accessors, nodes: list[dict], i: int, ext: Any) -> None:
    """Turn an ``EXT_mesh_gpu_instancing`` node into one child node per instance."""
    path = f"nodes[{i}].extensions.EXT_mesh_gpu_instancing"
    attrs = doc.get(ext if isinstance(ext, dict) else {}, "attributes", dict, path)
    columns: dict[str, np.ndarray] = {}
    for key, width in (("TRANSLATION", 3), ("ROTATION", 4), ("SCALE", 3)):
        if key in attrs:
            a = accessors.floats(doc.index(attrs, key, "accessors", f"{path}.attributes"))
            if a.shape[1] != width:
                raise doc.error(
                    f"{path}.attributes.{key}", f"{a.shape[1]} components, not {width}", "re-export it"
                )
            columns[key] = a
    counts = {len(a) for a in columns.values()}
    if len(counts) != 1:
        raise doc.error(
            f"{path}.attributes",
            "the instance attributes differ in length (or there are none)",
            "re-export it",
        )
    mesh = nodes[i].pop("mesh")
    names = (("TRANSLATION", "translation"), ("ROTATION", "rotation"), ("SCALE", "scale"))
    for k in range(counts.pop()):
        instance: dict[str, Any] = {"mesh": mesh, "children": []}
        for key, name in names:
            if key in columns:
                instance[name] = columns[key][k].astype(float).tolist()
        nodes.append(instance)
        nodes[i]["children"].append(len(nodes) - 1)
