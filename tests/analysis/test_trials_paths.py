"""``run_trials`` and its types on the paths a plain run does not take: the loop constructor,
defaults, the divergence limits, learning laws, noise, and ``first_trial_above``.

References are closed form on a static ``SP = 1`` (``e_{j+1} = (1 - L) e_j``) or written out
by hand (E1 with ``S`` from a naive recursion). These tests were added for mutants of
``analysis/trials.py`` that survived the earlier suite (benchmarks/mutation).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import naive_simulate

from mimoilc import IlcProblem, PreviewFilter, StateSpaceModel, run_trials
from mimoilc.core.closedloop import closed_loop
from mimoilc.errors import ShapeError

TS = 1e-3
ONE = StateSpaceModel.gain(1.0, TS)


def _gain(k):
    return PreviewFilter(StateSpaceModel.gain(k, TS), 0)


@pytest.fixture
def r(rng):
    return rng.standard_normal((40, 1))


def test_from_loop_uses_s_and_sp(r):
    P = StateSpaceModel.from_zpk([], [0.9], 0.1, TS)
    C = StateSpaceModel.gain(2.0, TS)
    loop = closed_loop(P, C)
    prob = IlcProblem.from_loop(loop, r)
    assert prob.sp is loop.SP and prob.s is loop.S
    S = loop.S
    np.testing.assert_allclose(prob.initial_error(), naive_simulate(S.A, S.B, S.C, S.D, r),
                               rtol=1e-10, atol=1e-12)


def test_error_is_s_r_minus_sp_f(rng, r):
    sp = StateSpaceModel.from_zpk([], [0.5], 0.5, TS)
    prob = IlcProblem(sp, r)
    f = rng.standard_normal((40, 1))
    ref = r - naive_simulate(sp.A, sp.B, sp.C, sp.D, f)
    np.testing.assert_allclose(prob.error(f), ref, rtol=1e-10, atol=1e-12)
    e0 = rng.standard_normal((40, 1))  # a given initial error is used instead of S r
    np.testing.assert_allclose(prob.error(f, e0), ref - r + e0, rtol=1e-10, atol=1e-12)


def test_default_trial_count_and_zero_trials(r):
    h = run_trials(IlcProblem(ONE, r), _gain(0.5))
    assert h.error_norm.shape == (21,)  # n_trials = 20 by default: trials 0..20
    h0 = run_trials(IlcProblem(ONE, r), _gain(0.5), None, 0)
    assert h0.error_norm.shape == (1,) and h0.diverged_at_trial is None
    np.testing.assert_allclose(h0.errors[0], r)
    with pytest.raises(ShapeError, match="n_trials"):
        run_trials(IlcProblem(ONE, r), _gain(0.5), None, -1)


def test_default_divergence_factor_is_1e3(r):
    # 1 - L = 1000.5: trial 1 has 1000.5 x the trial-0 error, above the default 1e3
    h = run_trials(IlcProblem(ONE, r), _gain(-999.5), None, 3)
    assert h.diverged_at_trial == 1
    assert "exceeded 1000 x" in h.message
    h = run_trials(IlcProblem(ONE, r), _gain(-999.5), None, 1, divergence_factor=1001.0)
    assert h.diverged_at_trial is None
    assert h.error_norm[1] == pytest.approx(1000.5 * np.linalg.norm(r, 2), rel=1e-12)


def test_non_finite_feedforward_stops_the_run(r):
    prob = IlcProblem(ONE, 1e10 * r)
    with np.errstate(over="ignore", invalid="ignore"):
        h = run_trials(prob, _gain(1e300), None, 5, divergence_factor=1e300)
    assert h.diverged_at_trial == 1
    assert "feedforward became non-finite" in h.message
    assert h.error_norm.shape == (1,)


def test_first_trial_above(r):
    h = run_trials(IlcProblem(ONE, r), _gain(0.0), None, 4)  # L = 0: e_j = e_0 exactly
    assert h.first_trial_above(1.0) is None  # equal is not above
    h = dataclasses.replace(h, error_norm=np.array([1.0, 0.5, 2.0, 3.0, 0.1]))
    assert h.first_trial_above(1.0) == 2
    assert h.first_trial_above(2.5) == 3
    assert h.first_trial_above(0.4) == 0  # trial 0 itself is above 0.4 x itself
    assert h.first_trial_above(5.0) is None
    assert not h.diverged


def test_first_trial_above_falls_back_to_the_divergence(r):
    h = run_trials(IlcProblem(ONE, r), _gain(-3.0), None, 20)  # x4 per trial, stops at 5
    assert h.diverged and h.diverged_at_trial == 5
    assert h.first_trial_above(1e6) == 5  # no stored trial is that far above: the stop is
    assert h.first_trial_above(1.0) == 1


class _HalfLaw:
    """A learning law ``f_{j+1} = f_j + e_j / 2`` (the ``update`` protocol of run_trials)."""

    def __init__(self, n_inputs=1, n_outputs=1):
        self.n_inputs, self.n_outputs, self.Ts = n_inputs, n_outputs, TS
        self.calls = []

    def update(self, f, e, trial):
        self.calls.append(trial)
        return f + 0.5 * e


def test_learning_law_is_used_and_validated(r):
    law = _HalfLaw()
    h = run_trials(IlcProblem(ONE, r), law, None, 3)
    assert law.calls == [0, 1, 2]
    np.testing.assert_allclose(h.errors[3], 0.5 ** 3 * r, rtol=1e-12)
    with pytest.raises(ShapeError, match="Q=None"):
        run_trials(IlcProblem(ONE, r), _HalfLaw(), _gain_q(), 3)
    with pytest.raises(ShapeError, match="learning law must map"):
        run_trials(IlcProblem(ONE, r), _HalfLaw(n_inputs=2), None, 3)


def _gain_q():
    from mimoilc import ZeroPhaseFilter

    return ZeroPhaseFilter.identity(1, TS)


class _FixedNoise:
    """``trial(j, N, p) -> (v_j, d_j)``: v = 0.01 (j + 1), d = 0.1 (j + 1), constant signals."""

    def trial(self, j, n_samples, n_channels):
        return (np.full((n_samples, n_channels), 0.01 * (j + 1)),
                np.full((n_samples, n_channels), 0.1 * (j + 1)))


def test_noise_adds_disturbance_and_measurement(r):
    # SP = 1, L = 0.5: f_{j+1} = f_j + (e_j + v_j) / 2 with e_j = r - f_j + d_j (by hand)
    h = run_trials(IlcProblem(ONE, r), _gain(0.5), None, 3, noise=_FixedNoise())
    f = np.zeros_like(r)
    for j in range(4):
        d, v = 0.1 * (j + 1), 0.01 * (j + 1)
        e = r - f + d
        np.testing.assert_allclose(h.errors[j], e, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(h.measured_errors[j], e + v, rtol=1e-12, atol=1e-14)
        f = f + 0.5 * (e + v)


def test_noise_sets_the_divergence_limit_from_trial_0(r):
    # the limit is divergence_factor x ||e_0 + d_0||: with d_0 = 0.1 and r tiny, trial 0 is
    # ~0.1 per sample; a limit taken from r alone (or divided by it) would stop at once
    tiny = 1e-6 * r
    h = run_trials(IlcProblem(ONE, tiny), _gain(0.5), None, 3, noise=_FixedNoise(),
                   divergence_factor=10.0)
    assert h.diverged_at_trial is None and h.error_norm.shape == (4,)
