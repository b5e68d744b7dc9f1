"""The library's timed stages: the log message each writes when it ends, and reading the seconds back.

Benches time these stages from the log (ComfyUI's server log, or the records of an in-process
run). The messages and their reader live here together, so rewording a message cannot leave a
bench reading nothing.
"""

from __future__ import annotations

import re
from typing import NamedTuple

# %-style, as logging takes them; each ends with the stage's seconds as "%.1f s".
STAGE_MESSAGES: dict[str, str] = {
    "shadows": "shadows at %d reference views measured in %.1f s",
    "part fit": "parts: %d, %d seen by the views, %d from a metal start; one material each fitted in %.1f s",
    "field start": "field started at the part materials in %.1f s",
}


class StageTime(NamedTuple):
    """One timed stage found in a log: its name (a key of :data:`STAGE_MESSAGES`), its seconds and
    the message as logged."""

    name: str
    seconds: float
    line: str


def _pattern(message: str) -> re.Pattern[str]:
    """The message with its fields as numbers, the last (the seconds) captured."""
    pieces = re.split(r"%(?:d|\.1f)", message)
    numbers = [r"-?[0-9]+"] * (len(pieces) - 2) + [r"([0-9]+(?:\.[0-9]+)?)"]
    body = "".join(re.escape(piece) + number for piece, number in zip(pieces[:-1], numbers, strict=True))
    return re.compile(body + re.escape(pieces[-1]))


_PATTERNS = {name: _pattern(message) for name, message in STAGE_MESSAGES.items()}


def find_stages(text: str) -> list[StageTime]:
    """Every timed stage logged in ``text`` (log lines with any prefix), in the order logged.

    Example:
        >>> log = "INFO x: " + STAGE_MESSAGES["field start"] % 26.74
        >>> find_stages(log)
        [StageTime(name='field start', seconds=26.7, line='field started at the part materials in 26.7 s')]
    """
    found = []
    for name, pattern in _PATTERNS.items():
        found += [(m.start(), StageTime(name, float(m.group(1)), m.group(0))) for m in pattern.finditer(text)]
    return [stage for _, stage in sorted(found, key=lambda pair: pair[0])]
