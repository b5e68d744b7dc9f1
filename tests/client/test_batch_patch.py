"""Jobs files, workflow patching, job ids and the model-file report (no server)."""

from __future__ import annotations

import json

import pytest

from flashtex.client.http import format_execution_error, format_prompt_error, output_files
from flashtex.client.jobs import JobsFileError, load_jobs
from flashtex.client.model_files import MODEL_FILES, check_workflow, format_problems
from flashtex.client.names import job_id, output_names, upload_name
from flashtex.client.node_defs import normalise_input
from flashtex.client.workflow import WorkflowError, check_batch_workflow, patch_workflow


def graph() -> dict:
    return {
        "1": {"class_type": "FlashTexLoadMesh", "inputs": {"mesh_file": "old.glb", "up_axis": "+Y"}},
        "2": {"class_type": "FlashTexHashGridTexture", "inputs": {"seed": 5, "levels": 8}},
        "3": {
            "class_type": "CLIPTextEncode",
            "inputs": {"text": "old positive", "clip": ["9", 1]},
            "_meta": {"title": "  positive PROMPT "},
        },
        "4": {
            "class_type": "CLIPTextEncode",
            "inputs": {"text": "old negative", "clip": ["9", 1]},
            "_meta": {"title": "Negative prompt"},
        },
        "5": {"class_type": "KSampler", "inputs": {"seed": 1, "positive": ["3", 0]}},
        "6": {"class_type": "KSamplerAdvanced", "inputs": {"noise_seed": ["12", 0]}},  # linked: kept
        "7": {"class_type": "FlashTexSDSOptimize", "inputs": {"seed": 0, "texture": ["2", 0]}},
        "8": {"class_type": "FlashTexExportGLB", "inputs": {"filename_prefix": "flashtex/mesh"}},
        "10": {"class_type": "FlashTexExportGLB", "inputs": {"filename_prefix": "x"}},
        "11": {
            "class_type": "CLIPTextEncode",
            "inputs": {"text": "untitled", "clip": ["9", 1]},
            "_meta": {"title": "CLIP Text Encode (Prompt)"},
        },
    }


def write(path, text):
    path.write_text(text, encoding="utf-8")
    return path


# -- jobs files -----------------------------------------------------------------------------------


def test_csv_jobs_resolve_meshes_next_to_the_jobs_file(tmp_path):
    (tmp_path / "m").mkdir()
    (tmp_path / "m" / "a.obj").write_text("v 0 0 0\n")
    (tmp_path / "b.glb").write_bytes(b"glTF")
    jobs = load_jobs(
        write(
            tmp_path / "jobs.csv",
            'mesh,prompt,seed,negative\nm/a.obj,"a chair, wooden",7,blurry\n\nb.glb,rust,,\n',
        )
    )
    assert [j.mesh for j in jobs] == [tmp_path / "m" / "a.obj", tmp_path / "b.glb"]
    assert [(j.prompt, j.seed, j.negative, j.line) for j in jobs] == [
        ("a chair, wooden", 7, "blurry", 2),
        ("rust", None, "", 4),
    ]
    assert jobs[0].mesh_text == "m/a.obj"


def test_csv_errors_name_every_bad_line(tmp_path):
    (tmp_path / "a.obj").write_text("v 0 0 0\n")
    path = write(
        tmp_path / "jobs.csv",
        "mesh,prompt,seed\na.obj,ok,1\nmissing.obj,x,\na.obj,x,seven\na.txt,x,\n,x,\na.obj,x,-3\na.obj,x,1,extra\n",
    )
    with pytest.raises(JobsFileError) as err:
        load_jobs(path)
    text = str(err.value)
    assert "6 bad jobs" in text
    for expected in (
        "jobs.csv line 3: mesh 'missing.obj' not found",
        "line 4: seed 'seven' is not a whole number",
        "line 5: mesh 'a.txt' is not a glb/gltf/obj/ply/stl/zip file",
        "line 6: no mesh",
        "line 7: seed -3 is outside",
        "line 8: 4 cells for 3 columns",
    ):
        assert expected in text, text
    assert "line 2" not in text


@pytest.mark.parametrize(
    ("header", "message"),
    [
        ("mesh,text\n", "unknown column(s) text"),
        ("prompt\n", "missing mesh"),
        ("", "is empty"),
    ],
)
def test_csv_header_errors(tmp_path, header, message):
    with pytest.raises(JobsFileError, match=message.replace("(", r"\(").replace(")", r"\)")):
        load_jobs(write(tmp_path / "jobs.csv", header))


def test_json_jobs_and_their_errors_with_lines(tmp_path):
    (tmp_path / "a.obj").write_text("v 0 0 0\n")
    good = [
        {"mesh": "a.obj", "prompt": "red", "seed": 3},
        {"mesh": "a.obj", "prompt": "", "negative": "dull"},
    ]
    jobs = load_jobs(write(tmp_path / "jobs.json", json.dumps(good, indent=1)))
    assert [(j.prompt, j.seed, j.negative, j.line) for j in jobs] == [
        ("red", 3, "", 2),
        ("", None, "dull", 7),
    ]

    bad = '[\n {"mesh": "a.obj", "prompt": "ok"},\n {"mesh": "a.obj", "prompt": 5},\n 7,\n'
    bad += ' {"mesh": "a.obj", "prompt": "x", "seed": 1.5, "colour": "red"},\n {"mesh": "a.obj"}\n]\n'
    with pytest.raises(JobsFileError) as err:
        load_jobs(write(tmp_path / "jobs.json", bad))
    text = str(err.value)
    assert "jobs.json line 3: prompt must be text" in text
    assert "line 4: not an object" in text
    assert "line 5: unknown key(s) colour" in text
    assert "line 6" not in text  # no prompt: the workflow's own is kept
    with pytest.raises(JobsFileError, match=r"jobs.json line 3: invalid JSON"):
        load_jobs(write(tmp_path / "jobs.json", '[\n {"mesh": "a.obj",\n  prompt: 1}]'))
    with pytest.raises(JobsFileError, match="must be a list"):
        load_jobs(write(tmp_path / "jobs.json", '{"mesh": "a.obj"}'))
    with pytest.raises(JobsFileError, match="has no jobs"):
        load_jobs(write(tmp_path / "jobs.json", "[]"))
    with pytest.raises(JobsFileError, match="cannot read"):
        load_jobs(tmp_path / "nope.csv")


# -- patching -------------------------------------------------------------------------------------


def test_patch_sets_mesh_prompts_seeds_and_prefixes_on_a_copy():
    g = graph()
    before = json.dumps(g, sort_keys=True)
    p = patch_workflow(g, "3d/ball_1234abcd.obj", "a wooden chair", 42, "blurry", "0123456789abcdef")
    assert json.dumps(g, sort_keys=True) == before  # the input is not changed
    assert p["1"]["inputs"] == {"mesh_file": "3d/ball_1234abcd.obj", "up_axis": "+Y"}
    assert p["3"]["inputs"]["text"] == "a wooden chair"
    assert p["4"]["inputs"]["text"] == "blurry"
    assert p["11"]["inputs"]["text"] == "untitled"  # only titled nodes take the prompt
    assert p["2"]["inputs"]["seed"] == p["5"]["inputs"]["seed"] == p["7"]["inputs"]["seed"] == 42
    assert p["6"]["inputs"]["noise_seed"] == ["12", 0]  # a linked seed stays linked
    assert p["8"]["inputs"]["filename_prefix"] == p["10"]["inputs"]["filename_prefix"]
    assert p["8"]["inputs"]["filename_prefix"] == "flashtex/batch/0123456789abcdef"


def test_patch_keeps_the_workflow_values_the_job_leaves_empty():
    p = patch_workflow(graph(), "m.glb", "", None, "", "f" * 16)
    assert p["3"]["inputs"]["text"] == "old positive"
    assert p["4"]["inputs"]["text"] == "old negative"
    assert p["2"]["inputs"]["seed"] == 5 and p["5"]["inputs"]["seed"] == 1


def test_patch_fills_primitive_strings_and_optimize_prompt_inputs():
    g = {
        "1": {"class_type": "FlashTexLoadMesh", "inputs": {"mesh_file": "a.glb"}},
        "2": {
            "class_type": "PrimitiveStringMultiline",
            "inputs": {"value": ""},
            "_meta": {"title": "Positive Prompt"},
        },
        "3": {
            "class_type": "FlashTexSDSOptimize",
            "inputs": {"prompt": "p", "negative_prompt": "n", "seed": 0, "clip": ["5", 1]},
        },
        "4": {"class_type": "FlashTexExportGLB", "inputs": {"filename_prefix": "x"}},
        "5": {"class_type": "CheckpointLoaderSimple", "inputs": {"ckpt_name": "sd.safetensors"}},
    }
    p = patch_workflow(g, "b.glb", "moss", None, "shiny", "a" * 16)
    assert p["2"]["inputs"]["value"] == "moss"
    assert p["3"]["inputs"] == {"prompt": "moss", "negative_prompt": "shiny", "seed": 0, "clip": ["5", 1]}
    # Without a CLIP, SDSOptimize ignores its prompt: it is no prompt target.
    del g["3"]["inputs"]["clip"], g["2"]
    with pytest.raises(WorkflowError, match='title "Positive prompt"'):
        patch_workflow(g, "b.glb", "moss", None, "", "a" * 16)


def test_patch_errors_when_the_job_has_no_target():
    g = graph()
    del g["3"]["_meta"]
    with pytest.raises(WorkflowError, match='title "Positive prompt"'):
        patch_workflow(g, "m.glb", "a chair", None, "", "0" * 16)
    patch_workflow(g, "m.glb", "", None, "", "0" * 16)  # an empty prompt needs no target
    del g["4"]["_meta"]
    with pytest.raises(WorkflowError, match='"Negative prompt"'):
        patch_workflow(g, "m.glb", "", None, "dull", "0" * 16)
    for node in ("2", "5", "7"):
        del g[node]
    with pytest.raises(WorkflowError, match="no seed input"):
        patch_workflow(g, "m.glb", "", 3, "", "0" * 16)


def test_workflow_shape_errors():
    with pytest.raises(WorkflowError, match="UI workflow.*Export \\(API\\)"):
        check_batch_workflow({"nodes": [], "links": [], "version": 0.4})
    with pytest.raises(WorkflowError, match="lack class_type"):
        check_batch_workflow({"1": {"inputs": {}}})
    with pytest.raises(WorkflowError, match="no FlashTexExportGLB"):
        check_batch_workflow({"1": {"class_type": "FlashTexLoadMesh", "inputs": {}}})


# -- ids and names --------------------------------------------------------------------------------


def test_job_id_is_stable_and_covers_every_input():
    g = graph()
    base = job_id("d" * 64, "a chair", 1, "", g)
    reordered = dict(reversed(list(graph().items())))
    assert job_id("d" * 64, "a chair", 1, "", reordered) == base  # content, not key order
    assert len(base) == 16 and int(base, 16) >= 0
    changed = graph()
    changed["2"]["inputs"]["levels"] = 9
    others = {
        job_id("e" * 64, "a chair", 1, "", g),
        job_id("d" * 64, "a chair!", 1, "", g),
        job_id("d" * 64, "a chair", 2, "", g),
        job_id("d" * 64, "a chair", None, "", g),
        job_id("d" * 64, "a chair", 1, "x", g),
        job_id("d" * 64, "a chair", 1, "", changed),
    }
    assert base not in others and len(others) == 6


def test_upload_and_output_names(tmp_path):
    assert upload_name(tmp_path / "my chair (v2).OBJ", "abcdef0123") == "my_chair_v2_abcdef01.obj"
    assert output_names("chair_01234567", ["7", "9", "9"]) == [
        "chair_01234567.glb",
        "chair_01234567_9.glb",
        "chair_01234567_9_2.glb",
    ]


# -- server texts ---------------------------------------------------------------------------------


def test_comfy_error_texts():
    node_errors = {
        "6": {
            "errors": [{"message": "Value 256 smaller than min of 512", "details": "resolution"}],
            "class_type": "FlashTexBakeUV",
        }
    }
    text = format_prompt_error({"message": "Prompt outputs failed validation", "details": ""}, node_errors)
    assert text == (
        "Prompt outputs failed validation; "
        "node 6 (FlashTexBakeUV): Value 256 smaller than min of 512 [resolution]"
    )
    failure = {"node_id": "1", "node_type": "FlashTexLoadMesh", "exception_message": "bad mesh\n"}
    assert (
        format_execution_error({**failure, "exception_type": "ValueError"})
        == "node 1 (FlashTexLoadMesh): bad mesh"
    )
    assert format_execution_error({**failure, "exception_type": "KeyError"}).endswith("KeyError: bad mesh")
    entry = {
        "outputs": {"10": {"3d": [{"filename": "b.glb"}]}, "2": {"3d": [{"filename": "a.glb"}]}, "3": {}}
    }
    assert [n for n, _ in output_files(entry)] == ["2", "10"]


def test_model_check_reports_every_missing_file_with_folder_and_source():
    info = {
        "CheckpointLoaderSimple": {"input": {"required": {"ckpt_name": [["other.safetensors"], {}]}}},
        "ControlNetLoader": {"input": {"required": {"control_net_name": [[]]}}},
        "VAELoader": {"input": {"required": {"vae_name": [["pixel_space"]]}}},
        "FlashTexLoadMesh": {
            "input": {
                "required": {
                    "mesh_file": ["COMBO", {"options": []}],
                    "up_axis": ["COMBO", {"options": ["+Y", "+Z"]}],
                }
            }
        },
    }
    g = {
        "1": {
            "class_type": "CheckpointLoaderSimple",
            "inputs": {"ckpt_name": "v1-5-pruned-emaonly.safetensors"},
        },
        "2": {
            "class_type": "ControlNetLoader",
            "inputs": {"control_net_name": "flashtex/LightControlNet.safetensors"},
        },
        "3": {"class_type": "VAELoader", "inputs": {"vae_name": "taesd"}},
        "4": {"class_type": "FlashTexLoadMesh", "inputs": {"mesh_file": "x.glb", "up_axis": "+Q"}},
        "5": {"class_type": "NoSuchNode", "inputs": {}},
        "6": {"class_type": "ControlNetLoader", "inputs": {"control_net_name": "mine.safetensors"}},
    }
    problems = check_workflow(g, info, skip={("FlashTexLoadMesh", "mesh_file")})
    assert {(p.node_id, p.kind, p.folder) for p in problems} == {
        ("1", "model", "checkpoints"),
        ("2", "model", "controlnet"),
        ("3", "model", "vae_approx"),
        ("4", "choice", None),
        ("5", "node", None),
        ("6", "model", "controlnet"),
    }
    text = format_problems(problems, "http://127.0.0.1:8188")
    assert "lacks 4 model files" in text
    assert (
        "v1-5-pruned-emaonly.safetensors (node 1 CheckpointLoaderSimple.ckpt_name): "
        "put it in ComfyUI/models/checkpoints/" in text
    )
    assert (
        "https://huggingface.co/stable-diffusion-v1-5/stable-diffusion-v1-5/resolve/main/v1-5-pruned-emaonly.safetensors"
        in text
    )
    assert "kangled/lightcontrolnet" in text and "saved as lightcontrolnet.safetensors" in text
    assert "taesd_encoder.pth" in text and "taesd_decoder.pth" in text and "models/vae_approx/" in text
    assert (
        "mine.safetensors (node 6 ControlNetLoader.control_net_name): put it in ComfyUI/models/controlnet/"
        in text
    )
    assert "'+Q' is not one of the server's options" in text
    assert "NoSuchNode, which ComfyUI at http://127.0.0.1:8188 does not have" in text
    assert normalise_input("x", ["INT", {"min": 0}]).choices is None
    assert all(entry.repo and entry.files and entry.folder for entry in MODEL_FILES.values())


def test_cli_seed_stays_within_the_nodes_range():
    import argparse

    from flashtex.client.cli import seed as _seed
    from flashtex.client.jobs import MAX_SEED

    assert MAX_SEED == 2**31 - 1 and _seed(str(MAX_SEED)) == MAX_SEED
    for bad in ("-1", str(MAX_SEED + 1)):
        with pytest.raises(argparse.ArgumentTypeError, match="0..2147483647"):
            _seed(bad)


def test_queue_ray_without_ray_says_how_to_install_it(tmp_path, monkeypatch, capsys):
    import sys

    from flashtex.cli import main

    (tmp_path / "m.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    (tmp_path / "jobs.csv").write_text("mesh,prompt\nm.obj,x\n")
    (tmp_path / "wf.json").write_text(json.dumps(graph()))
    monkeypatch.setitem(sys.modules, "ray", None)  # what `import ray` does where it is not installed
    rc = main(["queue", str(tmp_path / "jobs.csv"), "--workflow", str(tmp_path / "wf.json"),
               "--out", str(tmp_path / "out"), "--ray"])  # fmt: skip
    err = capsys.readouterr().err
    assert rc == 2 and "python -m pip install 'ray>=2.40'" in err, err


def test_ray_options_need_ray(tmp_path, capsys):
    from flashtex.cli import main

    rc = main(["queue", "jobs.csv", "--workflow", "wf.json", "--out", str(tmp_path), "--workers", "2"])
    assert rc == 2 and "--workers is an option of --ray" in capsys.readouterr().err
