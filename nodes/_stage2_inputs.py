"""The sockets and setting names the stage-2 nodes share: SDSOptimize and SDSGuidance declare
them once here, and the legacy SDSOptimize takes the same declarations."""

from __future__ import annotations

from comfy_api.latest import io

from ._common import CONTROL, LIGHT, MESH, TEXTURE, VIEWS

# SDSGuidance's settings (SDSConfig fields), in the order saved graphs keep their widgets.
GUIDANCE_SETTINGS = (
    "cfg", "lambda_sds", "t_max", "t_min", "grad_clip", "control_strength_start", "control_strength_end",
    "batch_size",
)  # fmt: skip


def stage2_sockets() -> list[io.Input]:
    """SDSOptimize's sockets (the legacy node's too): the mesh, the texture, the views and their
    cameras and light."""
    return [
        MESH.Input("mesh", tooltip="From LoadMesh."),
        TEXTURE.Input("texture", tooltip="From HashGridTexture (a copy is trained; it is unchanged)."),
        io.Image.Input(
            "reference_views", tooltip="One image per view (LoadReferenceViews; GridSplit a sheet)."
        ),
    ]


def camera_sockets() -> list[io.Input]:
    return [
        VIEWS.Input("views", optional=True, tooltip="The views' cameras (default: FlashTex's 4)."),
        LIGHT.Input("light", optional=True, tooltip="The views' light (default: built-in studio)."),
    ]


def guidance_sockets(optional: bool = False) -> list[io.Input]:
    """SDSGuidance's sockets (the legacy node's, all optional there)."""
    return [
        io.Model.Input(
            "model",
            optional=optional,
            tooltip="The image MODEL (SD1.5, SDXL, SD3.5, FLUX.1, Z-Image, Qwen-Image, a fine-tune).",
        ),
        io.Conditioning.Input(
            "positive",
            optional=optional,
            tooltip="From LightControlNetApply; FlashTex TextEncode adds view prompts.",
        ),
        io.Conditioning.Input("negative", optional=optional, tooltip="From LightControlNetApply."),
        io.Vae.Input(
            "vae",
            optional=optional,
            tooltip="SDS encoder (gradients flow through it): TAESD (vae_approx) is far cheaper.",
        ),
        CONTROL.Input(
            "sds_control", optional=True, tooltip="From LightControlNetApply: re-rendered per view."
        ),
    ]


def view_prompt_inputs() -> list[io.Input]:
    """The legacy SDSOptimize's view prompts: a CLIP and the prompt again (new graphs: FlashTex
    TextEncode carries them)."""
    return [
        io.Clip.Input(
            "clip", optional=True, tooltip="With prompt: adds 'front/side/back view' per SDS view."
        ),
        io.String.Input(
            "prompt",
            multiline=True,
            default="",
            optional=True,
            tooltip="With clip: the prompt again; each SDS view gets ', front/side/back view' appended.",
        ),
    ]
