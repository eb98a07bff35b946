"""``StateSpaceModel.simulate`` by the (block-)modal form against a naive recursion.

Two paths share the sum-of-terms form of ``core.evaluate``: first-order recursions (one
``lfilter`` per pole, conjugate pairs once) for short trials and unstable models, and an FFT
convolution with the cached impulse response for long trials of stable models. Both are
checked against ``conftest.naive_simulate`` (``x[k+1] = A x[k] + B u[k]`` on ``A`` itself) at
30-60 states, with delay chains, Jordan blocks and clusters solved per point; tolerance
``1e-9`` of the largest output sample.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import naive_simulate, random_stable_model

from mimoilc import StateSpaceModel
from mimoilc.core import simulate as sim
from mimoilc.core.evaluate import modal_form


def _check(m, u, tol=1e-9):
    y = m.simulate(u)
    ref = naive_simulate(m.A, m.B, m.C, m.D, u)
    np.testing.assert_allclose(y, ref, rtol=0, atol=tol * np.max(np.abs(ref)))
    return y


@pytest.mark.parametrize("N", [50, sim.FFT_MIN_SAMPLES + 1, 1200])
@pytest.mark.parametrize("n", [30, 45, 60])
def test_random_models_match_naive_recursion(rng, n, N):
    m = random_stable_model(rng, n, 2, 3, radius=0.98)
    assert m._modal is not None
    _check(m, rng.standard_normal((N, 3)))


@pytest.mark.parametrize("N", [80, 700])
def test_delay_chain_in_series_block_modal(rng, N):
    """An exact zero cluster (delay chain) times a model: the block route when the chain is
    short; a 12-sample chain before 20 states is hard to decouple (basis condition near or
    above 1e12: block route after the check, or the Schur route). Both match the recursion."""
    short = StateSpaceModel.delay(3, 2, 1e-3) @ random_stable_model(rng, 30, 2, 2, radius=0.95)
    assert short._modal is not None and short._modal.powers
    _check(short, rng.standard_normal((N, 2)))
    long = StateSpaceModel.delay(12, 2, 1e-3) @ random_stable_model(rng, 20, 2, 2, radius=0.95)
    assert long._modal is None or long._modal.cond > 1e6
    _check(long, rng.standard_normal((N, 2)))


@pytest.mark.parametrize("N", [100, 900])
def test_jordan_blocks_pairs_and_solved_clusters(rng, N):
    """Jordan blocks (power sums), a near-defective 2x2 pair, a 3-cluster solved per point."""
    J = np.zeros((12, 12))
    J[:3, :3] = 0.8 * np.eye(3) + 0.5 * np.eye(3, k=1)            # Jordan block, size 3
    J[3:5, 3:5] = [[0.5, 0.4], [0.0, 0.5 + 1e-7]]                  # close pair
    J[5:8, 5:8] = np.diag([0.6, 0.6 + 1e-7, 0.6 + 2e-7]) + np.diag([0.3, 0.3], 1)
    J[8:, 8:] = np.diag([-0.3, 0.2, 0.1, 0.0])
    S = np.linalg.qr(rng.standard_normal((12, 12)))[0]
    m = StateSpaceModel(S @ J @ S.T, rng.standard_normal((12, 2)), rng.standard_normal((2, 12)),
                        rng.standard_normal((2, 2)), 1e-3)
    assert m._modal is not None
    _check(m, rng.standard_normal((N, 2)), tol=1e-8)


def test_unstable_model_uses_the_recursions(rng):
    A = np.diag([1.002, 0.5, -0.3])
    m = StateSpaceModel(A, rng.standard_normal((3, 1)), rng.standard_normal((1, 3)),
                        np.zeros((1, 1)), 1e-3)
    assert not sim._is_stable(m._modal)
    _check(m, rng.standard_normal((1000, 1)), tol=1e-11)


def test_impulse_response_is_the_markov_sequence(rng):
    m = StateSpaceModel.delay(3, 2, 1e-3) @ random_stable_model(rng, 9, 2, 2, radius=0.9)
    h = sim.impulse_response(m._modal, m.D, 40)
    ref = m.markov(40)
    np.testing.assert_allclose(h, ref, rtol=0, atol=1e-12 * np.abs(ref).max())


def test_fft_cache_follows_the_trial_length(rng):
    m = random_stable_model(rng, 10, 1, 2, radius=0.9)
    for N in (400, 300, 400):
        _check(m, rng.standard_normal((N, 2)))
        assert m._modal.__dict__["_impulse_cache"]["key"][0] == N


def test_conjugate_pairs_are_filtered_once(rng):
    m = random_stable_model(rng, 16, 2, 2, radius=0.9)
    w = sim._conjugate_weights(m._modal)
    n_complex = int(np.sum(np.abs(m._modal.lam.imag) > 0))
    assert np.sum(w == 2) == np.sum(w == 0) == n_complex // 2
    _check(m, rng.standard_normal((100, 2)), tol=1e-11)


def test_empty_and_zero_state_cases(rng):
    m = random_stable_model(rng, 5, 2, 2)
    form = modal_form(m.A, m.B, m.C)
    assert sim.simulate_modal(form, m.D, np.zeros((0, 2))).shape == (0, 2)
    form = modal_form(m.A, m.B, m.C)
    y = sim.simulate_modal(form, m.D, np.zeros((300, 2)))
    assert np.all(y == 0)
