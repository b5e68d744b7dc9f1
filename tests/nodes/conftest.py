"""Fixtures of the in-process adapter tests (test_guidance.py, test_sds_families.py): the guidance
module imported with ComfyUI, the tiny SD1.5 models and a small ball to render."""

from __future__ import annotations

import pytest
import trimesh
from comfy_inproc import guidance_module

from flashtex.mesh.triangle_mesh import Mesh
from flashtex.render.gbuffer import RenderMesh


@pytest.fixture(scope="module")
def g():
    return guidance_module()


@pytest.fixture(scope="module")
def tiny():
    import sd_test_models

    return {
        "model": sd_test_models.tiny_unet_patcher(),
        "control_net": sd_test_models.tiny_controlnet(),
        "vae": sd_test_models.taesd_vae(),
    }


@pytest.fixture(scope="module")
def ball() -> RenderMesh:
    m = trimesh.creation.icosphere(subdivisions=2)
    return RenderMesh.from_mesh(Mesh(m.vertices.astype("float32") * 0.8, m.faces.astype("int64")))
