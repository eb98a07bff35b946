"""Start-up of ``mimoilc printer``: the study's imports leave out what it never uses.

The printer command is CPU-bound on both cores (this process and the figure worker), so its
start-up matters (issue 12). ``scipy.fft`` (it pulls ``scipy.special``), python-flint,
``scipy.sparse``/``scipy.sparse.linalg``, tqdm, ``scipy.io``, ``mimoilc.ident`` and clarabel
serve other paths (the exact Smith route, extended-precision modal forms, the Krylov route,
progress bars, ``.mat`` files, FRF files, the convex H-infinity fallback): each is imported by
the function that needs it. A fresh interpreter imports what ``cli.studies.cmd_printer``
imports and lists which of them came in; the second test shows the check can fail.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

ENV = {**os.environ, "PYTHONWARNINGS": "ignore"}

#: Imported by nothing on the printer command's import path.
NOT_IMPORTED = ("scipy.fft", "scipy.special", "flint", "scipy.sparse", "tqdm", "scipy.io",
                "mimoilc.ident", "clarabel")

#: What cmd_printer imports before the run (the command line's own module first).
PRINTER_IMPORTS = ("import mimoilc.cli.studies; "
                   "from mimoilc.studies._render import FigureRenderer; "
                   "from mimoilc.core.result import jsonable; "
                   "from mimoilc.studies.printer.study import run_printer_study")


def _imported_after(code: str) -> list[str]:
    """Which of :data:`NOT_IMPORTED` a fresh interpreter holds after running ``code``."""
    probe = f"import json, sys; {code}; print(json.dumps([m for m in {NOT_IMPORTED!r} " \
            "if m in sys.modules]))"
    p = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                       timeout=300, env=ENV)
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout.strip().splitlines()[-1])


def test_printer_study_imports_none_of_the_slow_optional_modules():
    assert _imported_after(PRINTER_IMPORTS) == []


def test_the_probe_sees_them_when_imported():
    got = _imported_after(PRINTER_IMPORTS + "; import scipy.fft, flint, tqdm")
    assert got == ["scipy.fft", "scipy.special", "flint", "tqdm"]
