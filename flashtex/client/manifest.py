"""``DIR/manifest.json``: what a batch did with each job, so a re-run knows what is left."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from ..core.paths import write_file_atomic
from .jobs import BadRow

# A record's status: "running" (its prompt may still be on a server), "retrying", "done",
# "failed" (after its retries, or at once for a failure a retry cannot change), "interrupted".
UNFINISHED = ("running", "retrying", "interrupted")


@dataclass
class BatchSummary:
    """What a batch came to; ``failures`` has one line per failed job and per bad row."""

    done: int = 0
    skipped: int = 0
    failed: int = 0
    bad_rows: int = 0
    total: int = 0
    failures: list[str] = field(default_factory=list)

    @property
    def finished(self) -> int:
        """Jobs that have an outcome in this run (done, skipped as done before, or failed)."""
        return self.done + self.skipped + self.failed

    @property
    def ok(self) -> bool:
        return not self.failed and not self.bad_rows


class Manifest:
    """One record per job id, and the jobs file's bad rows; rewritten atomically on every change.

    ``{"version": 1, "workflow": path, "jobs": {job id: {mesh, prompt, seed, negative, line,
    status, server, prompt_id, outputs, output, seconds, error, attempts}}, "bad_rows": [{line,
    mesh, prompt, error}]}``; output paths are relative to the manifest's folder.
    """

    def __init__(self, path: Path, workflow: str) -> None:
        self.path = path
        self.data = {"version": 1, "workflow": workflow, "jobs": {}, "bad_rows": []}
        if path.is_file():
            try:
                old = json.loads(path.read_text(encoding="utf-8"))
                if isinstance(old, dict) and isinstance(old.get("jobs"), dict):
                    self.data["jobs"] = old["jobs"]
            except (OSError, ValueError) as exc:
                raise ValueError(f"{path} is not a manifest this tool wrote ({exc}); move it away") from exc

    def get(self, jid: str) -> dict | None:
        return self.data["jobs"].get(jid)

    def is_done(self, jid: str) -> bool:
        rec = self.get(jid)
        outputs = (rec or {}).get("outputs") or []
        return bool(rec and rec.get("status") == "done" and outputs) and all(
            (self.path.parent / o).is_file() for o in outputs
        )

    def earlier_prompt(self, jid: str) -> tuple[str, str] | None:
        """``(server URL, prompt id)`` of an earlier run's prompt for the job that never came back
        (that run was killed or interrupted), or None."""
        rec = self.get(jid) or {}
        if rec.get("status") in UNFINISHED and rec.get("server") and rec.get("prompt_id"):
            return rec["server"], rec["prompt_id"]
        return None

    def update(self, jid: str, **fields) -> None:
        self.data["jobs"].setdefault(jid, {}).update(fields)
        self.save()

    def set_bad_rows(self, rows: list[BadRow]) -> None:
        """Record this run's bad rows (the jobs file's, as it is now: earlier runs' are dropped)."""
        self.data["bad_rows"] = [
            {"line": r.line, "mesh": r.mesh_text, "prompt": r.prompt, "error": r.error} for r in rows
        ]
        self.save()

    def mark_interrupted(self) -> list[str]:
        """Every job still "running" becomes "interrupted" (prompt id kept); returns their ids."""
        ids = [jid for jid, rec in self.data["jobs"].items() if rec.get("status") == "running"]
        for jid in ids:
            self.data["jobs"][jid]["status"] = "interrupted"
        if ids:
            self.save()
        return ids

    def save(self) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        write_file_atomic(self.path, (json.dumps(self.data, indent=1, sort_keys=False) + "\n").encode())
