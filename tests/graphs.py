"""Builders for API-format nodes of this pack, with the defaults the tests use.

Each returns ``{"class_type": ..., "inputs": {...}}``; keyword arguments override inputs, so a
node's full input list is spelled out once here, not in every test graph.
"""

from __future__ import annotations


def node(class_type: str, **inputs) -> dict:
    return {"class_type": class_type, "inputs": inputs}


def load_mesh(mesh_file: str, **overrides) -> dict:
    return node(
        "FlashTexLoadMesh", **{"mesh_file": mesh_file, "up_axis": "+Y", "max_faces": 10**6, **overrides}
    )


def hash_grid(**overrides) -> dict:
    small = {
        "levels": 8,
        "features_per_level": 2,
        "log2_table_size": 14,
        "base_resolution": 16,
        "per_level_scale": 1.447,
        "hidden": 32,
        "seed": 0,
    }
    return node("FlashTexHashGridTexture", **{**small, **overrides})


def bake_uv(mesh: list, texture: list, **overrides) -> dict:
    defaults = {"resolution": 512, "unwrap": "auto", "unwrap_part_faces": 8000}
    return node("FlashTexBakeUV", mesh=mesh, texture=texture, **{**defaults, **overrides})


def export_glb(baked: list, prefix: str) -> dict:
    return node("FlashTexExportGLB", baked=baked, filename_prefix=prefix)


def sds_optimize(mesh: list, texture: list, reference_views: list, **overrides) -> dict:
    small = {
        "iterations": 4,
        "resolution": 64,
        "lr": 0.01,
        "lambda_recon": 1000.0,
        "lambda_reg": 10.0,
        "jitter_deg": 1.0,
        "seed": 0,
    }
    return node(
        "FlashTexSDSOptimize",
        mesh=mesh,
        texture=texture,
        reference_views=reference_views,
        **{**small, **overrides},
    )


def light_controlnet(positive: list, negative: list, control_net: list, image: list, **overrides) -> dict:
    defaults = {"mode": "light", "strength": 1.0, "start_percent": 0.0, "end_percent": 1.0}
    return node(
        "FlashTexLightControlNetApply",
        positive=positive,
        negative=negative,
        control_net=control_net,
        image=image,
        **{**defaults, **overrides},
    )


# Smaller settings for running the example workflows on 2 CPU cores: the runs check the wiring,
# not the quality.
FAST_INPUTS: dict[str, dict] = {
    "FlashTexHashGridTexture": {"levels": 4, "log2_table_size": 12, "hidden": 16, "init_steps": 5},
    "FlashTexRenderTurntable": {"frames": 2, "size": 64},
    "FlashTexRenderLightCondition": {"tile_size": 64},
    "FlashTexBakeUV": {"resolution": 512},
    "FlashTexSDSOptimize": {"iterations": 3, "resolution": 64, "warmup": 1, "batch_size": 2},
    "FlashTexSDSOptimizeV2": {"iterations": 3, "resolution": 64},
    "FlashTexStage2Settings": {"warmup": 1},
    "FlashTexSDSGuidance": {"batch_size": 2},
    "FlashTexRenderViews": {"tile_size": 64},
    "EmptyLatentImage": {"width": 128, "height": 128},
    "EmptySD3LatentImage": {"width": 128, "height": 128},
    "ImageScale": {"width": 128, "height": 128},
    "KSampler": {"steps": 2},
    "SaveAnimatedWEBP": {"method": "fastest"},
}


def speed_up(graph: dict) -> dict:
    """Apply :data:`FAST_INPUTS` in place to the inputs a workflow sets as values (links stay)."""
    for n in graph.values():
        for name, value in FAST_INPUTS.get(n["class_type"], {}).items():
            if name in n["inputs"] and not isinstance(n["inputs"][name], list):
                n["inputs"][name] = value
    return graph


def mesh_to_glb(mesh_file: str, prefix: str) -> dict:
    """LoadMesh -> ProceduralTexture (checker) -> BakeUV (512) -> ExportGLB: a mesh file's way to a
    GLB with the least in between (the mesh-file tests and bench/bench_mesh_corpus.py)."""
    texture = {"pattern": "checker", "frequency": 4.0, "roughness": 0.5, "metallic": 0.0, "bump": 0.0}
    return {
        "1": load_mesh(mesh_file),
        "2": {"class_type": "FlashTexProceduralTexture", "inputs": texture},
        "3": bake_uv(["1", 0], ["2", 0]),
        "4": export_glb(["3", 0], prefix),
    }


def model_free_workflow() -> dict:
    """A batch workflow that needs no model: mesh, hash grid, bake, export, and a titled prompt."""
    return {
        "1": load_mesh("placeholder.obj"),
        "4": hash_grid(seed=1),
        "6": bake_uv(["1", 0], ["4", 0], resolution=512),
        "7": export_glb(["6", 0], "flashtex/placeholder"),
        "8": {
            **node("PrimitiveStringMultiline", value="workflow text"),
            "_meta": {"title": "Positive prompt"},
        },
        "9": node("PreviewAny", source=["8", 0]),
    }
