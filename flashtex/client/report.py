"""Progress of a batch: one bar over all jobs (tqdm, on a terminal) with a line per event."""

from __future__ import annotations

import sys
import threading
from collections.abc import Callable

Log = Callable[[str], None]


_WRITE = threading.Lock()


def stderr_line(line: str) -> None:
    """One whole line to stderr: jobs in threads never interleave inside each other's lines."""
    with _WRITE:
        sys.stderr.write(line + "\n")
        sys.stderr.flush()


class BatchProgress:
    """Lines go to ``log``; on a terminal (and with tqdm installed) a bar over the ``total`` jobs
    stays below them. ``advance()`` once per job that has an outcome."""

    def __init__(self, total: int, log: Log = stderr_line, bar: bool | None = None) -> None:
        self._log = log
        self._bar = None
        if bar is None:
            bar = log is stderr_line and sys.stderr.isatty()
        if bar:
            try:
                from tqdm import tqdm
            except ImportError:
                tqdm = None
            if tqdm is not None:
                self._bar = tqdm(total=total, unit="job", file=sys.stderr, dynamic_ncols=True, leave=True)

    def line(self, text: str) -> None:
        if self._bar is not None:
            with _WRITE:
                self._bar.write(text, file=sys.stderr)
        else:
            self._log(text)

    def advance(self, n: int = 1) -> None:
        if self._bar is not None:
            self._bar.update(n)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
