"""``mimoilc frf``: excite -> simulate -> estimate -> fit -> check, and bad input (exit 2)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import naive_simulate, random_stable_model

import mimoilc as mi
from mimoilc.cli import main
from mimoilc.ident.frffile import read_signals_csv, write_frf, write_signals_csv
from mimoilc.io import read_frf
from mimoilc.learning.frf_inverse import design_frf_inverse
from mimoilc.learning.lawfile import save_law

TS = 1e-3


@pytest.fixture
def measured(tmp_path, rng, capsys):
    """Two orthogonal experiments on a 2x2 plant with noise, estimated to g.npz."""
    g = random_stable_model(rng, 4, 2, 2, Ts=TS, radius=0.7)
    assert main(["frf", "excite", "--Ts", "0.001", "--channels", "2", "--period", "200",
                 "--periods", "6", "--band", "5", "400", "--amplitude", "1", "0.5",
                 "--out", str(tmp_path / "ex"), "--json"]) == 0
    desc = json.loads(capsys.readouterr().out)
    assert desc["orthogonal"] == "hadamard" and len(desc["files"]) == 2
    args = ["frf", "estimate", "--Ts", "0.001", "--period", "200"]
    for e in (1, 2):
        u = read_signals_csv(tmp_path / "ex" / f"u_{e}.csv")
        np.testing.assert_allclose(np.sqrt(np.mean(u ** 2, axis=0)), [1.0, 0.5])
        y = naive_simulate(g.A, g.B, g.C, g.D, u) + 0.01 * rng.standard_normal((u.shape[0], 2))
        write_signals_csv(tmp_path / f"y_{e}.csv", y, ["y_1", "y_2"])
        args += ["--experiment", str(tmp_path / "ex" / f"u_{e}.csv"), str(tmp_path / f"y_{e}.csv")]
    assert main(args + ["--out", str(tmp_path / "g.npz"), "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    return g, tmp_path, args, rep


def test_estimate_fit_check_end_to_end(measured, capsys):
    g, d, args, rep = measured
    assert rep["noise_rms"] == pytest.approx([0.01, 0.01], rel=0.15)
    frf = read_frf(d / "g.npz")
    z = np.abs(frf.data - g.freqresp(frf.w)) / frf.data_std
    assert np.mean(z < 3) >= 0.9
    assert main(["frf", "fit", str(d / "g.npz"), "--auto", "--out", str(d / "plant.npz"),
                 "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    plant = mi.io.load_plant(d / "plant.npz")
    assert plant.is_stable() and s["stable"] is True
    assert s["fraction_within_3_std"] >= 0.9
    # a law designed from the FRF, checked robustly on two "machines"
    law = design_frf_inverse(frf, mi.ZeroPhaseFilter.butterworth(2, 1.0, 2, TS)).law
    save_law(d / "law.npz", law)
    write_frf(d / "g2.csv", mi.FRF(frf.w, 1.1 * frf.data, TS, frf.data_std))
    assert main(["frf", "check", str(d / "g.npz"), str(d / "g2.csv"), "--filter",
                 str(d / "law.npz"), "--uncertainty", "3", "--json"]) == 0
    c = json.loads(capsys.readouterr().out)
    assert len(c["frfs"]) == 2 and c["worst_frf"].endswith("g2.csv")
    assert "finite trials not checked" in c["scope"]
    assert c["frfs"][0]["coverage_per_entry"] == pytest.approx(1 - np.exp(-9))


def _err(capsys):
    return capsys.readouterr().err


@pytest.mark.parametrize("mutate,match", [
    (lambda y: y[:-1], "input samples but"),
    (lambda y: np.where(np.arange(y.size).reshape(y.shape) == 5, np.nan, y), "NaN"),
])
def test_estimate_bad_signals_exit_2_no_file(measured, capsys, mutate, match):
    g, d, args, _ = measured
    y = read_signals_csv(d / "y_1.csv")
    bad = mutate(y)
    (d / "bad.csv").write_text("y_1, y_2\n" + "\n".join(
        ", ".join("nan" if np.isnan(v) else repr(float(v)) for v in row) for row in bad) + "\n")
    a = list(args)
    a[a.index(str(d / "y_1.csv"))] = str(d / "bad.csv")
    assert main(a + ["--out", str(d / "new.npz")]) == 2
    e = _err(capsys)
    assert e.startswith("mimoilc: error:") and match in e
    assert not (d / "new.npz").exists()


def test_estimate_period_not_dividing_and_too_few_experiments(measured, capsys):
    g, d, args, _ = measured
    a = list(args)
    a[a.index("200")] = "350"
    assert main(a + ["--out", str(d / "new.npz")]) == 2
    assert "does not divide" in _err(capsys)
    one = args[:6] + args[6:9]
    assert main(one + ["--out", str(d / "new.npz")]) == 2
    assert "at least 2 experiments" in _err(capsys)
    assert not (d / "new.npz").exists()


@pytest.mark.parametrize("rows,match", [
    ("1, 1, 0\n1, 1, 0\n", "duplicate"),
    ("2, 1, 0\n1, 1, 0\n", "increase"),
    ("1, 1, 0\n700, 1, 0\n", "Nyquist"),
    ("1, nan, 0\n2, 1, 0\n", "NaN"),
])
def test_fit_bad_frf_csv_exit_2(tmp_path, capsys, rows, match):
    (tmp_path / "g.csv").write_text("# Ts = 0.001\nfreq_hz, re_11, im_11\n" + rows)
    assert main(["frf", "fit", str(tmp_path / "g.csv"), "--order", "2", "--out",
                 str(tmp_path / "p.npz")]) == 2
    assert match in _err(capsys)
    assert not (tmp_path / "p.npz").exists()


def test_excite_bad_band_exit_2(tmp_path, capsys):
    assert main(["frf", "excite", "--Ts", "0.001", "--channels", "2", "--period", "100",
                 "--periods", "2", "--band", "10", "900", "--out", str(tmp_path / "x")]) == 2
    assert "Nyquist" in _err(capsys)
    assert not (tmp_path / "x").exists()


def test_design_and_check_on_measured_frfs(tmp_path, rng, capsys):
    """design FRF --method frf-inverse --q-tune; design PLANT --q-tune --tune-on FRF...;
    check FRF1 FRF2 --uncertainty K: worst case and where."""
    sp = mi.StateSpaceModel(np.diag([0.6, 0.3]), np.array([[1.0, 0.3], [0.2, 1.0]]), np.eye(2),
                            np.zeros((2, 2)), TS)
    np.savez(tmp_path / "plant.npz", A=sp.A, B=sp.B, C=sp.C, D=sp.D, Ts=TS)
    w = np.linspace(0.02, 3.0, 120)
    H = sp.freqresp(w)
    std = 0.02 * np.abs(H) + 1e-3
    write_frf(tmp_path / "a.npz", mi.FRF(w, H, TS, std))
    write_frf(tmp_path / "b.csv", mi.FRF(w, 1.3 * H, TS, std))
    assert main(["design", str(tmp_path / "a.npz"), "--method", "frf-inverse", "--q-order", "2",
                 "--q-tune", "--uncertainty", "2", "--save", str(tmp_path / "inv.npz"),
                 "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["robust_holds"] is True and d["finite_trial_checked"] is False
    assert d["robust_max"] < 1
    assert main(["design", str(tmp_path / "plant.npz"), "--method", "mimo-zpetc", "--q-order",
                 "2", "--q-tune", "--tune-on", str(tmp_path / "a.npz"), str(tmp_path / "b.csv"),
                 "--save", str(tmp_path / "z.npz"), "--json"]) == 0
    z = json.loads(capsys.readouterr().out)
    assert z["tune_worst_frf"].endswith("b.csv") and z["tune_worst_max"] < 1
    assert main(["check", str(tmp_path / "a.npz"), str(tmp_path / "b.csv"), "--filter",
                 str(tmp_path / "z.npz"), "--uncertainty", "2", "--json"]) == 0
    c = json.loads(capsys.readouterr().out)
    assert c["worst_frf"].endswith("b.csv")
    assert {f["name"] for f in c["frfs"]} == {str(tmp_path / "a.npz"), str(tmp_path / "b.csv")}
    # a model-based method on an FRF is refused with a pointer to the fit
    assert main(["design", str(tmp_path / "a.npz"), "--method", "mimo-zpetc"]) == 2
    assert "frf fit" in capsys.readouterr().err
