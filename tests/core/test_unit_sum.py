"""The unit-circle modal sums and the fused E3/E8 route (``core.unit_sum``), each against a
computation written differently: one ``numpy.linalg.solve`` of ``(zI - A) x = B`` per
frequency, python-control's ``frequency_response`` with numpy's SVD, and 128-bit ball
arithmetic (python-flint) for lightly damped poles and for E3 on a long grid."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from conftest import control_e3, flint_response, jordan_model, random_stable_model

from mimoilc import PreviewFilter, StateSpaceModel, ZeroPhaseFilter, e3, e8
from mimoilc.analysis.loopdata import loop_entries
from mimoilc.core import arc_series
from mimoilc.core import evaluate as ev
from mimoilc.core import unit_sum as us
from mimoilc.core.linalg import loop_sigma_entries

W = np.r_[0.0, np.geomspace(1e-4, np.pi, 401)]


def _solve(m, w):
    """``C (e^{jw} I - A)^-1 B + D``, one dense solve per frequency, shape (n, p, q)."""
    n = m.n_states
    return np.array([m.C @ np.linalg.solve(np.exp(1j * wk) * np.eye(n) - m.A, m.B) + m.D
                     for wk in w])


def _entries(m, w):
    """The unit plan's response, shape (n, p, q)."""
    H = us._unit_entries(us.unit_plan_of(m), w)
    return H.T.reshape(w.size, *m.shape)


def _lightly_damped(rng, n_pairs, p, q, margin, scale=1.0):
    """Pole pairs within ``margin`` of the unit circle (and one real pole), rotated by a
    random orthogonal basis; ``B``, ``C`` scaled by ``scale`` and ``1/scale``."""
    blocks = [np.array([[0.3]])]
    for t in rng.uniform(0.01, 3.0, n_pairs):
        r = 1.0 - margin * rng.uniform(0.5, 1.0)
        blocks.append(r * np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]]))
    A = scipy.linalg.block_diag(*blocks)
    S = np.linalg.qr(rng.standard_normal(A.shape))[0]
    n = A.shape[0]
    return StateSpaceModel(S @ A @ S.T, scale * rng.standard_normal((n, q)),
                           rng.standard_normal((p, n)) / scale, rng.standard_normal((p, q)),
                           1e-3), np.angle(np.linalg.eigvals(A))


@pytest.mark.parametrize("n, p", [(1, 1), (6, 1), (16, 2), (12, 3), (20, 4)])
@pytest.mark.parametrize("scale", [1e-9, 1.0, 1e9])
def test_entries_match_dense_solves(rng, n, p, scale):
    m = random_stable_model(rng, n, p, p, radius=0.98)
    m = StateSpaceModel(m.A, m.B * scale, m.C, m.D * scale, m.Ts)
    ref = _solve(m, W)
    got = _entries(m, W)
    err = np.abs(got - ref).max(axis=(1, 2)) / np.abs(ref).max(axis=(1, 2))
    assert err.max() <= 1e-11


def test_repeated_and_real_poles_match_dense_solves(rng):
    """Jordan blocks (a delay chain at 0, a repeated pole) and real poles: the block-modal
    form's powers and products."""
    m = jordan_model(rng, [(0.0, 4), (0.7, 2), (0.9, 1), (-0.5, 1)], 2, 2)
    assert m._modal.powers or m._modal.pairs.size
    ref = _solve(m, W)
    err = np.abs(_entries(m, W) - ref).max() / np.abs(ref).max()
    assert err <= 1e-11


@pytest.mark.parametrize("p", [1, 2, 3, 4])
def test_poles_near_the_circle(rng, p):
    """Poles within 1e-4 of the unit circle, evaluated at their angles (the peaks) and on a
    grid, against 128-bit arithmetic: the real arithmetic of the unit plan loses nothing
    against the complex evaluation of the same form (within 2x of its error per frequency,
    plus 1e-15 of the peak); the form itself (eigenvalues rounded at distance ~1e-4 from the
    circle) is within 1e-10 per frequency and within 10x of python-control's largest error
    (measured: 2.5-8x, at the resonances; its Hessenberg solve keeps the poles implicit)."""
    m, angles = _lightly_damped(rng, 4, p, p, 1e-4)
    w = np.unique(np.r_[np.abs(angles), np.linspace(0.0, np.pi, 40)])
    exact = flint_response(m, w)
    scale = np.abs(exact).max(axis=(1, 2))
    ours = np.abs(_entries(m, w) - exact).max(axis=(1, 2)) / scale
    cplx = np.abs(ev.evaluate_modal(m._modal, m.D, np.exp(1j * w)) - exact).max(
        axis=(1, 2)) / scale
    ctrl = m.to_control().frequency_response(w / m.Ts).complex
    ctrl = np.moveaxis(np.asarray(ctrl).reshape(p, p, w.size), -1, 0)
    theirs = np.abs(ctrl - exact).max(axis=(1, 2)) / scale
    assert np.all(ours <= 2 * cplx + 1e-15)
    assert ours.max() <= 1e-10 and ours.max() <= 10 * theirs.max()


def _loop(rng, p, n_sp=8, n_l=6, preview=2):
    sp = random_stable_model(rng, n_sp, p, p, radius=0.97)
    lbar = random_stable_model(rng, n_l, p, p, radius=0.9)
    return sp, PreviewFilter(lbar, preview), ZeroPhaseFilter.butterworth(3, 0.4, p, 1e-3)


@pytest.mark.parametrize("p", [1, 2, 3, 4])
@pytest.mark.parametrize("with_q", [True, False])
def test_e3_matches_python_control(rng, p, with_q):
    sp, L, Q = _loop(rng, p)
    Q = Q if with_q else None
    w = np.linspace(0.0, np.pi, 3001)
    fused = us.loop_sigma_models(sp, L, Q, w)
    assert fused is not None
    ref = control_e3(sp, L, Q, w)
    assert np.abs(fused[1] - ref).max() <= 1e-12 * ref.max()
    r = e3(sp, L, Q, w)
    np.testing.assert_array_equal(r.values, fused[1])


def test_preview_zero_and_large(rng):
    for preview in (0, 11):
        sp, L, Q = _loop(rng, 2, preview=preview)
        w = np.linspace(0.0, np.pi, 500)
        ref = control_e3(sp, L, Q, w)
        assert np.abs(e3(sp, L, Q, w).values - ref).max() <= 1e-12 * ref.max()


def test_e8_base_matches_the_entry_route(rng):
    sp, L, Q = _loop(rng, 2)
    w = np.linspace(0.0, np.pi, 777)
    _, G, Le, _, _ = loop_entries(sp, L, None, w)
    base = loop_sigma_entries(None, Le, G, sp.shape)
    np.testing.assert_allclose(e8(sp, L, Q, w).values, Q.scalar_response(w) * base,
                               rtol=1e-11, atol=1e-14 * base.max())


def test_huge_and_tiny_entries_use_the_svd(rng):
    """Loop entries of 1e260 and 1e300 (their squares overflow): the points are recomputed
    by the SVD; against numpy's SVD of the direct responses."""
    for s in (1e130, 1e150):
        sp, L, _ = _loop(rng, 2, preview=0)
        sp = StateSpaceModel(sp.A, sp.B * s, sp.C, sp.D * s, sp.Ts)
        L = PreviewFilter(StateSpaceModel(L.lbar.A, L.lbar.B, L.lbar.C * s, L.lbar.D * s,
                                          sp.Ts), 0)
        w = np.linspace(0.0, np.pi, 200)
        X = np.eye(2) - _solve(L.lbar, w) @ _solve(sp, w)
        ref = np.linalg.svd(X, compute_uv=False)[:, 0]
        got = us.loop_sigma_models(sp, L, None, w)[1]
        assert np.all(np.isfinite(got)) and ref.max() > 1e200
        np.testing.assert_allclose(got, ref, rtol=1e-9)


def test_poles_on_the_circle_fall_back(rng):
    """An integrator in Lbar (pole at 1, so w = 0 is a limit): the fused route declines and
    E3 is the general route's."""
    sp = random_stable_model(rng, 4, 1, 1, radius=0.9)
    lbar = StateSpaceModel([[1.0]], [[1.0]], [[0.1]], [[1.0]], sp.Ts)
    L = PreviewFilter(lbar, 1)
    w = np.linspace(0.0, np.pi, 100)
    assert us.loop_sigma_models(sp, L, None, w) is None
    assert np.all(np.isfinite(e3(sp, L, None, w).values[1:]))


def test_bad_grids_take_the_general_route_and_its_errors(rng):
    sp, L, Q = _loop(rng, 2)
    for bad in ([0.0, np.nan], [0.0, 4.0], [1.0], [[0.0, 1.0]]):
        assert us.loop_sigma_models(sp, L, Q, bad) is None
        with pytest.raises(ValueError):
            e3(sp, L, Q, bad)


def _moderate_model(rng):
    """Close, coupled pole pairs (basis condition ~10^2..10^3: below REFINE_COND)."""
    blocks = []
    for r, t in ((0.995, 0.05), (0.95, 0.4), (0.9, 1.2)):
        lam = r * np.exp(1j * t)
        R = np.array([[lam.real, lam.imag], [-lam.imag, lam.real]])
        blocks.append(np.block([[R, 0.3 * np.eye(2)], [np.zeros((2, 2)), R * (1 + 1e-3)]]))
    A = scipy.linalg.block_diag(*blocks)
    S = np.linalg.qr(rng.standard_normal((12, 12)))[0]
    return StateSpaceModel(S @ A @ S.T, rng.standard_normal((12, 2)),
                           rng.standard_normal((2, 12)), rng.standard_normal((2, 2)), 1e-3)


def test_long_grids_refine_moderately_conditioned_forms(rng):
    """On at least REFINE_MIN_POINTS frequencies a form with basis condition between
    REFINE_LONG_COND and REFINE_COND gets extended-precision residues (once); shorter grids
    keep the double form."""
    m = _moderate_model(rng)
    form = m._modal
    assert ev.REFINE_LONG_COND < form.cond <= ev.REFINE_COND
    assert ev.long_grid_form(m, ev.REFINE_MIN_POINTS - 1) is form
    long = ev.long_grid_form(m, ev.REFINE_MIN_POINTS)
    assert long is not form and ev.long_grid_form(m, 10**6) is long
    w = np.r_[np.geomspace(1e-3, np.pi, 40), 0.05, 0.4, 1.2]
    exact = flint_response(m, w)
    scale = np.abs(exact).max(axis=(1, 2))
    H = ev.evaluate_modal(long, m.D, np.exp(1j * w), unit=True)
    assert (np.abs(H - exact).max(axis=(1, 2)) / scale).max() <= 2e-13


def test_e3_on_a_long_grid_against_128_bit_arithmetic(rng):
    """E3 on 10^5 frequencies of a loop with a moderately conditioned SP (refined on the long
    grid) and an approximate inverse as Lbar (E3 small, so errors in L SP show): at 60
    frequencies against E3 from 128-bit solves, norm-wise no worse than python-control."""
    sp = _moderate_model(rng)
    lbar = StateSpaceModel(*(np.asarray(x) for x in _inverse_ish(sp)), sp.Ts)
    L, Q = PreviewFilter(lbar, 0), ZeroPhaseFilter.butterworth(3, 0.3, 2, 1e-3)
    w = np.linspace(0.0, np.pi, 100_000)
    ours = e3(sp, L, Q, w).values
    idx = np.linspace(0, w.size - 1, 60).astype(int)
    X = np.eye(2) - flint_response(lbar, w[idx]) @ flint_response(sp, w[idx])
    exact = Q.scalar_response(w[idx]) * np.linalg.svd(X, compute_uv=False)[:, 0]
    ctrl = control_e3(sp, L, Q, w[idx])
    err = np.abs(ours[idx] - exact).max() / exact.max()
    assert err <= max(np.abs(ctrl - exact).max() / exact.max(), 1e-13)


def _inverse_ish(sp):
    """A stable realisation of ``SP(1)^-1`` plus a small first-order correction: ``L SP`` near
    ``I`` at low frequencies."""
    K = np.linalg.inv(_solve(sp, [0.0])[0].real)
    return np.array([[0.5]]), np.ones((1, 2)) * 1e-3, np.ones((2, 1)) * 1e-3, K


@pytest.mark.parametrize("uniform", [False, True])
def test_chunks_give_the_values_of_separate_calls(rng, uniform):
    """A grid of several chunks (the last one partial, the work buffer reused from a longer
    call): every point gets the value it gets on a short grid of its own, to an ulp or two (the
    BLAS kernel treats the last columns of a product differently); and against
    python-control at the chunk edges. A non-uniform grid (the direct pass) cut anywhere; a
    uniform one (the arc series) cut at its chunks' edges, every part long enough for the
    series (elsewhere the arcs, the route and the degree of each chunk's series change, and so
    does the rounding: up to 1.4e-12 relative where E3 is 1e-12 of its maximum); the parts'
    steps differ from the whole's by an ulp, which moves values below 1e-9 of the maximum by
    up to 3e-14 relative (cancellation in ``I - L SP`` and the stop band of ``Q``)."""
    sp, L, Q = _loop(rng, 2)
    if uniform:
        c = (us.CHUNK // arc_series.SPAN) * arc_series.SPAN
        parts = -(-us.ARC_MIN_POINTS // c)  # chunks per part
        w = np.linspace(0.0, np.pi, 2 * parts * c + 17)
        cuts = [0, parts * c, w.size]
    else:
        w = np.pi * np.linspace(0.0, 1.0, 3 * us.CHUNK + 17) ** 1.01
        assert arc_series.uniform_step(w) is None
        cuts = [0, 5, us.CHUNK - 3, us.CHUNK + 1, 2 * us.CHUNK + 11, w.size]
    plans = [us.unit_plan_of(m, w.size) for m in (sp, L.lbar)]
    whole = us.loop_sigma_unit(*plans, sp.shape, L.preview, Q, w)
    parts = np.concatenate([us.loop_sigma_unit(*plans, sp.shape, L.preview, Q, w[a:b])
                            for a, b in zip(cuts[:-1], cuts[1:])])
    if uniform:  # the parts' steps differ from the whole's by an ulp: so does the basis
        big = whole >= 1e-9 * whole.max()
        assert big.mean() > 0.8
        np.testing.assert_allclose(parts[big], whole[big], rtol=1e-14, atol=0)
        np.testing.assert_allclose(parts, whole, rtol=1e-13, atol=0)
    else:
        np.testing.assert_allclose(parts, whole, rtol=1e-14, atol=0)
    idx = np.r_[0:40, us.CHUNK - 20:us.CHUNK + 20, w.size - 40:w.size]
    ref = control_e3(sp, L, Q, w[idx])
    assert np.abs(whole[idx] - ref).max() <= 1e-12 * ref.max()
