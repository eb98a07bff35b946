"""The arc power series (``core.arc_series``) and the uniform-grid route of ``core.unit_sum``:
the truncation bound against the exact remainder in 128-bit ball arithmetic (python-flint),
the entries against one dense solve per frequency, E3 against the direct pass and
python-control."""

from __future__ import annotations

import math

import flint
import numpy as np
import pytest
import scipy.linalg
from conftest import control_e3, flint_response, jordan_model, random_stable_model

from mimoilc import PreviewFilter, StateSpaceModel, ZeroPhaseFilter, e3
from mimoilc.core import arc_series as ar
from mimoilc.core import unit_sum as us
from mimoilc.core.modal_sum import unit_points

EPS = np.finfo(float).eps


# ------------------------------------------------------------------ grids
@pytest.mark.parametrize("lo, hi, n", [(0.0, np.pi, 100_000), (0.0, np.pi, 3), (0.1, 2.0, 4097),
                                       (1e-3, 1e-3 + 1e-6, 5000)])
def test_uniform_grids_are_accepted(lo, hi, n):
    w = np.linspace(lo, hi, n)
    step = ar.uniform_step(w)
    assert step is not None
    assert abs(step - (hi - lo) / (n - 1)) <= 4 * EPS * (hi - lo) / (n - 1)
    # every point within GRID_ULPS ulps of the ideal one (what the module docstring states)
    ideal = lo + np.arange(n) * step
    assert np.abs(w - ideal).max() <= ar.GRID_ULPS * np.spacing(hi)


def test_other_grids_are_refused():
    w = np.linspace(0.0, np.pi, 5000)
    bent = w.copy()
    bent[2500] += 16 * np.spacing(np.pi)
    for bad in (np.geomspace(1e-3, np.pi, 5000), bent, w[::-1], np.zeros(10), w[:2],
                np.r_[w, np.pi + 1e-3]):
        assert ar.uniform_step(bad) is None


# ------------------------------------------------------------------ the bound
def _exact_tail(K, T, P):
    """``sum_{k > P} binom(K+k-1, k) T^k = (1 - T)^-K - sum_{k <= P}`` in 256-bit balls
    (upper end of the ball)."""
    old = flint.ctx.prec
    flint.ctx.prec = 256
    try:
        t = flint.arb(T)
        head = sum((flint.arb(math.comb(K + k - 1, k)) * t ** k for k in range(P + 1)),
                   flint.arb(0))
        tail = (1 - t) ** (-K) - head
        return float(tail.upper())
    finally:
        flint.ctx.prec = old


@pytest.mark.parametrize("K", [1, 2, 3, 5, 12])
@pytest.mark.parametrize("P", [4, 10, 16])
def test_tail_bound_is_an_upper_bound(K, P):
    for T in np.linspace(0.0, 0.6, 25)[1:]:
        bound = ar.tail_bound(K, T, P)
        assert bound >= _exact_tail(K, T, P)


@pytest.mark.parametrize("K", [1, 2, 4, 12])
def test_t_limit_keeps_the_tail_below_a_quarter_ulp(K):
    t = ar.t_limit(K)
    assert ar.tail_bound(K, t) * (1 + t) ** K <= 2.0 ** -54
    assert ar.tail_bound(K, t * (1 + 1e-9)) * (1 + t * (1 + 1e-9)) ** K > 2.0 ** -54
    assert ar.t_limit(K, 8) < t  # a lower degree needs arcs farther from the poles


def _acb(x):
    return flint.acb(float(np.real(x)), float(np.imag(x)))


def test_truncated_series_within_the_bound_128_bit(rng):
    """Each function of a plan (first-order terms, a product, powers up to 12 at 0 and at a
    real ``mu``) on arcs of a fine grid: the series truncated at the degree the arc needs,
    summed in 128-bit arithmetic from the double coefficients, is within ``|f(z0)| R_K(T)`` of
    the function at ``z0 (1 + v)`` (the remainder itself), and that is below ``2^-54 |f(z)|``.
    Poles within 1e-3 of the circle, so some arcs are refused and others need high degree."""
    old = flint.ctx.prec
    flint.ctx.prec = 128
    try:
        lam = np.r_[(1 - 1e-3) * np.exp(0.5j), 0.9 * np.exp(2.0j), 0.3, 0.0 + 0.2j]
        basis = ar.ArcBasis(np.pi / 20000, 33, ar.DEGREE)
        w0 = np.r_[0.5 + np.linspace(-0.05, 0.05, 15), np.linspace(0.1, 3.0, 12)]
        z0 = unit_points(w0)
        cases = [(lam[0], 1), (lam[1], 1), (lam[2], 1), (0.0, 12), (0.3, 3)]
        checked = refused = 0
        for mu, K in cases:
            T = basis.r * np.abs(1 / (z0 - mu))
            d = ar._degrees(K, ar.DEGREE, T)
            for c in range(z0.size):
                if d[c] > ar.DEGREE:
                    refused += 1
                    continue
                g = 1 / (z0[c] - mu) if mu != 0 else np.conj(z0[c])
                sig = -basis.r * z0[c] * g
                coef = [g ** K * math.comb(K + i - 1, i) * sig ** i for i in range(d[c] + 1)]
                Z0 = flint.acb(0, float(w0[c])).exp()
                for i in range(0, basis.span, 4):
                    u = _acb(basis.v[i] / basis.r)
                    series = sum((_acb(a) * u ** k for k, a in enumerate(coef)), flint.acb(0))
                    z = Z0 * (1 + _acb(basis.v[i]))
                    f = (z - _acb(mu)) ** (-K)
                    err = abs(complex(series - f))
                    bound = abs(g) ** K * ar.tail_bound(K, T[c], d[c])
                    # the coefficients are rounded doubles: allow their rounding, ~ a few ulps
                    assert err <= bound + 8 * EPS * abs(g) ** K * (1 + T[c]) ** K
                    assert bound <= 2.0 ** -54 * abs(complex(f)) * (1 + 1e-12)
                    checked += 1
        assert checked > 500 and refused > 0
    finally:
        flint.ctx.prec = old


# ------------------------------------------------------------------ entries
def _solve(m, w):
    """``C (e^{jw} I - A)^-1 B + D``, one dense solve per frequency, shape (p q, n)."""
    n = m.n_states
    H = np.array([m.C @ np.linalg.solve(np.exp(1j * wk) * np.eye(n) - m.A, m.B) + m.D
                  for wk in w])
    return H.reshape(w.size, -1).T


def _lightly_damped(rng, p, margin):
    blocks = [np.array([[0.0]]), np.array([[0.4]])]
    for t in (0.3, 1.1, 2.5):
        r = 1.0 - margin
        blocks.append(r * np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]]))
    A = scipy.linalg.block_diag(*blocks)
    S = np.linalg.qr(rng.standard_normal(A.shape))[0]
    n = A.shape[0]
    return StateSpaceModel(S @ A @ S.T, rng.standard_normal((n, p)),
                           rng.standard_normal((p, n)), rng.standard_normal((p, p)), 1e-3)


def _models(rng):
    yield "random 1x1", random_stable_model(rng, 6, 1, 1, radius=0.98)
    yield "random 2x2", random_stable_model(rng, 12, 2, 2, radius=0.98)
    yield "random 3x3", random_stable_model(rng, 10, 3, 3, radius=0.95)
    yield "repeated poles, delay chain", jordan_model(rng, [(0.0, 4), (0.7, 2), (0.9, 1),
                                                             (-0.5, 1)], 2, 2)
    yield "poles 1e-3 from the circle, one at 0", _lightly_damped(rng, 2, 1e-3)


def test_entries_on_arcs_match_dense_solves(rng):
    """Entries by the series on served arcs and by the direct pass, both against one dense
    solve per frequency at the stored grid points: the series within 1e-11 relative per
    frequency (the test of the direct pass's own tolerance) and at most 4x the direct pass's
    largest error plus a few ulps of the entries' scale."""
    w = np.linspace(0.0, np.pi, 300 * ar.SPAN)
    basis = ar.arc_basis(ar.uniform_step(w))
    span = basis.span
    n_arcs = w.size // span
    z0 = unit_points(w[span // 2:n_arcs * span:span])
    for name, m in _models(rng):
        up = us.unit_plan_of(m)
        out = np.empty((up.W.shape[0], n_arcs * span), complex)
        served = ar.arc_entries(up, z0, basis, out)
        assert served.mean() > 0.5, name
        served[np.arange(n_arcs) % 10 != 3] = False  # every 10th arc: fewer dense solves
        cols = np.repeat(served, span)
        ww = w[:n_arcs * span][cols]
        ref = _solve(m, ww)
        direct = us._unit_entries(up, ww)
        scale = np.abs(ref).max(axis=0)
        ours = (np.abs(out[:, cols] - ref).max(axis=0) / scale)
        theirs = (np.abs(direct - ref).max(axis=0) / scale)
        assert ours.max() <= 1e-11, name
        assert ours.max() <= 4 * theirs.max() + 16 * EPS, name


def test_arcs_near_poles_are_refused(rng):
    """A pole 1e-4 from the circle: the arcs around its angle are left to the exact pass."""
    m = _lightly_damped(rng, 1, 1e-4)
    up = us.unit_plan_of(m)
    w = np.linspace(0.0, np.pi, 30_000)
    basis = ar.arc_basis(ar.uniform_step(w))
    n_arcs = w.size // basis.span
    wc = w[basis.span // 2:n_arcs * basis.span:basis.span]
    _, degree = ar.arc_coefficients(up, unit_points(wc), basis.r)
    refused = degree > basis.degree
    # poles at angles 0.3, 1.1, 2.5: refused within r / t_limit (about 0.05 rad here)
    gap = np.abs(wc[:, None] - np.array([0.3, 1.1, 2.5])).min(axis=1)
    assert refused[gap < 2e-3].all() and not refused[gap > 0.1].any()
    assert 0 < refused.mean() < 0.15


# ------------------------------------------------------------------ E3 through the route
def _served(m, w):
    """The fraction of the grid's whole arcs the series serve for the model ``m``."""
    basis = ar.arc_basis(ar.uniform_step(w))
    n_arcs = w.size // basis.span
    z0 = unit_points(w[basis.span // 2:n_arcs * basis.span:basis.span])
    degree = ar.arc_coefficients(us.unit_plan_of(m, w.size), z0, basis.r)[1]
    return float(np.mean(degree <= basis.degree))


def _direct(sp, L, Q, w):
    plans = [us.unit_plan_of(m, w.size) for m in (sp, L.lbar)]
    out = np.empty(w.size)
    us._run(*plans, sp.shape, L.preview, us._sections(Q), unit_points(w), out)
    return out


@pytest.mark.parametrize("p", [1, 2, 3])
@pytest.mark.parametrize("preview", [0, 1, 5, 12])
@pytest.mark.parametrize("with_q", [True, False])
def test_e3_on_uniform_grids_matches_direct_pass_and_control(rng, p, preview, with_q):
    """A grid of whole arcs plus a partial one (so the tail is the direct pass's): against
    the direct pass and python-control to 1e-12 of the curve's maximum."""
    sp = random_stable_model(rng, 8, p, p, radius=0.97)
    L = PreviewFilter(random_stable_model(rng, 6, p, p, radius=0.9), preview)
    Q = ZeroPhaseFilter.butterworth(3, 0.4, p, 1e-3) if with_q else None
    w = np.linspace(0.0, np.pi, us.ARC_MIN_POINTS + 11)
    assert w.size % ar.SPAN and ar.uniform_step(w) is not None
    assert _served(sp, w) > 0.5 and _served(L.lbar, w) > 0.5  # the series route, mostly
    got = us.loop_sigma_models(sp, L, Q, w)[1]
    ref = _direct(sp, L, Q, w)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12 * ref.max())
    idx = np.r_[0:30, 5000:5030, w.size - 30:w.size]
    ctrl = control_e3(sp, L, Q, w[idx])
    assert np.abs(got[idx] - ctrl).max() <= 1e-12 * ctrl.max()
    np.testing.assert_array_equal(e3(sp, L, Q, w).values, got)


def test_e3_lightly_damped_loop(rng):
    """SP with poles 1e-3 from the circle (refused arcs next to served ones) and a delay
    chain in Lbar: against the direct pass."""
    sp = _lightly_damped(rng, 2, 1e-3)
    L = PreviewFilter(jordan_model(rng, [(0.0, 6), (0.5, 2)], 2, 2), 3)
    Q = ZeroPhaseFilter.butterworth(2, 0.3, 2, 1e-3)
    w = np.linspace(0.0, np.pi, 40_000)
    assert 0.5 < _served(sp, w) < 1
    got = us.loop_sigma_models(sp, L, Q, w)[1]
    ref = _direct(sp, L, Q, w)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12 * ref.max())
    assert np.max(np.abs(got - ref) / ref) <= 1e-9


def test_non_uniform_grids_take_the_direct_pass(rng, monkeypatch):
    """The series route is never entered on a non-uniform grid (it would raise here), and the
    values are the direct pass's (to rounding: the production pass runs in chunks, whose
    matrix products BLAS may round differently from one call on the whole grid)."""
    sp = random_stable_model(rng, 8, 2, 2, radius=0.97)
    L = PreviewFilter(random_stable_model(rng, 6, 2, 2, radius=0.9), 2)
    w = np.unique(np.r_[np.geomspace(1e-4, np.pi, 5000), 0.0])

    def no_arcs(*args, **kwargs):
        raise AssertionError("the arc-series route ran on a non-uniform grid")

    monkeypatch.setattr(us, "_run_arcs", no_arcs)
    ref = _direct(sp, L, None, w)
    np.testing.assert_allclose(us.loop_sigma_models(sp, L, None, w)[1], ref, rtol=1e-13,
                               atol=1e-14 * ref.max())


def test_printer_e3_against_direct_pass_and_128_bit():
    """The printer (SP, the MIMO ZPETC L, the tuned 3rd-order Q) on 10^5 frequencies: the
    series route against the direct pass (1e-12 absolute: E3 is at most 3.2e-3, so both show
    the rounding of ``I - L SP`` at the scale of ``I``), and both against E3 from 128-bit
    solves at 60 frequencies (evenly spread and at the largest differences): norm-wise no
    worse than python-control (the criterion of ``test_unit_sum``'s long grid). Measured here:
    series 4.2e-11, direct pass 2.7e-11 at these frequencies (the bench's 200: 4.1e-11 and
    5.3e-11): both the rounding of the modal forms' sums, which the series share."""
    from mimoilc.analysis.qtuning import tune_q
    from mimoilc.inversion.mimo_zpetc import design_mimo_zpetc
    from mimoilc.studies.printer.study import printer_setup

    su = printer_setup()
    sp = su.sp_model
    L = design_mimo_zpetc(sp).filter
    Q = tune_q(su.frf_SP, L, 3).filter
    w = np.linspace(0.0, np.pi, 100_000)
    assert _served(sp, w) > 0.9 and _served(L.lbar, w) > 0.9
    got = e3(sp, L, Q, w).values
    ref = _direct(sp, L, Q, w)
    diff = np.abs(got - ref)
    assert diff.max() <= 1e-12  # E3 <= 3.2e-3: the rounding of I - L SP, at the scale of I
    idx = np.unique(np.r_[np.argsort(diff)[-30:], np.linspace(0, w.size - 1, 30).astype(int)])
    X = np.eye(2) - np.exp(1j * L.preview * w[idx])[:, None, None] * (
        flint_response(L.lbar, w[idx]) @ flint_response(sp, w[idx]))
    exact = Q.scalar_response(w[idx]) * np.linalg.svd(X, compute_uv=False)[:, 0]
    err_series = np.abs(got[idx] - exact).max() / exact.max()
    ctrl = control_e3(sp, L, Q, w[idx])
    assert err_series <= max(np.abs(ctrl - exact).max() / exact.max(), 1e-13)


def test_blocks_of_arcs_give_the_values_of_one_block(rng, monkeypatch):
    """The coefficients computed block by block (one chunk of arcs per block) give the values
    of one block for the whole grid, to rounding (a product's last columns may round
    differently in the BLAS kernel)."""
    sp = _lightly_damped(rng, 2, 1e-3)
    L = PreviewFilter(random_stable_model(rng, 6, 2, 2, radius=0.9), 2)
    Q = ZeroPhaseFilter.butterworth(3, 0.4, 2, 1e-3)
    w = np.linspace(0.0, np.pi, 5 * us.CHUNK + 123)
    monkeypatch.setattr(us, "ARC_MIN_POINTS", 1000)
    whole = us.loop_sigma_models(sp, L, Q, w)[1]
    monkeypatch.setattr(us, "ARC_BLOCK", 1)
    blocks = us.loop_sigma_models(sp, L, Q, w)[1]
    np.testing.assert_allclose(blocks, whole, rtol=1e-13, atol=1e-15 * whole.max())
