"""The docstring examples of every flashtex module, run as one test per module.

Modules are imported by their package name (``flashtex.render.raster``), as users import them, so the
examples see the same classes as the rest of the library.
"""

from __future__ import annotations

import doctest
import importlib
import pkgutil
import types
from pathlib import Path

import pytest

import flashtex

# __main__ runs the command line when imported.
ALL_MODULES = sorted(
    m.name for m in pkgutil.walk_packages(flashtex.__path__, "flashtex.") if not m.name.endswith(".__main__")
)


def has_examples(name: str) -> bool:
    finder = doctest.DocTestFinder()
    return any(t.examples for t in finder.find(importlib.import_module(name), name))


# Only modules with examples are tests of their own: one without would pass having checked nothing.
MODULES = [name for name in ALL_MODULES if has_examples(name)]


def run_examples(module: types.ModuleType) -> tuple[int, int, str]:
    """(failed, attempted, report) of the examples in ``module`` and its members."""
    lines: list[str] = []
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS)
    for test in doctest.DocTestFinder().find(module, module.__name__):
        runner.run(test, out=lines.append)
    result = runner.summarize(verbose=False)
    return result.failed, result.attempted, "".join(lines)


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    failed, _, report = run_examples(importlib.import_module(name))
    assert failed == 0, report


def test_the_library_has_examples_and_every_module_is_listed():
    root = Path(flashtex.__file__).parent
    on_disk = {
        "flashtex." + ".".join(p.relative_to(root).with_suffix("").parts).removesuffix(".__init__")
        for p in root.rglob("*.py")
        if p.name != "__main__.py"
    } - {"flashtex.__init__", "flashtex"}
    assert set(ALL_MODULES) == on_disk
    attempted = sum(run_examples(importlib.import_module(n))[1] for n in MODULES)
    assert attempted >= 60, attempted
    assert len(MODULES) >= 20, MODULES


def test_a_wrong_example_fails():
    planted = types.ModuleType("planted")
    planted.__doc__ = ">>> 1 + 1\n3\n"
    failed, attempted, report = run_examples(planted)
    assert (failed, attempted) == (1, 1) and "Expected:\n    3\nGot:\n    2" in report
