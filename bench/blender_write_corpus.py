"""Mesh files as Blender's own exporters write them (runs in .venv-blender's Python).

``python bench/blender_write_corpus.py DIR`` builds one scene and exports it six ways into DIR:
GLB, GLB with Draco, glTF with a separate .bin, OBJ (polygons kept), binary PLY (polygons kept)
and STL; and a seventh file, ``blender_uv.glb``: a textured cube whose image is read through its
second UV map and a Mapping node, which Blender's exporter writes as ``texCoord: 1`` and
``KHR_texture_transform``. The scene has what real
assets have: a prism on a concave 66-cornered star (n-gon caps), Suzanne (quads and
triangles), two linked duplicates of her (one mirrored with scale -1 in x, one scaled
non-uniformly), and a cylinder with n-gon caps turned about two axes. The files are the input
of ``bench_mesh_corpus.py``'s second table; Blender's importers are the reference there.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import bpy


def star_prism() -> bpy.types.Object:
    import bmesh  # only importable once bpy is

    mesh = bpy.data.meshes.new("star")
    bm = bmesh.new()
    n = 66
    bottom = []
    for i in range(n):
        r = 1.0 if i % 2 == 0 else 0.35
        t = 2 * math.pi * i / n
        bottom.append(bm.verts.new((r * math.cos(t), r * math.sin(t), 0.0)))
    face = bm.faces.new(bottom)
    extruded = bmesh.ops.extrude_face_region(bm, geom=[face])
    top = [v for v in extruded["geom"] if isinstance(v, bmesh.types.BMVert)]
    bmesh.ops.translate(bm, verts=top, vec=(0, 0, 0.5))
    bmesh.ops.recalc_face_normals(bm, faces=bm.faces)
    bm.to_mesh(mesh)
    bm.free()
    obj = bpy.data.objects.new("star_prism", mesh)
    bpy.context.collection.objects.link(obj)
    obj.location = (3, 0, 0)
    return obj


def build_scene() -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    star_prism()
    bpy.ops.mesh.primitive_monkey_add(location=(0, 0, 0))
    monkey = bpy.context.active_object
    for name, location, scale in (
        ("mirrored", (-3, 0, 0), (-1, 1, 1)),
        ("stretched", (0, 3, 0), (2, 1, 0.5)),
    ):
        twin = monkey.copy()  # a linked duplicate: the same mesh data, as instancing
        twin.name = name
        twin.location, twin.scale = location, scale
        bpy.context.collection.objects.link(twin)
    bpy.ops.mesh.primitive_cylinder_add(vertices=40, end_fill_type="NGON", location=(0, -3, 1))
    bpy.context.active_object.rotation_euler = (0.4, 0.7, 0.0)


def export(folder: Path) -> None:
    gltf = dict(export_apply=True, export_yup=True)
    bpy.ops.export_scene.gltf(filepath=str(folder / "blender.glb"), export_format="GLB", **gltf)
    bpy.ops.export_scene.gltf(
        filepath=str(folder / "blender_draco.glb"),
        export_format="GLB",
        export_draco_mesh_compression_enable=True,
        **gltf,
    )
    bpy.ops.export_scene.gltf(
        filepath=str(folder / "blender_separate.gltf"), export_format="GLTF_SEPARATE", **gltf
    )
    axes = dict(forward_axis="NEGATIVE_Z", up_axis="Y")
    bpy.ops.wm.obj_export(filepath=str(folder / "blender.obj"), export_materials=False, **axes)
    bpy.ops.wm.ply_export(filepath=str(folder / "blender.ply"), ascii_format=False, **axes)
    bpy.ops.wm.stl_export(filepath=str(folder / "blender.stl"), **axes)


def textured_cube(folder: Path) -> None:
    """A cube with four coloured image quadrants, read through UV map "second" (a smaller copy of
    the first) and a Mapping node (moved, turned, scaled), exported as blender_uv.glb."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.mesh.primitive_cube_add()
    cube = bpy.context.active_object
    second = cube.data.uv_layers.new(name="second")
    for loop in second.data:
        loop.uv = (0.1 + 0.8 * loop.uv[0], 0.1 + 0.8 * loop.uv[1])
    size = 64
    image = bpy.data.images.new("quadrants", size, size)
    colours = {(0, 0): (0, 0, 1), (1, 0): (1, 1, 1), (0, 1): (1, 0, 0), (1, 1): (0, 1, 0)}  # (x, y up)
    pixels = []
    for y in range(size):
        for x in range(size):
            pixels += [*colours[(2 * x // size, 2 * y // size)], 1.0]
    image.pixels = pixels
    image.pack()
    material = bpy.data.materials.new("quadrants")
    material.use_nodes = True
    nodes, links = material.node_tree.nodes, material.node_tree.links
    texture = nodes.new("ShaderNodeTexImage")
    texture.image = image
    mapping = nodes.new("ShaderNodeMapping")
    mapping.inputs["Location"].default_value = (0.3, 0.1, 0.0)
    mapping.inputs["Rotation"].default_value = (0.0, 0.0, 0.4)
    mapping.inputs["Scale"].default_value = (0.6, 0.7, 1.0)
    uv_map = nodes.new("ShaderNodeUVMap")
    uv_map.uv_map = "second"
    links.new(uv_map.outputs["UV"], mapping.inputs["Vector"])
    links.new(mapping.outputs["Vector"], texture.inputs["Vector"])
    links.new(texture.outputs["Color"], nodes["Principled BSDF"].inputs["Base Color"])
    cube.data.materials.append(material)
    bpy.ops.export_scene.gltf(
        filepath=str(folder / "blender_uv.glb"), export_format="GLB", export_apply=True, export_yup=True
    )


def main() -> None:
    folder = Path(sys.argv[-1])
    folder.mkdir(parents=True, exist_ok=True)
    build_scene()
    export(folder)
    textured_cube(folder)


if __name__ == "__main__":
    main()
