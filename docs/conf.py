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

# executed tutorials: run at every build, fail the build on an error in a cell
nb_execution_mode = "force"
nb_execution_timeout = 600
nb_execution_raise_on_error = True
nb_merge_streams = True

myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence"]
myst_heading_anchors = 3

autosummary_generate = True
autodoc_typehints = "none"
autodoc_default_options = {"members": False}
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
numpydoc_validation_checks: set[str] = set()

html_theme = "alabaster"
html_static_path: list[str] = []
html_theme_options = {"description": "Multivariable iterative learning control",
                      "fixed_sidebar": True}
nitpicky = False
suppress_warnings = ["mystnb.unknown_mime_type"]
