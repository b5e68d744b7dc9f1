"""When each kind of loss term runs: the warm-up, then SDS and reconstruction alternating."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from .config import OptimizeConfig

# What a term is to the schedule: reconstruction, score distillation, a regulariser (every step)
# or the fill of what no reference sees.
TermKind = Literal["recon", "sds", "reg", "fill"]


@dataclass(frozen=True)
class Schedule:
    """Which kinds of term run at a step, and how far the run is past its warm-up.

    ``"recon"`` terms always run before ``warmup``; with ``alternate``, ``"sds"`` terms run on
    even steps after warm-up and ``"recon"`` on odd ones; ``"reg"`` terms every step; ``"fill"``
    terms (what the references do not see) every step, but with ``alternate`` only in the
    warm-up: after it, SDS paints those parts, from the warm-up's fill as its start.
    """

    warmup: int = OptimizeConfig.warmup
    alternate: bool = False

    def __post_init__(self) -> None:
        if self.warmup < 0:
            raise ValueError(f"warmup must be >= 0. Got {self.warmup}")

    def active(self, kind: TermKind, step: int) -> bool:
        """Whether terms of ``kind`` run at ``step`` (0-based).

        Example:
            With SDS, 2 warm-up steps of reconstruction (and fill), then SDS and reconstruction:

            >>> s = Schedule(warmup=2, alternate=True)
            >>> [[k for k in ("recon", "sds", "fill") if s.active(k, step)] for step in range(5)]
            [['recon', 'fill'], ['recon', 'fill'], ['sds'], ['recon'], ['sds']]
        """
        if kind == "reg":
            return True
        if kind == "fill":
            return not self.alternate or step < self.warmup
        if not self.alternate or step < self.warmup:
            return kind == "recon"
        return (kind == "sds") == ((step - self.warmup) % 2 == 0)

    def progress(self, step: int, iterations: int) -> float:
        """Fraction of the steps after warm-up done at ``step``: 0 at the end of the warm-up (or
        the last step, if the warm-up is longer than the run), 1 at the last step."""
        start = min(self.warmup, iterations - 1)
        span = max(iterations - 1 - start, 1)
        return (step - start) / span
