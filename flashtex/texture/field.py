"""The material-field interface: a function from surface points to PBR material parameters.

Anything callable as ``field(points) -> dict`` is a field: the hash-grid texture, an analytic
test pattern, a texture looked up from an existing UV map. Points are in the mesh's normalised
space (see :mod:`flashtex.mesh.load`). The returned dict holds, for N points:

* ``albedo``: (N, 3) float32 linear base colour in [0, 1],
* ``roughness``: (N, 1) float32 in [0, 1] (GGX perceptual roughness),
* ``metallic``: (N, 1) float32 in [0, 1],
* ``normal``: (N, 3) float32 unit tangent-space normal, (0, 0, 1) = unperturbed
  (frame as in :mod:`flashtex.mesh.tangents`).
"""

from __future__ import annotations

import copy
from typing import Protocol

import torch

from ..core.checks import check_shape
from ..core.devices import concrete

MATERIAL_KEYS = ("albedo", "roughness", "metallic", "normal")
MATERIAL_CHANNELS = {"albedo": 3, "roughness": 1, "metallic": 1, "normal": 3}


class MaterialField(Protocol):
    def __call__(self, points: torch.Tensor) -> dict[str, torch.Tensor]: ...


def check_material(sample: dict[str, torch.Tensor], num_points: int) -> None:
    """Check that a field's output has every key with shape (N, C)."""
    for key in MATERIAL_KEYS:
        if key not in sample:
            raise ValueError(f"a material field must return {list(MATERIAL_KEYS)}; {key!r} is missing")
        check_shape(f"material field output {key!r}", sample[key], (num_points, MATERIAL_CHANNELS[key]))


def field_on(field: MaterialField, device: torch.device | str) -> MaterialField:
    """``field`` ready to run on ``device``: a torch module whose parameters are elsewhere is
    copied there (never moved in place: ComfyUI shares cached outputs between nodes and runs);
    anything else (an analytic field follows its input's device) is returned as it is."""
    if not isinstance(field, torch.nn.Module):
        return field
    param = next(iter(field.parameters()), None)
    if param is None or param.device == concrete(device):
        return field
    return copy.deepcopy(field).to(device)
