"""``mimoilc campaign`` through the command line only: a machine that is not the design model,
every bad measurement (exit 2, one line, store unchanged), idempotent next, guard, limits,
discard, report, export round trips, simulate on loop and SP files, a non-square law."""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.io
from campaign_support import (
    A_TRUE,
    B_TRUE,
    C2,
    D2,
    TS,
    cli,
    dump,
    lti_law,
    machine,
    smooth_e0,
    write_csv,
    write_files,
)
from conftest import naive_simulate

from mimoilc.analysis.trials import IlcProblem, run_trials
from mimoilc.core.filters import PreviewFilter
from mimoilc.core.systems import StateSpaceModel
from mimoilc.learning import LtiLaw, load_law, save_law
from mimoilc.learning.campaign import Campaign
from mimoilc.learning.signals import read_signal

N = 80


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    return write_files(tmp_path_factory.mktemp("files"))


def init(tmp_path, files, *extra):
    d = tmp_path / "camp"
    rc, out, err = cli("campaign", "init", d, "--law", files["law"], "--trial-length", N,
                       "--json", *extra)
    assert rc == 0, err
    return d, json.loads(out)


def trial(d, tmp_path, mach, j):
    """One trial as an engineer runs it: next -> FF.csv -> machine -> E.csv -> record."""
    rc, out, err = cli("campaign", "next", d, "--out", tmp_path / f"f{j}.csv", "--json")
    assert rc == 0, err
    f = read_signal(tmp_path / f"f{j}.csv", N, 2, kind="f")
    write_csv(tmp_path / f"e{j}.csv", mach(f), "x [m],y [m]")
    rc, out, err = cli("campaign", "record", d, "--error", tmp_path / f"e{j}.csv", "--json")
    assert rc == 0, err
    return json.loads(out)


def test_learning_on_a_machine_that_is_not_the_model(tmp_path, files):
    d, info = init(tmp_path, files)
    assert (info["n_inputs"], info["n_outputs"], info["n_samples"]) == (2, 2, N)
    e0 = smooth_e0(N)
    mach = machine(e0)
    norms = [trial(d, tmp_path, mach, j)["error_norm"] for j in range(8)]
    assert norms[-1] < 0.1 * norms[0]
    # the same campaign written out by hand, on the same machine: equal bit for bit
    law = load_law(files["law"])
    f = np.zeros((N, 2))
    for j in range(8):
        e = mach(f)
        assert norms[j] == np.linalg.norm(e, 2)
        f = law.update(f, e, j)
    rc, out, _ = cli("campaign", "next", d, "--out", tmp_path / "last.npy")
    assert np.load(tmp_path / "last.npy").tobytes() == f.tobytes()
    rc, out, _ = cli("campaign", "status", d, "--json")
    st = json.loads(out)
    assert st["n_trials"] == 8 and len(st["error_norm"]) == 8 and len(st["rms"][0]) == 2
    assert st["best_trial"] == int(np.argmin(st["error_norm"]))
    assert st["verdict"] in ("learning", "not improving")
    rc, out, _ = cli("campaign", "status", d)
    assert rc == 0 and "verdict:" in out


def test_next_is_idempotent(tmp_path, files):
    d, _ = init(tmp_path, files)
    cli("campaign", "next", d, "--out", tmp_path / "a.csv")
    cli("campaign", "next", d, "--out", tmp_path / "b.csv")
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()
    assert read_signal(tmp_path / "a.csv", N, 2, kind="f").tobytes() == np.zeros((N, 2)).tobytes()
    assert (tmp_path / "a.csv").read_text().startswith("Fx [N],Fy [N]\n")


def _bad_files(tmp_path):
    ok = smooth_e0(N)
    nan = ok.copy()
    nan[5, 1] = np.nan
    (tmp_path / "garbage.npy").write_bytes(b"\x00\x01 not an array")
    (tmp_path / "text.csv").write_text("x,y\n" + "1,2\n" * 10 + "1,oops\n" + "1,2\n" * 69)
    return {
        "wrong length": (write_csv(tmp_path / "short.csv", ok[:-1]), "80 samples"),
        "wrong channel count": (write_csv(tmp_path / "wide.csv", np.c_[ok, ok[:, 0]]),
                                "2 channel"),
        "NaN": (write_csv(tmp_path / "nan.csv", nan), "NaN or inf at sample 5, channel 1"),
        "unreadable": (tmp_path / "garbage.npy", "cannot read"),
        "missing": (tmp_path / "absent.csv", "no such file"),
        "text in a number": (tmp_path / "text.csv", "line 12, column 2: 'oops'"),
        "other channels": (write_csv(tmp_path / "names.csv", ok, "z [m],y [m]"),
                           "channel names z, y do not match"),
    }


def test_every_bad_measurement_is_refused(tmp_path, files):
    d, _ = init(tmp_path, files)
    good = write_csv(tmp_path / "good.csv", smooth_e0(N))
    before = dump(d)
    rc, out, err = cli("campaign", "record", d, "--error", good)
    assert rc == 2 and out == ""
    assert err.count("\n") == 1 and "no feedforward handed out for trial 0" in err
    assert dump(d) == before
    cli("campaign", "next", d, "--out", tmp_path / "f.csv")
    before = dump(d)
    for cause, (path, msg) in _bad_files(tmp_path).items():
        rc, out, err = cli("campaign", "record", d, "--error", path)
        assert rc == 2, cause
        assert err.startswith("mimoilc: error: ") and err.count("\n") == 1, (cause, err)
        assert msg in err, (cause, err)
        assert dump(d) == before, cause
    rc, _, err = cli("campaign", "record", d, "--error", good)
    assert rc == 0, err


def test_guard_and_limits(tmp_path, files):
    d, info = init(tmp_path, files, "--limit", 2.0, 0.9, "--guard", 3)
    assert info["limits"] == [2.0, 0.9] and info["guard"] == 3.0
    e0 = smooth_e0(N)
    good = machine(e0)
    for j in range(3):
        assert trial(d, tmp_path, good, j)["guard"] is None
    # the machine turns unstable: the error grows 100x
    rec = trial(d, tmp_path, lambda f: 100.0 * good(f) + 100.0 * e0, 3)
    assert rec["verdict"] == "diverging" and rec["guard"]["overall"]
    rc, out, err = cli("campaign", "next", d, "--out", tmp_path / "g.npy", "--json")
    nxt = json.loads(out)
    assert nxt["source"] == f"guard: best trial {rec['best_trial']}"
    h = Campaign.open(d).history
    assert np.load(tmp_path / "g.npy").tobytes() == h.f[rec["best_trial"]].tobytes()
    assert np.all(np.abs(h.f) <= [2.0, 0.9])
    rc, out, _ = cli("campaign", "next", d, "--out", tmp_path / "forced.npy", "--force", "--json")
    assert json.loads(out)["source"] == "law (forced past the guard)"
    rc, out, _ = cli("campaign", "status", d, "--json")
    st = json.loads(out)
    assert st["verdict"] == "diverging" and st["guard_events"][0]["trial"] == 3
    assert st["clipping"], "the 0.9 limit clips this campaign's feedforward"
    assert all(max(c["samples_clipped"]) > 0 for c in st["clipping"])


def test_discard_report_export(tmp_path, files):
    d, _ = init(tmp_path, files)
    mach = machine(smooth_e0(N))
    for j in range(3):
        trial(d, tmp_path, mach, j)
    rc, out, err = cli("campaign", "discard", d, "--trial", 1, "--json")
    assert rc == 0, err and json.loads(out)["discarded"] == [1]
    rc, _, err = cli("campaign", "discard", d, "--trial", 7)
    assert rc == 2 and "trial 7 has not been recorded" in err
    rc, out, err = cli("campaign", "report", d, "--out", tmp_path / "figs")
    assert rc == 0, err
    for name in ("error_norms.png", "last_trial.png"):
        assert (tmp_path / "figs" / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    h = Campaign.open(d).history
    for suffix in (".npz", ".mat"):
        rc, _, err = cli("campaign", "export", d, "--out", tmp_path / f"x{suffix}")
        assert rc == 0, err
        z = (dict(np.load(tmp_path / "x.npz")) if suffix == ".npz"
             else scipy.io.loadmat(tmp_path / "x.mat"))
        assert z["e"].shape == (3, N, 2) and z["f"].shape == (3, N, 2)
        assert z["e"].tobytes() == h.e.tobytes() and z["f"].tobytes() == h.f.tobytes()
        assert np.ravel(z["error_norm"]).tobytes() == h.error_norm.tobytes()
        assert np.ravel(z["discarded"]).tolist() == [0.0, 1.0, 0.0]
        s = json.loads(str(np.ravel(z["settings"])[0]))
        assert s["n_samples"] == N and s["e_names"] == ["x", "y"]
        law_a = np.asarray(load_law(files["law"]).to_fields()["A"], dtype=float)
        assert np.ravel(z["law_A"]).tobytes() == np.ravel(law_a).tobytes()
    rc, _, err = cli("campaign", "export", d, "--out", tmp_path / "x.csv")
    assert rc == 2 and "export to .npz or .mat" in err


def test_simulate_on_sp_file_equals_run_trials(tmp_path, files):
    d, _ = init(tmp_path, files)
    e0 = smooth_e0(N)
    np.save(tmp_path / "e0.npy", e0)
    rc, out, err = cli("campaign", "simulate", d, "--plant", files["true"], "--trials", 6,
                       "--reference", tmp_path / "e0.npy", "--json")
    assert rc == 0, err
    st = json.loads(out)
    law = lti_law()
    ref = run_trials(IlcProblem(StateSpaceModel(A_TRUE, B_TRUE, C2, D2, TS), e0), law.L, law.Q,
                     5)
    np.testing.assert_allclose(st["error_norm"], ref.error_norm, rtol=1e-12)
    assert st["error_norm"][-1] < 0.1 * st["error_norm"][0]
    # independent check of trial 3's error: the naive recursion of the true machine
    h = Campaign.open(d).history
    np.testing.assert_allclose(h.e[3], e0 - naive_simulate(A_TRUE, B_TRUE, C2, D2, h.f[3]),
                               atol=1e-12)


def test_simulate_on_loop_file(tmp_path, files):
    """A loop file (P and C): R is the reference r and e_0 = S r."""
    P = StateSpaceModel(np.diag([1.0, 1.0]), np.diag([0.01, 0.02]), np.eye(2), np.zeros((2, 2)),
                        TS)  # two integrators
    np.savez(tmp_path / "loop.npz", P_A=P.A, P_B=P.B, P_C=P.C, P_D=P.D, C_A=np.zeros((0, 0)),
             C_B=np.zeros((0, 2)), C_C=np.zeros((2, 0)), C_D=np.diag([20.0, 10.0]), Ts=TS)
    from mimoilc.io import load_loop

    sp, s = load_loop(tmp_path / "loop.npz")
    from mimoilc.methods import design

    law = LtiLaw(design(sp, "mimo-zpetc").filter)
    save_law(tmp_path / "law.npz", law)
    d = tmp_path / "c"
    assert cli("campaign", "init", d, "--law", tmp_path / "law.npz", "--trial-length", N)[0] == 0
    r = smooth_e0(N)
    write_csv(tmp_path / "r.csv", r)
    rc, out, err = cli("campaign", "simulate", d, "--plant", tmp_path / "loop.npz",
                       "--trials", 4, "--reference", tmp_path / "r.csv", "--json")
    assert rc == 0, err
    h = Campaign.open(d).history
    # trial 0: e_0 = S r, S = (I + P C)^-1 simulated independently
    np.testing.assert_allclose(h.e[0], naive_simulate(s.A, s.B, s.C, s.D, r), atol=1e-12)
    assert json.loads(out)["error_norm"][-1] < 1e-3 * json.loads(out)["error_norm"][0]
    rc, _, err = cli("campaign", "simulate", d, "--plant", files["model"], "--trials", 1,
                     "--reference", tmp_path / "missing.csv")
    assert rc == 2 and "no such file" in err


def test_non_square_law_through_the_cli(tmp_path):
    """p = 2 errors, q = 1 feedforward: SP = [1; 0.5] z^-1 (a static gain and a delay)."""
    sp = StateSpaceModel(np.zeros((1, 1)), np.ones((1, 1)), np.array([[1.0], [0.5]]),
                         np.zeros((2, 1)), TS)
    np.savez(tmp_path / "sp.npz", A=sp.A, B=sp.B, C=sp.C, D=sp.D, Ts=TS)
    pinv = np.linalg.pinv(np.array([[1.0], [0.5]]))  # 1 x 2
    L = PreviewFilter(StateSpaceModel(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((1, 0)),
                                      0.5 * pinv, TS), 1)
    save_law(tmp_path / "law.npz", LtiLaw(L))
    d = tmp_path / "c"
    assert cli("campaign", "init", d, "--law", tmp_path / "law.npz", "--trial-length", N)[0] == 0
    e0 = np.outer(np.linspace(0, 1, N) ** 2, [1.0, 0.5])
    np.save(tmp_path / "e0.npy", e0)
    rc, out, err = cli("campaign", "simulate", d, "--plant", tmp_path / "sp.npz", "--trials", 5,
                       "--reference", tmp_path / "e0.npy", "--json")
    assert rc == 0, err
    st = json.loads(out)
    assert st["error_norm"][-1] < st["error_norm"][0]
    cli("campaign", "export", d, "--out", tmp_path / "x.npz")
    z = np.load(tmp_path / "x.npz")
    assert z["e"].shape == (5, N, 2) and z["f"].shape == (5, N, 1)
    rc, _, err = cli("campaign", "next", d, "--out", tmp_path / "f.csv")
    assert read_signal(tmp_path / "f.csv", N, 1, kind="f").shape == (N, 1)


def test_refusals_of_the_other_commands(tmp_path, files):
    d, _ = init(tmp_path, files)
    before = dump(d)
    for out, msg in [(tmp_path / "ff.xlsx", "unsupported signal file type '.xlsx'"),
                     (tmp_path / "nodir" / "ff.csv", "does not exist")]:
        rc, _, err = cli("campaign", "next", d, "--out", out)
        assert rc == 2 and msg in err and err.count("\n") == 1
    assert dump(d) == before  # nothing handed out
    rc, _, err = cli("campaign", "init", d, "--law", files["law"], "--trial-length", N)
    assert rc == 2 and "exists already" in err
    assert dump(d) == before
    rc, _, err = cli("campaign", "report", d, "--out", tmp_path / "figs")
    assert rc == 2 and "no trial recorded yet" in err
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "campaign.sqlite").write_text("not a database")
    rc, _, err = cli("campaign", "status", tmp_path / "bad")
    assert rc == 2 and "campaign store unusable" in err and err.count("\n") == 1
    rc, _, err = cli("campaign", "status", tmp_path / "none")
    assert rc == 2 and "no campaign here" in err
    rc, _, err = cli("campaign", "init", tmp_path / "c3", "--law", files["law"],
                     "--trial-length", 10**11)
    assert rc == 2 and "GiB" in err and not (tmp_path / "c3" / "campaign.sqlite").exists()
