"""Sphinx configuration of the mimoilc documentation (built with ``make docs``).

No network at build time: no intersphinx, MathJax is only referenced by the pages (loaded by the
reader's browser), tutorials are executed locally by myst-nb.
"""

from __future__ import annotations

import os
import sys

sys.path.insert(0, os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "src")))

project = "mimoilc"
author = "the mimoilc developers"
copyright = "2026, the mimoilc developers"  # noqa: A001

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
    "myst_nb",
]

source_suffix = {".rst": "restructuredtext", ".md": "myst-nb"}
exclude_patterns = ["_build", "_templates", "ARCHITECTURE.md", "mutation.md", "**/.ipynb_checkpoints",
                    "jupyter_execute"]
master_doc = "index"
templates_path = ["_templates"]

# executed tutorials: fail the build on an error in a cell. A tutorial is executed in every
# fresh build folder (CI, tests/test_docs_build.py) and again whenever its code *or the library*
# changed: jupyter-cache keys the outputs on the notebook's code, and the cache lives in a folder
# named after a digest of every file under src/mimoilc (set in setup() below), so outputs shown
# are always those of the current code with the current library. ``make docs -j auto`` executes
# the tutorials in parallel.
nb_execution_mode = "cache"
nb_execution_timeout = 600
nb_execution_raise_on_error = True
nb_merge_streams = True

myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence"]
myst_heading_anchors = 3

autosummary_generate = True
autodoc_typehints = "none"
autodoc_default_options = {"members": False}
# classes: numpydoc's summary tables of the public methods and properties (linking to their
# entries, which autodoc :members: writes on the same page; see the module template)
numpydoc_show_class_members = True
numpydoc_show_inherited_class_members = True
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
numpydoc_validation_checks: set[str] = set()

html_theme = "alabaster"
html_static_path: list[str] = []
html_theme_options = {"description": "Multivariable iterative learning control",
                      "fixed_sidebar": True}
nitpicky = False
suppress_warnings = ["mystnb.unknown_mime_type"]


def _skip_non_public(app, what, name, obj, skip, options):
    """The API pages list what a module exports: a module-level function or class that is not
    in its module's ``__all__`` (an internal helper) is left out. Methods are not affected."""
    import importlib

    modname = getattr(obj, "__module__", None)
    if not modname or not str(modname).startswith("mimoilc") or getattr(obj, "__qualname__", "") != name:
        return None
    try:
        mod = importlib.import_module(modname)
    except ImportError:
        return None
    public = getattr(mod, "__all__", None)
    if public is not None and getattr(mod, name, None) is obj and name not in public:
        return True
    return None


def _library_digest() -> str:
    """SHA-256 (16 hex digits) of the names and bytes of every file under src/mimoilc."""
    import hashlib
    from pathlib import Path

    src = Path(__file__).resolve().parent.parent / "src" / "mimoilc"
    h = hashlib.sha256()
    for p in sorted(src.rglob("*.py")):
        h.update(p.relative_to(src).as_posix().encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:16]


def _execution_cache(app, config):
    """The tutorials' execution cache: ``<build>/.jupyter_cache/<library digest>``.

    The caches of other digests (an older library) can never be used again: they are removed,
    so the build folder keeps one cache instead of one per library change."""
    import re
    import shutil
    from pathlib import Path

    root = Path(app.outdir).resolve().parent / ".jupyter_cache"
    digest = _library_digest()
    if root.is_dir():
        for old in root.iterdir():
            if old.is_dir() and old.name != digest and re.fullmatch(r"[0-9a-f]{16}", old.name):
                shutil.rmtree(old, ignore_errors=True)
    config.nb_execution_cache_path = str(root / digest)


def _execute_in_parallel(app):
    """Execute the tutorials that are not in the cache yet, one process per core, before the
    pages are read (builder-inited).

    Sphinx's parallel read hands consecutive pages to one process, so the tutorials (all under
    ``tutorials/``) would otherwise execute one after the other. Here jupyter-cache's
    ``local-parallel`` executor runs them at the same time, each in its own folder as myst-nb
    does, and caches the outputs; myst-nb then finds every one in the cache (keyed on the code)
    and executes nothing. A tutorial that fails here is not cached: myst-nb executes it again
    while reading and fails the build with its error, as without this step.
    """
    import logging
    from pathlib import Path

    from jupyter_cache import get_cache
    from jupyter_cache.executors import load_executor
    from sphinx.util.matching import Matcher

    if app.config.nb_execution_mode != "cache":
        return
    src = Path(app.srcdir)
    excluded = Matcher(app.config.exclude_patterns)
    notebooks = [p for p in sorted(src.rglob("*.md"))
                 if not excluded(p.relative_to(src).as_posix())
                 and "```{code-cell}" in p.read_text(encoding="utf-8")]
    if not notebooks:
        return
    cache = get_cache(app.config.nb_execution_cache_path)
    uris = [cache.add_nb_to_project(str(p), read_data={"name": "myst_nb_md",
                                                        "type": "plugin"}).uri
            for p in notebooks]
    log = logging.getLogger("mimoilc.docs.execute")  # a plain logger: the executor reads .level
    log.setLevel(logging.WARNING)
    load_executor("local-parallel", cache=cache, logger=log).run_and_cache(
        filter_uris=uris, timeout=app.config.nb_execution_timeout, allow_errors=False)


def setup(app):
    app.connect("autodoc-skip-member", _skip_non_public)
    app.connect("config-inited", _execution_cache)
    app.connect("builder-inited", _execute_in_parallel)
