"""Render GLB files with Blender Cycles, as an independent renderer for bench_fidelity.py.

Runs under Blender's Python (``.venv-blender/bin/python``, made by ``scripts/setup_blender.sh``),
never under the pack's environment: it imports ``bpy`` and nothing of the pack. One JSON job
file on the command line::

    {"renders": [{"glb": "a.glb", "hdri": "studio.exr", "out": "a_0.exr",
                  "eye": [0, 0, 5], "fov_deg": 30, "size": 256}, ...],
     "samples": 128}

Cameras are given in glTF axes (+Y up, front +Z), looking at the origin with +Y up, vertical
field of view ``fov_deg``, as :mod:`flashtex.render.cameras` defines them; the glTF importer turns the
mesh into Blender's axes (+Z up) and so is each camera. The HDRI is the world's Environment
Texture, equirectangular, unrotated (Blender's layout: image centre +X). Each output is a linear
EXR, RGBA, the alpha channel the object's coverage, with the Standard view transform, so pixels
are scene-linear radiance like the pack's renders.
"""

from __future__ import annotations

import json
import math
import sys

import bpy
from mathutils import Matrix, Vector


def gltf_to_blender(v) -> Vector:
    x, y, z = v
    return Vector((x, -z, y))


def reset_scene(samples: int, size: int) -> bpy.types.Scene:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = samples
    scene.cycles.use_denoising = True
    scene.cycles.max_bounces = 4
    scene.render.resolution_x = scene.render.resolution_y = size
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = True
    scene.render.filter_size = 1.5
    scene.view_settings.view_transform = "Standard"
    scene.view_settings.look = "None"
    scene.view_settings.exposure = 0.0
    scene.view_settings.gamma = 1.0
    scene.render.image_settings.file_format = "OPEN_EXR"
    scene.render.image_settings.color_mode = "RGBA"
    scene.render.image_settings.color_depth = "32"
    return scene


def set_world(scene: bpy.types.Scene, hdri: str) -> None:
    world = bpy.data.worlds.new("env")
    world.use_nodes = True
    nodes, links = world.node_tree.nodes, world.node_tree.links
    nodes.clear()
    env = nodes.new("ShaderNodeTexEnvironment")
    env.image = bpy.data.images.load(hdri, check_existing=True)
    env.image.colorspace_settings.name = "Linear Rec.709"
    env.interpolation = "Linear"
    background = nodes.new("ShaderNodeBackground")
    output = nodes.new("ShaderNodeOutputWorld")
    links.new(env.outputs["Color"], background.inputs["Color"])
    links.new(background.outputs["Background"], output.inputs["Surface"])
    scene.world = world


def set_camera(scene: bpy.types.Scene, eye, fov_deg: float) -> None:
    data = bpy.data.cameras.new("cam")
    data.sensor_fit = "VERTICAL"
    data.angle_y = math.radians(fov_deg)
    data.clip_start, data.clip_end = 0.01, 1000.0
    cam = bpy.data.objects.new("cam", data)
    scene.collection.objects.link(cam)
    position = gltf_to_blender(eye)
    forward = (-position).normalized()  # towards the origin
    right = forward.cross(Vector((0.0, 0.0, 1.0))).normalized()  # Blender's up is +Z (glTF +Y)
    up = right.cross(forward)
    # A camera looks down its local -Z with +Y up: columns X = right, Y = up, Z = -forward.
    rotation = Matrix((right, up, -forward)).transposed().to_4x4()
    cam.matrix_world = Matrix.Translation(position) @ rotation
    scene.camera = cam


def main() -> None:
    job = json.load(open(sys.argv[1]))
    samples = int(job.get("samples", 128))
    loaded = None
    for r in job["renders"]:
        key = (r["glb"], r["hdri"], r["size"])
        if key != loaded:
            scene = reset_scene(samples, int(r["size"]))
            bpy.ops.import_scene.gltf(filepath=r["glb"])
            set_world(scene, r["hdri"])
            loaded = key
        for obj in [o for o in scene.objects if o.type == "CAMERA"]:
            bpy.data.objects.remove(obj)
        set_camera(scene, r["eye"], float(r["fov_deg"]))
        scene.render.filepath = r["out"]
        bpy.ops.render.render(write_still=True)
        print("rendered", r["out"], flush=True)


if __name__ == "__main__":
    main()
