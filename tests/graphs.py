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
