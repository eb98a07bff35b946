"""``mimoilc sweep`` and the fleet: E6 only for a diagonal ``L``; the finite-trial basis.

``--criterion E6`` with a method whose ``L`` is not diagonal on the inputs (MIMO ZPETC on a
coupled plant) is refused before the sweep (exit 2, one line, no table); a diagonal law keeps
it. A later input whose ``L`` is not diagonal is refused in its own row. ``robust_q`` refuses E6
for a non-diagonal ``L``. The table carries what the finite-trial radius rests on
(``finite_trial_method``, ``finite_trial_norm_bound``, ``finite_trial_radius_check``), checked
against :func:`mimoilc.lifted_convergence`, and the summary counts "not certified" apart.
"""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

import mimoilc as mi
from mimoilc.cli import main
from mimoilc.errors import OptionError
from mimoilc.fleet import SweepSpec, robust_q, summarise, sweep
from mimoilc.studies.example7 import example7_plant


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def plants(tmp_path_factory):
    d = tmp_path_factory.mktemp("sweep_e6")
    G = example7_plant()
    coupled = []
    for k, s in enumerate((1.0, 1.1)):
        g = G.scaled(s)
        p = d / f"coupled{k}.npz"
        np.savez(p, A=g.A, B=g.B, C=g.C, D=g.D, Ts=g.Ts)
        coupled.append(p)
    g1 = mi.StateSpaceModel.from_zpk([], [0.5], 0.5, 1.0)
    g2 = mi.StateSpaceModel.from_zpk([], [0.3], 0.7, 1.0)
    zero = mi.StateSpaceModel.gain(0.0, 1.0)
    diag = mi.StateSpaceModel.from_blocks([[g1, zero], [zero, g2]])
    pd = d / "a_diagonal.npz"
    np.savez(pd, A=diag.A, B=diag.B, C=diag.C, D=diag.D, Ts=diag.Ts)
    return {"dir": d, "coupled": coupled, "diagonal": pd}


def test_e6_for_a_mimo_law_is_refused_before_the_sweep(capsys, plants, tmp_path):
    out_csv = tmp_path / "t.csv"
    code, out, err = run(capsys, "sweep", *plants["coupled"], "--method", "mimo-zpetc",
                         "--q-order", "2", "--q-tune", "--criterion", "E6", "--out", out_csv)
    assert code == 2 and out == "" and err.count("\n") == 1
    assert err.startswith("mimoilc: error: --criterion E6") and "not diagonal" in err
    assert "coupled0.npz" in err and not out_csv.exists()


def test_e6_for_a_diagonal_law_is_its_verdict(capsys, plants, tmp_path):
    out_csv = tmp_path / "t.csv"
    code, out, err = run(capsys, "sweep", *plants["coupled"], "--method", "multiloop-zpetc",
                         "--q-order", "2", "--q-tune", "--criterion", "E6", "--out", out_csv,
                         "--json")
    assert code == 0, err
    s = json.loads(out)
    assert s["n_designed"] == 2 and s["n_refused"] == 0
    rows = list(csv.DictReader(out_csv.open()))
    L = mi.design(example7_plant(), "multiloop-zpetc").filter
    Q = mi.ZeroPhaseFilter.butterworth(2, float(rows[0]["q_cutoff_rad_per_sample"]), 2, 1.0)
    assert float(rows[0]["criterion_max"]) == pytest.approx(
        mi.e6(example7_plant(), L, Q).max, rel=1e-6)


def test_a_later_non_diagonal_input_is_refused_in_its_row(plants):
    # the diagonal plant sorts first: MIMO ZPETC inverts it by a diagonal L
    files = [str(plants["diagonal"]), str(plants["coupled"][0])]
    rows = sweep(files, SweepSpec("mimo-zpetc", q_order=2, q_tune=True, criterion="E6"))
    assert rows[0]["error"] == "" and rows[0]["criterion_holds"] is True
    assert rows[1]["error"].startswith("OptionError: --criterion E6")
    assert "not diagonal" in rows[1]["error"] and rows[1]["criterion_max"] is None


def test_robust_q_refuses_e6_for_a_mimo_law():
    G = example7_plant()
    L = mi.design(G, "mimo-zpetc").filter
    with pytest.raises(OptionError, match="not diagonal"):
        robust_q([("a", G), ("b", G.scaled(1.1))], L, 2, criterion="E6")
    Ld = mi.design(G, "multiloop-zpetc").filter
    law = robust_q([("a", G), ("b", G.scaled(1.1))], Ld, 2, criterion="E6")
    assert all(v < 1 for v in law.member_max.values())


def test_finite_trial_basis_columns(capsys, plants, tmp_path):
    out_csv = tmp_path / "t.csv"
    code, out, err = run(capsys, "sweep", *plants["coupled"], "--method", "mimo-zpetc",
                         "--q-order", "2", "--q-tune", "--trial-length", "40", "--out", out_csv)
    assert code == 0, err
    assert "shown to converge on" in out
    rows = list(csv.DictReader(out_csv.open()))
    for row, s in zip(rows, (1.0, 1.1)):
        g = example7_plant().scaled(s)
        L = mi.design(g, "mimo-zpetc").filter  # each input gets its own design
        Q = mi.ZeroPhaseFilter.butterworth(2, float(row["q_cutoff_rad_per_sample"]), 2, 1.0)
        lc = mi.lifted_convergence(g, L, Q, 40)
        assert row["finite_trial_method"] == lc.method == "dense"  # N q = 80
        assert row["finite_trial_radius_check"] == lc.radius_check
        assert float(row["finite_trial_norm_bound"]) == pytest.approx(lc.norm_bound, rel=1e-9)
        assert row["finite_trial_converges"] == {True: "true", False: "false", None: ""}[
            lc.converges]


def test_summary_counts_not_certified_apart():
    spec = SweepSpec("mimo-zpetc", trial_length=50)
    base = {"error": "", "criterion_max": 0.5, "criterion_holds": True, "criterion_worst_w": 1.0,
            "trial_length": 50, "q_cutoff_hz": None, "final_error_norm": None, "seconds": 0.1}
    rows = [dict(base, input=f"p{k}", finite_trial_converges=c)
            for k, c in enumerate((True, None, False, True))]
    s = summarise(rows, spec)
    assert (s["n_finite_trial_checked"], s["n_finite_trial_converges"],
            s["n_finite_trial_not_certified"]) == (4, 2, 1)
