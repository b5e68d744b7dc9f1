"""Hostile requests for node tests: NaN and infinity sent as JSON tokens, and reading which
inputs a refusal names (a validation error per input, or an execution error's message)."""

from __future__ import annotations

import json
import math

import requests
from comfy_server import PromptResult

HOSTILE = [math.nan, math.inf, -math.inf]


def queue_json(comfy, graph: dict) -> tuple[dict, PromptResult | None]:
    """Queue ``graph`` with NaN and infinity written as JSON tokens, as a hostile client may.

    Returns ``POST /prompt``'s answer and, when something was queued, how it ended. ComfyUI runs
    the outputs whose branch validated and lists the others' errors in ``node_errors``."""
    body = json.dumps({"prompt": graph, "client_id": "hostile"}, allow_nan=True)
    r = requests.post(
        comfy.url + "/prompt", data=body, headers={"Content-Type": "application/json"}, timeout=60
    )
    answer = r.json()
    return answer, comfy.wait(answer["prompt_id"], timeout_s=120) if r.status_code == 200 else None


def refused_inputs(answer: dict, result: PromptResult | None, node_id: str) -> list[str]:
    """The inputs a refusal of ``node_id`` names: from validation errors (one entry per error)
    or from the execution error's message (``"<node>: <input> must be ..."``)."""
    errors = answer.get("node_errors") or {}
    if errors:
        assert list(errors) == [node_id], errors
        return [e["extra_info"]["input_name"] for e in errors[node_id]["errors"]]
    assert result is not None and not result.ok, "the prompt ran"
    assert result.error["node_id"] == node_id, result.error
    message = result.error["exception_message"]
    return [message.split(": ", 1)[1].split(" ")[0]]
