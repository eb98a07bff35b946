r"""Tests of the state-space H-infinity learning filter (E11, mimoilc.hinf).

Closed-form optimum used throughout (derivation)
------------------------------------------------
Take a SISO ``SP(z) = 1 - a z^-1 = (z - a)/z`` with one NMP zero ``|a| > 1`` and a weight
``W`` that is bi-stable (stable, minimum phase, biproper), e.g. ``W = 1`` or
``W = q_c^2`` with ``q_c = (1 - c)/(1 - c z^-1)``. Write ``X = W Lbar``; ``X`` ranges over all of
``RH-inf`` when ``Lbar`` does. The weighted error is

    F = W (z^-p - Lbar SP) = W z^-p - X SP.

Every admissible ``F`` is stable and satisfies the interpolation condition
``F(a) = W(a) a^-p`` (``SP(a) = 0``). Conversely, any stable ``F`` with ``F(a) = W(a) a^-p`` comes
from the stable ``X = (W z^-p - F) z / (z - a)`` (the pole at ``a`` cancels). By the maximum
modulus principle on ``|z| >= 1`` (Nevanlinna-Pick with one point), ``||F||_inf >= |F(a)|``,
with equality for the constant ``F = W(a) a^-p``. Hence

    gamma_opt = |W(a)| |a|^-p,         for every preview p >= 0,

and ``p = 0`` is the standard problem with ``gamma_opt = |W(a)|``. For ``W = 1`` the optimal
``Lbar = -a^-p (1 + a z^-1 + ... + a^(p-1) z^-(p-1))`` is an FIR filter.

A strictly proper ``SP = z^-1 (1 - a z^-1)`` gives, for ``p >= 1`` (``|z^-1| = 1`` on the circle),
``gamma_opt = |W(a)| |a|^-(p-1)``; for ``p = 0`` and ``W = 1`` the error must equal 1 at
``z = inf`` (``Lbar SP`` is strictly proper), so ``gamma_opt = 1`` (``Lbar = 0``).

MIMO: ``SP = U diag(1 - a_1 z^-1, 1 - a_2 z^-1) V^T`` with constant orthogonal ``U, V``. Then
``||z^-p I - Lbar SP|| = ||z^-p I - (V^T Lbar U) Sigma||``; the (i, i) entry of the error alone
needs ``|W(a_i)| |a_i|^-p``, and a diagonal ``V^T Lbar U`` attains the maximum, so
``gamma_opt = max_i |W(a_i)| |a_i|^-p`` (scalar ``W`` commutes with everything).

Butterworth weights (zeros at ``z = -1``): the infimum is still ``|W(a)| |a|^-p`` (approached,
not attained); the regularised problem with ``W_eps`` (zeros at ``-(1 - eps)``, same DC gain) is
bi-stable, so its optimum is exactly ``|W_eps(a)| |a|^-p``.
"""

import numpy as np
import pytest
from conftest import first_order_q, mimo_nmp, siso_nmp, w_first_order

from mimoilc.core.filters import ZeroPhaseFilter
from mimoilc.core.systems import StateSpaceModel
from mimoilc.errors import (
    ContinuousTimeError,
    NonFiniteError,
    OptionError,
    SamplingTimeError,
    ShapeError,
    UnstableSystemError,
)
from mimoilc.hinf.design import design_hinf

TS = 1e-3
TOL = 1e-6


def check_design(d, gamma_ref, preview):
    assert d.preview == preview and d.filter.preview == preview
    assert d.stable and d.filter.is_stable()
    assert d.method == "sb10dd"
    # optimum found to the iteration tolerance, never below the infimum
    assert d.gamma == pytest.approx(gamma_ref, rel=20 * TOL)
    assert d.achieved_norm >= gamma_ref * (1 - 1e-9)
    # the filter achieves the reported gamma within the bisection tolerance
    assert d.achieved_norm <= d.gamma * (1 + 1e-9)
    assert d.achieved_norm == pytest.approx(d.gamma, rel=20 * TOL)
    # (the two-block route sets weighted_norm = gamma: compare with the closed form instead)
    assert d.weighted_norm == pytest.approx(gamma_ref, rel=20 * TOL)
    lo, hi = d.gamma_bounds
    # SB10DD may reject levels a hair above the optimum (ill-conditioned Riccati there)
    assert lo <= gamma_ref * (1 + 1e-7) and hi / lo - 1 <= TOL * 1.0001


@pytest.mark.parametrize("a", [1.5, -2.0])
@pytest.mark.parametrize("p", [0, 1, 2, 3])
def test_siso_single_nmp_zero_unweighted(a, p):
    d = design_hinf(siso_nmp(a), p, tol=TOL)
    check_design(d, abs(a) ** -p, p)
    assert d.regularisation.exact
    np.testing.assert_allclose(d.unstable_zeros, [a])


def test_siso_optimal_filter_is_the_fir_interpolant():
    """Beyond the norm: L SP ~ 1 - a^-p z^p... i.e. Lbar SP = z^-p - a^-p (constant error)."""
    a, p = 1.5, 3
    d = design_hinf(siso_nmp(a), p, tol=1e-9)
    w = np.linspace(0, np.pi, 64)
    err = np.exp(-1j * w * p) - (d.lbar.freqresp(w) * siso_nmp(a).freqresp(w))[:, 0, 0]
    np.testing.assert_allclose(np.abs(err), a ** -p, rtol=1e-4)


@pytest.mark.parametrize("p", [0, 2])
def test_siso_first_order_weight_closed_form(p):
    a, c = 1.5, 0.8
    d = design_hinf(siso_nmp(a), p, first_order_q(c), tol=TOL)
    check_design(d, abs(w_first_order(c, a)) * abs(a) ** -p, p)
    assert d.regularisation.exact and d.regularisation.weight_zeros_moved == 0


@pytest.mark.parametrize("p", [1, 2, 3])
def test_strictly_proper_exact_delay_absorption(p):
    a = 1.5
    d = design_hinf(siso_nmp(a, delay=1), p, tol=TOL)
    check_design(d, a ** -(p - 1), p)
    assert d.regularisation.delays_absorbed == 1
    assert d.regularisation.effective_preview == p - 1
    assert d.regularisation.rho == 0.0


def test_preview_below_delay_is_refused():
    """p = 0 < delay 1: the optimum is Lbar = 0 (gamma_opt = 1, nothing learnt): refused with the
    minimum preview named (issue 9 item 3), not returned as a filter."""
    from mimoilc.errors import OptionError

    with pytest.raises(OptionError, match="at least 1 samples"):
        design_hinf(siso_nmp(1.5, delay=1), 0, tol=TOL)


@pytest.mark.parametrize("p", [0, 1, 3])
def test_mimo_rotated_closed_form(p):
    a1, a2 = 1.5, -2.5
    d = design_hinf(mimo_nmp(a1, a2), p, tol=TOL)
    check_design(d, max(abs(a1) ** -p, abs(a2) ** -p), p)
    assert d.lbar.shape == (2, 2)


def test_mimo_rotated_weighted_closed_form():
    a1, a2, c, p = 1.5, -2.5, 0.7, 2
    d = design_hinf(mimo_nmp(a1, a2), p, first_order_q(c, 2), tol=TOL)
    ref = max(abs(w_first_order(c, a)) * abs(a) ** -p for a in (a1, a2))
    check_design(d, ref, p)


def test_butterworth_weight_regularisation_effect():
    """gamma_eps = |W_eps(a)| |a|^-p exactly; it decreases to the infimum |W(a)| |a|^-p as
    eps -> 0, and the true achieved norm never exceeds gamma_eps (|W / W_eps| <= 1)."""
    a, p, order, wc = 1.5, 2, 2, 0.3
    q = ZeroPhaseFilter.butterworth(order, wc, 1, TS)
    b, den = q.b, q.a

    def qc(z):
        return np.polyval(b[::-1], 1 / z) / np.polyval(den[::-1], 1 / z)

    inf_ref = abs(qc(a)) ** 2 * a ** -p
    gaps = []
    for eps in (1e-1, 1e-2, 1e-3):
        d = design_hinf(siso_nmp(a), p, q, weight_eps=eps, tol=TOL)
        # q_eps = q_c(1) ((1 + (1 - eps) z^-1) / (2 - eps))^n * a(1) / a(z^-1)
        q_eps_a = qc(1.0) * ((1 + (1 - eps) / a) / (2 - eps)) ** order \
            * np.polyval(den[::-1], 1.0) / np.polyval(den[::-1], 1 / a)
        assert d.gamma == pytest.approx(abs(q_eps_a) ** 2 * a ** -p, rel=20 * TOL)
        assert inf_ref * (1 - 1e-9) <= d.achieved_norm <= d.gamma * (1 + 1e-9)
        assert d.regularisation.weight_zeros_moved == order
        assert d.stable
        gaps.append(d.achieved_norm / inf_ref - 1)
    assert gaps[0] > gaps[1] > gaps[2] > 0
    assert gaps[2] < 1e-3


def test_zero_preview_is_the_standard_problem():
    """p = 0: L = Lbar (causal) and the optimum is the standard |W(a)| (no preview gain)."""
    a, c = -2.0, 0.5
    d = design_hinf(siso_nmp(a), 0, first_order_q(c), tol=TOL)
    assert d.filter.preview == 0
    check_design(d, abs(w_first_order(c, a)), 0)
    w = np.linspace(0, np.pi, 7)
    np.testing.assert_allclose(d.filter.freqresp(w), d.lbar.freqresp(w))


def test_filter_applies_to_a_trial():
    """The returned PreviewFilter is usable on trial signals (non-causal shift by p)."""
    d = design_hinf(siso_nmp(1.5), 2, tol=1e-4)
    e = np.zeros((20, 1))
    e[10, 0] = 1.0
    y = d.filter.apply(e)
    h = d.lbar.markov(12)[:, 0, 0]
    np.testing.assert_allclose(y[8:20, 0], h[:12], atol=1e-12)


# ----------------------------------------------------------------------------- bad input
def test_bad_inputs_raise_typed_errors():
    import control

    sp = siso_nmp(1.5)
    with pytest.raises(ContinuousTimeError):
        design_hinf(control.ss([[-1.0]], [[1.0]], [[1.0]], [[1.0]]), 1)
    with pytest.raises(SamplingTimeError):
        design_hinf(sp, 1, ZeroPhaseFilter.butterworth(2, 0.3, 1, 2e-3))
    with pytest.raises(UnstableSystemError):
        design_hinf(StateSpaceModel([[1.2]], [[1.0]], [[1.0]], [[1.0]], TS), 1)
    with pytest.raises(OptionError):
        design_hinf(sp, -1)
    with pytest.raises(OptionError):
        design_hinf(sp, 1.5)
    with pytest.raises(ShapeError):
        design_hinf(sp, 1, ZeroPhaseFilter.butterworth(2, 0.3, 2, TS))
    with pytest.raises(NonFiniteError):
        design_hinf(sp, 1, tol=np.nan)
    with pytest.raises(NonFiniteError):
        design_hinf(StateSpaceModel([[0.0]], [[1.0]], [[np.inf]], [[1.0]], TS), 1)
