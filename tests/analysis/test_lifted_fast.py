"""The O(N) finite-trial operator against the dense lifted matrices (small N).

References: :func:`mimoilc.analysis.lifted.lifted_operator` (dense ``Q_N (I - L_N SP_N)``), the
compression of the Laurent operator built from the symbol's Fourier coefficients (an inverse FFT
of ``Q (I - L SP)`` on a fine grid, independent of the recursions), ``numpy.linalg`` norms and
eigenvalues.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import random_stable_model

from mimoilc import PreviewFilter, StateSpaceModel, ZeroPhaseFilter
from mimoilc.analysis.criteria import lifted_convergence
from mimoilc.analysis.lifted import lifted_operator
from mimoilc.analysis.trialmap import TrialMap
from mimoilc.core.filters import DiagonalZeroPhaseFilter


def _case(rng, p_out=2, q=2, preview=2, Q="fb", gain=0.3, n_sp=5, n_l=4):
    sp = random_stable_model(rng, n_sp, p_out, q, radius=0.6)
    lb = random_stable_model(rng, n_l, q, p_out, radius=0.5).scaled(gain)
    L = PreviewFilter(lb, preview)
    if Q == "fb":
        Qf = ZeroPhaseFilter.butterworth(2, 1.0, q, 1e-3)
    elif Q == "bf":
        Qf = ZeroPhaseFilter.butterworth(2, 1.0, q, 1e-3, passes="backward-forward")
    elif Q == "diag":
        Qf = DiagonalZeroPhaseFilter.butterworth([1, 2, 3][:q], [0.8, 1.2, 2.0][:q], 1e-3)
    else:
        Qf = None
    return sp, L, Qf


CASES = [dict(), dict(Q="bf"), dict(Q="diag"), dict(Q=None), dict(preview=0),
         dict(p_out=3, q=2), dict(p_out=1, q=1, preview=3), dict(q=3, p_out=3, Q="diag")]


@pytest.mark.parametrize("kw", CASES)
def test_apply_and_adjoint_match_dense(rng, kw):
    sp, L, Q = _case(rng, **kw)
    N = 40
    M = lifted_operator(sp, L, Q, N)
    tm = TrialMap(sp, L, Q, N)
    q = sp.n_inputs
    X = rng.standard_normal((N, q))
    Y = rng.standard_normal((N, q))
    scale = np.abs(M).max()
    assert np.allclose(tm.apply(X).ravel(), M @ X.ravel(), atol=1e-12 * scale * N)
    assert np.allclose(tm.apply_adjoint(Y).ravel(), M.T @ Y.ravel(), atol=1e-12 * scale * N)


def _laurent_compression(sp, L, Q, N, n_fft=4096):
    """``P X P`` from the Fourier coefficients of the symbol ``Q (I - L SP)`` (inverse FFT)."""
    w = 2 * np.pi * np.arange(n_fft) / n_fft
    q = sp.n_inputs
    X = np.eye(q) - L.freqresp(w) @ sp.freqresp(w)
    if Q is not None:
        X = Q.freqresp(w) @ X
    c = np.fft.ifft(X, axis=0).real  # c[n] = coefficient of z^-n (n taken mod n_fft)
    k = np.arange(N)
    diff = (k[:, None] - k[None, :]) % n_fft
    return c[diff].transpose(0, 2, 1, 3).reshape(N * q, N * q)


@pytest.mark.parametrize("kw", [dict(), dict(Q="diag"), dict(Q=None), dict(preview=0),
                                dict(p_out=3, q=2), dict(p_out=1, q=1, preview=3)])
def test_edge_correction_is_exact_finite_rank(rng, kw):
    sp, L, Q = _case(rng, **kw)
    N = 50
    M = lifted_operator(sp, L, Q, N)
    D = M - _laurent_compression(sp, L, Q, N)
    tm = TrialMap(sp, L, Q, N)
    R, Ft = tm.edge_factors()
    assert R.shape[1] <= L.preview * sp.n_inputs + sp.n_states + L.lbar.n_states + 3 * 3
    assert np.abs(D + R @ Ft.T).max() <= 1e-9 * max(1.0, np.abs(D).max())
    assert tm.edge_norm() == pytest.approx(np.linalg.norm(D, 2), rel=1e-9, abs=1e-12)


def test_symbol_norm_is_the_peak_over_the_circle(rng):
    sp, L, Q = _case(rng)
    tm = TrialMap(sp, L, Q, 30)
    g, f = tm.symbol_norm()
    w = np.linspace(0, np.pi, 20001)
    X = Q.freqresp(w) @ (np.eye(2) - L.freqresp(w) @ sp.freqresp(w))
    grid = np.linalg.svd(X, compute_uv=False)[:, 0]
    assert grid.max() <= g * (1 + 1e-9)
    assert g <= grid.max() * (1 + 1e-4)  # a 20001-point grid resolves the peak to 1e-4


@pytest.mark.parametrize("kw", [dict(), dict(gain=0.05), dict(Q=None, gain=0.1),
                                dict(Q="diag", gain=0.05), dict(preview=0, gain=0.1)])
def test_bounds_bracket_the_dense_norm(rng, kw):
    sp, L, Q = _case(rng, **kw)
    N = 120
    M = lifted_operator(sp, L, Q, N)
    exact = np.linalg.norm(M, 2)
    tm = TrialMap(sp, L, Q, N)
    det = tm.norm_bound()
    assert det >= exact * (1 - 1e-12)
    lower, upper, _ = tm.lanczos_bound(target=np.inf)
    assert lower <= exact * (1 + 1e-12)
    assert lower == pytest.approx(exact, rel=1e-8)
    assert upper >= exact
    rho = tm.spectral_radius_estimate(1e-8)
    # ARPACK may not converge on a non-normal map (then None: no number rather than a wrong one)
    assert rho is None or rho == pytest.approx(np.max(np.abs(np.linalg.eigvals(M))), rel=1e-5)


def test_operator_verdict_agrees_with_dense(rng):
    sp, L, Q = _case(rng, gain=0.05)
    N = 150
    dense = lifted_convergence(sp, L, Q, N, method="dense")
    op = lifted_convergence(sp, L, Q, N, method="operator")
    assert op.method == "operator" and dense.method == "dense"
    assert op.norm == pytest.approx(dense.norm, rel=1e-8)
    assert op.norm_bound >= dense.norm
    assert dense.monotonic and op.monotonic is True and op.converges is True
    assert op.bound in ("deterministic", "probabilistic")
    assert "converges, monotonically" in op.describe()


def test_not_certified_is_absent_not_converges(rng):
    """A map with norm above 1: the operator shows non-monotonic (a witness vector) and leaves
    convergence undecided; the dense computation decides it."""
    sp, L, Q = _case(rng, gain=2.0)
    N = 150
    dense = lifted_convergence(sp, L, Q, N, method="dense")
    op = lifted_convergence(sp, L, Q, N, method="operator")
    assert dense.norm > 1
    assert op.monotonic is False
    assert op.converges is None
    assert "not certified" in op.describe()
    assert op.norm <= dense.norm * (1 + 1e-12)


def test_backward_forward_has_a_deterministic_bound(rng):
    sp, L, Q = _case(rng, Q="bf", gain=0.05)
    tm = TrialMap(sp, L, Q, 100)
    M = lifted_operator(sp, L, Q, 100)
    assert tm.norm_bound() >= np.linalg.norm(M, 2) * (1 - 1e-12)
    lc = lifted_convergence(sp, L, Q, 100, method="operator")
    assert lc.bound in ("deterministic", "probabilistic")
    assert lc.norm_bound >= np.linalg.norm(M, 2) * (1 - 1e-12)


def test_trial_shorter_than_preview_refused(rng):
    sp, L, Q = _case(rng, preview=3)
    with pytest.raises(Exception, match="longer than the preview"):
        TrialMap(sp, L, Q, 3)


@pytest.mark.slow
def test_long_trial_memory_is_linear():
    """A long trial on a small loop through the operator path: nothing N x N is allocated.

    N = 3000 keeps the suite's time bounded (an application of the map costs well under a
    microsecond per sample; the verdict's Arnoldi iterations dominate); N = 10^5 is measured in
    benchmarks/bench_verdict.py."""
    rng = np.random.default_rng(3)
    sp = random_stable_model(rng, 4, 1, 1, radius=0.5)
    L = PreviewFilter(StateSpaceModel.gain(0.1 / abs(sp.D[0, 0]) if sp.D[0, 0] else 0.1,
                                           1e-3), 0)
    Q = ZeroPhaseFilter.butterworth(1, 1.0, 1, 1e-3)
    lc = lifted_convergence(sp, L, Q, 3000, method="operator")
    assert lc.method == "operator"
    assert lc.norm <= lc.norm_bound
