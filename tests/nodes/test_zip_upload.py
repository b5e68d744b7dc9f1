"""Asset zips through a real server: POST /flashtex/upload_zip as the upload button sends them, the
mesh inside through LoadMesh, hostile zips refused in the pack's words with nothing written, a
batch of zips through ``flashtex queue`` and its cleanup."""

from __future__ import annotations

import hashlib
import json
import re

import pytest
import requests
import trimesh
from graphs import mesh_to_glb, model_free_workflow
from hostile_zips import HOSTILE_ZIPS, snapshot
from mesh_corpus import BOX_AREA, triangle_area, write_gltf_zip

from flashtex.cli import main


def test_a_zip_unpacks_on_the_server_and_its_mesh_runs(comfy, tmp_path):
    archive = write_gltf_zip(tmp_path, "sketchfab_chair.zip")
    folder = f"sketchfab_chair_{hashlib.sha256(archive.read_bytes()).hexdigest()[:8]}"
    assert not (comfy.input_dir / "3d" / folder).exists()
    reply = comfy.upload_zip(archive)
    assert reply.status_code == 200, reply.text
    body = reply.json()
    assert body == {
        "name": f"3d/{folder}/chair/scene.gltf",
        "meshes": [f"3d/{folder}/chair/scene.gltf"],
        "files": 3,
    }
    info = requests.get(comfy.url + "/object_info/FlashTexLoadMesh", timeout=30).json()
    assert body["name"] in info["FlashTexLoadMesh"]["input"]["required"]["mesh_file"][1]["options"]
    result = comfy.run(mesh_to_glb(body["name"], "flashtex/zip_upload"))
    assert result.ok, result.error_text()
    scene = trimesh.load(comfy.saved_glb(result, "4"), force="scene", process=False)
    assert sum(triangle_area(g.vertices, g.faces) for g in scene.dump()) == pytest.approx(BOX_AREA, rel=0.005)
    assert comfy.upload_zip(archive).json() == body  # the same download again: the same folder


@pytest.mark.parametrize("case", ["escape", "link", "bomb", "lying header", "no mesh", "not a zip"])
def test_hostile_zips_are_refused_and_nothing_is_written(comfy, tmp_path, case):
    write, message = HOSTILE_ZIPS[case]
    archive = write(tmp_path / "asset.zip")
    before, around = snapshot(comfy.input_dir), snapshot(comfy.base)
    reply = comfy.upload_zip(archive)
    assert reply.status_code == 400, reply.text
    error = reply.json()["error"]
    assert error.startswith("FlashTex upload: 'asset.zip' cannot be unpacked: "), error
    assert re.search(message, error), error
    assert snapshot(comfy.input_dir) == before and snapshot(comfy.base) == around
    assert comfy.alive()


def test_the_route_refuses_a_request_without_a_zip(comfy, tmp_path):
    (tmp_path / "chair.glb").write_bytes(b"glTF")
    for files in ({"other": ("x.zip", b"PK")}, {"file": ("chair.glb", b"glTF")}):
        reply = requests.post(comfy.url + "/flashtex/upload_zip", files=files, timeout=30)
        assert reply.status_code == 400 and reply.json()["error"].startswith("FlashTex upload: "), reply.text


def test_a_batch_of_zips_queues_and_cleans_up_its_folders(comfy, tmp_path, capsys):
    jobs = tmp_path / "jobs.csv"
    write_gltf_zip(tmp_path, "chair.zip")
    jobs.write_text("mesh,seed\nchair.zip,5\n")
    (tmp_path / "workflow.json").write_text(json.dumps(model_free_workflow(), indent=1))
    mine = comfy.input_dir / "3d" / "not_from_a_zip"
    mine.mkdir(parents=True, exist_ok=True)
    (mine / "keep.obj").write_text("v 0 0 0\n")
    args = ["queue", str(jobs), "--workflow", str(tmp_path / "workflow.json"), "--server", comfy.url]
    assert main([*args, "--out", str(tmp_path / "out"), "--cleanup"]) == 0, capsys.readouterr().err
    manifest = json.loads((tmp_path / "out" / "manifest.json").read_text())
    (record,) = manifest["jobs"].values()
    folder = next(f for f in record["server_files"] if f.startswith("input:"))
    assert folder.startswith("input:3d/chair_") and folder.endswith("/"), record["server_files"]
    assert not (comfy.input_dir / folder[len("input:") :]).exists()
    assert len(list((tmp_path / "out").glob("*.glb"))) == 1
    refused = requests.post(
        comfy.url + "/flashtex/cleanup",
        json={"files": ["input:3d/not_from_a_zip/", "input:3d/../"]},
        timeout=30,
    ).json()
    assert refused["refused"] == ["input:3d/not_from_a_zip/", "input:3d/../"]
    assert (mine / "keep.obj").is_file()
