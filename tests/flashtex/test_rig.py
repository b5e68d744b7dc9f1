"""Camera rigs out and in (flashtex.render.rig, flashtex.render.view_kit, flashtex.render.reference_sheet)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch
import trimesh
from gltf_check import assert_valid
from meshes import write_glb_with_normals
from rigs import TO_WORLD, odd_cameras

from flashtex.cli import main
from flashtex.light.builtin import default_light
from flashtex.mesh.load import load_mesh
from flashtex.render.cameras import canonical_cameras, jittered, orbit_cameras, orbited
from flashtex.render.gbuffer import RenderMesh, surface
from flashtex.render.reference_sheet import fit_cameras, reference_views, views_from_sheet
from flashtex.render.rig import RigError, cameras_from_rig, check_views_fit, read_rig, rig_from_cameras
from flashtex.render.sheet import combine_grid
from flashtex.render.view_kit import write_view_kit


def test_a_rig_in_the_file_frame_sees_the_file_as_the_cameras_see_the_normalised_mesh():
    cams = odd_cameras()
    rig = rig_from_cameras(cams, TO_WORLD, 256)
    points = torch.rand(50, 3) * 2 - 1
    xy, depth = cams.project(points, 256, 256)
    file_points = points.double().numpy() @ TO_WORLD[:3, :3].T + TO_WORLD[:3, 3]
    for i, cam in enumerate(rig):
        assert np.allclose(cam.camera_to_world[:3, :3] @ cam.camera_to_world[:3, :3].T, np.eye(3), atol=1e-9)
        local = (np.linalg.inv(cam.camera_to_world) @ np.c_[file_points, np.ones(50)].T).T[:, :3]
        f = 0.5 * 256 / math.tan(math.radians(cam.yfov_deg) / 2)
        pixel = np.stack([128 + f * local[:, 0] / -local[:, 2], 128 - f * local[:, 1] / -local[:, 2]], -1)
        assert np.allclose(pixel, xy[i].numpy(), atol=1e-3)  # the same pixels, in the file's frame
        assert np.allclose(-local[:, 2], 3.0 * depth[i].numpy(), rtol=1e-5)  # depths in file units
    back = cameras_from_rig(rig, TO_WORLD)
    assert torch.allclose(back.world_to_cam, cams.world_to_cam, atol=1e-5)
    assert torch.allclose(back.eye, cams.eye, atol=1e-5) and torch.equal(back.fov_deg, cams.fov_deg)
    assert torch.allclose(back.azimuth_deg, cams.azimuth_deg, atol=1e-4)


def test_the_kit_writes_a_valid_rig_glb_and_cameras_json_that_read_back_as_the_cameras(tmp_path):
    source = write_glb_with_normals(
        trimesh.creation.icosphere(subdivisions=2), tmp_path / "ball.glb", TO_WORLD
    )
    mesh = load_mesh(source)
    cams = odd_cameras()
    kit = write_view_kit(mesh, cams, tmp_path / "kit", default_light(), 64)
    assert_valid(tmp_path / "kit" / "rig.glb")
    names = sorted(p.name for p in (tmp_path / "kit").iterdir())
    for expected in ("rig.glb", "cameras.json", "light_sheet.png", "depth_sheet.png", "normal_sheet.png",
                     "template_sheet.png", "view_2_normal.png", "README.txt"):  # fmt: skip
        assert expected in names
    for path in (kit.rig, kit.cameras):
        rig = read_rig(path)
        assert [c.name for c in rig] == ["view_0", "view_1", "view_2"]
        back = cameras_from_rig(rig, mesh.to_world)
        assert torch.allclose(back.world_to_cam, cams.world_to_cam, atol=1e-4), path
        assert torch.allclose(back.fov_deg, cams.fov_deg, atol=1e-4)
    # The rig's mesh is where the file has it.
    original = trimesh.load(source, force="mesh")
    rig_mesh = trimesh.load(kit.rig, force="mesh")
    assert np.allclose(rig_mesh.bounds, original.bounds, atol=1e-4)
    doc = json.loads((tmp_path / "kit" / "cameras.json").read_text())
    assert doc["cameras"][0]["width"] == 64 and doc["format"] == "flashtex-cameras"
    # The template is grey where each view sees the mesh, transparent elsewhere.
    from flashtex.render.reference_sheet import load_sheet

    template = load_sheet(kit.sheets["template"])
    views, masks = views_from_sheet(template, 1, 3)
    seen = surface(RenderMesh.from_mesh(mesh), cams, 64, 64).mask
    assert torch.equal(masks > 0.5, seen)


def _gltf(nodes: list, cameras: list, roots: list) -> bytes:
    return json.dumps({"asset": {"version": "2.0"}, "scenes": [{"nodes": roots}], "nodes": nodes,
                       "cameras": cameras}).encode()  # fmt: skip


def test_a_blender_style_rig_reads_through_its_node_tree_in_name_order(tmp_path):
    persp = {
        "type": "perspective",
        "perspective": {"yfov": math.radians(35.0), "aspectRatio": 1.0, "znear": 0.1},
    }
    s = math.sqrt(0.5)
    nodes = [
        {
            "name": "Rig",
            "scale": [2, 2, 2],
            "rotation": [0, s, 0, s],
            "children": [1, 2, 3],
        },  # turned 90 about +Y
        {"name": "Camera.010", "camera": 0, "translation": [0, 0, 1]},
        {"name": "Camera", "camera": 0, "matrix": [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 1, 3, 1]},
        {"name": "Camera.002", "camera": 0, "translation": [1, 0, 0]},
    ]
    path = tmp_path / "blender.gltf"
    path.write_bytes(_gltf(nodes, [persp], [0]))
    rig = read_rig(path)
    assert [c.name for c in rig] == ["Camera", "Camera.002", "Camera.010"]
    # The parent's scale moves the cameras but leaves their rotation rigid.
    assert np.allclose(rig[2].camera_to_world[:3, 3], [2, 0, 0], atol=1e-9)
    assert np.allclose(rig[0].camera_to_world[:3, 3], [6, 2, 0], atol=1e-9)
    r = rig[1].camera_to_world[:3, :3]
    assert np.allclose(r @ r.T, np.eye(3), atol=1e-9) and np.allclose(r[:, 2], [1, 0, 0], atol=1e-9)
    assert rig[0].yfov_deg == pytest.approx(35.0)

    ortho = {"type": "orthographic", "orthographic": {"xmag": 1, "ymag": 1, "zfar": 10, "znear": 0.1}}
    path.write_bytes(_gltf([{"name": "Top", "camera": 0}], [ortho], [0]))
    with pytest.raises(RigError, match="'Top' is orthographic"):
        read_rig(path)
    path.write_bytes(_gltf([{"name": "Empty"}], [], [0]))
    with pytest.raises(RigError, match="has no cameras"):
        read_rig(path)
    bad = tmp_path / "cameras.json"
    bad.write_text(json.dumps({"cameras": [{"camera_to_world": [[1, 0, 0]], "yfov_deg": 30}]}))
    with pytest.raises(RigError, match="4 x 4"):
        read_rig(bad)
    bad.write_text("{not json")
    with pytest.raises(RigError, match="not JSON"):
        read_rig(bad)


def test_views_that_do_not_fit_their_rig_are_refused_with_the_numbers():
    rig = rig_from_cameras(canonical_cameras(), np.eye(4), 512)
    check_views_fit(rig, 4, 256, 256)  # a uniformly smaller render of the same cameras is fine
    with pytest.raises(RigError, match="3 views for the 4 cameras"):
        check_views_fit(rig, 3, 512, 512)
    with pytest.raises(RigError, match="the views are 640 x 512; the pack trains on square views"):
        check_views_fit(rig, 4, 512, 640)
    wide = rig_from_cameras(canonical_cameras(), np.eye(4), 640, 512)
    with pytest.raises(RigError, match=r"aspect 1.250 but the views are 512 x 512"):
        check_views_fit(wide, 4, 512, 512)
    with pytest.raises(ValueError, match="hold 6 views but there are 4 cameras"):
        fit_cameras((6, 64, 64))
    with pytest.raises(ValueError, match="connect the mesh"):
        fit_cameras((4, 64, 64), rig)


def test_a_sheet_cuts_into_views_with_their_alpha_as_masks():
    tiles = torch.rand(4, 8, 8, 4)
    tiles[..., 3] = (torch.arange(4) / 3.0)[:, None, None]
    views, masks, cams = reference_views(combine_grid(tiles, 2, 2)[0].numpy(), 2, 2)
    assert torch.equal(views, tiles[..., :3]) and torch.equal(masks, tiles[..., 3]) and len(cams) == 4
    views, masks = views_from_sheet(np.ones((8, 16, 3), np.float32), 1, 2)
    assert views.shape == (2, 8, 8, 3) and bool((masks == 1).all())
    with pytest.raises(ValueError, match="alpha is 0 everywhere"):
        reference_views(np.zeros((16, 16, 4), np.float32), 2, 2)


def test_orbit_jitter_carries_any_camera_rigidly_and_a_look_at_camera_to_its_new_angles():
    cams = orbit_cameras([0.0, 30.0, -75.0], [0.0, 15.0, -20.0], [5.0, 4.0, 3.0], 30.0)
    moved = orbited(cams, torch.tensor([3.0, -2.0, 5.0]), torch.tensor([1.0, 2.0, -3.0]))
    expected = orbit_cameras([3.0, 28.0, -70.0], [1.0, 17.0, -23.0], [5.0, 4.0, 3.0], 30.0)
    assert torch.allclose(moved.world_to_cam, expected.world_to_cam, atol=1e-5)
    odd = odd_cameras()
    points = torch.rand(20, 3)
    turned = orbited(odd, torch.full((3,), 40.0), torch.zeros(3))
    turn = torch.tensor([[math.cos(math.radians(40)), 0, math.sin(math.radians(40))], [0, 1.0, 0],
                         [-math.sin(math.radians(40)), 0, math.cos(math.radians(40))]])  # fmt: skip
    # A camera turned with the object sees the turned object as it saw the object: aim and roll kept.
    a, _ = odd.project(points, 64, 64)
    b, _ = turned.project(points @ turn.T, 64, 64)
    assert torch.allclose(a, b, atol=1e-3)
    g = torch.Generator().manual_seed(0)
    assert not torch.allclose(jittered(odd, 1.0, g).world_to_cam, odd.world_to_cam)


def test_the_views_command_writes_a_kit_and_refuses_bad_views(tmp_path, capsys):
    source = write_glb_with_normals(trimesh.creation.box(), tmp_path / "box.glb")
    out = tmp_path / "kit"
    assert main(["views", str(source), "-o", str(out), "--views", "0,0; 90,10", "--resolution", "64"]) == 0
    rig = read_rig(out / "cameras.json")
    assert len(rig) == 2 and rig[1].width == 64
    assert np.allclose(rig[1].camera_to_world[:3, 3] / np.linalg.norm(rig[1].camera_to_world[:3, 3]),
                       [math.cos(math.radians(10)), math.sin(math.radians(10)), 0.0], atol=1e-5)  # fmt: skip
    assert "wrote 2 views" in capsys.readouterr().out
    assert main(["views", str(source), "-o", str(out), "--views", "0;90"]) == 2
    assert "azimuth,elevation pairs" in capsys.readouterr().err


PERSPECTIVE = {"type": "perspective", "perspective": {"yfov": 0.5}}


@pytest.mark.parametrize(
    ("doc", "message"),
    [
        ({"nodes": [5], "scenes": [{"nodes": [0]}]}, r"expected an object, found an integer at nodes\[0\]"),
        ({"nodes": [{"camera": "a"}]}, r"found a string at nodes\[0\]\.camera"),
        (
            {"nodes": [{"camera": 0, "matrix": [1, 2]}], "cameras": [PERSPECTIVE]},
            r"16 finite numbers.*matrix",
        ),
        ({"nodes": [{"camera": 0, "rotation": "q"}], "cameras": [PERSPECTIVE]}, r"nodes\[0\]\.rotation"),
        ({"nodes": [{"children": ["x"]}]}, r"'x' is not a node index .* at nodes\[0\]\.children\[0\]"),
        ({"nodes": [{"children": [0]}]}, r"node 0 has two parents \(or is its own child\)"),
        ({"nodes": [{"camera": 0}], "cameras": [5]}, r"found an integer at cameras\[0\]"),
        ({"nodes": [{"camera": 3}], "cameras": [PERSPECTIVE]}, r"nodes\[0\]\.camera"),
        ({"nodes": [{"camera": 0}], "cameras": [{"type": "perspective"}]}, r"'perspective' is missing"),
        ({"nodes": [], "scenes": [{"nodes": [4]}]}, r"4 is not a node index at scenes\[0\]\.nodes\[0\]"),
    ],
)
def test_a_malformed_rig_gltf_is_refused_naming_where(tmp_path, doc, message):
    path = tmp_path / "rig.gltf"
    path.write_text(json.dumps(doc))
    with pytest.raises(RigError, match=message) as caught:
        read_rig(path)
    assert str(caught.value).startswith("'rig.gltf' is not a valid glTF 2.0 file: ")


def test_without_scenes_a_camera_under_a_parent_is_read_once(tmp_path):
    path = tmp_path / "rig.gltf"
    parent = {"name": "rig", "translation": [1, 0, 0], "children": [1]}
    path.write_text(
        json.dumps({"nodes": [parent, {"name": "view_0", "camera": 0}], "cameras": [PERSPECTIVE]})
    )
    (camera,) = read_rig(path)
    assert camera.camera_to_world[:3, 3].tolist() == [1.0, 0.0, 0.0]
