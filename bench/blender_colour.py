"""Blender's own reading of a file's base colour, as the reference for UV sets and texture transforms
(runs in .venv-blender's Python).

``python bench/blender_colour.py JOB.json`` reads ``{"pairs": [[source, export], ...]}`` and
writes ``JOB.out.json``: per pair, the mean absolute difference (0..1, sRGB, over RGB) between the
two files' base colour as Cycles draws it from three orthographic views, and the share of pixels
compared. Each material's Base Color input is wired to an Emission shader in its place, so what
Cycles draws is the colour the material's node tree gives: Blender's glTF importer turns
``texCoord`` into a UV Map node and ``KHR_texture_transform`` into a Mapping node, and Cycles
evaluates them. Pixels count where both renders cover them.
"""

from __future__ import annotations

import json
import math
import sys
import tempfile
from pathlib import Path

import bpy
import numpy as np
from mathutils import Vector

SIZE = 96
VIEWS = ((1.0, 0.6, 1.4), (-1.2, -0.5, 0.8), (0.3, 1.5, -1.0))


def _emission_only() -> None:
    """Every material draws its base colour unlit: Base Color's link (or value) into an Emission."""
    for material in bpy.data.materials:
        if not material.use_nodes:
            continue
        nodes, links = material.node_tree.nodes, material.node_tree.links
        bsdf = next((n for n in nodes if n.type == "BSDF_PRINCIPLED"), None)
        output = next((n for n in nodes if n.type == "OUTPUT_MATERIAL"), None)
        if bsdf is None or output is None:
            continue
        emission = nodes.new("ShaderNodeEmission")
        base = bsdf.inputs["Base Color"]
        if base.is_linked:
            links.new(base.links[0].from_socket, emission.inputs["Color"])
        else:
            emission.inputs["Color"].default_value = base.default_value
        links.new(emission.outputs["Emission"], output.inputs["Surface"])


def render_views(path: str) -> np.ndarray:
    """(len(VIEWS), SIZE, SIZE, 4) float RGBA renders of the file's base colour."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.import_scene.gltf(filepath=path)
    _emission_only()
    scene = bpy.context.scene
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = 4
    scene.cycles.use_denoising = False
    scene.render.resolution_x = scene.render.resolution_y = SIZE
    scene.render.film_transparent = True
    scene.view_settings.view_transform = "Standard"
    scene.render.image_settings.file_format = "PNG"
    scene.render.image_settings.color_mode = "RGBA"
    world = bpy.data.worlds.new("black")
    world.color = (0.0, 0.0, 0.0)
    scene.world = world
    corners = [
        obj.matrix_world @ Vector(c) for obj in scene.objects if obj.type == "MESH" for c in obj.bound_box
    ]
    lo = Vector([min(c[i] for c in corners) for i in range(3)])
    hi = Vector([max(c[i] for c in corners) for i in range(3)])
    centre, diagonal = (lo + hi) / 2, (hi - lo).length
    camera = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
    camera.data.type = "ORTHO"
    camera.data.ortho_scale = 1.05 * diagonal
    scene.collection.objects.link(camera)
    scene.camera = camera
    shots = []
    with tempfile.TemporaryDirectory() as tmp:
        for k, direction in enumerate(VIEWS):
            d = Vector(direction).normalized()
            camera.location = centre + d * 2 * diagonal
            camera.rotation_euler = (-d).to_track_quat("-Z", "Y").to_euler()
            camera.data.clip_end = 4 * diagonal + 1
            scene.render.filepath = str(Path(tmp) / f"view{k}.png")
            bpy.ops.render.render(write_still=True)
            image = bpy.data.images.load(scene.render.filepath)
            shots.append(np.array(image.pixels[:], np.float32).reshape(SIZE, SIZE, 4))
            bpy.data.images.remove(image)
    return np.stack(shots)


def compare(source: str, export: str) -> dict:
    row: dict = {"source": source, "export": export}
    try:
        a, b = render_views(source), render_views(export)
    except Exception as exc:  # Blender's importers raise RuntimeError and others
        row["error"] = f"{type(exc).__name__}: {str(exc).strip().splitlines()[-1][:300]}"
        return row
    both = (a[..., 3] > 0.99) & (b[..., 3] > 0.99)
    row["covered"] = float(both.mean())
    row["colour_difference"] = float(np.abs(a[..., :3] - b[..., :3])[both].mean()) if both.any() else math.nan
    return row


def main() -> None:
    job = Path(sys.argv[-1])
    spec = json.loads(job.read_text())
    rows = [compare(s, e) for s, e in spec["pairs"]]
    job.with_suffix(".out.json").write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
