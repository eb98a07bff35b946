"""``run_trials(store_signals=False)`` keeps the last trial's signals, also when a run diverges.

The reference is closed form: on a static ``SP = 1`` with ``L = -3`` (``Q = I``) every trial
multiplies the error by ``1 - L SP = 4`` and adds ``L e_j`` to ``f``, so after ``j`` updates
``e_j = 4^j e_0`` and ``f_j = (1 - 4^j) e_0``. With ``divergence_factor = 1e3`` trial 5
(``4^5 = 1024``) stops the run and trial 4 is the last stored one.
"""

from __future__ import annotations

import numpy as np
import pytest

from mimoilc import IlcProblem, PreviewFilter, StateSpaceModel, run_trials

TS = 1e-3


@pytest.fixture
def problem(rng):
    return IlcProblem(StateSpaceModel.gain(1.0, TS), rng.standard_normal((50, 1)))


def _gain_filter(k):
    return PreviewFilter(StateSpaceModel.gain(k, TS), 0)


@pytest.mark.parametrize("store", [True, False])
def test_diverging_run_keeps_the_last_stored_trial(problem, store):
    e0 = problem.reference
    h = run_trials(problem, _gain_filter(-3.0), None, 20, store_signals=store)
    assert h.diverged_at_trial == 5
    np.testing.assert_allclose(h.error_norm, 4.0 ** np.arange(5) * np.linalg.norm(e0, 2),
                               rtol=1e-12)
    np.testing.assert_allclose(h.errors[-1], 4.0 ** 4 * e0, rtol=1e-12)
    np.testing.assert_allclose(h.feedforwards[-1], (1 - 4.0 ** 4) * e0, rtol=1e-12)
    assert h.errors.shape[0] == (5 if store else 1)
    assert h.feedforwards.shape[0] == (5 if store else 1)


def test_converging_run_without_signals_keeps_the_final_trial(problem):
    # L = 0.5: e_j = 0.5^j e_0, f_j = (1 - 0.5^j) e_0
    e0 = problem.reference
    h = run_trials(problem, _gain_filter(0.5), None, 7, store_signals=False)
    assert h.diverged_at_trial is None
    assert h.errors.shape == (1, 50, 1)
    np.testing.assert_allclose(h.errors[0], 0.5 ** 7 * e0, rtol=1e-12)
    np.testing.assert_allclose(h.feedforwards[0], (1 - 0.5 ** 7) * e0, rtol=1e-12)
    assert h.error_norm.shape == (8,)


def test_dead_beat_run_without_signals_keeps_the_zero_final_error(rng):
    # L = 1 on SP = 1: e_1 = 0 exactly, and trial 1 (not trial 0) is what is kept
    prob = IlcProblem(StateSpaceModel.gain(1.0, TS), rng.standard_normal((10, 1)))
    h = run_trials(prob, _gain_filter(1.0), None, 3, divergence_factor=1e3, store_signals=False)
    assert h.diverged_at_trial is None
    np.testing.assert_allclose(h.errors[0], 0.0, atol=1e-12)
    np.testing.assert_allclose(h.feedforwards[0], prob.reference, rtol=1e-12)
