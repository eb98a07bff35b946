"""Trial-varying noise: reproducible generation, spectra against closed forms, the stationary
error floor of E2 against Monte Carlo over independent repetitions (three standard errors), and
a decreasing learning gain that lowers the floor."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mimoilc import PreviewFilter, StateSpaceModel, ZeroPhaseFilter
from mimoilc.analysis.noise import (
    TrialNoise,
    band_edges,
    coloured_noise,
    lti_maps,
    periodogram,
    stationary_floor,
    white_noise,
)
from mimoilc.analysis.trials import IlcProblem, run_trials
from mimoilc.core.result import jsonable
from mimoilc.errors import ShapeError
from mimoilc.learning.lti import LtiLaw
from mimoilc.learning.schedule import ScheduledLaw

TS = 1e-3


def siso_setup():
    sp = StateSpaceModel.from_zpk([0.0], [0.8, 0.5], 0.2, TS)
    dc = 0.2 / ((1 - 0.8) * (1 - 0.5))
    L = PreviewFilter(StateSpaceModel.gain(0.5 / dc, TS), 1)
    Q = ZeroPhaseFilter.butterworth(2, 0.5, 1, TS)
    d = coloured_noise(StateSpaceModel.from_zpk([], [0.9], 0.1, TS), 1.0)
    return sp, L, Q, white_noise(0.05, 1), d


def test_seeds_reproducible_and_trials_independent():
    _, _, _, v, d = siso_setup()
    tn = TrialNoise(v, d, seed=7)
    a = tn.trial(3, 100, 1)
    b = TrialNoise(v, d, seed=7).trial(3, 100, 1)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    c = tn.trial(4, 100, 1)
    assert not np.array_equal(a[0], c[0]) and not np.array_equal(a[1], c[1])
    assert not np.array_equal(a[0], TrialNoise(v, d, seed=8).trial(3, 100, 1)[0])
    with pytest.raises(ShapeError):
        tn.trial(0, 10, 2)


def test_run_trials_with_noise_is_reproducible():
    sp, L, Q, v, d = siso_setup()
    prob = IlcProblem(sp, np.sin(np.linspace(0, 6, 200))[:, None])
    h1 = run_trials(prob, L, Q, 5, noise=TrialNoise(v, d, seed=1))
    h2 = run_trials(prob, L, Q, 5, noise=TrialNoise(v, d, seed=1))
    np.testing.assert_array_equal(h1.errors, h2.errors)
    np.testing.assert_array_equal(h1.measured_errors, h2.measured_errors)
    # measured = true + v_j, and the law learnt from the measured error
    v0, d0 = TrialNoise(v, d, seed=1).trial(0, 200, 1)
    np.testing.assert_allclose(h1.errors[0], prob.reference + d0)
    np.testing.assert_allclose(h1.measured_errors[0], prob.reference + d0 + v0)
    np.testing.assert_allclose(h1.feedforwards[1], Q.apply(L.apply(h1.measured_errors[0])))
    assert run_trials(prob, L, Q, 2).measured_errors is None


def test_coloured_spectrum_and_variance_closed_form():
    a, b, s = 0.9, 0.1, 2.0
    src = coloured_noise(StateSpaceModel.from_zpk([], [a], b, TS), s)
    w = np.linspace(0, np.pi, 7)
    expect = s ** 2 * b ** 2 / np.abs(np.exp(1j * w) - a) ** 2
    np.testing.assert_allclose(src.spectrum(w)[:, 0, 0].real, expect, rtol=1e-12)
    # stationary from the first sample: variance of sample 0 over independent draws
    rng = np.random.default_rng(5)
    x0 = np.array([src.sample(rng, 3)[0, 0] for _ in range(4000)])
    var = s ** 2 * b ** 2 / (1 - a ** 2)
    se = var * np.sqrt(2 / x0.size)
    assert abs(np.mean(x0 ** 2) - var) < 3 * se


def test_stein_solution_scalar_closed_form_and_mimo_iteration():
    sp, L, Q, v, d = siso_setup()
    w = np.linspace(0, np.pi, 33)
    A, B = lti_maps(sp, L, Q, w)
    tn = TrialNoise(v, None)
    fl = stationary_floor(sp, A, B, tn, w)
    G = sp.freqresp(w)[:, 0, 0]
    pf = np.abs(B[:, 0, 0]) ** 2 * 0.05 ** 2 / (1 - np.abs(A[:, 0, 0]) ** 2)
    np.testing.assert_allclose(fl.true[:, 0], np.abs(G) ** 2 * pf, rtol=1e-10)
    np.testing.assert_allclose(fl.measured[:, 0], np.abs(G) ** 2 * pf + 0.05 ** 2, rtol=1e-10)
    # MIMO: against iterating the covariance recursion to convergence
    rng = np.random.default_rng(2)
    A2 = 0.3 * (rng.standard_normal((4, 2, 2)) + 1j * rng.standard_normal((4, 2, 2)))
    B2 = rng.standard_normal((4, 2, 2)) + 0j
    sp2 = StateSpaceModel.gain(np.array([[1.0, 0.4], [0.2, 0.7]]), TS)
    tn2 = TrialNoise(white_noise([0.1, 0.3], 2), white_noise([0.2, 0.05], 2))
    w2 = np.linspace(0.1, 3, 4)
    fl2 = stationary_floor(sp2, A2, B2, tn2, w2)
    Pn = np.diag([0.1 ** 2 + 0.2 ** 2, 0.3 ** 2 + 0.05 ** 2])
    for k in range(4):
        assert np.max(np.abs(np.linalg.eigvals(A2[k]))) < 1
        P = np.zeros((2, 2), complex)
        for _ in range(3000):
            P = A2[k] @ P @ A2[k].conj().T + B2[k] @ Pn @ B2[k].conj().T
        Pe = sp2.D @ P @ sp2.D.T + np.diag([0.2 ** 2, 0.05 ** 2])
        np.testing.assert_allclose(fl2.true[k], np.diag(Pe).real, rtol=1e-9)


def test_no_stationary_floor_is_reported_not_nan():
    sp = StateSpaceModel.gain(1.0, TS)
    L = PreviewFilter(StateSpaceModel.gain(2.5, TS))  # |1 - L SP| = 1.5
    w = np.linspace(0, np.pi, 5)
    fl = stationary_floor(sp, *lti_maps(sp, L, None, w), TrialNoise(white_noise(1.0, 1)), w)
    d = fl.as_dict()
    assert d["stationary"] is False
    json.dumps(jsonable(d), allow_nan=False)


def _monte_carlo(sp, law_or_L, Q, noise_of, n_samples, n_trials, n_rep):
    true, meas = [], []
    for rep in range(n_rep):
        h = run_trials(IlcProblem(sp, np.zeros((n_samples, sp.n_outputs))), law_or_L, Q,
                       n_trials, noise=noise_of(rep), store_signals=False)
        true.append(periodogram(h.errors[-1])[1])
        meas.append(periodogram(h.measured_errors[-1])[1])
    return periodogram(h.errors[-1])[0], np.array(true), np.array(meas)


def _check_bands(w, mc, pred, n_bands=6):
    n_rep = mc.shape[0]
    for b in band_edges(w.size, n_bands):
        per_rep = mc[:, b].mean(axis=1)  # (n_rep, p): one independent value per repetition
        se = per_rep.std(axis=0, ddof=1) / np.sqrt(n_rep)
        assert np.all(np.abs(per_rep.mean(axis=0) - pred[b].mean(axis=0)) < 3 * se), \
            (w[b][0], per_rep.mean(axis=0), pred[b].mean(axis=0), se)


def test_floor_prediction_matches_monte_carlo_siso():
    sp, L, Q, v, d = siso_setup()
    N = 512

    def noise(rep):
        return TrialNoise(v, d, seed=1000 + rep)

    w, true, meas = _monte_carlo(sp, L, Q, noise, N, 20, 60)
    fl = stationary_floor(sp, *lti_maps(sp, L, Q, w), noise(0), w)
    assert np.max(fl.spectral_radius) < 0.85  # 0.85^40: the transient is gone by trial 20
    _check_bands(w, true, fl.true)
    _check_bands(w, meas, fl.measured)
    assert np.all(fl.rms_true > fl.rms_no_learning)  # learning adds noise, never removes it


@pytest.mark.slow
def test_floor_prediction_matches_monte_carlo_mimo():
    sp = StateSpaceModel(np.diag([0.7, 0.5]), np.eye(2), [[0.3, 0.1], [0.05, 0.4]],
                         np.zeros((2, 2)), TS)
    L = PreviewFilter(StateSpaceModel.gain(0.6 * np.linalg.inv(np.array(
        [[0.3, 0.1], [0.05, 0.4]]) @ np.diag([1 / 0.3, 1 / 0.5])), TS), 1)
    Q = ZeroPhaseFilter.butterworth(1, 1.0, 2, TS)
    load = coloured_noise(sp, [0.2, 0.1])  # an input load disturbance through SP

    def noise(rep):
        return TrialNoise(white_noise([0.02, 0.04], 2), load, seed=rep)

    w, true, meas = _monte_carlo(sp, L, Q, noise, 512, 20, 50)
    fl = stationary_floor(sp, *lti_maps(sp, L, Q, w), noise(0), w)
    assert np.max(fl.spectral_radius) < 0.85
    _check_bands(w, true, fl.true)
    _check_bands(w, meas, fl.measured)


def test_decreasing_gain_lowers_the_floor():
    sp, L, Q, v, d = siso_setup()
    N, J, R = 256, 40, 30
    const, sched = [], []
    base = LtiLaw(L, Q)
    law = ScheduledLaw(base, start=10, scale=2.0)
    r = np.sin(np.linspace(0, 4 * np.pi, N))[:, None]
    for rep in range(R):
        tn = TrialNoise(v, d, seed=rep)
        hc = run_trials(IlcProblem(sp, r), base, None, J, noise=tn, store_signals=False)
        hs = run_trials(IlcProblem(sp, r), law, None, J, noise=tn, store_signals=False)
        # the noise part of the true error at the last trial: remove this trial's d_J, and the
        # noise-free error the law converges to
        const.append(np.mean(hc.errors[-1] ** 2))
        sched.append(np.mean(hs.errors[-1] ** 2))
    const, sched = np.array(const), np.array(sched)
    diff = const - sched
    assert diff.mean() > 3 * diff.std(ddof=1) / np.sqrt(R)
    # and it approaches the feedback-only level (the disturbance d alone) from above
    w = np.linspace(0, np.pi, 2001)
    fl = stationary_floor(sp, *lti_maps(sp, L, Q, w), TrialNoise(v, d), w)
    assert sched.mean() < 0.5 * (fl.rms_true[0] ** 2 + fl.rms_no_learning[0] ** 2)
    # same fixed point: without noise the scheduled law converges to the base law's error
    hc = run_trials(IlcProblem(sp, r), base, None, 200)
    hs = run_trials(IlcProblem(sp, r), law, None, 200)
    assert hs.error_norm[-1] < 1.05 * hc.error_norm[-1] + 1e-12


def test_scheduled_law_fields_round_trip():
    _, L, Q, _, _ = siso_setup()
    law = ScheduledLaw(LtiLaw(L, Q), start=3, scale=1.5, floor=0.01)
    back = ScheduledLaw.from_fields(law.to_fields())
    rng = np.random.default_rng(0)
    f, e = rng.standard_normal((50, 1)), rng.standard_normal((50, 1))
    for j in (0, 3, 4, 100):
        np.testing.assert_array_equal(back.update(f, e, j), law.update(f, e, j))
    assert law.gain(1000) == 0.01 and law.gain(4) == pytest.approx(1 / (1 + 1 / 1.5))
