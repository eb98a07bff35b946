"""The command line: JSON outputs against independent computations, and clean failures."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import scipy.linalg
import scipy.signal
from conftest import sort_roots
from slycot import ab08nd

from mimoilc import StateSpaceModel
from mimoilc.cli import main
from mimoilc.studies.example7.model import example7_plant


def _save_plant(path, g):
    np.savez(path, A=g.A, B=g.B, C=g.C, D=g.D, Ts=g.Ts)
    return str(path)


@pytest.fixture
def ex7_file(tmp_path):
    return _save_plant(tmp_path / "ex7.npz", example7_plant())


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_zeros_json_equals_slycot(capsys, ex7_file):
    code, out, err = run(capsys, "zeros", ex7_file, "--json")
    assert code == 0 and err == ""
    res = json.loads(out)
    f = np.load(ex7_file)
    A, B, C, D = (np.array(f[k], dtype=float) for k in "ABCD")
    o = ab08nd(A.shape[0], B.shape[1], C.shape[0], A, B, C, D)
    ref = scipy.linalg.eigvals(o[8][:o[0], :o[0]], o[9][:o[0], :o[0]])
    ref = sort_roots(ref[np.isfinite(ref)])
    got = sort_roots([complex(a, b) for a, b in res["zeros"]])
    np.testing.assert_allclose(got, ref, atol=1e-8)
    unstable = [complex(a, b) for a, b in res["unstable_zeros"]]
    assert len(unstable) == 1 and abs(unstable[0] - 1.1025) < 1e-3
    assert ref[np.abs(ref) >= 1].size == 1


def test_zeros_text(capsys, ex7_file):
    code, out, _ = run(capsys, "zeros", ex7_file)
    assert code == 0 and "transmission zeros" in out and "unstable (|z| >= 1): 1" in out


def test_design_multiloop_q_tune_json(capsys, ex7_file, tmp_path):
    save = tmp_path / "L.npz"
    code, out, err = run(capsys, "design", ex7_file, "--method", "multiloop-zpetc",
                         "--q-order", "2", "--q-tune", "--json", "--save", str(save))
    assert code == 0, err
    res = json.loads(out)
    for key in ("method", "preview", "Ts", "stable", "n_states", "unstable_zeros", "q_order",
                "q_cutoff_rad_per_sample", "criterion_max", "criterion_worst_w"):
        assert key in res
    assert res["method"] == "multiloop-zpetc" and res["preview"] == 1 and res["stable"]
    assert res["q_order"] == 2 and res["Ts"] == 1.0
    assert abs(complex(*res["unstable_zeros"][0]) - 1.1025) < 1e-3
    assert res["criterion_max"] < 1
    # independent check of the tuned Q against the saved filter: E3 < 1 at the cut-off
    f = np.load(save)
    assert int(f["preview"]) == 1
    g = example7_plant()
    w = np.linspace(0, np.pi, 4001)
    z = np.exp(1j * w)
    G = np.array([g.C @ np.linalg.solve(zk * np.eye(g.n_states) - g.A, g.B) + g.D for zk in z])
    Lb = np.array([f["C"] @ np.linalg.solve(zk * np.eye(f["A"].shape[0]) - f["A"], f["B"])
                   + f["D"] for zk in z])
    Lw = z[:, None, None] ** int(f["preview"]) * Lb
    b, a = scipy.signal.butter(2, res["q_cutoff_rad_per_sample"] / np.pi)
    q = np.abs(scipy.signal.freqz(b, a, worN=w)[1]) ** 2
    crit = np.linalg.svd(q[:, None, None] * (np.eye(2) - Lw @ G), compute_uv=False)[:, 0]
    assert crit.max() < 1
    assert crit.max() == pytest.approx(res["criterion_max"], rel=1e-3)


def test_design_fixed_cutoff_and_text(capsys, ex7_file):
    code, out, err = run(capsys, "design", ex7_file, "--method", "multiloop-zpetc",
                         "--q-order", "1", "--q-cutoff", "2.5", "--json")
    assert code == 2 and out == "" and "E3 fails" in err  # a failing design is an error
    code, out, _ = run(capsys, "design", ex7_file, "--method", "multiloop-zpetc",
                       "--q-order", "1", "--q-cutoff", "2.5", "--json", "--allow-nonconvergent")
    res = json.loads(out)
    assert code == 0 and res["q_cutoff_rad_per_sample"] == 2.5 and not res["criterion_holds"]
    assert "converges" not in res  # no finite trial was checked
    code, out, err = run(capsys, "design", ex7_file, "--method", "multiloop-zpetc")
    assert code == 2 and "E3 fails" in err  # with Q = I the law diverges
    code, out, _ = run(capsys, "design", ex7_file, "--method", "multiloop-zpetc",
                       "--allow-nonconvergent")
    assert code == 0 and "preview 1" in out and "E3 fails" in out


def _assert_clean_failure(code, out, err):
    assert code == 2
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("mimoilc: error: ")
    assert "Traceback" not in err


def test_bad_inputs_fail_cleanly_and_write_nothing(capsys, tmp_path, ex7_file):
    A, B, C, D = 0.5 * np.eye(2), np.eye(2), np.eye(2), np.zeros((2, 2))
    np.savez(tmp_path / "cont.npz", A=A, B=B, C=C, D=D, Ts=0.0)
    np.savez(tmp_path / "nan.npz", A=A * np.nan, B=B, C=C, D=D, Ts=1.0)
    np.savez(tmp_path / "missing.npz", A=A, B=B, C=C, Ts=1.0)
    np.savez(tmp_path / "unstable.npz", A=2 * A + 0.5, B=B, C=C, D=D, Ts=1.0)
    np.savez(tmp_path / "rect.npz", A=A, B=np.ones((2, 3)), C=C, D=np.zeros((2, 3)), Ts=1.0)
    np.savez(tmp_path / "neg.npz", A=A, B=B, C=C, D=D, Ts=-1.0)
    # strong static interaction: multi-loop I - L G = -[[0, 2], [2, 0]] at w = 0, no Q can help
    g = StateSpaceModel.from_zpk([], [0.5], 0.5, 1.0)
    inter = StateSpaceModel.from_blocks([[g, g.scaled(2.0)], [g.scaled(2.0), g]])
    _save_plant(tmp_path / "inter.npz", inter)
    (tmp_path / "junk.npz").write_bytes(b"garbage")
    # (argv, a phrase of the cause the one-line message must name)
    cases = [
        (("zeros", str(tmp_path / "cont.npz")), "Ts = 0 is continuous time"),
        (("zeros", str(tmp_path / "nan.npz")), "NaN or inf"),
        (("zeros", str(tmp_path / "missing.npz")), "missing field(s) D"),
        (("zeros", str(tmp_path / "neg.npz")), "Ts must be > 0"),
        (("zeros", str(tmp_path / "junk.npz")), "not an .npz archive"),
        (("zeros", str(tmp_path / "does_not_exist.npz")), "no such file"),
        (("design", str(tmp_path / "unstable.npz"), "--method", "multiloop-zpetc"), "unstable"),
        (("design", str(tmp_path / "rect.npz"), "--method", "multiloop-zpetc"),
         "needs a square system, got 2 x 3"),
        (("design", str(tmp_path / "cont.npz"), "--method", "multiloop-zpetc"), "continuous"),
        (("design", str(tmp_path / "inter.npz"), "--method", "multiloop-zpetc",
          "--q-order", "2", "--q-tune"), "cannot be met"),
        (("design", ex7_file, "--method", "multiloop-zpetc", "--q-tune"),
         "--q-tune needs --q-order"),
        (("design", ex7_file, "--method", "multiloop-zpetc", "--q-order", "2"),
         "exactly one of --q-cutoff WC or --q-tune"),
        (("design", ex7_file, "--method", "multiloop-zpetc", "--q-order", "2",
          "--q-cutoff", "4.0"), "--q-cutoff must be in (0, pi)"),
        (("design", ex7_file, "--method", "multiloop-zpetc", "--trial-length", "1"),
         "--trial-length must be >= 2"),
        (("design", ex7_file, "--method", "multiloop-zpetc", "--margin", "1.5"),
         "--margin must be in [0, 1)"),
        (("design", ex7_file, "--method", "hinf"), "needs --preview"),
    ]
    for k, (argv, phrase) in enumerate(cases):
        out_file = tmp_path / f"out{k}.npz"
        code, out, err = run(capsys, *argv, "--json", *(("--save", str(out_file))
                                                         if argv[0] == "design" else ()))
        _assert_clean_failure(code, out, err)
        assert phrase in err, (argv, err)
        assert not out_file.exists(), argv
    # the multi-loop interaction case: the message names where the criterion fails (w = 0,
    # where sigma_max(I - L G) = 2 for this plant: |-[[0, 2], [2, 0]]| = 2)
    code, out, err = run(capsys, "design", str(tmp_path / "inter.npz"), "--method",
                         "multiloop-zpetc", "--q-order", "2", "--q-tune")
    assert "at w = 0 rad/sample" in err and "sigma_max(I - L SP) there is 2" in err


def test_bad_save_paths_name_the_cause(capsys, tmp_path, ex7_file):
    folder = tmp_path / "L.npz"
    folder.mkdir()
    cases = [
        (str(tmp_path / "L.txt"), "end in .npz or .mat"),
        (str(folder), "is a folder"),
        (str(tmp_path / "nodir" / "L.npz"), "does not exist"),
        (ex7_file, "is the input file"),
    ]
    before = open(ex7_file, "rb").read()
    for save, phrase in cases:
        code, out, err = run(capsys, "design", ex7_file, "--method", "multiloop-zpetc",
                             "--q-order", "2", "--q-cutoff", "0.05", "--save", save)
        _assert_clean_failure(code, out, err)
        assert phrase in err, (save, err)
    assert open(ex7_file, "rb").read() == before  # the input was not replaced
    assert folder.is_dir() and not any(folder.iterdir())


@pytest.mark.parametrize("argv,phrase", [
    (("design", "P.npz", "--method", "bogus"), "invalid choice: 'bogus'"),
    (("design", "P.npz", "--method", "hinf", "--preview", "x"), "invalid int value: 'x'"),
    (("design", "P.npz"), "the following arguments are required: --method"),
    (("zeros",), "the following arguments are required: plant"),
    (("frobnicate",), "invalid choice: 'frobnicate'"),
])
def test_argument_errors_exit_2_and_name_the_argument(capsys, argv, phrase):
    with pytest.raises(SystemExit) as exc:
        main(list(argv))
    out, err = capsys.readouterr()
    assert exc.value.code == 2 and out == ""
    assert phrase in err and "Traceback" not in err


def test_os_error_is_one_line_exit_2(capsys, monkeypatch, ex7_file):
    import mimoilc.cli.design

    def full_disk(path):
        raise OSError(28, "No space left on device", str(path))

    monkeypatch.setattr(mimoilc.cli.design, "load_fields", full_disk)
    code, out, err = run(capsys, "design", ex7_file, "--method", "multiloop-zpetc")
    _assert_clean_failure(code, out, err)
    assert "No space left on device" in err


def test_cli_subprocess_no_traceback(tmp_path):
    np.savez(tmp_path / "cont.npz", A=[[0.5]], B=[[1.0]], C=[[1.0]], D=[[0.0]], Ts=0.0)
    p = subprocess.run([sys.executable, "-m", "mimoilc.cli", "zeros", str(tmp_path / "cont.npz")],
                       capture_output=True, text=True, timeout=120)
    _assert_clean_failure(p.returncode, p.stdout, p.stderr)
    assert "continuous" in p.stderr


def test_example7_json(example7_cli_run):
    """``mimoilc example7 --json`` (the session's run, tests/conftest.py) against independent
    computations."""
    from conftest import EXAMPLE7_TRIALS

    _, res, _ = example7_cli_run
    assert res["n_trials"] == EXAMPLE7_TRIALS
    zu = res["unstable_zeros"]
    assert len(zu) == 1 and abs(zu[0][0] - 1.1025) < 1e-3
    d = res["designs"]["multiloop_q_identity"]
    assert d["E6_max"] < 1 and d["criterion_max"] > 1 and not d["criterion_holds"]
    assert "converges" not in d  # the study's key for the criterion is criterion_holds
    assert len(d["error_norm"]) == EXAMPLE7_TRIALS + 1
    rob = res["designs"]["multiloop_robust"]
    assert rob["criterion_holds"] and rob["q_order"] == 2
    assert rob["error_norm"][-1] < rob["error_norm"][0]
    assert set(res["designs"]) >= {"multiloop_q_identity", "multiloop_robust", "mimo_zpetc",
                                   "mimo_zmetc", "mimo_hinf_same_q"}
    # independent checks of the numbers: trial 0 has f = 0 and S = I, so ||e_0||_2 is the
    # reference's sigma_max; E3 of the multi-loop filter by one dense solve per frequency
    from conftest import direct_freqresp

    from mimoilc import default_grid, design_multiloop_zpetc
    from mimoilc.studies.example7.model import example7_reference

    r = example7_reference(res["N"])
    for name in ("multiloop_q_identity", "multiloop_robust"):
        assert res["designs"][name]["error_norm"][0] == pytest.approx(np.linalg.norm(r, 2),
                                                                      rel=1e-12)
    g = example7_plant()
    L = design_multiloop_zpetc(g).filter
    w = default_grid(6000)
    G = direct_freqresp(g.A, g.B, g.C, g.D, w)
    lb = L.lbar
    Lw = np.exp(1j * w * L.preview)[:, None, None] * direct_freqresp(lb.A, lb.B, lb.C, lb.D, w)
    base = np.linalg.svd(np.eye(2) - Lw @ G, compute_uv=False)[:, 0]
    assert d["criterion_max"] == pytest.approx(base.max(), rel=1e-6)
    b, a = scipy.signal.butter(2, rob["q_cutoff_rad_per_sample"] / np.pi)
    qw = np.abs(scipy.signal.freqz(b, a, worN=w)[1]) ** 2
    assert rob["criterion_max"] == pytest.approx(np.max(qw * base), rel=1e-6)
    assert np.max(qw * base) < 1


def _independent_e3(f, g, q_b_a, w):
    """sup_w sigma_max(Q (I - L G)) from the saved filter fields, by per-frequency solves."""
    z = np.exp(1j * w)
    G = np.array([g.C @ np.linalg.solve(zk * np.eye(g.n_states) - g.A, g.B) + g.D for zk in z])
    nL = f["A"].shape[0]
    Lb = np.array([f["C"] @ np.linalg.solve(zk * np.eye(nL) - f["A"], f["B"]) + f["D"]
                   for zk in z])
    Lw = z[:, None, None] ** int(f["preview"]) * Lb
    q = np.ones_like(w) if q_b_a is None else np.abs(
        scipy.signal.freqz(*q_b_a, worN=w)[1]) ** 2
    return np.linalg.svd(q[:, None, None] * (np.eye(G.shape[1]) - Lw @ G),
                         compute_uv=False)[:, 0]


def test_design_mimo_zpetc_json_and_saved_filter(capsys, ex7_file, tmp_path):
    """E10 from the CLI: required fields; the saved L inverts G at low frequency."""
    save = tmp_path / "Lm.npz"
    code, out, err = run(capsys, "design", ex7_file, "--method", "mimo-zpetc", "--q-order",
                         "2", "--q-tune", "--json", "--save", str(save))
    assert code == 0, err
    res = json.loads(out)
    for key in ("method", "preview", "Ts", "stable", "n_states", "unstable_zeros", "q_order",
                "q_cutoff_rad_per_sample", "criterion_max", "criterion_worst_w"):
        assert key in res
    assert res["method"] == "mimo-zpetc" and res["stable"] and res["criterion_max"] < 1
    f = np.load(save)
    # the reported E3 is that of the saved L with the tuned Q (dense grid, written out here)
    crit = _independent_e3(f, example7_plant(), scipy.signal.butter(
        res["q_order"], res["q_cutoff_rad_per_sample"] / np.pi), np.linspace(0, np.pi, 4001))
    assert crit.max() == pytest.approx(res["criterion_max"], rel=1e-3)
    w = np.linspace(1e-4, 0.02, 50)
    # below the zero's frequency (0.0975 rad/sample) L G ~ I with Q = I
    assert _independent_e3(f, example7_plant(), None, w).max() < 0.05


def test_design_hinf_json_gamma_equals_achieved(capsys, ex7_file, tmp_path):
    """E11 from the CLI: the saved filter's verified norm matches the reported gamma."""
    save = tmp_path / "Lh.npz"
    code, out, err = run(capsys, "design", ex7_file, "--method", "hinf", "--preview", "3",
                         "--q-order", "2", "--q-cutoff", "0.1", "--json", "--save", str(save))
    assert code == 0, err
    res = json.loads(out)
    for key in ("gamma", "achieved_norm", "preview", "stable", "criterion_max"):
        assert key in res
    assert res["preview"] == 3 and res["stable"]
    f = np.load(save)
    w = np.linspace(0, np.pi, 3001)
    crit = _independent_e3(f, example7_plant(), scipy.signal.butter(2, 0.1 / np.pi), w)
    assert crit.max() <= res["gamma"] * (1 + 1e-3)
    assert crit.max() == pytest.approx(res["achieved_norm"], rel=1e-3)


def test_design_hinf_needs_preview(capsys, ex7_file, tmp_path):
    save = tmp_path / "never.npz"
    code, out, err = run(capsys, "design", ex7_file, "--method", "hinf", "--save", str(save))
    _assert_clean_failure(code, out, err)
    assert "needs --preview" in err  # the cause, not only the prefix
    assert not save.exists()


def test_design_trial_length_reports_lifted_verdict(capsys, ex7_file):
    """--trial-length N: the finite-trial verdict equals an independent lifted computation."""
    from mimoilc import ZeroPhaseFilter, design_mimo_zpetc
    from mimoilc.analysis.lifted import lifted_model, lifted_preview, lifted_zero_phase

    code, out, err = run(capsys, "design", ex7_file, "--method", "mimo-zpetc", "--q-order", "2",
                         "--q-tune", "--trial-length", "150", "--json")
    assert code == 0, err
    res = json.loads(out)
    assert res["trial_length"] == 150 and res["finite_trial_converges"]
    assert res["q_cutoff_rad_per_sample"] <= res["q_cutoff_criterion_rad_per_sample"] + 1e-15
    g = example7_plant()
    L = design_mimo_zpetc(g).filter
    # the cut-off and pass order the CLI chose, rebuilt here; Q = q^2 is not the CLI's form
    Q = ZeroPhaseFilter.butterworth(2, res["q_cutoff_rad_per_sample"], 2, 1.0,
                                    passes=res["q_passes"])
    N = 150
    M = lifted_zero_phase(Q, N) @ (np.eye(2 * N) - lifted_preview(L, N) @ lifted_model(g, N))
    rho = np.max(np.abs(np.linalg.eigvals(M)))
    assert rho == pytest.approx(res["finite_trial_spectral_radius"], rel=1e-6)
    assert rho < 1


@pytest.fixture
def ex7_frf_file(tmp_path):
    g = example7_plant()
    w = np.linspace(0.0, np.pi, 200)
    path = tmp_path / "ex7_frf.npz"
    np.savez(path, w=w, data=g.freqresp(w), Ts=g.Ts)
    return str(path), w


def test_check_on_frf_matches_independent_e3(capsys, ex7_file, ex7_frf_file, tmp_path):
    """`check` of a saved filter on a measured FRF: E3 equals a per-frequency numpy evaluation."""
    frf_path, w = ex7_frf_file
    save = tmp_path / "L.npz"
    code, _, err = run(capsys, "design", ex7_file, "--method", "multiloop-zpetc", "--save",
                       str(save), "--allow-nonconvergent")  # L alone (Q = I) fails E3
    assert code == 0, err
    code, out, err = run(capsys, "check", frf_path, "--filter", str(save), "--q-order", "2",
                         "--q-cutoff", "0.14", "--json")
    assert code == 0, err
    res = json.loads(out)
    assert res["evaluated_on"] == "frf"
    crit = _independent_e3(np.load(save), example7_plant(), scipy.signal.butter(2, 0.14 / np.pi),
                           w)
    assert res["E3_max"] == pytest.approx(crit.max(), rel=1e-9)
    assert res["E3_worst_w"] == pytest.approx(w[np.argmax(crit)])
    assert res["criterion_holds"] == (crit.max() < 1) and "converges" not in res


def test_design_hinf_convex_from_frf_file(capsys, ex7_frf_file, tmp_path):
    """E11 designed from measured data alone; the saved filter's E3 on the model agrees."""
    frf_path, w = ex7_frf_file
    save = tmp_path / "Lc.npz"
    code, out, err = run(capsys, "design", frf_path, "--method", "hinf-convex", "--preview",
                         "3", "--q-order", "2", "--q-cutoff", "0.14", "--json", "--save",
                         str(save))
    assert code == 0, err
    res = json.loads(out)
    assert res["designed_from"] == "frf" and res["stable"] and res["criterion_holds"]
    crit = _independent_e3(np.load(save), example7_plant(), scipy.signal.butter(2, 0.14 / np.pi),
                           w)
    assert crit.max() == pytest.approx(res["criterion_max"], rel=1e-6)
    assert crit.max() < 1


def test_frf_file_refusals(capsys, ex7_frf_file, tmp_path):
    frf_path, w = ex7_frf_file
    save = tmp_path / "never.npz"
    code, out, err = run(capsys, "design", frf_path, "--method", "mimo-zpetc", "--save", str(save))
    _assert_clean_failure(code, out, err)
    assert "FRF" in err and not save.exists()
    bad = tmp_path / "bad_frf.npz"
    np.savez(bad, w=w, Ts=1.0, data_re=np.zeros((w.size, 2, 2)))  # data_im missing
    code, out, err = run(capsys, "design", str(bad), "--method", "hinf-convex", "--preview", "2")
    _assert_clean_failure(code, out, err)
    assert "data_im" in err  # the missing field is named


def _lifted_from_powers(A, B, C, D, N, shift=0):
    """Block lower-triangular Toeplitz matrix of ``z^shift (C (zI - A)^-1 B + D)`` over N
    samples, from powers of A (independent of the library's simulation)."""
    p, q = D.shape
    h = [np.asarray(D, float)]
    AkB = np.asarray(B, float)
    for _ in range(1, N):
        h.append(C @ AkB)
        AkB = A @ AkB
    M = np.zeros((N * p, N * q))
    for k in range(N):
        for l in range(k + 1):
            M[k * p:(k + 1) * p, l * q:(l + 1) * q] = h[k - l]
    out = np.zeros_like(M)
    out[:(N - shift) * p] = M[shift * p:]
    return out


def test_check_trial_length_uses_q(capsys, ex7_file, tmp_path):
    """`check --trial-length N` with a Q from the options: the dense trial map includes Q
    (and differs from the Q = I verdict of the same law)."""
    save = tmp_path / "L.npz"
    code, _, err = run(capsys, "design", ex7_file, "--method", "multiloop-zpetc", "--save",
                       str(save), "--allow-nonconvergent")
    assert code == 0, err
    N = 80
    results = {}
    for label, extra in (("I", ()), ("q", ("--q-order", "2", "--q-cutoff", "0.14"))):
        code, out, err = run(capsys, "check", ex7_file, "--filter", str(save),
                             "--trial-length", str(N), "--json", *extra)
        assert code == 0, err
        results[label] = json.loads(out)
    f = np.load(save)
    g = example7_plant()
    G = _lifted_from_powers(g.A, g.B, g.C, g.D, N)
    L = _lifted_from_powers(f["A"], f["B"], f["C"], f["D"], N, shift=int(f["preview"]))
    b, a = scipy.signal.butter(2, 0.14 / np.pi)
    imp = np.zeros(N)
    imp[0] = 1.0
    t = scipy.signal.lfilter(b, a, imp)
    T = np.array([[t[k - l] if k >= l else 0.0 for l in range(N)] for k in range(N)])
    assert results["q"]["q_passes"] in ("forward-backward", "backward-forward")
    QN = T.T @ T if results["q"]["q_passes"] == "forward-backward" else T @ T.T
    refs = {"I": np.eye(2 * N), "q": np.kron(QN, np.eye(2))}
    for label, Qn in refs.items():
        M = Qn @ (np.eye(2 * N) - L @ G)
        res = results[label]
        assert res["trial_length"] == N
        assert res["finite_trial_norm"] == pytest.approx(np.linalg.norm(M, 2), rel=1e-9)
        if label == "I":
            # Q = I, SP strictly proper: M is exactly block lower-triangular, so its eigenvalues
            # are those of its 2 x 2 diagonal blocks (dense eigenvalues of this far-from-normal
            # map are off by 20 %: 9.66 against 7.90)
            assert all(not np.any(M[2 * k:2 * k + 2, 2 * k + 2:]) for k in range(N))
            exact = max(np.max(np.abs(np.linalg.eigvals(M[2 * k:2 * k + 2, 2 * k:2 * k + 2])))
                        for k in range(N))
            assert res["finite_trial_radius_check"] == "structure"
            assert res["finite_trial_spectral_radius"] == pytest.approx(exact, rel=1e-9)
        else:  # dense eigenvalues, with the accuracy they state
            assert res["finite_trial_radius_check"] == "dense"
            assert res["finite_trial_spectral_radius"] == pytest.approx(
                np.max(np.abs(np.linalg.eigvals(M))), rel=1e-2)
        if res["finite_trial_converges"] is not None:
            assert res["finite_trial_converges"] == (res["finite_trial_spectral_radius"] < 1)
    assert results["q"]["finite_trial_norm"] < 0.5 * results["I"]["finite_trial_norm"]
