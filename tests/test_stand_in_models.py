"""scripts/stand_in_models.py knows a stand-in for every model file a shipped workflow loads."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def script():
    spec = importlib.util.spec_from_file_location("stand_in_models", REPO / "scripts" / "stand_in_models.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_every_file_a_shipped_workflow_loads_has_a_stand_in(tmp_path):
    s = script()
    needed = s.workflow_files()
    table = s.builders(tmp_path)
    assert "flux1-dev.safetensors" in needed and "sd_xl_base_1.0.safetensors" in needed
    assert set(needed) <= set(table), sorted(set(needed) - set(table))
    # A workflow that loads a file no stand-in covers is found (a planted one).
    extra = tmp_path / "api"
    extra.mkdir()
    graph = {"1": {"class_type": "UNETLoader", "inputs": {"unet_name": "not_a_known_model.safetensors"}}}
    (extra / "planted.json").write_text(json.dumps(graph))
    assert set(s.workflow_files(extra)) - set(table) == {"not_a_known_model.safetensors"}
