"""``mimoilc frf check --q-tune`` as a user runs it: the tuned Q keeps the default margin of
``design --q-tune`` (it was tuned to 1 - 1e-12), and the worst case is never printed as "1"."""

from __future__ import annotations

import contextlib
import io
import json

import numpy as np

from mimoilc import PreviewFilter, StateSpaceModel
from mimoilc.analysis.qtuning import DEFAULT_MARGIN
from mimoilc.cli import main
from mimoilc.cli.frf import _vs_one
from mimoilc.learning import LtiLaw, save_law

TS = 1e-3


def _cli(*args):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main([str(a) for a in args])
    return rc, out.getvalue(), err.getvalue()


def _files(tmp_path):
    g = StateSpaceModel([[0.9]], [[1.0]], [[0.1]], [[0.0]], TS)        # SP: gain 1 at DC
    w = np.linspace(0.01, 3.0, 150)
    data = g.freqresp(w)
    np.savez(tmp_path / "sp.npz", Ts=TS, w=w, data=data, data_std=0.01 * np.abs(data))
    # L = 1 / SP(z) z: exact inverse apart from the delay -> E3 fails only where Q must cut
    L = PreviewFilter(StateSpaceModel([[0.0]], [[0.0]], [[0.0]], [[1.0]], TS), 0)
    save_law(tmp_path / "law.npz", LtiLaw(L))
    return tmp_path / "sp.npz", tmp_path / "law.npz"


def test_q_tune_keeps_the_default_margin(tmp_path):
    sp, law = _files(tmp_path)
    rc, out, err = _cli("frf", "check", sp, "--filter", law, "--q-tune", 2, "--uncertainty", 3,
                        "--json")
    assert rc == 0, err
    d = json.loads(out)
    assert d["holds_on_all"] and d["worst_max"] < 1 - DEFAULT_MARGIN * (1 - 1e-6)
    assert d["worst_max"] > 1 - 2 * DEFAULT_MARGIN  # tuned to the margin, not far below it
    rc, out2, err = _cli("frf", "check", sp, "--filter", law, "--q-tune", 2, "--uncertainty", 3,
                         "--margin", 0.05, "--json")
    assert rc == 0, err
    assert json.loads(out2)["worst_max"] < 0.95
    rc, _, err = _cli("frf", "check", sp, "--filter", law, "--margin", 0.05)
    assert rc == 2 and "--margin applies to --q-tune" in err and err.count("\n") == 1


def test_worst_case_is_not_printed_as_one():
    assert _vs_one(0.999999999998548) == "0.999999999999"  # first length not read as 1
    assert _vs_one(1.0) == "1"
    assert _vs_one(0.9989999) == "0.999"  # six digits when they already tell it from 1
    assert _vs_one(1.0000004) == "1.0000004"
