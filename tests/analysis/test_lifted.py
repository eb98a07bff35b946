"""Lifted (block Toeplitz) operators: equal to simulation, to filter application, and to run_trials.

"Lifted simulation equals run_trials": the trial-to-trial map f_{j+1} = Q_N (I - L_N SP_N) f_j
+ Q_N L_N S_N r built from lifted matrices reproduces every stored f_j and e_j of run_trials.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import random_stable_model

from mimoilc import (
    IlcProblem,
    PreviewFilter,
    StateSpaceModel,
    ZeroPhaseFilter,
    design_multiloop_zpetc,
    lifted_model,
    lifted_operator,
    lifted_preview,
    lifted_zero_phase,
    run_trials,
)
from mimoilc.analysis.lifted import toeplitz_from_markov
from mimoilc.studies.example7.model import example7_plant, example7_reference


def vec(x):
    return np.asarray(x).reshape(-1)  # time-major: vec(u)[k*c + i] = u[k, i]


def unvec(v, c):
    return v.reshape(-1, c)


def test_lifted_model_blocks_are_markov_parameters_from_powers(rng):
    g = random_stable_model(rng, 5, 2, 3, Ts=1.0)
    N = 7
    M = lifted_model(g, N)
    assert M.shape == (N * 2, N * 3)
    for k in range(N):
        for l in range(N):
            blk = M[k * 2:(k + 1) * 2, l * 3:(l + 1) * 3]
            if k < l:
                np.testing.assert_array_equal(blk, 0.0)
            elif k == l:
                np.testing.assert_allclose(blk, g.D)
            else:
                ref = g.C @ np.linalg.matrix_power(g.A, k - l - 1) @ g.B
                np.testing.assert_allclose(blk, ref, rtol=1e-9, atol=1e-12)


def test_lifted_model_times_vec_u_equals_simulate(mimo14, rng):
    N = 150
    u = rng.standard_normal((N, 2))
    y = unvec(lifted_model(mimo14, N) @ vec(u), 2)
    np.testing.assert_allclose(y, mimo14.simulate(u), rtol=1e-9, atol=1e-10)


def test_lifted_preview_and_zero_phase_equal_apply(rng):
    lbar = random_stable_model(rng, 4, 2, 2, Ts=1.0, radius=0.8)
    L = PreviewFilter(lbar, 3)
    Q = ZeroPhaseFilter.butterworth(2, 0.5, 2, 1.0)
    N = 80
    x = rng.standard_normal((N, 2))
    np.testing.assert_allclose(unvec(lifted_preview(L, N) @ vec(x), 2), L.apply(x),
                               rtol=1e-10, atol=1e-12)
    QN = lifted_zero_phase(Q, N)
    np.testing.assert_allclose(unvec(QN @ vec(x), 2), Q.apply(x), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(QN, QN.T, atol=1e-14)  # T^T T is symmetric ...
    assert np.min(np.linalg.eigvalsh(QN)) > -1e-12    # ... positive semi-definite


def test_toeplitz_from_markov_siso_known():
    h = np.array([1.0, 2.0, 3.0])[:, None, None]
    np.testing.assert_array_equal(toeplitz_from_markov(h),
                                  [[1, 0, 0], [2, 1, 0], [3, 2, 1]])


@pytest.mark.parametrize("with_q", [False, True])
def test_lifted_iteration_equals_run_trials_example7(with_q):
    g = example7_plant()
    N = 60
    r = example7_reference(N)
    L = design_multiloop_zpetc(g).filter
    Q = ZeroPhaseFilter.butterworth(2, 0.15, 2, g.Ts) if with_q else None
    hist = run_trials(IlcProblem(g, r), L, Q, n_trials=4)
    assert hist.n_trials == 5
    SPn, Ln = lifted_model(g, N), lifted_preview(L, N)
    Qn = lifted_zero_phase(Q, N) if with_q else np.eye(2 * N)
    M = lifted_operator(g, L, Q, N)
    np.testing.assert_allclose(M, Qn @ (np.eye(2 * N) - Ln @ SPn), atol=1e-12)
    f = np.zeros(2 * N)
    for j in range(5):
        e = vec(r) - SPn @ f
        np.testing.assert_allclose(hist.feedforwards[j], unvec(f, 2), rtol=1e-8, atol=1e-9)
        np.testing.assert_allclose(hist.errors[j], unvec(e, 2), rtol=1e-8, atol=1e-9)
        f = Qn @ (f + Ln @ e)


def test_lifted_iteration_equals_run_trials_with_sensitivity(rng):
    # a problem with S != I: e_0 = S r
    sp = random_stable_model(rng, 6, 2, 2, Ts=1e-3, radius=0.9)
    s = random_stable_model(rng, 3, 2, 2, Ts=1e-3, radius=0.5)
    lbar = StateSpaceModel.gain(0.1 * np.eye(2), 1e-3)
    L = PreviewFilter(lbar, 1)
    N = 40
    r = rng.standard_normal((N, 2))
    hist = run_trials(IlcProblem(sp, r, s), L, None, n_trials=3)
    Sn, SPn, Ln = lifted_model(s, N), lifted_model(sp, N), lifted_preview(L, N)
    f = np.zeros(2 * N)
    for j in range(4):
        e = Sn @ vec(r) - SPn @ f
        np.testing.assert_allclose(hist.errors[j], unvec(e, 2), rtol=1e-8, atol=1e-10)
        f = f + Ln @ e


def test_lifted_zero_phase_backward_forward_equals_apply():
    from mimoilc import ZeroPhaseFilter
    from mimoilc.analysis.lifted import lifted_zero_phase

    N = 80
    Q = ZeroPhaseFilter.butterworth(2, 0.3, 2, 1.0, passes="backward-forward")
    X = np.random.default_rng(7).standard_normal((N, 2))
    assert np.allclose(lifted_zero_phase(Q, N) @ X.ravel(), Q.apply(X).ravel(), atol=1e-12)
