"""Node inputs made from the library's setting declarations (:mod:`flashtex.core.settings`), and
the widget values turned back into settings: a setting is declared once, in the library, with its
default, range and tooltip, and every node that shows it shows exactly that."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import fields

from comfy_api.latest import io

from ..flashtex.core.settings import Spec, specs


def _default(cls, name: str):
    return next(f.default for f in fields(cls) if f.name == name)


def setting_input(cls, name: str, optional: bool = False) -> io.Input:
    """The widget of setting ``name`` of the dataclass ``cls``."""
    spec: Spec = specs(cls)[name]
    default, tooltip = _default(cls, name), spec.tooltip
    widget = dict(spec.widget or {})
    if spec.ui_choices is not None:
        label = next(k for k, v in spec.ui_choices.items() if v == default)
        return io.Combo.Input(
            spec.ui_name or name,
            options=list(spec.ui_choices),
            default=label,
            optional=optional,
            tooltip=tooltip,
        )
    if spec.choices is not None:
        return io.Combo.Input(
            name, options=list(spec.choices), default=default, optional=optional, tooltip=tooltip
        )
    if isinstance(default, bool):
        return io.Boolean.Input(name, default=default, optional=optional, tooltip=tooltip)
    low, high = widget.get("min", spec.low), widget.get("max", spec.high)
    kind = io.Int.Input if isinstance(default, int) else io.Float.Input
    return kind(
        name, default=default, min=low, max=high, step=widget.get("step"), optional=optional, tooltip=tooltip
    )


def setting_inputs(cls, names: Iterable[str], optional: Iterable[str] = ()) -> list[io.Input]:
    """:func:`setting_input` of each of ``names``, in that order; those in ``optional`` optional."""
    optional = set(optional)
    return [setting_input(cls, n, n in optional) for n in names]


def from_widgets(cls, values: dict) -> dict:
    """The settings of ``cls`` in a node's widget ``values`` (by input name), as field values: a
    combo of names (``pixels_per_step``) becomes the value it names. Other keys are left out."""
    out = {}
    for name, spec in specs(cls).items():
        key = spec.ui_name or name
        if key in values:
            value = values[key]
            out[name] = spec.ui_choices[value] if spec.ui_choices is not None else value
    return out
