"""How ComfyUI's frontend (1.32) builds a node from its ``GET /object_info`` definition.

A node's inputs in the frontend's order (:func:`node_inputs`), its output types, the sockets
frontend extensions add (:func:`extra_sockets`) and what each entry of a UI workflow node's
``widgets_values`` stands for (:func:`widget_slots`): widgets for the widget-type inputs (INT,
FLOAT, STRING, BOOLEAN, COMBO, ...; not ``forceInput`` ones) in ``input_order``; a second value
after a seed or ``control_after_generate`` INT ("fixed", "increment", ...), a control and a
filter after such a COMBO; an ``upload`` button value last for a required media combo; and the
widget layouts of the core nodes whose extensions add their own (:data:`EXTENSION_LAYOUTS`).
V3 combos are ``["COMBO", {"options": [...]}]``, V1 combos ``[[...options], {...}]``.

The workflow generator (``scripts/build_workflows.py``) writes UI workflows from this, and the
tests' workflow checker reads them back with it.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Any

# Node types the frontend registers itself; /object_info does not know them.
FRONTEND_ONLY_TYPES = frozenset({"Note", "MarkdownNote", "Reroute", "PrimitiveNode"})
NOTE_TYPES = frozenset({"Note", "MarkdownNote"})
# Input types the frontend makes a widget for (ComfyWidgets in src/scripts/widgets.ts).
WIDGET_TYPES = frozenset(
    {"INT", "FLOAT", "STRING", "BOOLEAN", "COMBO", "MARKDOWN", "COLOR", "TEXTAREA", "IMAGECOMPARE"}
)
# Input types core extensions make their own widgets for (Load3D's viewport, the webcam): any value.
EXTENSION_WIDGET_TYPES = frozenset({"LOAD_3D", "WEBCAM", "PREVIEW_3D"})
CONTROL_VALUES = ("fixed", "increment", "decrement", "randomize")
COMBO_CONTROL_VALUES = (*CONTROL_VALUES, "increment-wrap")
SEED_NAMES = ("seed", "noise_seed")
UPLOAD_FLAGS = ("image_upload", "video_upload", "animated_image_upload", "audio_upload", "file_upload")
# Upload flags for which the frontend adds an "upload" button widget (serialised as "image").
BUTTON_UPLOAD_FLAGS = ("image_upload", "video_upload", "animated_image_upload")
ANY = "*"
FILE_INPUT_NAME = re.compile(r"(^|_)(name|file)\d*$")
# VAELoader lists TAESD as "taesd" (and kin) once their two files are in models/vae_approx.
VAE_APPROX_NAMES = {"vae_name": ("taesd", "taesdxl", "taesd3", "taef1")}
FILE_VALUE = re.compile(r"[^/\\]\.[A-Za-z0-9]{1,12}$")
# Core nodes whose frontend extensions add widgets of their own (frontend 1.32.9, checked in a
# browser by tests/test_frontend.py): every widgets_values entry in order, as (slot, input name);
# None marks a value the extension owns (buttons, a 3D viewport) that is stored but not checked.
EXTENSION_LAYOUTS: dict[str, tuple[tuple[str, str | None], ...]] = {
    "LoadImageOutput": (("image", "image"), ("auto-refresh", None), ("refresh", None), ("upload", None)),
    "WebcamCapture": (
        ("image", None),
        ("width", "width"),
        ("height", "height"),
        ("capture_on_queue", "capture_on_queue"),
        ("capture", None),
    ),
    "Load3D": (
        ("model_file", "model_file"),
        ("upload 3d model", None),
        ("upload extra resources", None),
        ("clear", None),
        ("image", None),
        ("width", "width"),
        ("height", "height"),
    ),
    "Preview3D": (("model_file", "model_file"), ("image", None)),
    "SaveGLB": (("filename_prefix", "filename_prefix"), ("image", None)),
}
# Input sockets those extensions add that /object_info does not list: name -> type. The frontend
# exports their values into the API prompt too (the server ignores them).
EXTENSION_SOCKETS: dict[str, dict[str, str]] = {
    "Preview3D": {"image": "PREVIEW_3D"},
    "SaveGLB": {"image": "PREVIEW_3D"},
}


@dataclass(frozen=True)
class InputDef:
    """One input of a node definition, normalised from V1 or V3 /object_info entries."""

    name: str
    type: str  # "COMBO" for combos (V1 list or V3 "COMBO")
    opts: dict = field(default_factory=dict)
    optional: bool = False
    choices: tuple | None = None  # combo options

    @property
    def widget_type(self) -> str:
        return str(self.opts.get("widgetType", self.type))

    @property
    def is_widget(self) -> bool:
        return self.widget_type in WIDGET_TYPES and not self.opts.get("forceInput", False)

    @property
    def is_file_picker(self) -> bool:
        """A combo of files on the server (upload flag, or named like ``ckpt_name``,
        ``clip_name1``, ``mesh_file``)."""
        if self.choices is None:
            return False
        return any(self.opts.get(f) for f in UPLOAD_FLAGS) or FILE_INPUT_NAME.search(self.name) is not None

    def is_artist_file(self, value: Any) -> bool:
        """Whether ``value`` (not in the options) is a file the artist must provide: a file picker
        and a value with a file extension ("model.safetensors", "3d/mesh.glb"; not "eulerx")."""
        if not (self.is_file_picker and isinstance(value, str)):
            return False
        return FILE_VALUE.search(value) is not None or value in VAE_APPROX_NAMES.get(self.name, ())

    @property
    def control_values(self) -> int:
        """How many control widgets the frontend adds after this input's widget."""
        if self.type == "INT" and (self.opts.get("control_after_generate") or self.name in SEED_NAMES):
            return 1
        if self.type == "COMBO" and self.opts.get("control_after_generate"):
            return 2  # the control combo and its filter-list string
        return 0


@dataclass(frozen=True)
class WidgetSlot:
    """One entry of a UI node's ``widgets_values``: an input's value, a control or a button."""

    kind: str  # "value", "control", "filter", "upload" or "extra" (an extension's own widget)
    input: InputDef


def normalise_input(name: str, spec: Any, optional: bool = False) -> InputDef:
    """One ``/object_info`` input spec as an :class:`InputDef`: the one reader of specs (the
    frontend model here, the model-file check, the per-job settings).

    >>> normalise_input("up_axis", [["+Y", "+Z"], {"default": "+Y"}]).choices
    ('+Y', '+Z')
    >>> normalise_input("sheet", ["COMBO", {"options": ["a.png"]}]).choices
    ('a.png',)
    """
    if isinstance(spec, (list, tuple)) and not spec:
        return InputDef(name, "", {}, optional, None)
    raw_type = spec[0] if isinstance(spec, (list, tuple)) else spec
    opts = spec[1] if isinstance(spec, (list, tuple)) and len(spec) > 1 and isinstance(spec[1], dict) else {}
    if isinstance(raw_type, (list, tuple)):
        return InputDef(name, "COMBO", opts, optional, tuple(raw_type))
    if raw_type == "COMBO":
        options = opts.get("options")
        choices = tuple(options) if isinstance(options, (list, tuple)) else None
        return InputDef(name, "COMBO", opts, optional, choices)
    return InputDef(name, str(raw_type), opts, optional, None)


def input_def(object_info: dict, class_type: str, name: str) -> InputDef | None:
    """Input ``name`` of node class ``class_type`` in ``/object_info`` (required, optional or
    hidden), or None when the class or the input is unknown."""
    inputs = (object_info.get(class_type) or {}).get("input") or {}
    for group in ("required", "optional"):
        if name in (inputs.get(group) or {}):
            return normalise_input(name, inputs[group][name], group == "optional")
    return None


def node_inputs(info: dict) -> dict[str, InputDef]:
    """A node's required and optional inputs in the frontend's order (``input_order``:
    required, then optional, then any input the order does not name); hidden inputs left out."""
    spec = info.get("input") or {}
    order = info.get("input_order") or {}
    result: dict[str, InputDef] = {}
    for category in ("required", "optional"):
        entries = spec.get(category) or {}
        names = [n for n in order.get(category, []) if n in entries]
        names += [n for n in entries if n not in names]
        for name in names:
            result[name] = normalise_input(name, entries[name], category == "optional")
    return result


def output_types(info: dict) -> list[str]:
    """A node's output types; a V1 combo output (a list of options) is "COMBO"."""
    return ["COMBO" if isinstance(t, list) else str(t) for t in info.get("output") or []]


def upload_input(info: dict) -> InputDef | None:
    """The input the frontend gives an upload button (and an ``upload`` socket), if any."""
    required = [i for i in node_inputs(info).values() if not i.optional]
    # Comfy.UploadImage: the first required media combo gets an upload button.
    media = next(
        (i for i in required if i.type == "COMBO" and any(i.opts.get(f) for f in BUTTON_UPLOAD_FLAGS)), None
    )
    return media


def extra_sockets(info: dict) -> dict[str, str]:
    """Input sockets the frontend adds beyond /object_info's inputs: name -> type."""
    extra = dict(EXTENSION_SOCKETS.get(info.get("name", ""), {}))
    upload = upload_input(info)
    if upload is not None:
        extra["upload"] = "IMAGEUPLOAD"
    return extra


def widget_slots(info: dict) -> list[WidgetSlot]:
    """What each entry of a UI node's ``widgets_values`` stands for, in order."""
    inputs = node_inputs(info)
    layout = EXTENSION_LAYOUTS.get(info.get("name", ""))
    if layout is not None:
        return [
            WidgetSlot("value", inputs[inp]) if inp in inputs else WidgetSlot("extra", InputDef(slot, "*"))
            for slot, inp in layout
        ]
    slots: list[WidgetSlot] = []
    for inp in inputs.values():
        if not inp.is_widget:
            continue
        slots.append(WidgetSlot("value", inp))
        if inp.control_values >= 1:
            slots.append(WidgetSlot("control", inp))
        if inp.control_values >= 2:
            slots.append(WidgetSlot("filter", inp))
    upload = upload_input(info)
    if upload is not None:  # the button's value ("image") is saved last: it is not in input_order
        slots.append(WidgetSlot("upload", upload))
    return slots
