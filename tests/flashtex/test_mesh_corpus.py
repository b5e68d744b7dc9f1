"""load_mesh on files as other tools write them (tests/mesh_corpus.py): the right surface or the reason."""

from __future__ import annotations

import importlib.util
import re

import numpy as np
import pytest
import trimesh
from mesh_corpus import (
    CORPUS,
    QUADRANTS,
    STAR_HOLE_AREA,
    STAR_PRISM_AREA,
    STAR_WASHER_AREA,
    box,
    star,
    star_hole,
    triangle_area,
    write_mirrored_no_normals,
    write_obj_star,
)

from flashtex.mesh.asset_zip import unpack_asset_zip
from flashtex.mesh.load import load_mesh
from flashtex.mesh.polygons import ear_clip, polygon_normal, triangulate_polygons
from flashtex.mesh.triangle_mesh import Mesh, MeshError


def world_area(mesh: Mesh) -> float:
    scale = float(np.cbrt(abs(np.linalg.det(mesh.to_world[:3, :3]))))
    return triangle_area(mesh.v_pos, mesh.t_pos_idx) * scale**2


def _present(entry) -> bool:
    return entry.needs is None or importlib.util.find_spec(entry.needs) is not None


@pytest.fixture(scope="module")
def corpus_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("corpus")
    for entry in CORPUS:
        if _present(entry):
            entry.write(d)
    return d


def corpus_mesh(path):
    """The mesh file of a corpus entry: itself, or for an asset zip the mesh it unpacks to."""
    if path.suffix != ".zip":
        return path
    root = path.parent / "unpacked"
    root.mkdir(exist_ok=True)
    return root / unpack_asset_zip(path, root).mesh


@pytest.mark.parametrize("entry", [c for c in CORPUS if c.area is not None], ids=lambda c: c.name)
def test_valid_files_give_their_true_area(corpus_dir, entry):
    if not _present(entry):
        pytest.skip(f"{entry.needs} is not installed")
    mesh = load_mesh(corpus_mesh(corpus_dir / entry.name))
    assert world_area(mesh) == pytest.approx(entry.area, rel=0.005)


def face_colours(uv: np.ndarray, faces: np.ndarray, image: np.ndarray) -> np.ndarray:
    """(F, C) the image's texel at each face's UV centroid (glTF UVs, repeating)."""
    c = uv[faces].mean(1) % 1.0
    h, w = image.shape[:2]
    return image[(c[:, 1] * h).astype(int).clip(0, h - 1), (c[:, 0] * w).astype(int).clip(0, w - 1)]


@pytest.mark.parametrize("entry", [c for c in CORPUS if c.colour is not None], ids=lambda c: c.name)
def test_textured_files_map_their_base_colour_through_the_uvs_it_reads(corpus_dir, entry):
    mesh = load_mesh(corpus_dir / entry.name)
    seen = face_colours(mesh.v_uv, mesh.t_pos_idx, mesh.texture)
    np.testing.assert_allclose(seen, np.broadcast_to(np.array(QUADRANTS[entry.colour]) / 255, seen.shape))
    assert ("TEXCOORD_1" in mesh.uv_source) == ("texcoord_1" in entry.name), mesh.uv_source
    assert ("KHR_texture_transform applied" in mesh.uv_source) == ("transform" in entry.name)


def test_only_some_parts_with_uvs_unwrap_the_whole_mesh_and_say_so(corpus_dir):
    mesh = load_mesh(corpus_dir / "partial_uvs.glb")
    assert mesh.v_uv is None
    assert mesh.uv_source.startswith("none kept: 1 of 2 parts have UVs"), mesh.uv_source


@pytest.mark.parametrize("entry", [c for c in CORPUS if c.error is not None], ids=lambda c: c.name)
def test_broken_files_are_refused_with_their_cause(corpus_dir, entry):
    if not _present(entry):
        pytest.skip(f"{entry.needs} is not installed")
    with pytest.raises(MeshError) as caught:
        load_mesh(corpus_dir / entry.name)
    text = str(caught.value)
    assert re.search(entry.error, text), text
    assert entry.name in text
    # Never Python's own words.
    assert "object has no attribute" not in text and "out of bounds for axis" not in text


def test_the_area_check_catches_a_fan_cut(tmp_path):
    # The defect the corpus guards against: trimesh's own OBJ reader fans the 66-gon caps.
    fanned = trimesh.load(write_obj_star(tmp_path), process=False)
    assert abs(fanned.area / STAR_PRISM_AREA - 1) > 0.05
    assert world_area(load_mesh(tmp_path / "star_prism.obj")) == pytest.approx(STAR_PRISM_AREA, rel=1e-6)


def test_a_draco_file_without_its_decoder_names_the_extension(corpus_dir, monkeypatch):
    if not (corpus_dir / "draco.glb").exists():
        pytest.skip("DracoPy is not installed")
    import sys

    monkeypatch.setitem(sys.modules, "DracoPy", None)  # import DracoPy now raises ImportError
    with pytest.raises(
        MeshError, match="KHR_draco_mesh_compression; install DracoPy .* re-export it from Blender"
    ):
        load_mesh(corpus_dir / "draco.glb")


def test_a_meshopt_file_without_its_decoder_names_the_extension(corpus_dir, monkeypatch):
    if not (corpus_dir / "meshopt.glb").exists():
        pytest.skip("meshopt is not installed")
    import sys

    monkeypatch.setitem(sys.modules, "meshopt", None)
    with pytest.raises(MeshError, match="EXT_meshopt_compression; install the meshopt package"):
        load_mesh(corpus_dir / "meshopt.glb")


def _world(mesh: Mesh) -> np.ndarray:
    return mesh.v_pos @ mesh.to_world[:3, :3].T + mesh.to_world[:3, 3]


def _outward(mesh: Mesh, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per vertex and per face of one box part: the dot of the normal with the way out."""
    centre = mesh.v_pos[mask].mean(0)
    vertex = np.einsum("vc,vc->v", mesh.v_nrm[mask], mesh.v_pos[mask] - centre)
    faces = mesh.t_pos_idx[mask[mesh.t_pos_idx].all(1)]
    t = mesh.v_pos[faces]
    geometric = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    face = np.einsum("fc,fc->f", geometric, t.mean(1) - centre)
    return vertex, face


# Where each box part sits in the file (the instanced file's root turns them 45 degrees about y).
_TURN = trimesh.transformations.rotation_matrix(np.pi / 4, [0, 1, 0])[:3, :3]
PART_CENTRES = {
    "mirrored_no_normals.glb": np.array([[2.0, 0, 0], [-2, 0, 0]]),
    "mirrored_instanced.gltf": np.array([[3.0, 0, 0], [-3, 0, 0], [0, 3, 0]]) @ _TURN.T,
}


@pytest.mark.parametrize("name", list(PART_CENTRES))
def test_mirrored_parts_face_out_like_the_unmirrored_one(corpus_dir, name):
    mesh = load_mesh(corpus_dir / name)
    assert mesh.v_nrm is not None
    centres = PART_CENTRES[name]
    part = np.linalg.norm(_world(mesh)[:, None] - centres[None], axis=2).argmin(1)
    for k in range(len(centres)):
        vertex, face = _outward(mesh, part == k)
        assert (vertex > 0).all() and (face > 0).all(), k


def test_a_mirrored_part_shades_as_the_mirror_image(tmp_path):
    mesh = load_mesh(write_mirrored_no_normals(tmp_path))
    right, left = mesh.v_pos[:, 0] > 0, mesh.v_pos[:, 0] < 0
    flip = np.array([-1.0, 1.0, 1.0])
    # Each left vertex's normal is the mirror of the right vertex at the mirrored position.
    for i in np.flatnonzero(left):
        candidates = np.flatnonzero(right & (np.abs(mesh.v_pos - mesh.v_pos[i] * flip).max(1) < 1e-5))
        mirrored = mesh.v_nrm[i] * flip
        assert any(np.allclose(mesh.v_nrm[j], mirrored, atol=1e-5) for j in candidates), i


def test_quantized_attributes_are_dequantized(corpus_dir):
    mesh = load_mesh(corpus_dir / "quantized.glb")
    v, _, uv, _ = box()
    world = mesh.v_pos @ mesh.to_world[:3, :3].T + mesh.to_world[:3, 3]
    for p in v:  # every box corner is there, within the quantization step
        assert np.abs(world - p).max(1).min() < 1 / 8192
    assert np.allclose(np.linalg.norm(mesh.v_nrm, axis=1), 1, atol=1e-5)
    assert all(np.abs(mesh.v_uv - t).max(1).min() < 2 / 65535 for t in uv)


def test_the_first_uv_set_is_the_one_kept(corpus_dir):
    mesh = load_mesh(corpus_dir / "two_uv_sets.glb")
    _, _, uv, _ = box()
    assert mesh.v_uv is not None
    assert all(np.abs(mesh.v_uv - t).max(1).min() < 1e-6 for t in uv)


def test_strips_and_fans_keep_one_winding(corpus_dir):
    for name in ("strip.glb", "fan.glb"):
        mesh = load_mesh(corpus_dir / name)
        t = mesh.v_pos[mesh.t_pos_idx]
        z = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])[:, 2]
        assert (z > 0).all() or (z < 0).all(), name


def test_big_files_keep_32_bit_indices(corpus_dir):
    mesh = load_mesh(corpus_dir / "big_indices.glb")
    assert mesh.num_vertices == 90_000 and mesh.t_pos_idx.max() > 65_535


def test_ascii_ply_polygons_are_ear_clipped(tmp_path):
    xy = star()
    lines = ["ply", "format ascii 1.0", f"element vertex {len(xy)}", "property float x", "property float y"]
    lines += ["property float z", "element face 1", "property list uchar int vertex_indices", "end_header"]
    lines += [f"{x} {y} 0" for x, y in xy] + [f"{len(xy)} " + " ".join(map(str, range(len(xy))))]
    (tmp_path / "cap.ply").write_text("\n".join(lines) + "\n")
    expected = 0.5 * np.linalg.norm(polygon_normal(np.c_[xy, np.zeros(len(xy))]))
    assert world_area(load_mesh(tmp_path / "cap.ply")) == pytest.approx(expected, rel=1e-6)


@pytest.mark.parametrize("seed", range(5))
def test_ear_clipping_covers_random_star_polygons_exactly(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(5, 80))
    t = np.sort(rng.uniform(0, 2 * np.pi, n))
    r = rng.uniform(0.2, 1.0, n)
    p = np.c_[r * np.cos(t), r * np.sin(t), np.zeros(n)]
    rotation = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    p = p @ rotation.T
    tri = ear_clip(p)
    assert tri.shape == (n - 2, 3)
    normal = polygon_normal(p)
    area = triangle_area(p, tri)
    assert area == pytest.approx(0.5 * np.linalg.norm(normal), rel=1e-9)
    q = p[tri]
    assert (np.cross(q[:, 1] - q[:, 0], q[:, 2] - q[:, 0]) @ normal > -1e-12).all()  # the polygon's winding


@pytest.mark.parametrize(
    ("name", "area"),
    [
        ("star_hole.obj", STAR_HOLE_AREA),
        ("star_hole.ply", STAR_HOLE_AREA),
        ("star_washer.obj", STAR_WASHER_AREA),
    ],
)
def test_bridge_polygons_cover_the_face_minus_its_hole(corpus_dir, name, area):
    # Dropping the repeated corners left 1.7 % of the cap uncovered (0.14 % of the washer).
    assert world_area(load_mesh(corpus_dir / name)) == pytest.approx(area, rel=2e-5)


@pytest.mark.parametrize("start", [0, 1, 5, 40, 70])
def test_a_bridge_polygon_is_clipped_from_any_first_corner_and_in_any_plane(start):
    v, face, area = star_hole()
    face = face[start:] + face[:start]
    rotation = np.linalg.qr(np.random.default_rng(start).normal(size=(3, 3)))[0]
    p = v @ rotation.T
    tri = triangulate_polygons(p, [face])
    assert len(tri) == len(face) - 2
    assert triangle_area(p, tri) == pytest.approx(area, rel=1e-9)
    normal = polygon_normal(p[face])
    q = p[tri]
    assert (np.cross(q[:, 1] - q[:, 0], q[:, 2] - q[:, 0]) @ normal > -1e-12).all()


def test_repeats_that_bound_no_area_fall_back_to_the_distinct_corners():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], float)
    assert triangulate_polygons(v, [[0, 1, 0, 2]]).tolist() == [[0, 1, 2]]
    assert triangulate_polygons(v, [[0, 1, 3, 2, 0]]).shape == (2, 3)  # closing corner: a quad
    assert triangulate_polygons(v, [[0, 1, 3, 2, 0, 1, 3, 2]]).shape == (2, 3)  # the loop twice


@pytest.mark.parametrize("reflex", range(4))
def test_a_concave_quad_is_cut_from_its_reflex_corner(reflex):
    dart = np.array([[0, 0, 0], [1, 2, 0], [0, 1, 0], [-1, 2, 0]], float)  # corner 2 is reflex
    order = [(k + 2 - reflex) % 4 for k in range(4)]  # put the reflex corner at position `reflex`
    tri = triangulate_polygons(dart[order], [[0, 1, 2, 3]])
    assert triangle_area(dart[order], tri) == pytest.approx(1.0)


def _gltf_with_bin(glb, folder):
    """A GLB rewritten as .gltf + .bin, so its JSON can be edited."""
    import json
    import struct

    data = glb.read_bytes()
    length = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20 : 20 + length])
    (folder / f"{glb.stem}.bin").write_bytes(data[20 + length + 8 :])
    doc["buffers"] = [{"byteLength": len(data) - 28 - length, "uri": f"{glb.stem}.bin"}]
    return doc


def test_damaged_gltf_json_is_only_ever_refused_in_words(tmp_path):
    # Random edits of valid files' JSON (wrong types, bad indices, huge counts, deleted keys):
    # each loads or is refused with a MeshError of its own words, never a Python error, a
    # trimesh error wrapped, or a crash (an unchecked byteStride once read outside the buffer).
    import copy
    import json
    import random

    from mesh_corpus import write_draco, write_gpu_instancing, write_mirrored_instanced, write_quantized
    from meshes import write_painted_box

    bases = [_gltf_with_bin(write_painted_box(tmp_path / "painted.glb"), tmp_path)]
    for write in (write_quantized, write_gpu_instancing, write_draco):
        if write is write_draco and importlib.util.find_spec("DracoPy") is None:
            continue
        bases.append(_gltf_with_bin(write(tmp_path), tmp_path))
    bases.append(json.loads(write_mirrored_instanced(tmp_path).read_text()))
    values = ["x", -1, 10**12, None, [], {}, 1.5, True, [1, 2], {"a": 1}, 0, 2**31]

    def paths(o, pre=()):
        items = o.items() if isinstance(o, dict) else enumerate(o) if isinstance(o, list) else ()
        for k, v in items:
            yield (*pre, k)
            yield from paths(v, (*pre, k))

    rng = random.Random(0)
    target, outcomes = tmp_path / "edited.gltf", {"loaded": 0, "refused": 0}
    for base in bases:
        where = list(paths(base))
        for _ in range(80):
            doc = copy.deepcopy(base)
            for _ in range(rng.randint(1, 2)):
                *parents, key = rng.choice(where)
                holder = doc
                try:
                    for k in parents:
                        holder = holder[k]
                    if isinstance(holder, dict) and rng.random() < 0.15:
                        del holder[key]
                    else:
                        holder[key] = copy.deepcopy(rng.choice(values))
                except (KeyError, IndexError, TypeError):  # an earlier edit removed the path
                    pass
            target.write_text(json.dumps(doc))
            try:
                load_mesh(target)
                outcomes["loaded"] += 1
            except MeshError as exc:
                assert "could not read" not in str(exc), str(exc)
                outcomes["refused"] += 1
    assert outcomes["loaded"] > 20 and outcomes["refused"] > 100, outcomes


@pytest.mark.parametrize("extra", ["colour", "uv"])
def test_binary_ply_with_mixed_polygons_keeps_colours_or_uvs(tmp_path, extra):
    import struct

    # A concave pentagon and a pentagon in one big-endian binary PLY: trimesh alone cannot read it.
    v = np.array(
        [[0, 0, 0], [2, 0, 0], [2, 2, 0], [1, 1, 0], [0, 2, 0], [3, 0, 0], [4, 0, 0], [4, 1, 0]], float
    )
    faces = [[0, 1, 2, 3, 4], [1, 5, 6, 7, 2]]
    props, fmt = ("uchar red", "uchar green", "uchar blue"), ">dddBBB"
    if extra == "uv":
        props, fmt = ("float s", "float t"), ">dddff"
    head = f"ply\nformat binary_big_endian 1.0\nelement vertex {len(v)}\n"
    head += "".join(f"property {t}\n" for t in ("double x", "double y", "double z", *props))
    head += f"element face {len(faces)}\nproperty list uchar uint vertex_indices\nend_header\n"
    more = (255, 0, 0) if extra == "colour" else ()
    body = b"".join(struct.pack(fmt, *p, *(more or (p[0] / 4, p[1] / 2))) for p in v)
    body += b"".join(struct.pack(">B", len(f)) + struct.pack(f">{len(f)}I", *f) for f in faces)
    (tmp_path / "mixed.ply").write_bytes(head.encode() + body)
    mesh = load_mesh(tmp_path / "mixed.ply")
    assert world_area(mesh) == pytest.approx(3.0 + 3.0)  # the notched square 3, the pentagon 3
    if extra == "colour":
        assert mesh.v_color is not None and np.allclose(mesh.v_color, [1, 0, 0], atol=1e-3)
    else:
        assert mesh.v_uv is not None and mesh.v_uv.min() >= 0 and mesh.v_uv.max() <= 1
