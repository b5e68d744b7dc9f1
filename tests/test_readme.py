"""The README and docs/*.md match the code: the node reference in docs/nodes.md is what the server
reports, everything they point at (workflows, pictures, files, headings, commands) exists, and
the figures they quote from a committed bench output (`bench/results/*.md`) are in it."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
README = (REPO / "README.md").read_text()
DOCS = sorted((REPO / "docs").glob("*.md"))
PAGES = {REPO / "README.md": README, **{path: path.read_text() for path in DOCS}}
README_MAX_LINES = 250

# [text](target) and ![alt](target), with an optional "title" after the target.
LINK = re.compile(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
PICTURE = re.compile(r"!\[[^\]]*\]\(\s*<?([^)\s>]+)")
FENCE = re.compile(r"^(```|~~~)")


def _node_reference():
    spec = importlib.util.spec_from_file_location("node_reference", REPO / "scripts" / "node_reference.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _prose(text: str) -> str:
    """``text`` without its fenced code blocks (a link in a code block is not a link)."""
    kept, fenced = [], False
    for line in text.splitlines():
        if FENCE.match(line.strip()):
            fenced = not fenced
        elif not fenced:
            kept.append(line)
    return "\n".join(kept)


def _anchors(text: str) -> set[str]:
    """The anchors GitHub gives the Markdown headings of ``text`` (lower case, punctuation
    dropped, spaces to hyphens, repeats numbered)."""
    seen: dict[str, int] = {}
    out = set()
    for line in _prose(text).splitlines():
        m = re.match(r"#{1,6}\s+(.*?)\s*#*\s*$", line)
        if not m:
            continue
        slug = re.sub(r"[^\w\- ]", "", m.group(1).lower()).replace(" ", "-")
        n = seen.get(slug, 0)
        seen[slug] = n + 1
        out.add(slug if n == 0 else f"{slug}-{n}")
    return out


def _local_links(text: str) -> list[str]:
    return [t for t in LINK.findall(_prose(text)) if not re.match(r"[a-z][a-z0-9+.-]*:", t, re.I)]


def test_node_reference_matches_the_servers_node_definitions(comfy):
    ref = _node_reference()
    expected = ref.section((REPO / "docs" / "nodes.md").read_text())
    assert ref.render(comfy.object_info()) == expected, (
        "docs/nodes.md's node reference is out of date: run .venv/bin/python scripts/node_reference.py"
    )


def test_node_reference_lists_every_pack_node(comfy):
    ours = sorted(n for n in comfy.object_info() if n.startswith("FlashTex"))
    assert sorted(_node_reference().ORDER) == ours


def test_every_workflow_is_described_and_every_picture_exists():
    for path in sorted((REPO / "workflows").glob("*.json")):
        assert f"`{path.stem}`" in README, f"README.md does not describe workflows/{path.name}"
    for page, text in PAGES.items():
        for target in PICTURE.findall(_prose(text)):
            shown = (page.parent / target).resolve()
            assert shown.is_file(), f"{page.relative_to(REPO)} shows {target}, which does not exist"


def test_every_relative_link_points_at_a_file_and_heading_that_exist():
    assert DOCS, "docs/ has no Markdown files"
    broken = []
    for page, text in PAGES.items():
        for target in _local_links(text):
            path, _, anchor = target.partition("#")
            dest = (page.parent / path).resolve() if path else page
            if not dest.exists() or REPO not in (dest, *dest.parents):
                broken.append(f"{page.relative_to(REPO)}: {target} (no such file in the repository)")
            elif anchor and dest.suffix == ".md" and anchor not in _anchors(dest.read_text()):
                broken.append(f"{page.relative_to(REPO)}: {target} (no such heading)")
    assert not broken, "broken links:\n" + "\n".join(broken)


def test_the_readme_links_every_page_of_docs():
    linked = {(REPO / t.partition("#")[0]).resolve() for t in _local_links(README)}
    missing = [p.name for p in DOCS if p.resolve() not in linked]
    assert not missing, f"README.md does not link docs/{', docs/'.join(missing)}"


def test_readme_is_short_and_begins_with_the_two_commands():
    lines = README.splitlines()
    assert len(lines) <= README_MAX_LINES, (
        f"README.md has {len(lines)} lines (at most {README_MAX_LINES}): move reference to docs/"
    )
    first_fence = next(i for i, line in enumerate(lines) if FENCE.match(line.strip()))
    first_heading = next((i for i, line in enumerate(lines) if line.startswith("## ")), len(lines))
    assert first_fence < first_heading, "README.md must show the two commands before its first section"
    assert lines[first_fence].strip() == "```bash", "README.md's first code block must be a bash block"
    block = []
    for line in lines[first_fence + 1 :]:
        if FENCE.match(line.strip()):
            break
        command = line.split("#", 1)[0].strip()
        if command:
            block.append(command)
    assert len(block) >= 2, f"README.md's first block has {len(block)} command(s), not the two"
    assert block[0].startswith("bash scripts/setup.sh"), f"first command is {block[0]!r}"
    assert block[1].startswith(".venv/bin/python -m pytest"), f"second command is {block[1]!r}"


def test_cli_commands_in_the_docs_exist():
    from flashtex.cli import main

    commands = {c for text in PAGES.values() for c in re.findall(r"python -m flashtex (\w+)", text)}
    assert commands, "no python -m flashtex command found in the docs"
    for command in sorted(commands):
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


RESULTS = re.compile(r"`(bench/results/[\w.-]+\.md)`")
FIGURE = re.compile(r"(?<![\w.])\d+(?:\.\d+)?(?![\w.])")


def quoted_results(text: str) -> list[tuple[str, list[str]]]:
    """Each paragraph that names a committed bench output (`bench/results/X.md`), with the tables
    that follow it, up to the next heading or paragraph that names a bench (``bench/...``,
    ``bench_*.py``):
    ``[(results path, [its sentences, table text, ...]), ...]``."""
    out = []
    blocks = re.split(r"\n\s*\n", _prose(text))
    for i, block in enumerate(blocks):
        for path in RESULTS.findall(block):
            tables, sentences = [], [block]
            for later in blocks[i + 1 :]:
                prose = not later.lstrip().startswith("|")
                if later.lstrip().startswith("#") or prose and re.search(r"\bbench[/_]", later):
                    break
                (tables if later.lstrip().startswith("|") else sentences).append(later)
            out.append((path, ["\n".join(sentences), *tables]))
    return out


def figures_missing(quoted: str, results: str) -> list[str]:
    """The figures of ``quoted`` that the committed output does not hold: its tables' cells, and
    the "N of M pass" of its sentences.

    A table row's cells (after the first, which names the row) must each be found on one line of
    the output, with all the cell's figures, and the cells' lines in order: so a row read along a
    line of the output and a column read down it (a table printed the other way round) both
    match, and a figure copied from the wrong line does not.
    """
    lines = [set(FIGURE.findall(line)) for line in results.splitlines()]
    missing = []
    for line in quoted.splitlines():
        if not line.lstrip().startswith("|"):
            missing += [m for m in re.findall(r"\d+ of \d+ pass", line) if m not in results]
            continue
        if set(line) <= set("|-: "):
            continue
        at = 0
        for cell in line.strip().strip("|").split("|")[1:]:
            figures = set(FIGURE.findall(cell))
            if not figures:
                continue
            found = next((i for i in range(at, len(lines)) if figures <= lines[i]), None)
            if found is None:
                missing.append(cell.strip())
            else:
                at = found
    return missing


def test_figures_quoted_from_committed_bench_outputs_are_in_them():
    quoted = [(page, path, parts) for page, text in PAGES.items() for path, parts in quoted_results(text)]
    assert quoted, "no page names a committed bench output"
    for page, path, parts in quoted:
        results = REPO / path
        assert results.is_file(), f"{page.name} quotes {path}, which is not committed"
        text = results.read_text()
        for part in parts:
            missing = figures_missing(part, text)
            assert not missing, f"{page.name}: figures not in {path}: {missing}"


def test_the_figure_check_fails_on_a_changed_figure():
    page = (REPO / "docs" / "mesh_files.md").read_text()
    ((path, parts),) = [q for q in quoted_results(page) if q[0].endswith("mesh_corpus.md")]
    results = (REPO / path).read_text()
    table = next(p for p in parts if "blender.obj" in p)
    assert not figures_missing(table, results)
    assert figures_missing(table.replace("| 1.00061 |", "| 1.00016 |"), results) == ["1.00016"] * 2
    assert figures_missing(parts[0].replace("42 of 42 pass", "43 of 43 pass"), results) == ["43 of 43 pass"]
    # A column read down the output (the shading table): a figure from another roughness fails.
    page = (REPO / "docs" / "benchmarks.md").read_text()
    ((path, parts),) = [q for q in quoted_results(page) if q[0].endswith("shading_accuracy.md")]
    results = (REPO / path).read_text()
    table = next(p for p in parts if "| metal |" in p)
    assert not figures_missing(table, results)
    assert figures_missing(table.replace("| 1.2% (0.9%) |", "| 1.1% (0.9%) |"), results) == ["1.1% (0.9%)"]
