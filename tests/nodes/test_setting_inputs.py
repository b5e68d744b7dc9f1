"""The stage-2 nodes show the library's settings as the library declares them: a node can never let
through a value the library refuses, nor show another default or tooltip."""

from __future__ import annotations

import copy
from dataclasses import dataclass

import pytest

from flashtex.core.settings import setting, specs
from flashtex.stage2.config import OptimizeConfig
from flashtex.stage2.sds import SDSConfig

NODES = ("FlashTexStage2Settings", "FlashTexSDSGuidance", "FlashTexSDSOptimizeV2", "FlashTexSDSOptimize")


def declared() -> dict:
    """Every setting by the input name a node shows it under: (spec, default)."""
    out = {}
    for cls in (OptimizeConfig, SDSConfig):
        defaults = {f: getattr(cls, f) for f in specs(cls)}
        for name, spec in specs(cls).items():
            out[spec.ui_name or name] = (spec, defaults[name])
    return out


def mismatches(object_info: dict) -> list[str]:
    """Node inputs that differ from the setting they show: a wider range, another default or tooltip."""
    problems = []
    settings = declared()
    for node in NODES:
        inputs = object_info[node]["input"]
        for group in ("required", "optional"):
            for name, entry in (inputs.get(group) or {}).items():
                if name not in settings:
                    continue
                spec, default = settings[name]
                opts = entry[1] if len(entry) > 1 else {}
                where = f"{node}.{name}"
                if spec.low is not None and "min" in opts and opts["min"] < spec.low:
                    problems.append(f"{where}: min {opts['min']} below the library's {spec.low}")
                if spec.low is not None and spec.low_open and opts.get("min") == spec.low:
                    problems.append(f"{where}: min {opts['min']} is a value the library refuses")
                if spec.high is not None and "max" in opts and opts["max"] > spec.high:
                    problems.append(f"{where}: max {opts['max']} above the library's {spec.high}")
                if spec.low is not None and "min" not in opts and entry[0] in ("INT", "FLOAT"):
                    problems.append(f"{where}: no min, the library's is {spec.low}")
                shown = spec.ui_choices and next(k for k, v in spec.ui_choices.items() if v == default)
                if opts.get("default") != (shown or default):
                    problems.append(f"{where}: default {opts.get('default')!r}, the library's {default!r}")
                if opts.get("tooltip") != spec.tooltip:
                    problems.append(f"{where}: another tooltip than the library's")
    return problems


def test_every_setting_a_node_shows_is_the_librarys(comfy):
    info = comfy.object_info()
    assert not mismatches(info)
    shown = {n for node in NODES for g in ("required", "optional") for n in info[node]["input"].get(g) or {}}
    assert {"lr", "warmup", "pixels_per_step", "specular", "cfg", "t_max", "batch_size"} <= shown
    # Planted: a node whose range lets through what the library refuses fails the check.
    planted = copy.deepcopy({k: info[k] for k in NODES})
    planted["FlashTexStage2Settings"]["input"]["required"]["lr"][1]["min"] = 0.0
    planted["FlashTexSDSGuidance"]["input"]["required"]["batch_size"][1]["max"] = 64
    problems = mismatches(planted)
    assert any("lr: min 0.0 is a value the library refuses" in p for p in problems), problems
    assert any("batch_size: max 64 above the library's 16" in p for p in problems), problems


def test_a_setting_cannot_declare_a_widget_wider_than_its_range():
    with pytest.raises(ValueError, match="widget max 100 above"):

        @dataclass(frozen=True)
        class Wide:
            steps: int = setting(4, low=1, high=16, widget={"max": 100})

    with pytest.raises(ValueError, match="out of its own range"):

        @dataclass(frozen=True)
        class Off:
            steps: int = setting(0, low=1, high=16)


def test_the_server_refuses_what_the_library_refuses(comfy):
    # ComfyUI's own validation uses the node's range, so a value past the library's never runs.
    from graphs import node

    required = comfy.object_info()["FlashTexStage2Settings"]["input"]["required"]
    widgets = {name: entry[1]["default"] for name, entry in required.items()}
    graph = {
        "1": node("FlashTexStage2Settings", **{**widgets, "lr": 0.0}),
        "2": node("PreviewAny", source=["1", 0]),
    }
    result = comfy.run(graph)
    assert not result.ok and "smaller than min" in result.error_text() and "lr" in result.error_text()
    graph["1"]["inputs"]["lr"] = 0.02
    assert comfy.run(graph).ok
