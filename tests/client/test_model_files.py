"""flashtex.client.model_files: the publication table, and a workflow's loader inputs checked against a
server's ``/object_info`` (here made from a fake ``models/`` tree, listed as ComfyUI lists it)."""

import pytest

from flashtex.client.model_files import (
    LOADER_FOLDERS,
    MODEL_EXTENSIONS,
    MODEL_FILES,
    ModelFile,
    WorkflowProblem,
    check_workflow,
    format_problems,
    published,
)
from flashtex.client.node_defs import normalise_input
from flashtex.core.paths import list_files

SERVER = "http://127.0.0.1:8188"


@pytest.fixture
def models(tmp_path):
    """A ComfyUI models/ folder: some files found, one under a sub-folder, one with a wrong extension."""
    root = tmp_path / "models"
    files = [
        "checkpoints/v1-5-pruned-emaonly.safetensors",
        "controlnet/flashtex/LightControlNet.safetensors",
        "controlnet/control_v11f1p_sd15_depth.pth.txt",  # saved with the wrong extension
        "controlnet/readme.md",
        "vae_approx/taesd_encoder.pth",  # taesd wants its decoder too
    ]
    for rel in files:
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_bytes(b"weights")
    (root / "vae").mkdir()
    return root


def object_info(models) -> dict:
    """What the server reports: each loader's combo lists the model files of its folder."""

    def listed(folder):
        return list_files(models / folder, MODEL_EXTENSIONS)

    vae = listed("vae") + (
        ["taesd"] if {"taesd_encoder.pth", "taesd_decoder.pth"} <= set(listed("vae_approx")) else []
    )
    return {
        "CheckpointLoaderSimple": {"input": {"required": {"ckpt_name": [listed("checkpoints"), {}]}}},
        "ControlNetLoader": {"input": {"required": {"control_net_name": [listed("controlnet")]}}},
        "VAELoader": {"input": {"required": {"vae_name": [vae]}}},
        "KSampler": {
            "input": {
                "required": {"seed": ["INT", {"min": 0}], "sampler_name": [["euler", "dpmpp_2m"]]},
                "optional": {"scheduler": ["COMBO", {"options": ["normal", "karras"]}]},
            }
        },
        "FlashTexLoadMesh": {"input": {"required": {"mesh_file": ["COMBO", {"options": []}]}}},
        "MyLoader": {"input": {"required": {"weights": [[]], "mode": [["a", "b"]]}}},
    }


def node(class_type, **inputs):
    return {"class_type": class_type, "inputs": inputs}


def problems_of(graph, models, **kw):
    return {
        (p.node_id, p.kind, p.input_name, p.value, p.folder)
        for p in check_workflow(graph, object_info(models), **kw)
    }


def test_the_fake_tree_lists_as_comfyui_would(models):
    info = object_info(models)
    assert info["ControlNetLoader"]["input"]["required"]["control_net_name"] == [
        ["flashtex/LightControlNet.safetensors"]
    ]
    assert info["VAELoader"]["input"]["required"]["vae_name"] == [[]]


def test_files_that_are_there_pass(models):
    graph = {
        "1": node("CheckpointLoaderSimple", ckpt_name="v1-5-pruned-emaonly.safetensors"),
        "2": node("ControlNetLoader", control_net_name="flashtex/LightControlNet.safetensors"),
        "3": node("KSampler", seed=5, sampler_name="euler", scheduler="karras", model=["1", 0]),
    }
    assert check_workflow(graph, object_info(models)) == []


def test_missing_files_name_their_folder(models):
    graph = {
        "1": node("CheckpointLoaderSimple", ckpt_name="dreamshaper_8_pruned.safetensors"),
        "2": node("ControlNetLoader", control_net_name="LightControlNet.safetensors"),  # not in flashtex/
        "3": node("VAELoader", vae_name="taesd"),
        "4": node("ControlNetLoader", control_net_name="someone_elses.safetensors"),
    }
    assert problems_of(graph, models) == {
        ("1", "model", "ckpt_name", "dreamshaper_8_pruned.safetensors", "checkpoints"),
        ("2", "model", "control_net_name", "LightControlNet.safetensors", "controlnet"),
        ("3", "model", "vae_name", "taesd", "vae_approx"),  # the published entry's folder, not VAELoader's
        ("4", "model", "control_net_name", "someone_elses.safetensors", "controlnet"),
    }


def test_a_file_with_the_wrong_extension_is_missing(models):
    graph = {"1": node("ControlNetLoader", control_net_name="control_v11f1p_sd15_depth.pth")}
    assert problems_of(graph, models) == {
        ("1", "model", "control_net_name", "control_v11f1p_sd15_depth.pth", "controlnet")
    }
    # Putting it right makes the problem go away.
    depth = models / "controlnet" / "control_v11f1p_sd15_depth.pth"
    (models / "controlnet" / "control_v11f1p_sd15_depth.pth.txt").rename(depth)
    assert problems_of(graph, models) == set()


def test_names_are_compared_exactly(models):
    graph = {"1": node("CheckpointLoaderSimple", ckpt_name="V1-5-pruned-emaonly.safetensors")}
    assert problems_of(graph, models) == {
        ("1", "model", "ckpt_name", "V1-5-pruned-emaonly.safetensors", "checkpoints")
    }


def test_unknown_nodes_and_choices(models):
    graph = {
        "7": node("NoSuchNode", x="y"),
        "8": node("KSampler", sampler_name="euler_x", scheduler="weird", seed="not checked: no combo"),
        "9": node("MyLoader", weights="custom.gguf", mode="c"),
        "10": node("MyLoader", weights="not_a_model_name"),
    }
    assert problems_of(graph, models) == {
        ("7", "node", None, None, None),
        ("8", "choice", "sampler_name", "euler_x", None),
        ("8", "choice", "scheduler", "weird", None),  # optional inputs are checked too
        ("9", "model", "weights", "custom.gguf", None),  # a model by its extension, folder unknown
        ("9", "choice", "mode", "c", None),
        ("10", "choice", "weights", "not_a_model_name", None),
    }


def test_skip_leaves_out_the_named_inputs(models):
    graph = {"1": node("FlashTexLoadMesh", mesh_file="ball.glb"), "2": node("KSampler", sampler_name="x")}
    assert problems_of(graph, models, skip={("FlashTexLoadMesh", "mesh_file")}) == {
        ("2", "choice", "sampler_name", "x", None)
    }
    assert ("1", "choice", "mesh_file", "ball.glb", None) in problems_of(graph, models)


def test_format_problems_says_where_each_file_goes_and_where_to_get_it(models):
    graph = {
        "1": node("CheckpointLoaderSimple", ckpt_name="dreamshaper_8_pruned.safetensors"),
        "2": node("ControlNetLoader", control_net_name="LightControlNet.safetensors"),
        "5": node("ControlNetLoader", control_net_name="LightControlNet.safetensors"),
        "3": node("VAELoader", vae_name="taesd"),
        "7": node("NoSuchNode"),
        "8": node("KSampler", sampler_name="euler_x"),
    }
    lines = format_problems(check_workflow(graph, object_info(models)), SERVER).splitlines()
    assert lines[0] == f"ComfyUI at {SERVER} lacks 3 model files this workflow needs:"
    assert lines[1] == (
        "  - LightControlNet.safetensors (node 2 ControlNetLoader.control_net_name, "
        "node 5 ControlNetLoader.control_net_name): put it in ComfyUI/models/controlnet/"
    )
    assert (
        lines[2]
        == "      LightControlNet (FlashTex): Hugging Face kangled/lightcontrolnet (https://huggingface.co/kangled/lightcontrolnet)"
    )
    assert lines[3] == (
        "      download https://huggingface.co/kangled/lightcontrolnet/resolve/main/"
        "diffusion_pytorch_model.safetensors into ComfyUI/models/controlnet/, "
        "saved as lightcontrolnet.safetensors"
    )
    assert (
        "      download https://huggingface.co/madebyollin/taesd/resolve/main/taesd_decoder.pth "
        "into ComfyUI/models/vae_approx/" in lines
    )
    assert "      (VAELoader lists 'taesd' once both files are in models/vae_approx)" in lines
    assert (
        f"node 7 is a NoSuchNode, which ComfyUI at {SERVER} does not have: "
        "install the custom node pack that provides it and restart ComfyUI"
    ) in lines
    assert (
        "node 8 KSampler.sampler_name = 'euler_x' is not one of the server's options for that input" in lines
    )


def test_format_problems_for_one_unpublished_file_and_for_none(models):
    graph = {"4": node("ControlNetLoader", control_net_name="someone_elses.safetensors")}
    text = format_problems(check_workflow(graph, object_info(models)), SERVER)
    assert text.splitlines()[0] == f"ComfyUI at {SERVER} lacks 1 model file this workflow needs:"
    assert "not a file FlashTex publishes: get it where the workflow's author says" in text
    assert format_problems([], SERVER) == ""


def test_published_ignores_case_and_sub_folders():
    assert published("Dreamshaper_8_Pruned.safetensors") is MODEL_FILES["dreamshaper_8_pruned.safetensors"]
    assert published("sd\\v1-5-pruned-emaonly.safetensors") is MODEL_FILES["v1-5-pruned-emaonly.safetensors"]
    assert published("my/LightControlNet_fp16.safetensors") is MODEL_FILES["lightcontrolnet.safetensors"]
    assert published("other.safetensors") is None


def test_model_file_urls_point_at_the_repository():
    entry = ModelFile("T", "a/b", ("x.pth", "sub/y.pth"), "vae")
    assert entry.urls() == [
        "https://huggingface.co/a/b/resolve/main/x.pth",
        "https://huggingface.co/a/b/resolve/main/sub/y.pth",
    ]


def test_the_table_is_consistent():
    for key, entry in MODEL_FILES.items():
        assert key == key.lower() and entry.repo.count("/") == 1 and entry.files, key
        assert len(entry.save_as) in (0, len(entry.files)), key
    assert set(LOADER_FOLDERS.values()) >= {e.folder for e in MODEL_FILES.values()} - {"vae_approx"}


def test_combo_options_of_both_spec_styles():
    def combo_options(spec):
        return normalise_input("x", spec).choices

    assert combo_options([["a", "b"], {"default": "a"}]) == ("a", "b")
    assert combo_options(("COMBO", {"options": ("x",)})) == ("x",)
    assert combo_options(["COMBO", {}]) is None
    assert combo_options(["INT", {"min": 0}]) is None
    assert combo_options([]) is None and combo_options(None) is None


def test_problems_are_plain_records():
    p = WorkflowProblem("1", "VAELoader", "vae_name", "x", "model", "vae")
    assert p == WorkflowProblem("1", "VAELoader", "vae_name", "x", "model", "vae")
    with pytest.raises(AttributeError):
        p.kind = "node"


def test_a_model_of_an_unknown_loader_gets_a_readable_place(models):
    graph = {"9": node("MyLoader", weights="custom.gguf")}
    text = format_problems(check_workflow(graph, object_info(models)), SERVER)
    assert "custom.gguf (node 9 MyLoader.weights): put it in" in text
    assert "models/the models sub-folder" not in text
    assert "put it in the models folder for that loader" in text


def test_the_report_names_the_servers_own_model_folders(models):
    graph = {"3": node("VAELoader", vae_name="missing.safetensors")}
    folders = {"vae": ["/srv/comfy/models/vae", "/mnt/shared/vae"]}
    text = format_problems(check_workflow(graph, object_info(models)), SERVER, folders)
    assert "put it in /srv/comfy/models/vae/" in text and "ComfyUI/models/vae" not in text
    # A server that does not say keeps the ComfyUI/models/<folder> wording.
    plain = format_problems(check_workflow(graph, object_info(models)), SERVER)
    assert "put it in ComfyUI/models/vae/" in plain
