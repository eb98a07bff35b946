"""Reliability of the command line: true verdicts, outputs that cannot be lost, one-line errors
with the right exit code, bounded work. Each case asserts the cause (a phrase of the message),
the exit code and that no file was written."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
import scipy.io
from conftest import random_stable_model

from mimoilc import StateSpaceModel
from mimoilc.cli import main
from mimoilc.studies.example7.model import example7_plant


def _save_plant(path, g, **extra):
    np.savez(path, A=g.A, B=g.B, C=g.C, D=g.D, Ts=g.Ts, **extra)
    return str(path)


def _save_gain_filter(path, gain, Ts=1.0, preview=0):
    g = np.atleast_2d(gain)
    np.savez(path, A=np.zeros((0, 0)), B=np.zeros((0, g.shape[1])), C=np.zeros((g.shape[0], 0)),
             D=g, Ts=Ts, preview=preview)
    return str(path)


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def assert_fails(code, out, err, phrase, exit_code=2):
    assert code == exit_code, err
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    assert phrase.lower() in lines[0].lower(), lines[0]


def strict_json(text):
    def bad(c):
        raise AssertionError(f"invalid JSON constant {c}")

    return json.loads(text, parse_constant=bad)


@pytest.fixture
def ex7_file(tmp_path):
    return _save_plant(tmp_path / "ex7.npz", example7_plant())


def listing(d):
    return sorted(p.name for p in d.iterdir())


# ----------------------------------------------------------------------- wrong answers
def test_check_refuses_unstable_plant(capsys, tmp_path):
    plant = _save_plant(tmp_path / "u.npz", StateSpaceModel.from_zpk([], [1.5], 1.0, 1.0))
    filt = _save_gain_filter(tmp_path / "L.npz", -0.5)
    code, out, err = run(capsys, "check", plant, "--filter", filt, "--json")
    assert_fails(code, out, err, "unstable")


def test_check_refuses_mimo_integrator(capsys, tmp_path):
    integ = StateSpaceModel(np.eye(2), np.eye(2), np.eye(2), np.zeros((2, 2)), 1.0)
    plant = _save_plant(tmp_path / "i.npz", integ)
    filt = _save_gain_filter(tmp_path / "L.npz", 0.5 * np.eye(2))
    code, out, err = run(capsys, "check", plant, "--filter", filt, "--json")
    assert_fails(code, out, err, "unstable")


def test_nonconvergent_designs_exit_2_and_write_nothing(capsys, tmp_path, ex7_file):
    save = tmp_path / "L.npz"
    code, out, err = run(capsys, "design", ex7_file, "--method", "multiloop-zpetc",
                         "--q-order", "2", "--q-cutoff", "3", "--save", save)
    assert_fails(code, out, err, "E3 fails")
    assert "--allow-nonconvergent" in err and not save.exists()
    # E3 holds, but trials of 200 samples diverge with the forward-backward passes
    code, out, err = run(capsys, "design", ex7_file, "--method", "mimo-zpetc", "--q-order", "2",
                         "--q-cutoff", "0.138", "--q-passes", "forward-backward",
                         "--trial-length", "200", "--save", save, "--json")
    assert_fails(code, out, err, "trials of 200 samples diverge")
    assert not save.exists()
    code, out, err = run(capsys, "design", ex7_file, "--method", "mimo-zpetc", "--q-order", "2",
                         "--q-cutoff", "0.138", "--q-passes", "forward-backward",
                         "--trial-length", "200", "--save", save, "--json",
                         "--allow-nonconvergent")
    assert code == 0, err
    res = strict_json(out)
    assert res["criterion_holds"] and not res["converges"] and not res["finite_trial_converges"]
    assert res["finite_trial_spectral_radius"] > 1 and save.exists()


def test_design_then_check_same_verdict_and_numbers(capsys, tmp_path, ex7_file):
    save = tmp_path / "law.npz"
    code, out, err = run(capsys, "design", ex7_file, "--method", "mimo-zpetc", "--q-order", "2",
                         "--q-tune", "--q-squared", "--trial-length", "150", "--save", save,
                         "--json")
    assert code == 0, err
    d = strict_json(out)
    code, out, err = run(capsys, "check", ex7_file, "--filter", save, "--trial-length", "150",
                         "--json")
    assert code == 0, err
    c = strict_json(out)
    for k in ("criterion", "criterion_holds", "converges", "finite_trial_converges",
              "q_order", "q_squared", "q_passes", "q_cutoff_rad_per_sample"):
        assert c[k] == d[k], k
    for k in ("criterion_max", "finite_trial_spectral_radius", "finite_trial_norm"):
        assert c[k] == pytest.approx(d[k], rel=1e-12), k
    assert d["q_squared"] and d["q_order"] == 2  # the prototype's order, not 4
    # an option given alone overrides one property of the law's Q
    code, out, err = run(capsys, "check", ex7_file, "--filter", save, "--q-passes",
                         "forward-backward" if d["q_passes"] == "backward-forward"
                         else "backward-forward", "--json")
    c2 = strict_json(out)
    assert c2["q_cutoff_rad_per_sample"] == d["q_cutoff_rad_per_sample"] and c2["q_squared"]
    assert c2["q_passes"] != d["q_passes"] and "converges" not in c2
    code, out, err = run(capsys, "check", ex7_file, "--filter", save, "--no-q-squared", "--json")
    assert not strict_json(out)["q_squared"]


def test_q_tune_margin_and_digits(capsys, ex7_file):
    """The tuned criterion is verified between grid points and printed with its digits."""
    from mimoilc import design_mimo_zpetc
    from mimoilc.analysis.criteria import format_criterion

    code, out, err = run(capsys, "design", ex7_file, "--method", "mimo-zpetc", "--q-order", "2",
                         "--q-tune", "--margin", "0", "--json")
    assert code == 0, err
    res = strict_json(out)
    g = example7_plant()
    L = design_mimo_zpetc(g).filter
    # independent dense check around the reported maximum: 200,001 points by direct solves
    w0 = res["criterion_worst_w"]
    w = np.linspace(max(w0 - 0.01, 0.0), w0 + 0.01, 200001)
    z = np.exp(1j * w)
    import scipy.signal

    b, a = scipy.signal.butter(2, res["q_cutoff_rad_per_sample"] / np.pi)
    q = np.abs(scipy.signal.freqz(b, a, worN=w)[1]) ** 2
    Gw = g.freqresp(w)
    Lw = z[:, None, None] ** L.preview * L.lbar.freqresp(w)
    crit = np.linalg.svd(q[:, None, None] * (np.eye(2) - Lw @ Gw), compute_uv=False)[:, 0]
    assert crit.max() < 1.0
    assert res["criterion_max"] == pytest.approx(crit.max(), abs=1e-9)
    assert format_criterion(0.99999974) == "0.99999974"
    assert format_criterion(1.000016) == "1.000016"


def test_complex_matrices_refused(capsys, tmp_path):
    np.savez(tmp_path / "c.npz", A=[[0.5 + 0.1j]], B=[[1.0]], C=[[1.0]], D=[[0.0]], Ts=1.0)
    code, out, err = run(capsys, "zeros", tmp_path / "c.npz")
    assert_fails(code, out, err, "complex")
    from mimoilc import ShapeError

    with pytest.raises(ShapeError, match="complex"):
        StateSpaceModel([[0.5 + 0.1j]], [[1.0]], [[1.0]], [[0.0]], 1.0)


def test_json_never_has_nan(capsys):
    from mimoilc.cli.common import emit

    emit({"x": float("nan"), "y": [1.0, float("inf")]}, True, [])
    out, _ = capsys.readouterr()
    d = strict_json(out)
    assert d["x"] is None and d["y"] == [1.0, None]
    assert d["x_reason"].startswith("NaN") and "+inf" in d["y_reason"]  # each null says why


# ----------------------------------------------------------------------- lost outputs
def test_save_is_atomic_and_keeps_old_file_on_failure(capsys, tmp_path, ex7_file, monkeypatch):
    save = tmp_path / "law.npz"
    args = ("design", ex7_file, "--method", "multiloop-zpetc", "--q-order", "2", "--q-tune",
            "--save", save)
    code, _, err = run(capsys, *args)
    assert code == 0, err
    before = save.read_bytes()

    def full_disk(*a, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(np, "savez", full_disk)
    code, out, err = run(capsys, *args[:-2], "--q-squared", "--save", save)
    assert code == 2 and "No space left" in err and "Traceback" not in err
    assert save.read_bytes() == before
    assert listing(tmp_path) == ["ex7.npz", "law.npz"]  # no temporary left behind


def test_save_upper_case_suffix_and_refusals(capsys, tmp_path, ex7_file):
    save = tmp_path / "L.NPZ"
    code, out, err = run(capsys, "design", ex7_file, "--method", "multiloop-zpetc", "--q-order",
                         "2", "--q-tune", "--save", save, "--json")
    assert code == 0, err
    assert strict_json(out)["saved"] == str(save) and save.exists()
    assert "L.NPZ.npz" not in listing(tmp_path)
    before = open(ex7_file, "rb").read()
    code, out, err = run(capsys, "design", ex7_file, "--method", "multiloop-zpetc", "--q-order",
                         "2", "--q-tune", "--save", ex7_file)
    assert_fails(code, out, err, "is the input file")
    assert open(ex7_file, "rb").read() == before
    code, out, err = run(capsys, "design", ex7_file, "--method", "multiloop-zpetc", "--q-order",
                         "2", "--q-tune", "--save", tmp_path / "L.txt")
    assert_fails(code, out, err, ".npz or .mat")
    code, out, err = run(capsys, "design", ex7_file, "--method", "multiloop-zpetc", "--q-order",
                         "2", "--q-tune", "--save", tmp_path / "nodir" / "L.npz")
    assert_fails(code, out, err, "does not exist")
    assert listing(tmp_path) == ["L.NPZ", "ex7.npz"]


def test_ctrl_c_and_internal_errors(capsys, monkeypatch, ex7_file):
    import mimoilc.cli.design as cli_design

    def interrupted(args):
        raise KeyboardInterrupt

    def bug(args):
        raise ZeroDivisionError("division by zero")

    monkeypatch.setattr(cli_design, "cmd_zeros", interrupted)
    code, out, err = run(capsys, "zeros", ex7_file)
    assert_fails(code, out, err, "interrupted", exit_code=130)
    monkeypatch.setattr(cli_design, "cmd_zeros", bug)
    code, out, err = run(capsys, "zeros", ex7_file)
    assert_fails(code, out, err, "internal error: ZeroDivisionError", exit_code=3)
    assert "--debug" in err
    with pytest.raises(ZeroDivisionError):
        main(["zeros", ex7_file, "--debug"])


# ----------------------------------------------------------------------- one line, not a traceback
def _bad_files(tmp_path):
    A, B, C, D = [[0.5]], [[1.0]], [[1.0]], [[0.0]]
    w = np.linspace(0, np.pi, 5)
    data = np.ones((5, 1, 1), dtype=complex)
    scipy.io.savemat(tmp_path / "struct.mat", {"A": A, "B": B, "C": C, "D": D,
                                               "Ts": {"value": 1.0}})
    np.savez(tmp_path / "ts_str.npz", A=A, B=B, C=C, D=D, Ts="1e-3")
    np.savez(tmp_path / "frf_str_data.npz", w=w, data=np.array(["x"] * 5), Ts=1.0)
    np.savez(tmp_path / "frf_str_w.npz", w=np.array(["a"] * 5), data=data, Ts=1.0)
    np.savez(tmp_path / "frf_str_re.npz", w=w, data_re=np.array(["a"] * 5),
             data_im=np.zeros(5), Ts=1.0)
    np.savez(tmp_path / "frf_str_ts.npz", w=w, data=data, Ts="one")
    np.savez(tmp_path / "frf_hz_ts0.npz", freq_hz=np.linspace(0, 10, 5), data=data, Ts=0.0)
    (tmp_path / "random.npz").write_bytes(os.urandom(300))
    (tmp_path / "folder.npz").mkdir()
    return [
        ("struct.mat", "MATLAB struct"),
        ("ts_str.npz", "must be numeric"),
        ("frf_str_data.npz", "'data' must be numeric"),
        ("frf_str_w.npz", "'w' must be numeric"),
        ("frf_str_re.npz", "'data_re' must be numeric"),
        ("frf_str_ts.npz", "'Ts' must be numeric"),
        ("frf_hz_ts0.npz", "Ts = 0"),
        ("random.npz", "not an .npz archive"),
        ("folder.npz", "is a folder"),
    ]


def test_bad_files_give_one_line(capsys, tmp_path):
    filt = _save_gain_filter(tmp_path / "L.npz", 0.5)
    for name, phrase in _bad_files(tmp_path):
        before = listing(tmp_path)
        code, out, err = run(capsys, "check", tmp_path / name, "--filter", filt)
        assert_fails(code, out, err, phrase)
        assert listing(tmp_path) == before, name


@pytest.mark.parametrize("preview, phrase", [("abc", "must be numeric"), (float("nan"), "integer"),
                                             (1.5, "integer")])
def test_bad_filter_preview(capsys, tmp_path, ex7_file, preview, phrase):
    np.savez(tmp_path / "L.npz", A=np.zeros((0, 0)), B=np.zeros((0, 2)), C=np.zeros((2, 0)),
             D=np.eye(2), Ts=1.0, preview=preview)
    code, out, err = run(capsys, "check", ex7_file, "--filter", tmp_path / "L.npz")
    assert_fails(code, out, err, phrase)


@pytest.mark.parametrize("n", ["0", "-5"])
def test_trial_length_too_short(capsys, tmp_path, ex7_file, n):
    save = tmp_path / "L.npz"
    code, out, err = run(capsys, "design", ex7_file, "--method", "multiloop-zpetc", "--q-order",
                         "2", "--q-tune", "--trial-length", n, "--save", save)
    assert_fails(code, out, err, "--trial-length must be >= 2")
    assert not save.exists()


def test_dense_lifted_matrices_refused_with_estimate():
    from mimoilc import PreviewFilter, ResourceError
    from mimoilc.analysis.lifted import lifted_operator

    g = example7_plant()
    L = PreviewFilter(StateSpaceModel.gain(np.eye(2), 1.0))
    with pytest.raises(ResourceError, match=r"GiB"):
        lifted_operator(g, L, None, 100000)


def test_mimo_zpetc_empty_and_huge(capsys, tmp_path):
    empty = StateSpaceModel(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((2, 0)), np.eye(2), 1.0)
    huge = random_stable_model(np.random.default_rng(1), 500, 2, 2, Ts=1.0, radius=0.9)
    for name, g, phrase in (("e.npz", empty, "no states"), ("h.npz", huge, "limit of 150")):
        save = tmp_path / f"L_{name}"
        code, out, err = run(capsys, "design", _save_plant(tmp_path / name, g), "--method",
                             "mimo-zpetc", "--save", save)
        assert_fails(code, out, err, phrase)
        assert not save.exists()


# ----------------------------------------------------------------------- bounded work
def test_bounded_work_refused_up_front(capsys, tmp_path, ex7_file):
    huge = random_stable_model(np.random.default_rng(2), 500, 2, 2, Ts=1.0, radius=0.9)
    big = _save_plant(tmp_path / "big.npz", huge)
    w = np.linspace(0, np.pi, 20000)
    np.savez(tmp_path / "frf.npz", w=w, data=example7_plant().freqresp(w), Ts=1.0)
    cases = [
        (("design", ex7_file, "--method", "hinf", "--preview", "150"), "limit of 160"),
        (("design", ex7_file, "--method", "hinf", "--preview", "100000000"), "limit of 160"),
        (("design", big, "--method", "hinf", "--preview", "3"), "limit of 160"),
        (("design", tmp_path / "frf.npz", "--method", "hinf-convex", "--preview", "3"),
         "limit of 4000"),
    ]
    for argv, phrase in cases:
        save = tmp_path / "never.npz"
        code, out, err = run(capsys, *argv, "--save", save)
        assert_fails(code, out, err, phrase)
        assert not save.exists()


# ----------------------------------------------------------------------- messages
def test_extra_json_field_is_ignored_with_a_warning(capsys, tmp_path):
    g = example7_plant()
    (tmp_path / "p.json").write_text(json.dumps({"A": g.A.tolist(), "B": g.B.tolist(),
                                                 "C": g.C.tolist(), "D": g.D.tolist(),
                                                 "Ts": g.Ts, "description": "stage 2, May"}))
    code, out, err = run(capsys, "zeros", tmp_path / "p.json", "--json")
    assert code == 0
    assert strict_json(out)["n_states"] == g.n_states
    assert err.strip() == f"mimoilc: warning: {tmp_path / 'p.json'}: ignoring unknown field(s) " \
                          "'description'"


def test_preview_given_to_zpetc_is_reported(capsys, ex7_file):
    code, out, err = run(capsys, "design", ex7_file, "--method", "multiloop-zpetc", "--preview",
                         "7", "--q-order", "2", "--q-tune", "--json")
    assert code == 0
    assert strict_json(out)["preview"] == 1
    assert err.strip() == ("mimoilc: note: --preview 7 ignored: multiloop-zpetc chooses its "
                           "preview from the plant's delay")


# ----------------------------------------------------------------------- degenerate API inputs
def test_degenerate_library_inputs_are_typed_errors():
    from mimoilc import (
        FRF,
        NonFiniteError,
        OptionError,
        PreviewFilter,
        design_hinf,
        e3,
        tune_q,
    )

    g = StateSpaceModel.from_zpk([], [0.5], 0.5, 1.0)
    L = PreviewFilter(StateSpaceModel.gain(0.9, 1.0))
    with pytest.raises(OptionError, match="n_scan"):
        tune_q(g, L, 2, n_scan=1)
    with pytest.raises(OptionError, match="at least 2 frequencies"):
        e3(g, L, w=[])
    with pytest.raises(OptionError, match=r"\[0, pi\]"):
        e3(g, L, w=[0.1, 4.0])
    with pytest.raises(OptionError, match=r"\[0, pi\]"):
        e3(g, L, w=[-0.1, 1.0])
    one = FRF([0.3], g.freqresp([0.3]), 1.0)
    with pytest.raises(OptionError, match="one point says nothing"):
        e3(one, L)
    integ = StateSpaceModel.from_zpk([], [1.0], 1.0, 1.0)  # 1 / (z - 1): infinite at w = 0
    with pytest.raises(NonFiniteError, match="not finite at w = 0"):
        e3(integ, L)
    with pytest.raises(OptionError, match="max_iter"):
        design_hinf(g, 2, max_iter=0)


@pytest.mark.parametrize("argv, phrase", [
    (["design", "PLANT", "--method", "mimo-zpetc", "--q-order", "2", "--q-cutoff", "abc"],
     "invalid float value: 'abc'"),
    (["design", "PLANT", "--method", "hinf", "--preview", "1e9"], "invalid int value: '1e9'"),
    (["design", "PLANT"], "required: --method"),
    (["campaign", "nosuch"], "invalid choice: 'nosuch'"),
    (["frf", "estimate"], "required: --Ts"),
    (["nosuch"], "invalid choice: 'nosuch'"),
])
def test_argument_errors_are_one_line_exit_2(capsys, tmp_path, ex7_file, argv, phrase):
    """argparse's default prints the usage block before the message; ours is one line that
    names the cause and where the help is."""
    argv = [str(ex7_file) if a == "PLANT" else a for a in argv]
    with pytest.raises(SystemExit) as e:
        main(argv)
    out, err = capsys.readouterr()
    assert e.value.code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and phrase in err and "--help" in err, err
