"""Convergence criteria E3, E6, E7, E8 and the lifted check, on models and on FRF data.

References: per-frequency numpy SVD of responses computed independently (dense solve per
frequency and scipy.signal.freqz), algebraic identities (E7 = E3; E8 = E3 for Q = q I), and the
finite-N lifted norm tending to the E3 value.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal
from conftest import direct_freqresp, random_stable_model

from mimoilc import (
    FRF,
    PreviewFilter,
    SamplingTimeError,
    ShapeError,
    StateSpaceModel,
    ZeroPhaseFilter,
    default_grid,
    design_multiloop_zpetc,
    e3,
    e6,
    e7,
    e8,
    fixed_points,
    lifted_convergence,
    sigma_max,
)
from mimoilc.studies.example7.model import example7_plant

W = np.linspace(0, np.pi, 801)


@pytest.fixture
def design(rng):
    """A 2x2 SP with interaction, a full (non-diagonal) L with preview 2 and a Butterworth Q."""
    sp = random_stable_model(rng, 6, 2, 2, Ts=1e-3, radius=0.9)
    lbar = random_stable_model(rng, 3, 2, 2, Ts=1e-3, radius=0.7)
    return sp, PreviewFilter(lbar, 2), ZeroPhaseFilter.butterworth(2, 0.4, 2, 1e-3)


def _independent(sp, L, Q, w):
    G = direct_freqresp(sp.A, sp.B, sp.C, sp.D, w)
    lb = L.lbar
    Lw = np.exp(1j * w * L.preview)[:, None, None] * direct_freqresp(lb.A, lb.B, lb.C, lb.D, w)
    _, h = scipy.signal.freqz(Q.b, Q.a, worN=w)
    return G, Lw, np.abs(h) ** 2


def test_e3_matches_per_frequency_numpy_svd(design):
    sp, L, Q = design
    G, Lw, q = _independent(sp, L, Q, W)
    ref = [np.linalg.svd(q[k] * (np.eye(2) - Lw[k] @ G[k]), compute_uv=False)[0]
           for k in range(W.size)]
    res = e3(sp, L, Q, W)
    np.testing.assert_allclose(res.values, ref, rtol=1e-9)
    assert res.max == pytest.approx(max(ref), rel=1e-9)
    assert res.worst_w == W[int(np.argmax(ref))]
    assert res.margin == pytest.approx(1 - max(ref), rel=1e-9)
    assert res.holds == (max(ref) < 1)
    assert res.evaluated_on == "model" and res.name == "E3"
    assert res.worst_hz == pytest.approx(res.worst_w / (2 * np.pi * 1e-3))
    assert "E3" in res.describe()
    # without Q
    ref0 = [np.linalg.svd(np.eye(2) - Lw[k] @ G[k], compute_uv=False)[0] for k in range(W.size)]
    np.testing.assert_allclose(e3(sp, L, None, W).values, ref0, rtol=1e-9)


def test_e7_equals_e3(design):
    sp, L, Q = design
    np.testing.assert_allclose(e7(sp, L, Q, W).values, e3(sp, L, Q, W).values, rtol=1e-10)
    np.testing.assert_allclose(e7(sp, L, None, W).values, e3(sp, L, None, W).values, rtol=1e-10)


def test_e6_for_diagonal_l_is_max_of_loop_moduli():
    g = example7_plant()
    L = design_multiloop_zpetc(g).filter
    Q = ZeroPhaseFilter.butterworth(1, 0.5, 2, g.Ts)
    Gw, Lw = g.freqresp(W), L.freqresp(W)
    _, h = scipy.signal.freqz(Q.b, Q.a, worN=W)
    loops = np.abs(np.abs(h)[:, None] ** 2 * (1 - Lw[:, [0, 1], [0, 1]] * Gw[:, [0, 1], [0, 1]]))
    np.testing.assert_allclose(e6(g, L, Q, W).values, loops.max(axis=1), rtol=1e-9, atol=1e-14)
    # on the design model ZPETC makes E6 trivial: 0 <= L_i SP_ii <= 1 (here = 1, no NMP zero)
    assert e6(g, L, None, W).max < 1e-9


def test_e8_equals_e3_for_scalar_q_and_bounds_it(design):
    sp, L, Q = design
    a, b = e8(sp, L, Q, W).values, e3(sp, L, Q, W).values
    assert np.all(a >= b * (1 - 1e-12))  # E8 is an upper bound of E3 ...
    np.testing.assert_allclose(a, b, rtol=1e-10)  # ... attained for Q = q I
    G, Lw, q = _independent(sp, L, Q, W)
    np.testing.assert_allclose(e8(sp, L, None, W).values, sigma_max(np.eye(2) - Lw @ G),
                               rtol=1e-9)
    with pytest.raises(ShapeError):
        e8(sp, L, StateSpaceModel.gain(np.eye(2), 1e-3), W)


def test_criteria_on_frf_equal_on_model(design):
    sp, L, Q = design
    frf = FRF.from_model(sp, W)
    for fn in (e3, e6, e7, e8):
        a, b = fn(frf, L, Q), fn(sp, L, Q, W)
        assert a.evaluated_on == "frf" and b.evaluated_on == "model"
        np.testing.assert_allclose(a.values, b.values, rtol=1e-12)
    Lfrf = FRF(W, L.freqresp(W), 1e-3)  # a learning filter given as data
    np.testing.assert_allclose(e3(frf, Lfrf, Q).values, e3(sp, L, Q, W).values, rtol=1e-12)
    fa, fb = fixed_points(frf, L, Q), fixed_points(sp, L, Q, w=W)
    np.testing.assert_allclose(fa.e_map, fb.e_map, rtol=1e-10, atol=1e-12)


def test_lifted_norm_tends_to_e3_as_n_grows():
    g = example7_plant()
    L = design_multiloop_zpetc(g).filter
    Q = ZeroPhaseFilter.butterworth(2, 0.12, 2, g.Ts)
    target = e3(g, L, Q, np.linspace(0, np.pi, 20001)).max
    gaps = [abs(lifted_convergence(g, L, Q, N).norm - target) for N in (25, 50, 100, 200)]
    assert np.all(np.diff(gaps) < 0)
    assert gaps[-1] < 0.05 * target


def test_fixed_point_ideal_inverse_gives_zero_error():
    # minimum-phase SISO: ZPETC is the exact inverse, Q = I, so E5 = 0 and E4 = SP^-1
    from mimoilc import design_zpetc

    g = StateSpaceModel.from_zpk([0.3], [0.9, 0.5], 0.7, 1.0)
    L = design_zpetc(g).filter
    fp = fixed_points(g, L, None, w=W)
    np.testing.assert_allclose(fp.e_map, 0.0, atol=1e-10)
    np.testing.assert_allclose(fp.f_map[:, 0, 0] * g.freqresp(W)[:, 0, 0], 1.0, rtol=1e-9)
    assert np.all(fp.error_gain() < 1e-10)


def test_default_grid():
    w = default_grid(1000)
    assert w[0] == 0.0 and w[-1] == pytest.approx(np.pi)
    assert np.all(np.diff(w) > 0) and w.size == 1001


def test_analysis_bad_input(design):
    sp, L, Q = design
    with pytest.raises(ShapeError):
        e3(sp, PreviewFilter(StateSpaceModel.gain(np.ones((3, 2)), 1e-3)), None, W)
    with pytest.raises(ShapeError):
        e3(sp, L, ZeroPhaseFilter.identity(3, 1e-3), W)
    with pytest.raises(SamplingTimeError):
        e3(sp, L, ZeroPhaseFilter.identity(2, 2e-3), W)
    with pytest.raises(SamplingTimeError):
        e3(sp, PreviewFilter(StateSpaceModel.gain(np.eye(2), 2e-3)), None, W)
    rect = StateSpaceModel.gain(np.ones((2, 3)), 1e-3)
    Lr = PreviewFilter(StateSpaceModel.gain(np.ones((3, 2)), 1e-3))
    assert e3(rect, Lr, None, W).values.shape == W.shape  # E3 is fine for non-square
    for fn in (e6, e7):
        with pytest.raises(ShapeError):
            fn(rect, Lr, None, W)
    frf = FRF.from_model(sp, W)
    with pytest.raises(ShapeError):  # FRF used on a grid that is not its own
        e3(frf, L, Q, W[::2])


def test_lifted_fixed_point_is_the_limit_of_run_trials():
    """The lifted fixed point (E4/E5 for a finite trial) is where run_trials ends up."""
    from mimoilc import IlcProblem, ZeroPhaseFilter, design_multiloop_zpetc, run_trials
    from mimoilc.analysis.criteria import lifted_convergence, lifted_fixed_point
    from mimoilc.studies.example7.model import example7_plant, example7_reference

    g = example7_plant()
    L = design_multiloop_zpetc(g).filter
    Q = ZeroPhaseFilter.butterworth(2, 0.02 * np.pi, 2, 1.0)
    prob = IlcProblem(g, example7_reference(150))
    assert lifted_convergence(g, L, Q, 150).spectral_radius < 0.9
    f_inf, e_inf = lifted_fixed_point(prob, L, Q)
    h = run_trials(prob, L, Q, 400)
    assert np.allclose(h.feedforwards[-1], f_inf, atol=1e-9 * np.abs(f_inf).max())
    assert np.allclose(h.errors[-1], e_inf, atol=1e-9 * np.abs(e_inf).max() + 1e-12)


def test_pass_order_decides_finite_trial_convergence_of_mimo_zpetc():
    """Example 7's MIMO ZPETC at its E3 cut-off: same |Q|, but only T T^T converges on trials."""
    from mimoilc import ZeroPhaseFilter, design_mimo_zpetc, e3
    from mimoilc.analysis.criteria import lifted_convergence
    from mimoilc.studies.example7.model import example7_plant

    g = example7_plant()
    L = design_mimo_zpetc(g).filter
    fb = ZeroPhaseFilter.butterworth(2, 0.05 * np.pi, 2, 1.0).squared()
    bf = fb.with_passes("backward-forward")
    assert e3(g, L, fb).holds and e3(g, L, bf).max == pytest.approx(e3(g, L, fb).max)
    assert lifted_convergence(g, L, fb, 200).spectral_radius > 1.5
    assert lifted_convergence(g, L, bf, 200).spectral_radius < 1.0
