"""The printer case study end to end (issue: `mimoilc printer`), run once through the CLI.

Checks the summary's required fields, that every figure and the CSV were written, the published
properties the surrogate must keep, and that the convergence verdicts agree with simulation on
the true plant: E3 holding on the measured FRF is sufficient, so a design whose criterion holds
must not diverge; the multi-loop design that ignores interaction must diverge.
"""

import csv
import json

import numpy as np
import pytest
from conftest import PRINTER_TRIALS

#: the printer case-study regressions are slow (deselect with -m "not slow")
pytestmark = pytest.mark.slow

NAMES = ["multiloop_ignoring", "multiloop_robust", "mimo_zpetc", "mimo_hinf", "mimo_hinf_comp"]
N_TRIALS = 13


@pytest.fixture(scope="module")
def study(printer_cli_run):
    """``mimoilc printer --out DIR --trials 13 --json``, run once per session (the conftest's
    ``printer_cli_run``; test_render compares its files with the in-process drawing)."""
    assert PRINTER_TRIALS == N_TRIALS
    return printer_cli_run


def test_summary_fields(study):
    out, s, _ = study
    for key in ("Ts", "N", "sp_model_unstable_zeros", "designs"):
        assert key in s
    assert s["Ts"] == pytest.approx(1e-3)
    assert s["N"] == 2001
    assert set(NAMES) <= set(s["designs"])
    for name in NAMES:
        d = s["designs"][name]
        for key in ("q_order", "q_cutoff_hz", "preview", "criterion_max", "criterion_holds",
                    "error_norm", "asymptotic_error_norm", "diverged_at_trial"):
            assert key in d, (name, key)
        assert len(d["error_norm"]) == N_TRIALS + 1
    on_disk = json.loads((out / "summary.json").read_text())
    assert on_disk["designs"]["mimo_zpetc"]["error_norm"] == s["designs"]["mimo_zpetc"][
        "error_norm"]


def test_outputs_written(study):
    out, s, err = study
    for f in ("fig6_bode_frf_P_Phat.png", "fig7_bode_Linv_vs_SPhat.png", "fig8_references.png",
              "fig9_error_norms.png", "fig10_errors_trial12.png",
              "fig11_zpetc_vs_hinf_same_q.png", "error_norms.csv", "summary.json"):
        assert (out / f).is_file() and (out / f).stat().st_size > 0, f
    with open(out / "error_norms.csv") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["trial"] + list(s["designs"])
    assert len(rows) == N_TRIALS + 2
    assert float(rows[1][1]) == pytest.approx(s["designs"][rows[0][1]]["error_norm"][0])
    assert "outputs" in err  # progress went to stderr, JSON alone to stdout


def test_published_properties(study):
    _, s, _ = study
    z = np.array([complex(*p) for p in s["sp_model_unstable_zeros"]])
    assert z.size == 2
    assert np.all(np.abs(z + 1.44) < 0.05)
    assert s["designs"]["mimo_zpetc"]["preview"] == 3
    assert s["designs"]["mimo_hinf"]["preview"] == 3


def test_verdicts_agree_with_simulation(study):
    _, s, _ = study
    d = s["designs"]
    # multi-loop ignoring interaction: meets E6 on the model, fails E3, diverges on P
    assert d["multiloop_ignoring"]["E6_max"] < 1
    assert not d["multiloop_ignoring"]["criterion_holds"]
    assert d["multiloop_ignoring"]["diverged_at_trial"] is not None
    for name in NAMES:
        if d[name]["criterion_holds"]:  # E3 on the FRF holds: sufficient for convergence
            assert d[name]["diverged_at_trial"] is None, name
            e = np.array(d[name]["error_norm"])
            assert e[-1] < 0.05 * e[0], name
    assert d["mimo_zpetc"]["criterion_holds"] and d["multiloop_robust"]["criterion_holds"]


def test_trial_zero_has_no_feedforward(study):
    """All designs start from f = 0, so trial 0's error is the same for all of them."""
    _, s, _ = study
    e0 = [s["designs"][n]["error_norm"][0] for n in NAMES]
    assert np.allclose(e0, e0[0], rtol=1e-12)


# ------------------------------------------------------------------ values, not keys
def test_published_outcomes(study):
    """THEORY's reported outcome: multi-loop ignoring interaction diverges; both MIMO designs
    reach a lower asymptotic error than robust multi-loop; MIMO designs have preview 3; the
    surrogate's ``SP^`` zeros are the sampling zeros of a ~0.1-sample input delay (the
    closed form ``(1 - a)^2 z^2 + (1 + 2a - 2a^2) z + a^2`` gives ``-1.448`` at ``a = 0.1``)."""
    _, s, _ = study
    d = s["designs"]
    a = 0.1
    z_ref = min(np.roots([(1 - a) ** 2, 1 + 2 * a - 2 * a ** 2, a ** 2]).real)
    assert z_ref == pytest.approx(-1.448, abs=1e-3)
    z = np.array([complex(*p) for p in s["sp_model_unstable_zeros"]])
    assert np.all(np.abs(z - z_ref) < 0.05) and np.all(np.abs(z) > 1)
    ign = d["multiloop_ignoring"]
    e = np.array(ign["error_norm"])
    assert ign["asymptotic_error_norm"] is None
    # diverged_at_trial: the first trial whose norm exceeds trial 0's, recomputed from the norms
    assert ign["diverged_at_trial"] == int(np.flatnonzero(e > e[0])[0])
    assert ign["max_error_growth"] == pytest.approx(e.max() / e[0], rel=1e-12)
    assert e[-1] > 5 * e[0]  # and it keeps growing: it diverges, it does not settle
    a_r = d["multiloop_robust"]["asymptotic_error_norm"]
    a_z = d["mimo_zpetc"]["asymptotic_error_norm"]
    a_h = d["mimo_hinf"]["asymptotic_error_norm"]
    a_c = d["mimo_hinf_comp"]["asymptotic_error_norm"]
    assert a_z < a_r and a_h < a_r
    for name in ("multiloop_robust", "mimo_zpetc", "mimo_hinf", "mimo_hinf_comp"):
        assert d[name]["diverged_at_trial"] is None
        assert d[name]["asymptotic_error_norm"] == d[name]["error_norm"][-1]
    c = s["comparison"]
    assert c["mimo_zpetc_beats_multiloop_robust"] is True
    assert c["mimo_hinf_beats_multiloop_robust"] is True
    assert c["hinf_vs_zpetc_same_q_reduction_percent"] == pytest.approx(
        100 * (1 - a_c / a_z), rel=1e-12)
    assert c["published_hinf_vs_zpetc_reduction_percent"] == 12.0
    assert d["multiloop_ignoring"]["loop_previews"] == d["multiloop_robust"]["loop_previews"]
    # Q = I with a preview: the last samples never learn, so the finite-trial map has the
    # eigenvalue 1 exactly (its last rows are those of I); no Q-free design converges strictly
    assert ign["finite_trial_converges"] is False and ign["finite_trial_radius_check"] == \
        "structure" and "eigenvalue 1" in ign["finite_trial_basis"]
    assert ign["finite_trial_spectral_radius"] is None  # shown >= 1; its value not computed


def test_csv_holds_the_summary_norms(study):
    out, s, _ = study
    with open(out / "error_norms.csv") as fh:
        rows = list(csv.reader(fh))
    names = rows[0][1:]
    for k, row in enumerate(rows[1:]):
        assert int(row[0]) == k
        for name, val in zip(names, row[1:]):
            assert float(val) == pytest.approx(s["designs"][name]["error_norm"][k], rel=1e-9)


@pytest.fixture(scope="module")
def setup():
    from mimoilc.studies.printer.study import printer_setup

    return printer_setup()


def _control_response(model, w, Ts):
    """A model's frequency response by python-control (rad/s), shape (n_freq, p, q)."""
    import control

    sys = control.ss(model.A, model.B, model.C, model.D, Ts)
    return np.moveaxis(np.asarray(sys.frequency_response(w / Ts).complex), -1, 0).reshape(
        len(w), model.n_outputs, model.n_inputs)


def _butter_q(order, cutoff, w):
    """``|q_c(e^{jw})|^2`` of ``scipy.signal.butter`` (forward-backward: the zero-phase Q)."""
    import scipy.signal

    b, a = scipy.signal.butter(order, cutoff / np.pi)
    return np.abs(scipy.signal.freqz(b, a, worN=w)[1]) ** 2


def test_multiloop_criteria_recomputed_with_python_control(study, setup):
    """E3 on the measured FRF and E6 on the model, for the multi-loop designs, recomputed:
    ``L`` from python-control, ``Q`` from scipy's Butterworth, the SVD by numpy."""
    from mimoilc import design_multiloop_zpetc

    _, s, _ = study
    d = s["designs"]
    su = setup
    ml = design_multiloop_zpetc(su.sp_model)
    w, Ts = su.frf_SP.w, su.Ts
    Lr = np.exp(1j * w * ml.filter.preview)[:, None, None] * _control_response(
        ml.filter.lbar, w, Ts)
    I_LG = np.eye(2) - Lr @ su.frf_SP.data
    e3_ign = np.linalg.svd(I_LG, compute_uv=False)[:, 0]
    assert d["multiloop_ignoring"]["criterion_max"] == pytest.approx(e3_ign.max(), rel=1e-8)
    assert d["multiloop_ignoring"]["criterion_worst_w"] == pytest.approx(w[np.argmax(e3_ign)])
    assert d["multiloop_ignoring"]["criterion_worst_hz"] == pytest.approx(
        w[np.argmax(e3_ign)] / (2 * np.pi * Ts))
    assert d["multiloop_ignoring"]["criterion_holds"] is bool(e3_ign.max() < 1)
    # E6 on the design model: max_i |1 - L_ii SP^_ii| (Q = I), E6 <= 1 for ZPETC by design
    G = _control_response(su.sp_model, w, Ts)
    e6 = np.max(np.abs(1 - np.einsum("kii->ki", Lr) * np.einsum("kii->ki", G)), axis=1)
    assert d["multiloop_ignoring"]["E6_max"] == pytest.approx(e6.max(), rel=1e-8)
    # robust multi-loop: the reported Q (order, cut-off) applied to the same L
    rob = d["multiloop_robust"]
    q = _butter_q(rob["q_order"], rob["q_cutoff_rad_per_sample"], w)
    e3_rob = q * e3_ign
    assert rob["criterion_max"] == pytest.approx(e3_rob.max(), rel=1e-8)
    assert rob["criterion_holds"] is bool(e3_rob.max() < 1) and rob["criterion_holds"]
    assert rob["q_cutoff_hz"] == pytest.approx(rob["q_cutoff_rad_per_sample"] / (2 * np.pi * Ts))


def test_robust_multiloop_cutoff_is_the_e8_boundary(study, setup):
    """The published rule for the robust multi-loop Q: the largest cut-off for which E8
    (``|q| sigma_max(I - L SP) < 1`` on the FRF) holds. At the reported cut-off it holds, 1 %
    higher it fails (python-control and scipy, not the tool's own criteria)."""
    from mimoilc import design_multiloop_zpetc

    _, s, _ = study
    rob = s["designs"]["multiloop_robust"]
    su = setup
    ml = design_multiloop_zpetc(su.sp_model)
    w, Ts = su.frf_SP.w, su.Ts
    Lr = np.exp(1j * w * ml.filter.preview)[:, None, None] * _control_response(
        ml.filter.lbar, w, Ts)
    sig = np.linalg.svd(np.eye(2) - Lr @ su.frf_SP.data, compute_uv=False)[:, 0]
    for order, hz in rob["cutoff_hz_per_order"].items():
        c = 2 * np.pi * Ts * hz
        assert np.max(_butter_q(int(order), c, w) * sig) < 1, order
        assert np.max(_butter_q(int(order), 1.01 * c, w) * sig) >= 1, order


def test_trial_zero_error_recomputed_with_python_control(study, setup):
    """Trial 0 (``f = 0``): ``e_0 = S r`` with ``S = (I + P C)^-1`` closed by python-control from
    the surrogate's ``P`` and ``C`` and simulated by ``control.forced_response``."""
    import control

    _, s, _ = study
    su = setup
    P = control.ss(su.P.A, su.P.B, su.P.C, su.P.D, su.Ts)
    C = control.ss(su.C.A, su.C.B, su.C.C, su.C.D, su.Ts)
    S = control.feedback(control.ss([], [], [], np.eye(2), su.Ts), P * C)
    r = su.reference
    t = np.arange(r.shape[0]) * su.Ts
    e0 = np.asarray(control.forced_response(S, T=t, U=r.T).outputs).T
    ref = np.linalg.norm(e0, 2)  # sigma_max(E), the source's trial norm
    for name in NAMES:
        assert s["designs"][name]["error_norm"][0] == pytest.approx(ref, rel=1e-7), name


def test_existing_output_folder_is_announced_not_wiped(tmp_path):
    from mimoilc.io import prepare_output_dir

    keep = tmp_path / "user_notes.txt"
    keep.write_text("mine")
    said = []
    prepare_output_dir(tmp_path, said.append)
    assert said and "already exists" in said[0]
    assert keep.read_text() == "mine"


def test_the_study_prints_no_numerical_warnings(study):
    """A warning line on the demo is noise a user cannot act on (one was scipy's
    ``matrix_balance`` casting LAPACK's unused permutation output; now silenced at the call)."""
    _, _, err = study
    assert "warning:" not in err, err
