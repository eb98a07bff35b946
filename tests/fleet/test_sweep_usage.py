"""Found by running ``mimoilc sweep`` as a user: a robust law whose cut-off is the top of the
search range names no limiting input; its verification is the refined one of design/check;
an output path that cannot be written is refused before the sweep runs."""

from __future__ import annotations

import contextlib
import io

import numpy as np
import pytest

import mimoilc as mi
from mimoilc.analysis.criteria import criterion
from mimoilc.cli import main
from mimoilc.fleet import robust as robust_mod
from mimoilc.fleet.robust import TOP_CUTOFF, robust_q

TS = 1e-3


def _stage(scale: float) -> mi.StateSpaceModel:
    A = np.diag([0.9, 0.8])
    B = scale * np.array([[0.1, 0.02], [0.01, 0.2]])
    return mi.StateSpaceModel(A, B, np.eye(2), np.zeros((2, 2)), TS)


def _cli(*args):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main([str(a) for a in args])
    return rc, out.getvalue(), err.getvalue()


def test_robust_law_at_the_top_of_the_range_names_no_limiting_input(tmp_path):
    members = [("a", _stage(1.0)), ("b", _stage(1.0 + 1e-9))]
    L = mi.design(members[0][1], "mimo-zpetc").filter
    law = robust_q(members, L, 2)
    assert law.cutoff == pytest.approx(TOP_CUTOFF) and law.at_search_top
    # verified as design/check verify it (refined between grid points)
    for name, sp in members:
        assert law.member_max[name] == criterion("E3", sp, L, law.Q).max
    # a member that needs a lower cut-off (one more sample of delay) does limit it
    late = ("late", mi.StateSpaceModel.delay(1, 2, TS) @ _stage(1.0))
    law2 = robust_q([*members, late], L, 2)
    assert not law2.at_search_top and law2.limiting == "late" and law2.cutoff < TOP_CUTOFF


def test_cli_says_no_input_limits_the_robust_law(tmp_path):
    for k in range(2):
        g = _stage(1.0 + 1e-9 * k)
        np.savez(tmp_path / f"m{k}.npz", A=g.A, B=g.B, C=g.C, D=g.D, Ts=TS)
    rc, out, err = _cli("sweep", tmp_path, "--method", "mimo-zpetc", "--q-order", 2,
                        "--q-tune", "--robust-law", tmp_path / "law.npz",
                        "--out", tmp_path / "t.csv")
    assert rc == 0, err
    assert "limited by no input (the top of the searched range" in out
    assert "limited by " + str(tmp_path) not in out


@pytest.mark.parametrize("extra, phrase", [
    (["--out", "{d}/nofolder/t.csv"], "does not exist"),
    (["--out", "{d}"], "must end in .csv or .parquet"),
    (["--out", "{d}/t.csv", "--robust-law", "{d}/nofolder/law.npz"], "does not exist"),
    (["--out", "{d}/t.csv", "--robust-law", "{d}/law.txt"], "must end in .npz or .mat"),
    (["--out", "{d}/t.csv", "--robust-law", "{d}"], "is a folder"),
])
def test_unwritable_outputs_are_refused_before_the_sweep(tmp_path, monkeypatch, extra, phrase):
    g = _stage(1.0)
    np.savez(tmp_path / "m.npz", A=g.A, B=g.B, C=g.C, D=g.D, Ts=TS)
    import mimoilc.cli.sweep as cli_sweep

    def no_sweep(*a, **k):
        raise AssertionError("the sweep ran before the output was checked")

    monkeypatch.setattr(cli_sweep, "sweep", no_sweep)
    args = [a.format(d=tmp_path) for a in extra]
    rc, out, err = _cli("sweep", tmp_path / "m.npz", "--method", "mimo-zpetc", "--q-order", 2,
                        "--q-tune", *args)
    assert rc == 2 and out == "" and err.count("\n") == 1 and phrase in err, err


def test_robust_module_exports():
    assert robust_mod.TOP_CUTOFF == 0.999 * np.pi


def test_no_dask_notice_is_a_line_of_its_own(tmp_path, monkeypatch):
    from mimoilc.fleet import engine

    monkeypatch.setattr(engine, "dask_available", lambda: False)
    for k in range(2):
        g = _stage(1.0 + 0.01 * k)
        np.savez(tmp_path / f"m{k}.npz", A=g.A, B=g.B, C=g.C, D=g.D, Ts=TS)
    rc, out, err = _cli("sweep", tmp_path, "--method", "mimo-zpetc", "--q-order", 2,
                        "--q-cutoff", 1.0, "--scheduler", "processes", "--out",
                        tmp_path / "t.csv")
    assert rc == 0, err
    lines = [seg.strip() for ln in err.split("\n") for seg in ln.split("\r")]
    assert any(seg.startswith("mimoilc: dask.distributed is not installed") and
               seg.endswith("running the sweep serially in this process") for seg in lines), err


@pytest.mark.parametrize("method", ["frf-inverse", "norm-optimal"])
def test_laws_without_an_lti_filter_are_refused_in_one_line(tmp_path, method):
    """A sweep judges LTI learning filters with E3-E8; the FFT and Riccati laws have no
    such filter (this used to end in 'internal error: AttributeError')."""
    plant = tmp_path / "sp.npz"
    np.savez(plant, A=[[0.5]], B=[[1.0]], C=[[0.5]], D=[[0.0]], Ts=TS)
    rc, out, err = _cli("sweep", plant, "--method", method, "--out", tmp_path / "rows.csv")
    assert rc == 2 and out == ""
    assert err.count("\n") == 1 and "not an LTI learning filter" in err
    assert "internal error" not in err and not (tmp_path / "rows.csv").exists()
    with pytest.raises(mi.OptionError, match="mimo-zpetc"):
        mi.fleet.table.SweepSpec(method)
