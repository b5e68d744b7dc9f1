"""Render the coverage of a rig GLB through each of its own cameras, in Blender (Cycles).

Runs under Blender's Python (``.venv-blender/bin/python``, made by ``scripts/setup_blender.sh``),
never under the pack's environment: it imports ``bpy`` and nothing of the pack. The rig is
imported with Blender's own glTF importer, cameras included, exactly as an artist imports it::

    render_rig_masks.py RIG.glb SIZE OUT_DIR

writes ``OUT_DIR/<camera name>.png`` for every camera: 8-bit greyscale, 255 where the mesh
covers the pixel centre. Coverage comes from Cycles' alpha with a 1-pixel box filter, thresholded
at one half: a pixel counts when the mesh covers at least half of it, which for a straight edge
is the pixel-centre test the pack's rasteriser makes.
"""

from __future__ import annotations

import os
import sys

import bpy


def main() -> None:
    rig, size, out = sys.argv[1], int(sys.argv[2]), sys.argv[3]
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    bpy.ops.import_scene.gltf(filepath=rig)
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = 64
    scene.cycles.use_denoising = False
    scene.cycles.pixel_filter_type = "BOX"
    scene.cycles.filter_width = 1.0
    scene.cycles.max_bounces = 0
    scene.render.resolution_x = scene.render.resolution_y = size
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = True
    scene.render.image_settings.file_format = "PNG"
    scene.render.image_settings.color_mode = "RGBA"
    os.makedirs(out, exist_ok=True)
    cameras = sorted((o for o in scene.objects if o.type == "CAMERA"), key=lambda o: o.name)
    for cam in cameras:
        scene.camera = cam
        path = os.path.join(out, f"{cam.name}_rgba.png")
        scene.render.filepath = path
        bpy.ops.render.render(write_still=True)
        image = bpy.data.images.load(path)
        alpha = list(image.pixels)[3::4]  # rows bottom-up, as Blender stores them
        width = image.size[0]
        rows = [alpha[i : i + width] for i in range(0, len(alpha), width)][::-1]
        mask = bpy.data.images.new(cam.name, width, len(rows), alpha=False)
        flat = []
        for row in rows[::-1]:
            for a in row:
                v = 1.0 if a >= 0.5 else 0.0
                flat += [v, v, v, 1.0]
        mask.pixels = flat
        mask.filepath_raw = os.path.join(out, f"{cam.name}.png")
        mask.file_format = "PNG"
        mask.save()
        print("rendered", cam.name, flush=True)


if __name__ == "__main__":
    main()
