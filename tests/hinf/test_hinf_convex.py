"""Tests of the convex (gridded) E11 route and its agreement with the state-space route.

Closed-form optima: see the derivation in ``test_hinf.py`` (one NMP zero ``a``: the optimal
weighted error is the constant ``W(a) a^-p``, ``gamma_opt = |W(a)| |a|^-p``).
"""

import numpy as np
import pytest
from conftest import first_order_q, mimo_nmp, siso_nmp, w_first_order

from mimoilc.core.filters import ZeroPhaseFilter
from mimoilc.core.frf import FRF
from mimoilc.core.systems import StateSpaceModel
from mimoilc.errors import OptionError, SamplingTimeError, ShapeError, UnstableSystemError
from mimoilc.hinf.convex import basis_generator, design_hinf_convex
from mimoilc.hinf.design import design_hinf

TS = 1e-3


@pytest.mark.parametrize("p", [0, 1, 3])
def test_siso_closed_form_fir(p):
    """W = 1: the optimal Lbar is FIR with p taps, so p + 1 taps represent it exactly."""
    a = 1.5
    d = design_hinf_convex(siso_nmp(a), p, n_taps=p + 2, n_freq=200)
    assert d.method == "convex" and d.stable and d.filter.preview == p
    assert d.gamma == pytest.approx(a ** -p, rel=1e-6)
    assert d.achieved_norm == pytest.approx(a ** -p, rel=1e-6)
    assert d.achieved_norm >= a ** -p * (1 - 1e-9)


def test_fixed_pole_basis_captures_iir_optimum():
    """SP = (1 - a z^-1)(1 - c z^-1), |c| < 1: the optimal Lbar = (z^-p - a^-p)/SP has the pole c.
    A basis with that pole is exact; the same number of FIR taps alone is not."""
    a, c, p = 1.5, 0.95, 2
    sp = StateSpaceModel([[0.0, 0.0], [1.0, 0.0]], [[1.0], [0.0]], [[-(a + c), a * c]],
                         [[1.0]], TS)
    np.testing.assert_allclose(np.sort(sp.zeros().real), [c, a], rtol=1e-9)
    with_pole = design_hinf_convex(sp, p, n_taps=p + 1, poles=[c], n_freq=300)
    fir_only = design_hinf_convex(sp, p, n_taps=p + 2, n_freq=300)
    assert with_pole.achieved_norm == pytest.approx(a ** -p, rel=1e-6)
    assert fir_only.achieved_norm > a ** -p * 1.01


def test_state_space_and_convex_agree_mimo_weighted():
    """Same problem (rotated 2x2, first-order Q, preview 2) by both routes: 1e-4 relative."""
    a1, a2, cq, p = 1.5, -2.5, 0.7, 2
    q = first_order_q(cq, 2)
    ss = design_hinf(mimo_nmp(a1, a2), p, q, tol=1e-8)
    cv = design_hinf_convex(mimo_nmp(a1, a2), p, q, n_taps=6, n_freq=120)
    ref = max(abs(w_first_order(cq, a)) * abs(a) ** -p for a in (a1, a2))
    assert cv.achieved_norm == pytest.approx(ss.achieved_norm, rel=1e-4)
    assert cv.gamma == pytest.approx(ss.gamma, rel=1e-4)
    assert cv.achieved_norm == pytest.approx(ref, rel=1e-5)


def test_state_space_and_convex_agree_random_mimo():
    """A generic 2x2 plant (random, seed fixed) with two NMP zeros and no closed form: both routes
    agree to 1e-4; the convex basis uses the minimum-phase zeros of SP as fixed poles."""
    import control

    np.random.seed(0)
    s = control.drss(4, 2, 2)
    sp = StateSpaceModel(0.9 * s.A, s.B, s.C, s.D + 0.5 * np.eye(2), TS)
    z = sp.zeros()
    assert np.sum(np.abs(z) > 1) == 2
    p = 2
    ss = design_hinf(sp, p, tol=1e-8)
    cv = design_hinf_convex(sp, p, n_taps=12, n_freq=120, poles=z[np.abs(z) < 1])
    assert cv.achieved_norm == pytest.approx(ss.achieved_norm, rel=1e-4)
    assert ss.achieved_norm <= cv.achieved_norm * (1 + 1e-6)  # SS optimum over all of RH-inf


def test_design_from_frf_data():
    """Designed from FRF data only (no model), verified afterwards on the model."""
    a, p = -2.0, 2
    sp = siso_nmp(a)
    w = np.linspace(0, np.pi, 250)
    frf = FRF(w, sp.freqresp(w), TS)
    d = design_hinf_convex(frf, p, first_order_q(0.6), n_taps=6)
    ref = abs(w_first_order(0.6, a)) * abs(a) ** -p
    assert d.info["verified_on"] == "FRF grid only"
    assert d.unstable_zeros.size == 0
    assert d.gamma == pytest.approx(ref, rel=1e-5)
    # independent check on a dense grid with the model the data came from
    from mimoilc.analysis.norms import linf_norm

    Q = first_order_q(0.6)
    n = linf_norm(lambda ww: Q.scalar_response(ww)[:, None, None]
                  * (1 - d.filter.freqresp(ww) * sp.freqresp(ww))).norm
    assert n == pytest.approx(ref, rel=1e-5)


@pytest.mark.slow
def test_cvxpy_and_direct_clarabel_backends_agree():
    for sp, n in ((siso_nmp(1.5), 1), (mimo_nmp(1.5, -2.5), 2)):
        kw = dict(n_taps=4, n_freq=40)
        d1 = design_hinf_convex(sp, 1, first_order_q(0.5, n), backend="clarabel", **kw)
        d2 = design_hinf_convex(sp, 1, first_order_q(0.5, n), backend="cvxpy", **kw)
        assert d1.gamma == pytest.approx(d2.gamma, rel=1e-6)


def test_butterworth_same_regularised_problem():
    """With weight_eps the convex route solves the regularised W_eps problem of design_hinf.

    The optimal Lbar = (z^-p - F / W_eps) / SP has the (double) zero of W_eps at -(1 - eps) as
    a pole, which the fixed-pole basis is given."""
    a, p, eps = 1.5, 1, 1e-2
    q = ZeroPhaseFilter.butterworth(1, 0.5, 1, TS)
    ss = design_hinf(siso_nmp(a), p, q, weight_eps=eps, tol=1e-8)
    cv = design_hinf_convex(siso_nmp(a), p, q, weight_eps=eps, n_taps=4,
                            poles=[-(1 - eps), -(1 - eps)], n_freq=300)
    assert cv.weighted_norm == pytest.approx(ss.gamma, rel=1e-4)


def test_basis_generator_structure():
    A, B = basis_generator(4, [0.5, 0.3 + 0.4j])
    assert A.shape == (6, 6) and B.shape == (6, 1)
    ev = np.sort_complex(np.linalg.eigvals(A))
    np.testing.assert_allclose(np.sort(np.abs(ev)), [0, 0, 0, 0.5, 0.5, 0.5], atol=1e-7)


def test_convex_bad_inputs():
    sp = siso_nmp(1.5)
    with pytest.raises(OptionError):
        design_hinf_convex(sp, -2)
    with pytest.raises(UnstableSystemError):
        design_hinf_convex(sp, 1, poles=[1.2])
    with pytest.raises(UnstableSystemError):
        design_hinf_convex(StateSpaceModel([[1.5]], [[1.0]], [[1.0]], [[1.0]], TS), 1)
    with pytest.raises(ShapeError):
        design_hinf_convex(sp, 1, w=np.array([0.0, 4.0]))
    with pytest.raises(SamplingTimeError):
        design_hinf_convex(sp, 1, ZeroPhaseFilter.butterworth(1, 0.5, 1, 2e-3))
    w = np.linspace(0, np.pi, 20)
    with pytest.raises(ShapeError):
        design_hinf_convex(FRF(w, sp.freqresp(w), TS), 1, w=w[:10])


@pytest.mark.slow
def test_state_space_and_convex_agree_mimo_butterworth():
    """MIMO (rotated 2x2, two NMP zeros), Q from a 2nd-order Butterworth, preview 2.

    With the zeros of ``q_c`` at ``z = -1`` the E11 infimum is not attained, so both routes are
    given the same stated regularisation ``weight_eps``: ``W_eps`` (zeros at ``-(1 - eps)``) is
    bi-stable, the state-space optimum is attained and bracketed by the bisection, and its closed
    form is ``max_i |W_eps(a_i)| |a_i|^-p``. The convex route solves the same ``|W_eps|``
    problem with the 4-fold pole ``-(1 - eps)`` of the optimal ``Lbar`` in its basis.
    ``eps = 0.1``: with ``eps = 0.01`` that 4-fold pole makes the basis so ill-conditioned that
    Clarabel stops a few per cent above the optimum (larger bases then do worse)."""
    a1, a2, p, eps = 1.5, -2.5, 2, 1e-1
    q = ZeroPhaseFilter.butterworth(2, 0.4, 2, TS)
    sp = mimo_nmp(a1, a2)
    ss = design_hinf(sp, p, q, weight_eps=eps, tol=1e-8)
    cv = design_hinf_convex(sp, p, q, weight_eps=eps, n_taps=4, poles=[-(1 - eps)] * 4,
                            n_freq=200)
    from mimoilc.hinf.design import regularised_weight

    _, b_eps, a_q, _ = regularised_weight(q, eps)

    def w_eps(z):
        return (np.polyval(b_eps[::-1], 1 / z) / np.polyval(a_q[::-1], 1 / z)) ** 2

    ref = max(abs(w_eps(a)) * abs(a) ** -p for a in (a1, a2))
    assert ss.gamma == pytest.approx(ref, rel=1e-6)
    assert cv.weighted_norm == pytest.approx(ss.weighted_norm, rel=1e-4)
    assert cv.gamma == pytest.approx(ss.gamma, rel=1e-4)
    assert cv.achieved_norm == pytest.approx(ss.achieved_norm, rel=1e-4)
    assert ss.achieved_norm <= ss.gamma * (1 + 1e-6)


@pytest.mark.slow
def test_convex_butterworth_badly_scaled_plant():
    """14-state 2x2 plant, 4th-order Butterworth Q (the benchmark problem): solved after exact
    output scaling, objective normalisation and dropping |W| < 1e-12 max |W| (it used to stop
    with a Clarabel NumericalError). The dense verified norm is at least the grid optimum and
    within 10 % of it (150 grid points: the gap is the grid's, not the solver's)."""
    import control

    np.random.seed(3)
    s = control.drss(14, 2, 2, strictly_proper=True)
    A = s.A * (0.98 / np.max(np.abs(np.linalg.eigvals(s.A))))
    sp = StateSpaceModel(A, s.B, s.C, s.D, TS)
    q = ZeroPhaseFilter.butterworth(4, 2 * np.pi * 23.5 * TS, 2, TS)
    d = design_hinf_convex(sp, 3, q, n_taps=20, n_freq=150)
    assert d.stable and d.info["n_dropped"] > 0
    assert d.achieved_norm < 1e-5
    assert d.gamma * (1 - 1e-3) <= d.achieved_norm <= 1.1 * d.gamma
