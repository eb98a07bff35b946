"""The edge correction of the backward-forward trial map (``Q_N = T T^T``), its norm bound and
Stein certificate, against dense matrices.

References: the dense lifted map :func:`mimoilc.analysis.lifted.lifted_operator`, the
compression ``P X P`` of the Laurent operator built from the symbol's Fourier coefficients (an
inverse FFT of ``Q (I - L SP)`` on a fine grid, independent of the recursions), the rank, 2-norm
and eigenvalues of dense matrices by ``numpy.linalg``.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import random_stable_model
from threadpoolctl import threadpool_limits

import mimoilc as mi
from mimoilc import PreviewFilter, ZeroPhaseFilter
from mimoilc.analysis.edges import edge_factors
from mimoilc.analysis.lifted import lifted_operator
from mimoilc.analysis.radius import stein_certificate
from mimoilc.analysis.trialmap import TrialMap
from mimoilc.core.filters import DiagonalZeroPhaseFilter

BF = "backward-forward"


@pytest.fixture(autouse=True, scope="module")
def _one_blas_thread():
    """Every BLAS on one thread in this module (the dense references' eigenvalues of maps of
    600 rows, the library's thin products): on the shared two cores a second BLAS thread only
    waits for a core (several times the CPU time, measured); the computations are the same."""
    with threadpool_limits(limits=1, user_api="blas"):
        yield


def _laurent_compression(sp, L, Q, N, n_fft=4096):
    """``P X P`` from the Fourier coefficients of the symbol ``Q (I - L SP)``."""
    w = 2 * np.pi * np.arange(n_fft) / n_fft
    q = sp.n_inputs
    X = Q.freqresp(w) @ (np.eye(q) - L.freqresp(w) @ sp.freqresp(w))
    c = np.fft.ifft(X, axis=0).real  # c[n]: coefficient of z^-n (n mod n_fft)
    k = np.arange(N)
    return c[(k[:, None] - k[None, :]) % n_fft].transpose(0, 2, 1, 3).reshape(N * q, N * q)


def _case(rng, p_out=2, q=2, preview=2, diag=False, gain=0.3, n_sp=5, n_l=4, order=2):
    sp = random_stable_model(rng, n_sp, p_out, q, radius=0.6)
    L = PreviewFilter(random_stable_model(rng, n_l, q, p_out, radius=0.5).scaled(gain), preview)
    if diag:
        Q = DiagonalZeroPhaseFilter.butterworth([1, 2, 3][:q], [0.8, 1.2, 2.0][:q], 1e-3, BF)
    else:
        Q = ZeroPhaseFilter.butterworth(order, 1.0, q, 1e-3, passes=BF)
    return sp, L, Q


CASES = [dict(), dict(preview=0), dict(preview=3, p_out=1, q=1), dict(p_out=3, q=2),
         dict(diag=True), dict(q=3, p_out=3, diag=True), dict(order=3, preview=1)]


@pytest.mark.parametrize("kw", CASES)
def test_backward_forward_edge_correction_is_exact_and_of_the_stated_rank(rng, kw):
    sp, L, Q = _case(rng, **kw)
    N = 50
    M = lifted_operator(sp, L, Q, N)
    D = M - _laurent_compression(sp, L, Q, N)
    tm = TrialMap(sp, L, Q, N)
    R, Ft = tm.edge_factors()
    nG = sp.n_states + L.lbar.n_states
    channels = Q.channels if kw.get("diag") else [Q] * sp.n_inputs
    nq = sum(2 * -(-c.order // 2) for c in channels)  # states of q_c: 2 per section
    assert R.shape[1] == Ft.shape[1] <= nG + nq  # no preview term in this order
    assert np.abs(D + R @ Ft.T).max() <= 1e-10 * max(1.0, np.abs(D).max())
    assert np.linalg.matrix_rank(D, tol=1e-9 * np.abs(D).max()) <= R.shape[1]
    assert tm.edge_norm() == pytest.approx(np.linalg.norm(D, 2), rel=1e-9, abs=1e-12)


def test_the_forward_backward_factors_are_unchanged_by_the_move(rng):
    """``TrialMap.edge_factors`` is :func:`edge_factors`, and the forward-backward order keeps
    its factors (checked against the dense difference)."""
    sp, L, Q = _case(rng)
    Q = Q.with_passes("forward-backward")
    N = 40
    tm = TrialMap(sp, L, Q, N)
    R, Ft = edge_factors(tm)
    D = lifted_operator(sp, L, Q, N) - _laurent_compression(sp, L, Q, N)
    assert np.abs(D + R @ Ft.T).max() <= 1e-10 * max(1.0, np.abs(D).max())
    assert R.shape[1] == L.preview * 2 + sp.n_states + L.lbar.n_states + 2 * 2


@pytest.mark.parametrize("kw", [dict(), dict(gain=0.05), dict(diag=True, gain=0.05),
                                dict(preview=0, gain=0.1), dict(gain=2.0)])
def test_backward_forward_norm_bound_is_above_the_dense_norm(rng, kw):
    sp, L, Q = _case(rng, **kw)
    N = 120
    exact = np.linalg.norm(lifted_operator(sp, L, Q, N), 2)
    tm = TrialMap(sp, L, Q, N)
    bound = tm.norm_bound()
    assert bound is not None and bound >= exact * (1 - 1e-12)
    # and not vacuous: the symbol peak is a lower limit of the norm as N grows
    assert bound <= tm.symbol_norm()[0] * (1 + 1e-9) + tm.edge_norm() * (1 + 1e-12)


def test_backward_forward_verdict_is_deterministic():
    """A monotone loop (the operator verdict's example, with the passes swapped): the bound
    decides, above the dense norm."""
    sp = mi.StateSpaceModel([[0.5]], [[1.0]], [[0.5]], [[0.0]], 1e-3)
    L = mi.design(sp, "mimo-zpetc").filter
    Q = ZeroPhaseFilter.butterworth(2, 0.3, 1, 1e-3, passes=BF)
    N = 150
    lc = mi.lifted_convergence(sp, L, Q, N, method="operator")
    dense = mi.lifted_convergence(sp, L, Q, N, method="dense")
    assert lc.bound == "deterministic" and 1 > lc.norm_bound >= dense.norm * (1 - 1e-12)
    assert lc.monotonic is True and lc.converges is True


# ---------------------------------------------------------------- Stein certificate
N_STEIN = 300


def _nonmonotone_bf(seed):
    rng = np.random.default_rng(seed)
    nx, q = int(rng.integers(2, 5)), int(rng.integers(1, 3))
    sp = random_stable_model(rng, nx, q, q, radius=0.7)
    L = mi.design(sp, "mimo-zpetc").filter
    Q = mi.tune_q(sp, L, 2).filter.with_passes(BF)
    M = lifted_operator(sp, L, Q, N_STEIN)
    return sp, L, Q, float(np.linalg.norm(M, 2)), float(np.max(np.abs(np.linalg.eigvals(M))))


@pytest.fixture(scope="module", params=[8, 1], ids=["siso", "2x2"])
def nonmonotone_bf(request):
    sp, L, Q, norm, rho = _nonmonotone_bf(request.param)
    assert norm > 1.0 > rho  # the premise, from the dense matrix
    return sp, L, Q, norm, rho


def test_stein_certificate_for_backward_forward(nonmonotone_bf):
    """A backward-forward map with norm above 1: the certificate proves rho < 1 (the dense
    radius is below 1) and never a level below the dense radius."""
    sp, L, Q, norm, rho = nonmonotone_bf
    tm = TrialMap(sp, L, Q, N_STEIN)
    assert tm.norm_bound() >= norm * (1 - 1e-12) > 1
    c = stein_certificate(tm, 1.0)
    assert c is not None and c.level == 1.0 and c.symbol_peak < 1.0
    for level in (rho * (1 - 1e-4), 0.5 * rho):
        assert stein_certificate(tm, level, windows=(32, 64)) is None


def test_operator_verdict_of_backward_forward_rests_on_the_certificate(nonmonotone_bf):
    sp, L, Q, norm, rho = nonmonotone_bf
    lc = mi.lifted_convergence(sp, L, Q, N_STEIN, method="operator")
    assert lc.converges is True and lc.radius_check == "bound"
    assert "Stein certificate" in lc.radius_note and lc.monotonic is False


# ---------------------------------------------------------------- weighted (off the unit circle)
def _symbol_on_circle(sp, L, Q, radius, n=4001):
    """``Q(z) (I - z^p Lbar(z) SP(z))`` on ``|z| = radius`` from the realisations and the
    filter's second-order sections, evaluated directly (no trial-map code)."""
    z = radius * np.exp(1j * np.linspace(0, np.pi, n))

    def ss(m, zz):
        eye = np.eye(m.n_states)
        return np.array([m.D + m.C @ np.linalg.solve(x * eye - m.A, m.B) for x in zz])

    def qc(zz):
        sos = Q.sos
        val = np.ones_like(zz)
        for b0, b1, b2, a0, a1, a2 in sos:
            val = val * (b0 + b1 / zz + b2 / zz**2) / (a0 + a1 / zz + a2 / zz**2)
        return val

    q = sp.n_inputs
    inner = np.eye(q) - (z ** L.preview)[:, None, None] * (ss(L.lbar, z) @ ss(sp, z))
    return (qc(z) * qc(1 / z))[:, None, None] * inner


@pytest.mark.parametrize("radius", [0.95, 1.0, 1.04])
def test_symbol_peak_off_the_unit_circle_is_the_direct_one(rng, radius):
    sp, L, Q = _case(rng, preview=1)
    tm = TrialMap(sp, L, Q, 40)
    r_in, r_out = tm.symbol_annulus()
    assert r_in < radius < r_out
    peak, _ = tm.symbol_norm(radius=radius)
    grid = np.linalg.svd(_symbol_on_circle(sp, L, Q, radius), compute_uv=False)[:, 0].max()
    assert grid <= peak * (1 + 1e-9)
    assert peak <= grid * (1 + 1e-4)  # the grid resolves the peak to 1e-4


@pytest.fixture(scope="module")
def example7_bf():
    """Example 7's multi-loop ZPETC with a backward-forward Q whose symbol peak on the unit
    circle is above 0.95, on a circle |z| = R > 1 below it; dense radius about 0.90."""
    from mimoilc.studies.example7.model import example7_plant

    g = example7_plant()
    L = mi.design_multiloop_zpetc(g).filter
    Q = ZeroPhaseFilter.butterworth(2, 0.0455 * np.pi, 2, g.Ts, passes=BF)
    N = 150
    M = lifted_operator(g, L, Q, N)
    return TrialMap(g, L, Q, N), float(np.max(np.abs(np.linalg.eigvals(M))))


def test_weighted_stein_certificate_proves_what_the_unit_circle_cannot(example7_bf):
    tm, rho = example7_bf
    assert tm.symbol_norm()[0] > 0.95 > rho  # no unweighted certificate can exist
    c = stein_certificate(tm, 0.95)
    assert c is not None and c.radius != 1.0 and c.symbol_peak < 0.95
    assert c.margin > c.guard and c.p_margin > c.guard
    # the weighted symbol's peak is the direct one on that circle
    grid = np.linalg.svd(_symbol_on_circle(tm.sp, tm.L, tm.Q, c.radius), compute_uv=False)
    assert grid[:, 0].max() <= c.symbol_peak * (1 + 1e-9)


def test_weighted_certificate_never_below_the_radius(example7_bf):
    tm, rho = example7_bf
    assert stein_certificate(tm, rho * (1 - 1e-4)) is None


def test_best_radius_is_no_worse_than_the_unit_circle(example7_bf):
    from mimoilc.analysis.stein import best_radius

    tm, _ = example7_bf
    R, peak = best_radius(tm)
    assert peak <= tm.symbol_norm()[0] * (1 + 2e-10)
    for other in (R * 0.995, R * 1.005):  # convex in log R: a minimum (to the search's step)
        assert tm.symbol_norm(radius=other)[0] >= peak * (1 - 1e-6)
