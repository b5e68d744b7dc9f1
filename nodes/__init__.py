"""ComfyUI adapters of the FlashTex library, one module per step."""

from .bake_uv import BakeUV
from .batch_cleanup import register as register_cleanup
from .environment import EnvironmentLightNode
from .export_glb import ExportGLB
from .export_views import ExportViews
from .grid import GridCombine, GridSplit
from .hashgrid_texture import HashGridTexture
from .light_condition import RenderLightCondition
from .light_controlnet import LightControlNetApply
from .load_mesh import LoadMesh
from .mesh_material import MeshMaterial
from .procedural_texture import ProceduralTexture
from .reference_views import LoadReferenceViews
from .render_views import RenderViews
from .sds_guidance import SDSGuidance
from .sds_optimize import SDSOptimize
from .sds_optimize_legacy import SDSOptimizeLegacy
from .stage2_settings import Stage2SettingsNode
from .text_encode import TextEncode
from .turntable import RenderTurntable
from .upload_zip import register as register_zip_upload
from .views import Views

NODES = [
    LoadMesh,
    MeshMaterial,
    EnvironmentLightNode,
    Views,
    ExportViews,
    LoadReferenceViews,
    RenderLightCondition,
    LightControlNetApply,
    GridSplit,
    GridCombine,
    ProceduralTexture,
    RenderViews,
    HashGridTexture,
    TextEncode,
    SDSGuidance,
    Stage2SettingsNode,
    SDSOptimize,
    SDSOptimizeLegacy,
    BakeUV,
    ExportGLB,
    RenderTurntable,
]

register_cleanup()
register_zip_upload()
