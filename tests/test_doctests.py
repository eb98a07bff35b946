"""The docstring examples of every module under src/mimoilc run and give what they show.

``doctest.testmod`` with ``ELLIPSIS | NORMALIZE_WHITESPACE`` on each module; a module without
examples passes trivially (it is still imported, so a broken import fails here). Nothing is
skipped: modules whose optional dependencies are missing fail loudly, as a user would see.
"""

from __future__ import annotations

import doctest
import importlib
import io
from pathlib import Path

import numpy as np
import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "mimoilc"


def _name(path: Path) -> str:
    parts = list(path.relative_to(SRC.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


MODULES = sorted(_name(p) for p in SRC.rglob("*.py") if p.name != "__main__.py")


@pytest.mark.parametrize("name", MODULES)
def test_module_doctests(name):
    module = importlib.import_module(name)
    finder = doctest.DocTestFinder()
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    out = io.StringIO()
    with np.printoptions(legacy="1.25"):  # numpy scalars print as 0.5, not np.float64(0.5)
        for test in finder.find(module, name):
            if test.examples:
                runner.run(test, out=out.write)
    res = runner.summarize(verbose=False)
    assert res.failed == 0, f"{res.failed} of {res.attempted} examples failed:\n{out.getvalue()}"


def test_the_main_functions_have_examples():
    """The main public functions show how they are called (numpydoc Examples section)."""
    import mimoilc

    names = ["design_hinf", "design_mimo_zpetc", "design_multiloop_zpetc", "e3", "tune_q",
             "run_trials", "load_plant", "design"]
    missing = [n for n in names if ">>>" not in (getattr(mimoilc, n).__doc__ or "")]
    assert not missing, f"no Examples section: {missing}"
