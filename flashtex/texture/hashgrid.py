"""Multi-resolution hash-grid texture field (Instant-NGP encoding + a small MLP), plain torch.

The field maps a surface point (normalised mesh space, :mod:`flashtex.mesh.load`) to PBR material
parameters and follows the :mod:`flashtex.texture.field` protocol. Defaults are FlashTex's (docs/design.md):
16 levels, 2 features per level, hash tables of 2^19 entries, base resolution 16, per-level
scale 1.447, one hidden layer of 64 ReLU units, 8 outputs.

Encoding: the point is mapped from [-1, 1]^3 to [0, 1]^3; level l has resolution
``N_l = floor(base * scale^l)`` and stores features at the ``(N_l + 1)^3`` grid corners, directly
when they fit in the table and through the spatial hash ``(x * 1) ^ (y * 2654435761) ^
(z * 805459861) mod T`` otherwise; features are trilinearly interpolated and concatenated.
Levels are stored in one table with per-level offsets, so coarse levels take only the entries
they need. On CUDA with tiny-cuda-nn importable, its HashGrid (same configuration) can be used
via ``backend="tcnn"``; its parameters then live in tcnn's own layout.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
import torch.nn.functional as F
from torch import nn

from .ranges import PAPER_RANGES, RANGE_PRESETS, FieldRanges, preset_ranges

# The paper's ranges, the default preset (flashtex.texture.ranges holds both presets).
ALBEDO_RANGE = PAPER_RANGES.albedo
METALLIC_RANGE = PAPER_RANGES.metallic
ROUGHNESS_RANGE = PAPER_RANGES.roughness
# Instant-NGP's hash primes, the middle one as the int32 with the same low 32 bits.
_PRIMES = (1, 2654435761 - (1 << 32), 805459861)


@dataclass(frozen=True)
class HashGridConfig:
    """Encoding and MLP sizes; every field is a user-facing knob of the HashGridTexture node."""

    levels: int = 16
    features_per_level: int = 2
    log2_table_size: int = 19
    base_resolution: int = 16
    per_level_scale: float = 1.447
    hidden: int = 64
    seed: int = 0
    ranges: str = "paper"  # the output ranges' preset (flashtex.texture.ranges): "paper" or "gltf"

    def resolutions(self) -> list[int]:
        return [int(self.base_resolution * self.per_level_scale**level) for level in range(self.levels)]

    def validate(self) -> None:
        checks = [
            (1 <= self.levels <= 32, "levels must be in [1, 32]"),
            (1 <= self.features_per_level <= 8, "features_per_level must be in [1, 8]"),
            (8 <= self.log2_table_size <= 24, "log2_table_size must be in [8, 24]"),
            (2 <= self.base_resolution <= 4096, "base_resolution must be in [2, 4096]"),
            (1.0 <= self.per_level_scale <= 4.0, "per_level_scale must be in [1, 4]"),
            (8 <= self.hidden <= 1024, "hidden must be in [8, 1024]"),
            (self.ranges in RANGE_PRESETS, f"ranges must be one of {list(RANGE_PRESETS)}"),
        ]
        for ok, message in checks:
            if not ok:
                raise ValueError(f"{message}. Got {asdict(self)}")


def remap(x: torch.Tensor, bounds: tuple[float, float]) -> torch.Tensor:
    """Affine map of values in [0, 1] onto ``bounds`` (used for every material channel)."""
    return bounds[0] + (bounds[1] - bounds[0]) * x


class HashGridEncoding(nn.Module):
    """Multi-resolution hash encoding: (P, 3) points in [-1, 1] -> (P, levels * features) float32."""

    def __init__(self, config: HashGridConfig) -> None:
        super().__init__()
        config.validate()
        self.config = config
        table = 1 << config.log2_table_size
        sizes, dense = [], []
        for res in config.resolutions():
            corners = (res + 1) ** 3
            dense.append(corners <= table)
            sizes.append(corners if corners <= table else table)
        offsets = [0]
        for s in sizes:
            offsets.append(offsets[-1] + s)
        # Plain Python ints: read on every forward, they must not live on the device.
        self.resolution: list[int] = config.resolutions()
        self.level_size: list[int] = sizes
        self.level_offset: list[int] = offsets[:-1]
        self.dense: list[bool] = dense
        g = torch.Generator().manual_seed(config.seed)
        init = (torch.rand(offsets[-1], config.features_per_level, generator=g, device="cpu") * 2 - 1) * 1e-4
        self.table = nn.Parameter(init)

    @property
    def output_dim(self) -> int:
        return self.config.levels * self.config.features_per_level

    def forward(self, points: torch.Tensor) -> torch.Tensor:
        x = ((points.float() + 1.0) * 0.5).clamp(0.0, 1.0)  # (P, 3) in [0, 1]
        # One level at a time: (P, 8) working sets stay in cache, which measured faster than
        # vectorising over levels (bench/bench_optimize.py).
        corners = [self._level_corners(x, level) for level in range(self.config.levels)]
        return _InterpolateLevels.apply(self.table, *(t for pair in corners for t in pair))

    def _level_corners(self, x: torch.Tensor, level: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Table rows (P, 8) int32 and trilinear weights (P, 8) of the 8 corners at one level."""
        res = self.resolution[level]
        pos = x * res
        # int32 index arithmetic: the hash only needs its low bits, which wrap-around
        # multiplication keeps.
        base = pos.floor().int().clamp(max=res - 1)
        frac = pos - base.float()
        c = base[..., None] + torch.arange(2, device=x.device, dtype=torch.int32)  # (P, 3, 2)
        # Corners as (P, 2, 2, 2) broadcasts, x slowest.
        cx, cy, cz = c[:, 0, :, None, None], c[:, 1, None, :, None], c[:, 2, None, None, :]
        if self.dense[level]:
            idx = cx + (res + 1) * (cy + (res + 1) * cz)
        else:
            # Hashed levels have power-of-two tables, so "mod T" is a bit mask.
            mask = self.level_size[level] - 1
            idx = ((cx * _PRIMES[0]) ^ (cy * _PRIMES[1]) ^ (cz * _PRIMES[2])) & mask
        idx = idx.flatten(1) + self.level_offset[level]  # (P, 8)
        wa = torch.stack([1.0 - frac, frac], dim=-1)  # (P, 3, 2)
        w = (wa[:, 0, :, None, None] * wa[:, 1, None, :, None] * wa[:, 2, None, None, :]).flatten(1)
        return idx, w


class _InterpolateLevels(torch.autograd.Function):
    """Per level l: out[:, l] = sum_k w_l[:, k] table[idx_l[:, k]]; returns (P, L * F).

    Gathers level by level (cache-friendly working sets; on the CPU with ``embedding_bag``'s
    weighted sum) and, backwards, scatters every level
    into one gradient buffer with index_add_. Autograd's own gather backward
    (embedding_dense_backward) sorts all indices on every step, which dominated a CPU iteration.
    """

    @staticmethod
    def forward(ctx, table: torch.Tensor, *corners: torch.Tensor) -> torch.Tensor:
        ctx.save_for_backward(*corners)
        ctx.table_shape = table.shape
        outs = []
        for idx, w in zip(corners[0::2], corners[1::2], strict=True):
            if table.device.type == "cpu":
                # One fused weighted gather, no (P, 8, F) intermediate: 1.3-1.6x faster a call on an
                # idle CPU (bench/bench_optimize.py). CUDA keeps the path it was measured with.
                outs.append(F.embedding_bag(idx, table, mode="sum", per_sample_weights=w.to(table.dtype)))
                continue
            feats = table.index_select(0, idx.reshape(-1)).view(*idx.shape, table.shape[1])
            outs.append((feats * w[..., None]).sum(1))
        return torch.cat(outs, dim=1)

    @staticmethod
    def backward(ctx, grad_out: torch.Tensor):
        corners = ctx.saved_tensors
        features = ctx.table_shape[1]
        grad = torch.zeros(ctx.table_shape, dtype=grad_out.dtype, device=grad_out.device)
        for level, (idx, w) in enumerate(zip(corners[0::2], corners[1::2], strict=True)):
            g = grad_out[:, level * features : (level + 1) * features]
            contrib = (w[..., None] * g[:, None, :]).reshape(-1, features)
            grad.index_add_(0, idx.reshape(-1).long(), contrib)  # the int32 path of index_add_ is slow
        return (grad, *([None] * len(corners)))


class HashGridField(nn.Module):
    """The FlashTex texture: hash encoding + MLP -> material dict (:mod:`flashtex.texture.field`).

    Output ranges (sigmoid, then remapped) are the config's preset (:mod:`flashtex.texture.ranges`):
    ``"paper"`` albedo in [0.03, 0.8], metallic in [0, 0.9], roughness in [0.08, 0.9]; ``"gltf"``
    albedo and metallic in [0, 1], roughness in [0.08, 1]. The tangent-space normal is
    ``normalize(2 s - 1 + (0, 0, 1))`` of the sigmoid ``s`` of the bump outputs, so a field at
    init (s = 0.5) has flat normals.

    Example:
        >>> f = HashGridField(HashGridConfig(levels=4, log2_table_size=12))
        >>> {k: tuple(v.shape) for k, v in f(torch.zeros(5, 3)).items()}
        {'albedo': (5, 3), 'roughness': (5, 1), 'metallic': (5, 1), 'normal': (5, 3)}
    """

    def __init__(self, config: HashGridConfig | None = None, backend: str = "torch") -> None:
        super().__init__()
        self.config = config or HashGridConfig()
        self.ranges: FieldRanges = preset_ranges(self.config.ranges)
        if backend not in ("torch", "tcnn"):
            raise ValueError(f"backend must be 'torch' or 'tcnn'. Got {backend!r}")
        self.backend = backend
        if backend == "tcnn":
            self.encoding = _tcnn_encoding(self.config)
            enc_dim = self.encoding.n_output_dims
        else:
            self.encoding = HashGridEncoding(self.config)
            enc_dim = self.encoding.output_dim
        g = torch.Generator().manual_seed(self.config.seed + 1)
        self.hidden = nn.Linear(enc_dim, self.config.hidden)
        self.out = nn.Linear(self.config.hidden, 8)
        for layer in (self.hidden, self.out):
            bound = 1.0 / layer.in_features**0.5
            with torch.no_grad():
                layer.weight.uniform_(-bound, bound, generator=g)
                layer.bias.uniform_(-bound, bound, generator=g)

    def raw(self, points: torch.Tensor) -> torch.Tensor:
        """(P, 3) points -> (P, 8) pre-activation outputs (albedo 3, metallic, roughness, bump 3)."""
        x = points if self.backend == "torch" else ((points + 1.0) * 0.5).clamp(0.0, 1.0)  # tcnn wants [0, 1]
        h = self.encoding(x).float()
        return self.out(F.relu(self.hidden(h)))

    def forward(self, points: torch.Tensor) -> dict[str, torch.Tensor]:
        s = torch.sigmoid(self.raw(points))
        bump = 2.0 * s[:, 5:8] - 1.0 + s.new_tensor([0.0, 0.0, 1.0])
        return {
            "albedo": remap(s[:, 0:3], self.ranges.albedo),
            "roughness": remap(s[:, 4:5], self.ranges.roughness),
            "metallic": remap(s[:, 3:4], self.ranges.metallic),
            "normal": F.normalize(bump, dim=1, eps=1e-8),
        }

    def to_dict(self) -> dict:
        """Config and weights, enough to rebuild the field with :meth:`from_dict`."""
        return {"config": asdict(self.config), "backend": self.backend, "state_dict": self.state_dict()}

    @staticmethod
    def from_dict(data: dict) -> HashGridField:
        field = HashGridField(HashGridConfig(**data["config"]), backend=data.get("backend", "torch"))
        field.load_state_dict(data["state_dict"])
        return field


def _tcnn_encoding(config: HashGridConfig) -> nn.Module:
    try:
        import tinycudann as tcnn
    except ImportError as exc:
        raise ValueError("backend 'tcnn' needs tiny-cuda-nn (tinycudann) installed for this CUDA") from exc
    return tcnn.Encoding(
        3,
        {
            "otype": "HashGrid",
            "n_levels": config.levels,
            "n_features_per_level": config.features_per_level,
            "log2_hashmap_size": config.log2_table_size,
            "base_resolution": config.base_resolution,
            "per_level_scale": config.per_level_scale,
        },
    )
