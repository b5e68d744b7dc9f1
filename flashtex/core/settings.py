"""Settings that describe themselves: dataclass fields carrying their range, tooltip and paper value.

A run's settings (:class:`flashtex.stage2.config.OptimizeConfig`,
:class:`flashtex.stage2.sds.SDSConfig`) declare each field with :func:`setting`. That one
declaration is the field's default, the range :func:`check_settings` enforces, the tooltip and
widget the nodes show (``nodes/_inputs.py`` builds their inputs from it) and the paper's value the
docs quote, so a new setting is added in one place and a node can never let through a value the
library refuses.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

KEY = "flashtex_setting"


@dataclass(frozen=True)
class Spec:
    """What :func:`setting` records about a field.

    Attributes:
        low, high: the inclusive range a number must lie in (None: unbounded on that side);
            ``low_open``: the low end is excluded (``lr > 0``).
        choices: the values a text field may take, or None.
        tooltip: what the field does, for the nodes and the docs.
        paper: the paper's (or the official code's) value, None where the pack adds the setting.
        term: which part of the run owns it (``"loop"``, ``"recon"``, ``"reg"``, ``"priors"``,
            ``"parts"``, ``"fill"``, ``"sds"``).
        widget: a node widget's own ``min`` / ``max`` / ``step`` where it differs from the range
            (a UI step of 64 pixels, say); it must lie inside the range.
        ui_choices: a node combo's options and the values they stand for, for a field a node
            shows as a combo of names (``pixels_per_step``: ``auto`` -> None).
        ui_name: the node input's name, when it is not the field's.
    """

    low: float | None = None
    high: float | None = None
    low_open: bool = False
    choices: tuple | None = None
    tooltip: str = ""
    paper: Any = None
    term: str = "loop"
    widget: Mapping[str, float] | None = None
    ui_choices: Mapping[str, Any] | None = None
    ui_name: str | None = None


def setting(default: Any, **spec: Any) -> Any:
    """A dataclass field of ``default`` with a :class:`Spec` (its keyword arguments).

    Raises:
        ValueError: a default outside its own range, or a widget range reaching outside it.

    Example:
        >>> @dataclass(frozen=True)
        ... class Knobs:
        ...     steps: int = setting(10, low=1, high=100, tooltip="How many.")
        >>> check_settings(Knobs(steps=0))
        Traceback (most recent call last):
        ...
        ValueError: steps must be in [1, 100]. Got 0
    """
    s = Spec(**spec)
    problem = _problem(default, s)
    if problem is not None:
        raise ValueError(f"the default {default!r} of a setting is out of its own range: {problem}")
    for key, value in (s.widget or {}).items():
        if key == "min" and s.low is not None and value < s.low:
            raise ValueError(f"a widget min {value} below the setting's low {s.low}")
        if key == "max" and s.high is not None and value > s.high:
            raise ValueError(f"a widget max {value} above the setting's high {s.high}")
    return dataclasses.field(default=default, metadata={KEY: s})


def specs(cls_or_obj: Any) -> dict[str, Spec]:
    """The :class:`Spec` of every field declared with :func:`setting`, by field name, in order."""
    return {f.name: f.metadata[KEY] for f in dataclasses.fields(cls_or_obj) if KEY in f.metadata}


def defaults(cls: Any) -> dict[str, Any]:
    """Each setting's default, by field name."""
    return {f.name: f.default for f in dataclasses.fields(cls) if KEY in f.metadata}


def _fmt(x: float) -> str:
    return f"{x:g}" if isinstance(x, float) else str(x)


def _problem(value: Any, s: Spec) -> str | None:
    """What is wrong with ``value`` for ``s`` (a sentence without the name), or None."""
    if s.choices is not None:
        return None if value in s.choices else f"must be one of {list(s.choices)}. Got {value!r}"
    if value is None or isinstance(value, bool) or (s.low is None and s.high is None):
        return None
    if not isinstance(value, (int, float)) or not math.isfinite(value):
        return f"must be a finite number. Got {value!r}"
    low_ok = s.low is None or (value > s.low if s.low_open else value >= s.low)
    if low_ok and (s.high is None or value <= s.high):
        return None
    lo = "-inf" if s.low is None else _fmt(s.low)
    hi = "inf" if s.high is None else _fmt(s.high)
    return f"must be in {'(' if s.low_open else '['}{lo}, {hi}]. Got {_fmt(value)}"


def check_settings(config: Any) -> None:
    """Raise ValueError naming the first field of ``config`` outside its :class:`Spec` (a node
    puts its own name in front, ``nodes/_common.py``)."""
    for name, s in specs(config).items():
        problem = _problem(getattr(config, name), s)
        if problem is not None:
            raise ValueError(f"{name} {problem}")
