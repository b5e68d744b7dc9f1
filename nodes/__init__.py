"""ComfyUI adapters of the FlashTex library, one module per step."""

from .bake_uv import BakeUV
from .environment import EnvironmentLightNode
from .export_glb import ExportGLB
from .grid import GridCombine, GridSplit
from .hashgrid_texture import HashGridTexture
from .light_condition import RenderLightCondition
from .light_controlnet import LightControlNetApply
from .load_mesh import LoadMesh
from .mesh_material import MeshMaterial
from .procedural_texture import ProceduralTexture
from .sds_optimize import SDSOptimize
from .turntable import RenderTurntable
from .views import Views

NODES = [
    LoadMesh,
    MeshMaterial,
    EnvironmentLightNode,
    Views,
    RenderLightCondition,
    LightControlNetApply,
    GridSplit,
    GridCombine,
    ProceduralTexture,
    HashGridTexture,
    SDSOptimize,
    BakeUV,
    ExportGLB,
    RenderTurntable,
]
