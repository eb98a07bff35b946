"""Start-up without ``scipy.signal`` and python-control (issue 12: ``mimoilc printer`` in 5 s).

``scipy.signal`` costs over a second to import (scipy 1.17 parses every docstring for its
array-API decorators and pulls in ``scipy.stats`` and ``scipy.interpolate``), python-control
another half second. The library's filters, recursions, Butterworth sections and the lead
feedback are computed without them (:mod:`mimoilc.core.recursions`,
:mod:`mimoilc.core.sections`, :mod:`mimoilc.core.feedback`); type checks against their model
classes look in ``sys.modules`` first. Each check runs in a fresh interpreter.
"""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

ENV = {**os.environ, "PYTHONWARNINGS": "ignore", "MPLBACKEND": "Agg"}
HEAVY = ("scipy.signal", "control", "scipy.stats", "scipy.interpolate")
REPORT = f"print(sorted(m for m in {HEAVY!r} if m in sys.modules))"


def _fresh(code: str, timeout: float = 600) -> list[str]:
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=timeout, env=ENV)
    assert p.returncode == 0, p.stderr[-3000:]
    return p.stdout.strip().splitlines()


def test_importing_every_public_name_and_subpackage_imports_neither():
    out = _fresh("import sys, mimoilc\n"
                 "for name in mimoilc.__all__:\n"
                 "    getattr(mimoilc, name)\n"
                 "import mimoilc.core, mimoilc.analysis, mimoilc.inversion, mimoilc.hinf\n"
                 "import mimoilc.methods, mimoilc.io, mimoilc.learning, mimoilc.ident\n"
                 "import mimoilc.studies.printer.study, mimoilc.cli.studies\n" + REPORT)
    assert out[-1] == "[]"


def test_the_printer_loop_filters_and_a_trial_import_neither():
    # what used scipy.signal or python-control: the lead feedback (Tustin), Butterworth Q in
    # sections, Q applied to a trial, simulation, to_model, the finite-trial operator
    code = """
import sys
import numpy as np
from mimoilc.studies.printer.study import PrinterSetup
from mimoilc.core.filters import ZeroPhaseFilter
from mimoilc.core.systems import StateSpaceModel
from mimoilc.analysis.trialmap import TrialMap
from mimoilc.core.filters import PreviewFilter
su = PrinterSetup(2001)
Q = ZeroPhaseFilter.butterworth(3, n_channels=2, Ts=su.Ts, cutoff_hz=17.7)
y = Q.apply(su.reference)
e = su.loop.SP.simulate(su.reference)
m = Q.to_model()
sp = StateSpaceModel.from_zpk([], [0.5], 0.5, 1e-3)
M = TrialMap(sp, PreviewFilter(StateSpaceModel.gain(1.0, 1e-3), 1), None, 50)
print(y.shape, e.shape, m.n_states, M.operator().shape)
""" + REPORT
    out = _fresh(code)
    assert out[0] == "(2001, 2) (2001, 2) 8 (50, 50)"  # 2 sections of 2 states per channel
    assert out[-1] == "[]"


def test_a_scipy_dlti_is_still_accepted_once_the_user_imported_scipy_signal():
    out = _fresh("import sys, scipy.signal, mimoilc\n"
                 "m = mimoilc.as_model(scipy.signal.dlti([0.5], [1.0, -0.5], dt=1e-3))\n"
                 "print(m.shape, m.Ts, m.n_states)\n"
                 "try:\n"
                 "    mimoilc.as_model(scipy.signal.lti([1.0], [1.0, 1.0]))\n"
                 "except mimoilc.ContinuousTimeError as exc:\n"
                 "    print('refused:', exc)\n")
    assert out[0] == "(1, 1) 0.001 1"
    assert out[1].startswith("refused: continuous-time scipy.signal.lti")


@pytest.mark.slow
def test_mimoilc_printer_end_to_end_imports_neither(tmp_path):
    code = ("import sys\nfrom mimoilc.cli import main\n"
            f"rc = main(['printer', '--out', {str(tmp_path / 'out')!r}, '--trials', '3'])\n"
            "assert rc == 0, rc\n" + REPORT)
    out = _fresh(code, timeout=1200)
    assert out[-1] == "[]", out
    assert (tmp_path / "out" / "summary.json").is_file()
