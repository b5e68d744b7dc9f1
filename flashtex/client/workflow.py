"""API-format workflows: reading and checking them, and patching a copy for one job."""

from __future__ import annotations

import copy
import hashlib
import json
import os
from pathlib import Path

DEFAULT_WORKFLOW = Path(__file__).resolve().parents[2] / "workflows" / "api" / "flashtex_relightable.json"

POSITIVE_TITLE = "positive prompt"
NEGATIVE_TITLE = "negative prompt"
TEXT_INPUTS = ("text", "prompt", "value")  # (FlashTex) TextEncode, legacy SDSOptimize, strings
SEED_INPUTS = {
    "KSampler": ("seed",),
    "KSamplerAdvanced": ("noise_seed",),
    "FlashTexSDSOptimize": ("seed",),
    "FlashTexSDSOptimizeV2": ("seed",),
    "FlashTexHashGridTexture": ("seed",),
}
LOAD_MESH = "FlashTexLoadMesh"
EXPORT_GLB = "FlashTexExportGLB"
OPTIMIZE = "FlashTexSDSOptimize"  # the legacy node, whose prompt input is set too
# A job's files besides its mesh, by jobs-file column: the node input each is uploaded into.
FILE_TARGETS = {
    "reference": ("FlashTexLoadReferenceViews", "sheet"),
    "cameras": ("FlashTexLoadReferenceViews", "rig"),
    "environment": ("FlashTexEnvironmentLight", "environment"),
}
# The inputs a job's uploads fill, by the column (or texture option) that gives them: their
# workflow values are replaced per job, so a server need not have them (check_workflow's skip).
UPLOADED_INPUTS = {(LOAD_MESH, "mesh_file"): "mesh", **{v: k for k, v in FILE_TARGETS.items()}}


class WorkflowError(ValueError):
    """A workflow that is no API-format graph, or that has nowhere to put a job's values."""


def load_workflow(path: str | os.PathLike) -> dict:
    """Read an API-format workflow (ComfyUI's "Export (API)"): ``{node id: {class_type, inputs}}``.

    Raises:
        WorkflowError: unreadable, not JSON, a UI-format workflow, or nodes without a class_type.
    """
    path = Path(path)
    try:
        graph = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError as exc:
        raise WorkflowError(f"workflow {path} not found") from exc
    except OSError as exc:
        raise WorkflowError(f"cannot read the workflow {path}: {exc.strerror or exc}") from exc
    except ValueError as exc:
        raise WorkflowError(f"workflow {path} is not JSON: {exc}") from exc
    check_batch_workflow(graph, str(path))
    return graph


def check_batch_workflow(graph, source: str = "the workflow") -> None:
    """Raise :class:`WorkflowError` unless a batch can run ``graph``: an API-format graph with a
    LoadMesh to take each job's mesh and an ExportGLB to give its GLB (the shape only; the
    tests' workflow checker validates a graph against a server's ``/object_info``)."""
    if isinstance(graph, dict) and isinstance(graph.get("nodes"), list) and "links" in graph:
        raise WorkflowError(
            f"{source} is a UI workflow; in ComfyUI use Workflow > Export (API) and pass that file"
        )
    if not isinstance(graph, dict) or not graph:
        raise WorkflowError(f"{source} is not an API-format workflow (an object of nodes by id)")
    bad = [
        str(k)
        for k, v in graph.items()
        if not (
            isinstance(v, dict) and isinstance(v.get("class_type"), str) and isinstance(v.get("inputs"), dict)
        )
    ]
    if bad:
        raise WorkflowError(f"{source}: node(s) {', '.join(bad)} lack class_type/inputs; is it API format?")
    if not any(n["class_type"] == EXPORT_GLB for n in graph.values()):
        raise WorkflowError(f"{source} has no {EXPORT_GLB} node, so no GLB would come back")
    if not any(n["class_type"] == LOAD_MESH for n in graph.values()):
        raise WorkflowError(f"{source} has no {LOAD_MESH} node to take the job's mesh")


def workflow_digest(graph: dict) -> str:
    """SHA-256 of the workflow's content (key order and formatting do not matter)."""
    return hashlib.sha256(json.dumps(graph, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def _title(node: dict) -> str:
    return str((node.get("_meta") or {}).get("title") or "").strip().lower()


def _is_link(value) -> bool:
    return isinstance(value, list)


def _set_text(node: dict, inputs: tuple[str, ...]) -> str | None:
    """The first of ``inputs`` the node has as a literal value (not a link), or None."""
    for name in inputs:
        if name in node["inputs"] and not _is_link(node["inputs"][name]):
            return name
    return None


def patch_workflow(
    graph: dict,
    mesh_name: str,
    prompt: str,
    seed: int | None,
    negative: str,
    job_id: str,
    files: dict[str, str] | None = None,
) -> dict:
    """A copy of an API-format ``graph`` set up for one job; ``graph`` itself is not changed.

    Rules:

    * every ``FlashTexLoadMesh`` node: ``mesh_file`` := ``mesh_name`` (the uploaded name);
    * prompt (when not empty): every node titled "Positive prompt" (``_meta.title``, case and
      surrounding spaces ignored) gets it in its ``text`` (CLIPTextEncode), ``prompt``
      (FlashTexSDSOptimize) or ``value`` (primitive string) input, the first of those it has
      as a value rather than a link; and every ``FlashTexSDSOptimize`` node with a ``prompt``
      input gets it. No such target is an error: title the prompt node "Positive prompt";
    * negative (when not empty): likewise for nodes titled "Negative prompt", and the
      ``negative_prompt``/``negative`` input of ``FlashTexSDSOptimize`` nodes;
    * seed (when given): the ``seed`` input of KSampler, FlashTexSDSOptimize and
      FlashTexHashGridTexture nodes and ``noise_seed`` of KSamplerAdvanced (not when linked);
      a seed with no target is an error;
    * every ``FlashTexExportGLB`` node: ``filename_prefix`` := ``flashtex/batch/<job_id>``;
    * ``files`` (column -> uploaded name, :data:`FILE_TARGETS`): ``reference`` goes into every
      ``FlashTexLoadReferenceViews``' ``sheet``, ``cameras`` into its ``rig`` and
      ``environment`` into every ``FlashTexEnvironmentLight``'s ``environment``; a file with no
      such node is an error.

    Raises:
        WorkflowError: when the job's prompt, negative prompt, seed or a file has nowhere to go.
    """
    check_batch_workflow(graph)
    g = copy.deepcopy(graph)
    targets = {"prompt": 0, "negative": 0, "seed": 0}
    for node in g.values():
        ct, title, inputs = node["class_type"], _title(node), node["inputs"]
        if ct == LOAD_MESH:
            inputs["mesh_file"] = mesh_name
        if ct == EXPORT_GLB:
            inputs["filename_prefix"] = f"flashtex/batch/{job_id}"
        if prompt:
            name = _set_text(node, TEXT_INPUTS) if title == POSITIVE_TITLE else None
            if name is None and ct == OPTIMIZE and _is_link(inputs.get("clip")):
                # SDSOptimize reads its prompt only with a CLIP connected (view prompts).
                name = _set_text(node, ("prompt",))
            if name is not None:
                inputs[name] = prompt
                targets["prompt"] += 1
        if negative:
            name = _set_text(node, TEXT_INPUTS) if title == NEGATIVE_TITLE else None
            if name is None and ct == OPTIMIZE:
                name = _set_text(node, ("negative_prompt", "negative"))
            if name is not None:
                inputs[name] = negative
                targets["negative"] += 1
        if seed is not None:
            for name in SEED_INPUTS.get(ct, ()):
                if name in inputs and not _is_link(inputs[name]):
                    inputs[name] = seed
                    targets["seed"] += 1
    for column, name in (files or {}).items():
        node_class, input_name = FILE_TARGETS[column]
        hits = [
            n
            for n in g.values()
            if n["class_type"] == node_class and not _is_link(n["inputs"].get(input_name))
        ]
        if not hits:
            raise WorkflowError(
                f"the job has a {column} file but the workflow has no {node_class} node to take it "
                f"(its {input_name!r} input); use a workflow with one, such as flashtex_reference_images"
            )
        for node in hits:
            node["inputs"][input_name] = name
    if prompt and not targets["prompt"]:
        raise WorkflowError(
            "the job has a prompt but the workflow has nowhere to put it: give the prompt's text node "
            '(CLIPTextEncode or a String primitive) the title "Positive prompt" (right-click > Title) '
            "and export the workflow (API) again"
        )
    if negative and not targets["negative"]:
        raise WorkflowError(
            "the job has a negative prompt but the workflow has nowhere to put it: title the negative "
            'text node "Negative prompt" and export the workflow (API) again'
        )
    if seed is not None and not targets["seed"]:
        raise WorkflowError(
            "the job has a seed but the workflow has no seed input (KSampler, FlashTexSDSOptimize or "
            "FlashTexHashGridTexture with a seed value) to put it in"
        )
    return g


def export_nodes(graph: dict) -> list[str]:
    """Ids of the graph's FlashTexExportGLB nodes, in numeric order."""
    ids = [k for k, v in graph.items() if v.get("class_type") == EXPORT_GLB]
    return sorted(ids, key=lambda k: (0, int(k), "") if k.isdigit() else (1, 0, k))
