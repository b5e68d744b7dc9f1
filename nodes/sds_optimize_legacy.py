"""FlashTex SDSOptimize (legacy): the single-node stage 2 of earlier releases, 34 inputs, kept so
saved graphs still open and run; new graphs use SDSOptimize with SDSGuidance and Stage2Settings."""

from __future__ import annotations

from comfy_api.latest import io

from ..flashtex.stage2.config import OptimizeConfig
from ..flashtex.stage2.schedule import Schedule
from ..flashtex.stage2.sds import SDSConfig, view_prompts
from ._common import CATEGORY, CONTROL, LIGHT, MESH, TEXTURE, VIEWS, node_errors
from ._guidance import encode_view_prompts
from ._inputs import finite_numbers
from ._stage2 import Stage2Settings, guidance_recipe, run_stage2

NAME = "FlashTex SDSOptimize"  # error wording; shown as "(legacy)" in the menu
D = OptimizeConfig()
S = SDSConfig()
WARMUP = Schedule().warmup  # reconstruction-only steps first (official code: 50)


def _guidance(model, positive, negative, vae, sds_control, clip, prompt: str, cfg: float, **knobs):
    """The recipe of the connected diffusion model's guidance (ValueError naming the fix)."""
    if positive is None or negative is None or vae is None:
        raise ValueError("with a model connected, connect positive, negative and vae too")
    views = encode_view_prompts(clip, view_prompts(prompt)) if clip is not None and prompt.strip() else None
    return guidance_recipe(model, positive, negative, vae, sds_control, cfg, views, **knobs)


def _sds_inputs() -> list:
    """The diffusion side of stage 2; all optional, so graphs without a model keep working."""
    f = io.Float.Input
    return [
        io.Model.Input(
            "model",
            optional=True,
            tooltip="The image MODEL (SD1.5, SDXL, SD3.5, FLUX.1, Z-Image, a fine-tune): SDS.",
        ),
        io.Conditioning.Input(
            "positive", optional=True, tooltip="From LightControlNetApply (or a text encode)."
        ),
        io.Conditioning.Input(
            "negative", optional=True, tooltip="From LightControlNetApply (or a text encode)."
        ),
        io.Vae.Input(
            "vae",
            optional=True,
            tooltip="SDS encoder (gradients flow through it): TAESD (vae_approx) is far cheaper than SD VAE.",
        ),
        CONTROL.Input(
            "sds_control", optional=True, tooltip="From LightControlNetApply: re-renders its image per view."
        ),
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
        f(
            "cfg",
            default=50.0,
            min=1.0,
            max=200.0,
            step=0.5,
            optional=True,
            tooltip="SDS guidance scale (paper: 50).",
        ),
        f(
            "lambda_sds",
            default=S.lambda_sds,
            min=0.0,
            max=1e4,
            optional=True,
            tooltip="Weight of the SDS loss.",
        ),
        f(
            "t_max",
            default=S.t_max,
            min=0.001,
            max=0.999,
            step=0.001,
            optional=True,
            tooltip="Noise level at the first SDS step.",
        ),
        f(
            "t_min",
            default=S.t_min,
            min=0.001,
            max=0.999,
            step=0.001,
            optional=True,
            tooltip="Noise level at the last step.",
        ),
        f(
            "grad_clip",
            default=S.grad_clip,
            min=0.0,
            max=10.0,
            step=0.01,
            optional=True,
            tooltip="Elementwise bound of the SDS gradient on the latents (paper: 0.1); 0: no clipping.",
        ),
        f(
            "control_strength_start",
            default=S.control_strength_start,
            min=0.0,
            max=2.0,
            step=0.01,
            optional=True,
            tooltip="ControlNet strength at the first SDS step; it falls linearly to the end value.",
        ),
        f(
            "control_strength_end",
            default=S.control_strength_end,
            min=0.0,
            max=2.0,
            step=0.01,
            optional=True,
            tooltip="ControlNet strength at the last SDS step (paper: 0).",
        ),
        io.Int.Input(
            "batch_size", default=S.batch_size, min=1, max=16, optional=True, tooltip="Views per SDS step."
        ),
        io.Int.Input(
            "warmup",
            default=WARMUP,
            min=0,
            max=10000,
            optional=True,
            tooltip="Reconstruction-only steps first.",
        ),
    ]


class SDSOptimizeLegacy(io.ComfyNode):
    @classmethod
    def define_schema(cls) -> io.Schema:
        return io.Schema(
            node_id="FlashTexSDSOptimize",
            display_name=f"{NAME} (legacy)",
            category=CATEGORY,
            is_deprecated=True,
            description="Deprecated: SDSOptimize with SDSGuidance and Stage2Settings is the same run. "
            "Stage 2: optimise a copy of the texture so renders at the reference views match the "
            "reference images. With a model, positive, negative and vae connected, steps after the warm-up "
            "alternate with score distillation at random views under a randomly turned light. The mesh "
            "output carries the UVs the bump was trained on: wire it into BakeUV.",
            inputs=[
                MESH.Input("mesh", tooltip="From LoadMesh."),
                TEXTURE.Input(
                    "texture", tooltip="From HashGridTexture (a copy is trained; the input is unchanged)."
                ),
                io.Image.Input("reference_views", tooltip="One image per view (GridSplit a 2x2 sheet)."),
                io.Int.Input(
                    "iterations",
                    tooltip="Optimisation steps (paper: 400).",
                    default=D.iterations,
                    min=1,
                    max=10000,
                ),
                io.Int.Input(
                    "resolution",
                    tooltip="Render size per view during optimisation (paper: 512).",
                    default=D.resolution,
                    min=64,
                    max=2048,
                    step=64,
                ),
                io.Float.Input(
                    "lr",
                    tooltip="Adam learning rate (paper: 0.01).",
                    default=D.lr,
                    min=1e-5,
                    max=1.0,
                    step=0.001,
                ),
                io.Float.Input(
                    "lambda_recon",
                    tooltip="Weight of the reference-view loss (paper: 1000).",
                    default=D.lambda_recon,
                    min=0.0,
                    max=1e5,
                ),
                io.Float.Input(
                    "lambda_reg",
                    tooltip="Weight of the albedo smoothness regulariser (paper: 10).",
                    default=D.lambda_reg,
                    min=0.0,
                    max=1e5,
                ),
                io.Float.Input(
                    "lambda_metallic_binary",
                    tooltip="Pulls metallic to 0 or 1 (one light cannot tell dark paint from dull metal).",
                    default=D.lambda_metallic_binary,
                    min=0.0,
                    max=1e4,
                    optional=True,
                ),
                io.Float.Input(
                    "lambda_roughness_smooth",
                    tooltip="Keeps roughness smooth over the surface.",
                    default=D.lambda_roughness_smooth,
                    min=0.0,
                    max=1e4,
                    optional=True,
                ),
                io.Float.Input(
                    "lambda_bump",
                    tooltip="Keeps the bump (normal map) flat where the references do not ask for relief.",
                    default=D.lambda_bump,
                    min=0.0,
                    max=1e4,
                    optional=True,
                ),
                io.Boolean.Input(
                    "occlusion",
                    tooltip="Shadows in the reconstruction: on for references rendered by a path tracer "
                    "(Blender Cycles) or photographed, so their contact shadows stay out of the albedo; "
                    "off for LightControlNet's sheets (their conditioning has no shadows).",
                    default=D.occlusion,
                    optional=True,
                ),
                io.Float.Input(
                    "jitter_deg",
                    tooltip="Random camera jitter at the reference views, degrees: absorbs generated views' "
                    "misalignment, blurs exact ones (use 0 for renders made at the views).",
                    default=D.jitter_deg,
                    min=0.0,
                    max=10.0,
                    step=0.1,
                ),
                io.Int.Input(
                    "seed",
                    tooltip="Seeds views, light turns and noise: the same seed gives the same result on CPU.",
                    default=0,
                    min=0,
                    max=2**31 - 1,
                ),
                VIEWS.Input(
                    "views", optional=True, tooltip="The reference views' cameras (default: FlashTex's 4)."
                ),
                LIGHT.Input(
                    "light", optional=True, tooltip="The reference light (default: built-in studio)."
                ),
                *_sds_inputs(),
                io.Float.Input(
                    "pixel_jitter",
                    tooltip="Random shift of the render within each pixel, pixels: fits the whole pixel as "
                    "a camera or renderer records it, not only its centre. With exact references (renders "
                    "at the views) use 1 with jitter_deg 0.",
                    default=D.pixel_jitter,
                    min=0.0,
                    max=4.0,
                    step=0.1,
                    optional=True,
                ),
                io.Float.Input(
                    "lambda_fill",
                    tooltip="Paints what no reference view sees (the underside, the insides of rings) like "
                    "the nearest surface a view sees. With a diffusion model connected it runs in the "
                    "warm-up only; then SDS paints those parts. 0: leave them as the field starts.",
                    default=D.lambda_fill,
                    min=0.0,
                    max=1e4,
                    optional=True,
                ),
            ],
            outputs=[
                TEXTURE.Output("trained_texture", display_name="trained_texture"),
                MESH.Output("mesh_with_uv", display_name="mesh_with_uv"),
            ],
        )

    @classmethod
    @finite_numbers
    def execute(
        cls,
        mesh,
        texture,
        reference_views,
        iterations,
        resolution,
        lr,
        lambda_recon,
        lambda_reg,
        jitter_deg,
        seed,
        views=None,
        light=None,
        model=None,
        positive=None,
        negative=None,
        vae=None,
        sds_control=None,
        clip=None,
        prompt="",
        cfg=50.0,
        warmup=WARMUP,
        lambda_metallic_binary=D.lambda_metallic_binary,
        lambda_roughness_smooth=D.lambda_roughness_smooth,
        lambda_bump=D.lambda_bump,
        occlusion=D.occlusion,
        pixel_jitter=D.pixel_jitter,
        lambda_fill=D.lambda_fill,
        **sds_knobs,
    ) -> io.NodeOutput:
        with node_errors(NAME):
            guidance = None
            if model is not None:
                guidance = _guidance(
                    model, positive, negative, vae, sds_control, clip, prompt, cfg, **sds_knobs
                )
            settings = Stage2Settings(
                {
                    "lr": lr,
                    "lambda_recon": lambda_recon,
                    "lambda_reg": lambda_reg,
                    "jitter_deg": jitter_deg,
                    "pixel_jitter": pixel_jitter,
                    "lambda_metallic_binary": lambda_metallic_binary,
                    "lambda_roughness_smooth": lambda_roughness_smooth,
                    "lambda_bump": lambda_bump,
                    "lambda_fill": lambda_fill,
                    "occlusion": occlusion,
                },
                warmup,
            )
            trained, uv_mesh = run_stage2(
                mesh,
                texture,
                reference_views,
                iterations,
                resolution,
                seed,
                views,
                light,
                guidance,
                settings,
                NAME,
            )
        return io.NodeOutput(trained, uv_mesh)
