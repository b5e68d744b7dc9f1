"""Stage 2 with diffusion guidance through the real server, on tiny random-weight models that the
tests build and save into the server's model folders (no downloads): an SD1.5-layout UNet
(UNETLoader), a full-size SD1.5 ControlNet in the diffusers layout LightControlNet is published
in (ControlNetLoader), TAESD (VAELoader) and a random CLIP-L text encoder (CLIPLoader).

LoadMesh -> RenderLightCondition -> LightControlNetApply -> KSampler -> VAEDecode -> GridSplit
-> HashGridTexture -> SDSOptimize -> BakeUV -> ExportGLB.
"""

from __future__ import annotations

import pytest
import sd_test_models
import trimesh
from gltf_check import assert_valid
from graphs import bake_uv, export_glb, hash_grid, light_controlnet, load_mesh, node, sds_optimize
from hostile import HOSTILE, queue_json, refused_inputs

UNET = "flashtex_test_unet.safetensors"
CONTROLNET = "flashtex_test_lightcontrolnet.safetensors"
TAESD = "flashtex_test_taesd.safetensors"
CLIP = "flashtex_test_clip_l.safetensors"


@pytest.fixture(scope="module")
def models(comfy):
    root = comfy.base / "models"
    for sub in ("diffusion_models", "controlnet", "vae", "text_encoders"):
        (root / sub).mkdir(parents=True, exist_ok=True)
    sd_test_models.save_tiny_unet(root / "diffusion_models" / UNET)
    sd_test_models.save_diffusers_controlnet(root / "controlnet" / CONTROLNET)
    sd_test_models.save_taesd(root / "vae" / TAESD)
    sd_test_models.save_random_clip_l(root / "text_encoders" / CLIP)
    yield root


@pytest.fixture(scope="module")
def ball(comfy, tmp_path_factory):
    path = tmp_path_factory.mktemp("sds") / "ball.obj"
    trimesh.creation.icosphere(subdivisions=3).export(path)
    return comfy.upload(path)


def graph(mesh_file: str, prefix: str, iterations: int = 4, **sds) -> dict:
    return {
        "1": load_mesh(mesh_file),
        "2": node(
            "FlashTexRenderLightCondition",
            mesh=["1", 0],
            mode="light",
            tile_size=64,
            grid_rows=2,
            supersample=1,
        ),
        "3": node("UNETLoader", unet_name=UNET, weight_dtype="default"),
        "4": node("ControlNetLoader", control_net_name=CONTROLNET),
        "5": node("VAELoader", vae_name=TAESD),
        "6": node("CLIPLoader", clip_name=CLIP, type="stable_diffusion"),
        "7": node("CLIPTextEncode", clip=["6", 0], text="a glazed ceramic ball"),
        "8": node("CLIPTextEncode", clip=["6", 0], text="blurry, low quality"),
        "9": light_controlnet(["7", 0], ["8", 0], ["4", 0], ["2", 0]),
        "10": node("EmptyLatentImage", width=128, height=128, batch_size=1),
        "11": node(
            "KSampler",
            model=["3", 0],
            seed=1,
            steps=2,
            cfg=7.5,
            sampler_name="euler",
            scheduler="normal",
            positive=["9", 0],
            negative=["9", 1],
            latent_image=["10", 0],
            denoise=1.0,
        ),
        "12": node("VAEDecode", samples=["11", 0], vae=["5", 0]),
        "13": node("FlashTexGridSplit", image=["12", 0], rows=2, cols=2),
        "14": hash_grid(seed=1),
        "15": sds_optimize(
            ["1", 0],
            ["14", 0],
            ["13", 0],
            iterations=iterations,
            views=["2", 1],
            light=["2", 2],
            model=["3", 0],
            positive=["9", 0],
            negative=["9", 1],
            vae=["5", 0],
            sds_control=["9", 2],
            clip=["6", 0],
            prompt="a glazed ceramic ball",
            warmup=1,
            batch_size=2,
            **sds,
        ),
        "16": bake_uv(["15", 1], ["15", 0]),
        "17": export_glb(["16", 0], prefix),
    }


def test_whole_graph_with_tiny_models_writes_a_valid_glb(comfy, models, ball):
    result = comfy.run(graph(ball, "flashtex/sds"))
    assert result.ok, result.error_text() + comfy.log_tail(80)
    assert_valid(comfy.saved_glb(result, "17"))


def test_model_without_vae_is_a_node_error(comfy, models, ball):
    g = graph(ball, "flashtex/novae")
    del g["15"]["inputs"]["vae"]
    result = comfy.run(g)
    assert (
        "FlashTex SDSOptimize (legacy): with a model connected, connect positive, negative and vae"
        in (result.error["exception_message"])
    )


def test_interrupt_during_sds_ends_the_prompt_and_the_next_one_runs(comfy, models, ball):
    # warmup=1: steps 2 and up alternate SDS and reconstruction. Sent once SDSOptimize (node 15)
    # has reported step 4, so SDS steps have run; it must stop within a step or two, not 5000.
    g = graph(ball, "flashtex/sdslong", iterations=5000)
    result, at, last = comfy.interrupt_at(g, "15", 4)
    assert not result.ok and result.error["node_id"] == "15", result.error
    assert last - at <= 2, (at, last)
    assert comfy.alive()
    after = comfy.run(graph(ball, "flashtex/sdsafter", iterations=2))
    assert after.ok, after.error_text()


def test_light_controlnet_start_after_end_is_a_node_error(comfy, models, ball):
    g = graph(ball, "flashtex/range")
    g["9"]["inputs"].update(start_percent=0.8, end_percent=0.2)
    result = comfy.run(g)
    assert (
        "FlashTex LightControlNetApply: start_percent (0.8) is after end_percent (0.2)"
        in (result.error["exception_message"])
    )


def test_controlled_conditioning_without_sds_control_is_a_node_error(comfy, models, ball):
    g = graph(ball, "flashtex/nocontrol")
    del g["15"]["inputs"]["sds_control"]
    result = comfy.run(g)
    assert (
        "FlashTex SDSOptimize (legacy): the conditioning carries a ControlNet but sds_control is not"
        in (result.error["exception_message"])
    )


@pytest.mark.parametrize("name", ["strength", "start_percent", "end_percent"])
def test_light_controlnet_refuses_nan_and_infinity_naming_the_input(comfy, models, ball, name):
    for value in HOSTILE:
        g = graph(ball, "flashtex/hostile")
        g["9"]["inputs"][name] = value
        answer, result = queue_json(comfy, g)
        assert refused_inputs(answer, result, "9") == [name], (value, answer, result)


# Settings away from their defaults, so a knob the split nodes failed to pass on would show.
KNOBS_SDS = {"cfg": 30.0, "t_max": 0.2, "t_min": 0.05, "grad_clip": 0.2}
KNOBS_STAGE2 = {"lr": 0.02, "lambda_fill": 5.0, "jitter_deg": 0.5, "pixel_jitter": 0.5}
# graph() sets warmup 1 and batch_size 2 on the single node; the split graph sets the same.


def split_graph(mesh_file: str, prefix: str, iterations: int = 4) -> dict:
    """:func:`graph` with the split nodes: FlashTex TextEncode (the prompt typed once),
    SDSGuidance, Stage2Settings and the 10-input SDSOptimize."""
    g = graph(mesh_file, prefix, iterations)
    g["7"] = node("FlashTexTextEncode", clip=["6", 0], text="a glazed ceramic ball")
    g["18"] = node(
        "FlashTexSDSGuidance",
        model=["3", 0],
        positive=["9", 0],
        negative=["9", 1],
        vae=["5", 0],
        sds_control=["9", 2],
        batch_size=2,
        **{"lambda_sds": 1.0, "control_strength_start": 1.0, "control_strength_end": 0.0, **KNOBS_SDS},
    )
    defaults = {"lambda_recon": 1000.0, "lambda_reg": 10.0, "lambda_metallic_binary": 10.0}
    defaults |= {"lambda_roughness_smooth": 100.0, "lambda_bump": 10.0, "occlusion": False}
    g["19"] = node("FlashTexStage2Settings", warmup=1, **{**defaults, **KNOBS_STAGE2})
    g["15"] = node(
        "FlashTexSDSOptimizeV2",
        mesh=["1", 0],
        texture=["14", 0],
        reference_views=["13", 0],
        views=["2", 1],
        light=["2", 2],
        guidance=["18", 0],
        settings=["19", 0],
        iterations=iterations,
        resolution=64,
        seed=3,
    )
    return g


def test_the_split_nodes_give_the_same_run_as_the_single_node(comfy, models, ball):
    """SDSGuidance + Stage2Settings + SDSOptimize against the legacy single node, same settings
    and seed: the same trained texture, so the same GLB bytes (CPU runs are deterministic)."""
    old = graph(ball, "flashtex/equal_old", iterations=6, **KNOBS_SDS, **KNOBS_STAGE2)
    old["15"]["inputs"]["seed"] = 3
    new = split_graph(ball, "flashtex/equal_new", iterations=6)
    a, b = comfy.run(old), comfy.run(new)
    assert a.ok and b.ok, a.error_text() + b.error_text()
    old_glb, new_glb = comfy.saved_glb(a, "17").read_bytes(), comfy.saved_glb(b, "17").read_bytes()
    assert old_glb == new_glb
    # And the check can fail: one knob changed gives another texture.
    new["19"]["inputs"]["lambda_fill"] = 0.0
    c = comfy.run(new)
    assert c.ok and comfy.saved_glb(c, "17").read_bytes() != old_glb


def test_sds_guidance_without_sds_control_on_controlled_conditioning_names_the_fix(comfy, models, ball):
    g = split_graph(ball, "flashtex/split_nocontrol")
    del g["18"]["inputs"]["sds_control"]
    result = comfy.run(g)
    assert (
        "FlashTex SDSGuidance: the conditioning carries a ControlNet but sds_control is not connected"
        in (result.error["exception_message"])
    )


def test_light_controlnet_reads_the_sheets_mode_and_refuses_another(comfy, models, ball):
    g = split_graph(ball, "flashtex/mode_mismatch", iterations=1)
    g["9"]["inputs"]["mode"] = "depth"  # the sheet (node 2) is rendered in light mode
    result = comfy.run(g)
    assert not result.ok and result.error["node_id"] == "9", result.error
    assert (
        "FlashTex LightControlNetApply: mode is 'depth' but the image is RenderLightCondition's 'light' sheet"
        in result.error["exception_message"]
    )
    g["9"]["inputs"]["mode"] = "from the sheet"
    g["17"]["inputs"]["filename_prefix"] = "flashtex/mode_from_sheet"
    assert comfy.run(g).ok


@pytest.mark.parametrize("name", ["cfg", "t_max", "grad_clip", "control_strength_end"])
def test_sds_guidance_refuses_nan_and_infinity_naming_the_input(comfy, models, ball, name):
    for value in HOSTILE:
        g = split_graph(ball, "flashtex/hostile_guidance", iterations=1)
        g["18"]["inputs"][name] = value
        answer, result = queue_json(comfy, g)
        assert refused_inputs(answer, result, "18") == [name], (value, answer, result)
