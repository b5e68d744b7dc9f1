"""One material a part: the parts of a mesh, the part fit, the field's start and the anchor."""

import numpy as np
import pytest
import torch
import trimesh

from flashtex.light.builtin import studio_environment
from flashtex.light.prefiltered import EnvironmentLight
from flashtex.mesh.parts import connected_labels, face_parts
from flashtex.mesh.triangle_mesh import Mesh
from flashtex.render.cameras import canonical_cameras
from flashtex.render.gbuffer import RenderMesh, render_views, surface
from flashtex.stage2.config import OptimizeConfig, compose_recipe
from flashtex.stage2.context import StepContext
from flashtex.stage2.part_materials import PartAnchorTerm, fit_part_materials, inner_pixels, start_field
from flashtex.stage2.reconstruction import ReconstructionTerm
from flashtex.stage2.train import train_texture
from flashtex.texture.hashgrid import HashGridConfig, HashGridField
from flashtex.texture.ranges import GLTF_RANGES

GOLD = (1.0, 0.766, 0.336)
PAINT = (0.7, 0.12, 0.1)


def split_cube() -> trimesh.Trimesh:
    """A cube whose 6 faces have their own vertices (as a loader splits them at creases)."""
    box = trimesh.creation.box([0.8, 0.8, 0.8])
    corners = box.vertices[box.faces].reshape(-1, 3)
    return trimesh.Trimesh(corners, np.arange(36).reshape(12, 3), process=False)


def two_parts() -> tuple[Mesh, np.ndarray]:
    """A gold ball beside a painted one (its vertices split along a seam, as a loader's UVs split
    them), normalised, and each face's true part (0 gold, 1 paint)."""
    ball = trimesh.creation.icosphere(subdivisions=3, radius=0.45)
    ball.apply_translation([-0.5, 0, 0])
    other = trimesh.creation.icosphere(subdivisions=3, radius=0.45)
    cube = trimesh.Trimesh(other.vertices[other.faces].reshape(-1, 3) + [0.5, 0, 0],
                           np.arange(3 * len(other.faces)).reshape(-1, 3), process=False)  # fmt: skip
    v = np.concatenate([ball.vertices, cube.vertices]).astype(np.float32)
    f = np.concatenate([ball.faces, cube.faces + len(ball.vertices)]).astype(np.int64)
    v = v / np.abs(v).max()
    truth = np.r_[np.zeros(len(ball.faces)), np.ones(len(cube.faces))].astype(np.int64)
    return Mesh(v, f), truth


class TwoMaterials(torch.nn.Module):
    """Gold on x < 0, red paint on x >= 0."""

    def forward(self, p):
        gold = (p[:, :1] < 0).to(p.dtype)
        normal = torch.zeros_like(p)
        normal[:, 2] = 1
        albedo = gold * p.new_tensor(GOLD) + (1 - gold) * p.new_tensor(PAINT)
        return {"albedo": albedo, "roughness": 0.25 + 0.1 * (1 - gold), "metallic": gold, "normal": normal}


def test_connected_labels_of_a_long_path_and_isolated_nodes():
    n = 2000
    path = np.stack([np.arange(n - 1), np.arange(1, n)], 1)[::-1]  # worst order for min-label hooking
    labels = connected_labels(n + 3, path)
    assert labels[:n].tolist() == [0] * n and labels[n:].tolist() == [1, 2, 3]


def test_face_parts_welds_split_vertices_and_keeps_pieces_apart():
    mesh, truth = two_parts()
    assert face_parts(mesh.v_pos, mesh.t_pos_idx).tolist() == truth.tolist()
    cube = split_cube()
    assert face_parts(cube.vertices, cube.faces).tolist() == [0] * 12
    # By vertex index alone each of its triangles is a piece: the weld is what joins them.
    edges = np.concatenate([cube.faces[:, [0, 1]], cube.faces[:, [1, 2]]])
    assert len(set(connected_labels(len(cube.vertices), edges)[cube.faces[:, 0]].tolist())) == 12
    assert face_parts(np.zeros((0, 3)), np.zeros((0, 3), np.int64)).shape == (0,)


@pytest.fixture(scope="module")
def scene():
    mesh, truth = two_parts()
    rm = RenderMesh.from_mesh(mesh)
    light = EnvironmentLight(studio_environment())
    cams = canonical_cameras()
    refs = render_views(rm, TwoMaterials(), cams, light, 128)
    return mesh, rm, torch.from_numpy(truth), light, cams, refs


def part_fit(scene, refs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    mesh, rm, parts, light, cams, _ = scene
    config = compose_recipe("cpu", resolution=128, pixel_fraction=1.0)
    term = ReconstructionTerm.from_config(refs, cams, light, config)
    ctx = StepContext(0, None, rm, config, torch.Generator().manual_seed(0))
    return fit_part_materials(term, ctx, parts, GLTF_RANGES)


@pytest.fixture(scope="module")
def clean_fit(scene):
    return part_fit(scene, scene[-1])


def test_inner_pixels_leaves_out_silhouettes_and_part_borders():
    label = torch.full((1, 6, 7), -1)
    label[0, 1:5, 1:4] = 0
    label[0, 1:5, 4:6] = 1
    inner = inner_pixels(label)[0]
    want = torch.zeros(6, 7, dtype=torch.bool)
    want[2:4, 2] = True  # part 0's pixels whose 4 neighbours are part 0 (column 3 touches part 1)
    assert torch.equal(inner, want)
    whole = inner_pixels(torch.full((2, 3, 3), 2))  # one part fills each image: its frame is a border
    assert whole.sum() == 2 and whole[:, 1, 1].all()


def test_the_part_fit_recovers_each_part_material_from_the_pack_s_own_renders(clean_fit):
    table, seen = clean_fit
    assert seen.tolist() == [True, True]
    gold, paint = table
    assert float(gold[4]) > 0.9 and float(paint[4]) < 0.05
    assert torch.allclose(gold[:3], torch.tensor(GOLD), atol=0.06)
    assert torch.allclose(paint[:3], torch.tensor(PAINT), atol=0.03)
    assert float(gold[3]) == pytest.approx(0.25, abs=0.06)
    assert float(paint[3]) == pytest.approx(0.35, abs=0.06)


def test_the_part_fit_ignores_what_borders_and_silhouettes_show(scene, clean_fit):
    # A path tracer's or a camera's pixel on a border mixes two surfaces: planted here as white.
    mesh, rm, parts, light, cams, refs = scene
    surf = surface(rm, cams, 128, 128)
    label = torch.where(surf.mask, parts[surf.vis.face.clamp(min=0)], -1)
    border = (label >= 0) & ~inner_pixels(label)
    assert int(border.sum()) > 900
    table, _ = part_fit(scene, torch.where(border[..., None], 1.0, refs))
    assert torch.allclose(table, clean_fit[0], atol=1e-4)


def test_the_part_fit_finds_paint_in_anti_aliased_views(scene):
    # From a quarter metallic alone the paint ends in the rough metal basin (metallic 0.96, loss
    # 1800x the paint's); the fit from each start keeps the paint.
    mesh, rm, parts, light, cams, _ = scene
    fine = render_views(rm, TwoMaterials(), cams, light, 512)
    refs = torch.nn.functional.avg_pool2d(fine.permute(0, 3, 1, 2), 4).permute(0, 2, 3, 1)
    table, _ = part_fit(scene, refs.contiguous())
    gold, paint = table
    assert float(gold[4]) > 0.9 and float(paint[4]) < 0.05
    assert torch.allclose(paint[:3], torch.tensor(PAINT), atol=0.03)


def test_start_field_and_the_anchor(scene):
    mesh, rm, parts, *_ = scene
    table = torch.tensor([[1.0, 0.77, 0.34, 0.25, 1.0], [0.7, 0.12, 0.1, 0.5, 0.0]])
    field = HashGridField(HashGridConfig(levels=4, log2_table_size=12, ranges="gltf"))
    anchor = PartAnchorTerm(rm, parts, table, torch.tensor([True, True]), weight=2.0, points=2048)

    def held(f) -> float:
        ctx = StepContext(0, f, rm, OptimizeConfig(), torch.Generator().manual_seed(1))
        ctx.cache.requests["parts"] = anchor.request(ctx)
        return float(anchor(ctx).detach())

    before = held(field)
    start_field(field, rm, parts, table, torch.Generator().manual_seed(2))
    after = held(field)
    assert before > 0.1 and after < 0.01 * before
    # A part the views do not show is not held.
    free = PartAnchorTerm(rm, parts, table, torch.tensor([True, False]), weight=2.0, points=2048)
    ctx = StepContext(0, HashGridField(HashGridConfig(levels=4, log2_table_size=12)), rm, OptimizeConfig(),
                      torch.Generator().manual_seed(1))  # fmt: skip
    ctx.cache.requests["parts"] = free.request(ctx)
    part = free._part
    value = float(free(ctx).detach())
    out = ctx.field(ctx.cache.requests["parts"])
    on_ball = part == 0
    want = ((out["metallic"][on_ball] - 1.0) ** 2 + (out["roughness"][on_ball] - 0.25) ** 2).sum() / len(part)
    assert value == pytest.approx(2.0 * float(want.detach()), rel=1e-4)


def test_train_texture_with_parts_finds_the_metal_and_leaves_the_input_field(scene):
    mesh, rm, parts, light, cams, refs = scene
    field = HashGridField(HashGridConfig(levels=4, log2_table_size=12, ranges="gltf"))
    before = {k: v.clone() for k, v in field.state_dict().items()}
    metallic = {}
    for weight in (0.0, 100.0):
        config = OptimizeConfig(iterations=20, resolution=128, jitter_deg=0.0, lambda_parts=weight)
        result = train_texture(mesh, field, refs, cams, light, config, warmup=20)
        with torch.no_grad():
            m = result.field(rm.v_pos[rm.t_pos_idx[parts == 0]].mean(1))["metallic"]
        metallic[weight] = float(m.mean())
        assert ("parts" in result.losses[0]) == (weight > 0)
    assert all(torch.equal(v, field.state_dict()[k]) for k, v in before.items())
    assert metallic[100.0] > 0.85 > metallic[0.0]


def test_a_part_the_masks_hide_is_not_fitted(scene):
    mesh, rm, parts, light, cams, refs = scene
    config = compose_recipe("cpu", resolution=128, pixel_fraction=1.0)
    surf = surface(rm, cams, 128, 128)
    on_paint = torch.zeros(surf.mask.shape, dtype=torch.bool)
    on_paint[surf.mask] = parts[surf.vis.face[surf.mask]] == 1
    term = ReconstructionTerm.from_config(refs, cams, light, config, masks=(~on_paint).float())
    ctx = StepContext(0, None, rm, config, torch.Generator().manual_seed(0))
    table, seen = fit_part_materials(term, ctx, parts, GLTF_RANGES)
    assert seen.tolist() == [True, False]
    assert float(table[0, 4]) > 0.9 and torch.allclose(table[1], torch.tensor([0.5, 0.5, 0.5, 0.54, 0.5]))
