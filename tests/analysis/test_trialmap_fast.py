"""The FFT Toeplitz products and the small-system runs behind the O(N) trial map, and the
estimate-guided finite-trial Q search, against dense matrices and naive loops.

References: :func:`mimoilc.analysis.lifted.toeplitz_from_markov` and
:func:`~mimoilc.analysis.lifted.lifted_operator` (dense), state recursions written out sample by
sample here, a Kronecker-form solve of the Stein equation, and the exact (dense-eigenvalue)
search of :func:`mimoilc.limit_for_finite_trials`.
"""

from __future__ import annotations

import sys

import numpy as np
import pytest
from conftest import random_stable_model

from mimoilc import (
    PreviewFilter,
    ZeroPhaseFilter,
    design_multiloop_zpetc,
    limit_for_finite_trials,
    tune_q,
)
from mimoilc.analysis import _toeplitz, qtuning, trialmap
from mimoilc.analysis._toeplitz import BlockToeplitz
from mimoilc.analysis.lifted import lifted_operator, lifted_zero_phase, toeplitz_from_markov
from mimoilc.analysis.trialmap import TrialMap
from mimoilc.errors import ShapeError
from mimoilc.studies.example7.model import example7_plant


@pytest.mark.parametrize("N, p, q, m", [(1, 1, 1, 1), (7, 2, 3, 4), (64, 3, 2, 1), (33, 1, 1, 5)])
def test_block_toeplitz_products_are_the_dense_ones(rng, N, p, q, m):
    h = rng.standard_normal((N, p, q))
    H = toeplitz_from_markov(h)  # (N p, N q)
    x = rng.standard_normal((N, q, m))
    y = rng.standard_normal((N, p, m))
    T = BlockToeplitz(h)
    dense = np.einsum("ab,bm->am", H, x.reshape(N * q, m)).reshape(N, p, m)
    assert np.allclose(T(x), dense, atol=1e-12 * np.abs(h).sum() * np.abs(x).max())
    denseT = (H.T @ y.reshape(N * p, m)).reshape(N, q, m)
    assert np.allclose(T.transpose_apply(y), denseT, atol=1e-12 * np.abs(h).sum() * 10)


def test_small_run_is_the_state_recursion(rng):
    n, ni, no, N, m = 4, 2, 3, 30, 5
    A = 0.8 * np.linalg.qr(rng.standard_normal((n, n)))[0]
    B, C, D = (rng.standard_normal(s) for s in [(n, ni), (no, n), (no, ni)])
    U = rng.standard_normal((N, ni, m))
    x0 = rng.standard_normal((n, m))
    y, xN = _toeplitz._small_run((A, B, C, D), U, x0)
    x = x0.copy()
    for k in range(N):  # naive loop
        assert np.allclose(y[k], C @ x + D @ U[k], atol=1e-12)
        x = A @ x + B @ U[k]
    assert np.allclose(xN, x, atol=1e-12)


def test_stein_solution(rng):
    A1 = 0.7 * np.linalg.qr(rng.standard_normal((3, 3)))[0]
    A2 = 0.9 * np.linalg.qr(rng.standard_normal((5, 5)))[0]
    C = rng.standard_normal((3, 5))
    Z = _toeplitz._stein(A1, A2, C)
    assert np.allclose(Z, A1 @ Z @ A2 + C, atol=1e-12)


def _loop(rng, q=2, preview=2):
    sp = random_stable_model(rng, 5, q, q, radius=0.6)
    L = PreviewFilter(random_stable_model(rng, 4, q, q, radius=0.5).scaled(0.3), preview)
    return sp, L


def test_with_q_reuses_g_and_matches_dense(rng):
    sp, L = _loop(rng)
    N = 40
    base = TrialMap(sp, L, None, N)
    X = rng.standard_normal((N, 2, 3))
    for Q in (ZeroPhaseFilter.butterworth(2, 0.7, 2, 1e-3),
              ZeroPhaseFilter.butterworth(3, 1.3, 2, 1e-3, passes="backward-forward")):
        tm = base.with_q(Q)
        M = lifted_operator(sp, L, Q, N)
        dense = (M @ X.reshape(N * 2, 3)).reshape(N, 2, 3)
        assert np.allclose(tm.apply(X), dense, atol=1e-12 * np.abs(M).max() * N)
        denseT = (M.T @ X.reshape(N * 2, 3)).reshape(N, 2, 3)
        assert np.allclose(tm.apply_adjoint(X), denseT, atol=1e-12 * np.abs(M).max() * N)


def test_g_markov_of_the_wrong_shape_is_refused(rng):
    sp, L = _loop(rng)
    with pytest.raises(ShapeError, match="g_markov"):
        TrialMap(sp, L, None, 20, g_markov=np.zeros((19, 2, 2)))


@pytest.fixture(scope="module")
def example7():
    g = example7_plant()
    L = design_multiloop_zpetc(g).filter
    return g, L, tune_q(g, L, 2, criterion="E8")


def _exact_search(g, L, t, N, margin):
    s = qtuning._FiniteTrialSearch(g, L, t, N, ("forward-backward", "backward-forward"),
                                   1 - margin, lambda: None)
    return qtuning._bisect(s.exact, t, N, 5, 1 - margin)


def _dense_rho(g, L, Q, N):
    return float(np.max(np.abs(np.linalg.eigvals(lifted_operator(g, L, Q, N)))))


def test_guided_search_is_the_exact_search(example7, monkeypatch):
    g, L, t = example7
    monkeypatch.setattr(qtuning, "GUIDED_FROM", 0)  # the Arnoldi-guided path at a small N
    N, margin = 60, 0.25
    res = limit_for_finite_trials(g, L, t, N, margin=margin, n_bisect=5)
    q_ex, r_ex, wc_ex, _, _ = _exact_search(g, L, t, N, margin)
    assert res.cutoff == wc_ex
    assert res.filter.passes == q_ex.passes
    assert res.finite_spectral_radius == pytest.approx(_dense_rho(g, L, res.filter, N), rel=1e-9)


def test_misleading_estimates_are_caught_by_the_exact_check(example7, monkeypatch):
    """Arnoldi estimates that claim convergence everywhere: the exact verification refutes the
    outcome and the search is repeated with exact eigenvalues."""
    g, L, t = example7
    N, margin = 60, 0.25
    monkeypatch.setattr(qtuning, "GUIDED_FROM", 0)
    monkeypatch.setattr(TrialMap, "spectral_radius_estimate", lambda self, tol=0, **kw: 0.0)
    res = limit_for_finite_trials(g, L, t, N, margin=margin, n_bisect=5)
    _, _, wc_ex, _, _ = _exact_search(g, L, t, N, margin)
    assert res.cutoff == wc_ex < t.cutoff
    assert _dense_rho(g, L, res.filter, N) < 1 - margin


def test_beyond_the_dense_size_only_certified_bounds_accept(example7, monkeypatch):
    """Without the dense check a cut-off is accepted only on a proof (the deterministic norm
    bound or a Stein certificate): the returned Q makes the dense map's spectral radius smaller
    than 1 - margin."""
    g, L, t = example7
    N, margin = 60, 0.25
    monkeypatch.setattr(qtuning, "MAX_DENSE_LIFTED_ORDER", 0)
    res = limit_for_finite_trials(g, L, t, N, margin=margin, n_bisect=4,
                                  passes=("forward-backward",))
    M = lifted_operator(g, L, res.filter, N)
    rho = np.max(np.abs(np.linalg.eigvals(M)))
    assert res.finite_check == "bound" and rho < res.finite_radius_below <= 1 - margin
    assert res.filter.passes == "forward-backward"
    if np.linalg.norm(M, 2) >= 1 - margin:  # not the norm bound: the reported radius is the
        assert res.finite_spectral_radius == pytest.approx(rho, rel=1e-6)  # estimate


def test_dense_q_products_unchanged_by_the_search(example7):
    """The exact search's dense map is the library's lifted operator (same Q_N)."""
    g, L, t = example7
    qf = ZeroPhaseFilter.butterworth(2, 0.1, 2, g.Ts)
    s = qtuning._FiniteTrialSearch(g, L, t, 30, ("forward-backward",), 0.95, lambda: None)
    M = lifted_zero_phase(qf, 30) @ (lifted_operator(g, L, None, 30))
    assert s._exact_one(qf) == pytest.approx(np.max(np.abs(np.linalg.eigvals(M))), rel=1e-10)


def test_predicted_cost_counts_the_edge_rank(rng):
    sp, L = _loop(rng)
    Q = ZeroPhaseFilter.butterworth(3, 0.5, 2, 1e-3)
    c = trialmap.predicted_cost(sp, L, Q, 1000)
    R, _ = TrialMap(sp, L, Q, 1000).edge_factors()
    assert c["edge_rank"] == R.shape[1]
    assert c["memory"] >= 2 * R.nbytes


def test_long_verdict_shows_its_stages_on_a_terminal(rng, monkeypatch, capsys):
    sp, L = _loop(rng)
    Q = ZeroPhaseFilter.butterworth(2, 0.5, 2, 1e-3)
    monkeypatch.setattr(trialmap, "PROGRESS_FROM", 0)
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)
    trialmap.operator_verdict(sp, L, Q, 200)
    err = capsys.readouterr().err
    assert "finite-trial verdict N = 200" in err and "MiB" in err
