"""The README matches the code: the node reference is what the server reports, and everything it
points at (workflows, pictures, commands) exists."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
README = (REPO / "README.md").read_text()


def _node_reference():
    spec = importlib.util.spec_from_file_location("node_reference", REPO / "scripts" / "node_reference.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_node_reference_matches_the_servers_node_definitions(comfy):
    ref = _node_reference()
    expected = ref.render(comfy.object_info())
    assert ref.section(README) == expected, (
        "README.md's node reference is out of date: run .venv/bin/python scripts/node_reference.py"
    )


def test_node_reference_lists_every_pack_node(comfy):
    ours = sorted(n for n in comfy.object_info() if n.startswith("FlashTex"))
    assert sorted(_node_reference().ORDER) == ours


def test_every_workflow_is_described_and_every_picture_exists():
    for path in sorted((REPO / "workflows").glob("*.json")):
        assert f"`{path.stem}`" in README, f"README.md does not describe workflows/{path.name}"
    for target in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", README):
        assert (REPO / target).is_file(), f"README.md shows {target}, which does not exist"


def test_cli_commands_in_the_readme_exist():
    from flashtex.cli import main

    for command in sorted(set(re.findall(r"python -m flashtex (\w+)", README))):
        try:
            main([command, "--help"])
        except SystemExit as exc:  # argparse exits 0 after printing help
            assert exc.code == 0, f"python -m flashtex {command} --help failed"


def test_every_pack_node_has_a_description_and_every_input_a_tooltip(comfy):
    """What ComfyUI shows on hover: a node description and a tooltip on each input."""
    missing = []
    for name, info in comfy.object_info().items():
        if not name.startswith("FlashTex"):
            continue
        if not info.get("description"):
            missing.append(f"{name}: description")
        for group in ("required", "optional"):
            for inp, spec in info["input"].get(group, {}).items():
                opts = spec[1] if len(spec) > 1 and isinstance(spec[1], dict) else {}
                if not opts.get("tooltip"):
                    missing.append(f"{name}.{inp}")
    assert not missing, "no tooltip: " + ", ".join(missing)
