"""Tests of the MIMO ZPETC learning filter L = D_R V L_S U (E10)."""

import control
import numpy as np
import pytest
from conftest import minphase_model

from mimoilc.core.systems import StateSpaceModel, as_model
from mimoilc.errors import (
    ContinuousTimeError,
    DesignError,
    ImproperSystemError,
    NotSquareError,
    UnstableSystemError,
)
from mimoilc.inversion.mimo_zpetc import design_mimo_zpetc

W = np.linspace(0.0, np.pi, 2001)  # up to Nyquist


def _example7():
    k1 = (1 - 0.97) / (1 - 0.73)          # G11(1) = 1
    k2 = -(1 + 0.73) / (1 + 0.97)         # G12(-1) = k2 (-1.97) / ((-1)(-1.73)) = 1
    z = control.tf([1, 0], [1], 1.0)
    g11 = k1 * (z - 0.73) / (z * (z - 0.97))
    g12 = k2 * (z - 0.97) / (z * (z - 0.73))
    num = [[g11.num[0][0], g12.num[0][0]], [g12.num[0][0], g11.num[0][0]]]
    den = [[g11.den[0][0], g12.den[0][0]], [g12.den[0][0], g11.den[0][0]]]
    return as_model(control.tf(num, den, 1.0))


def _sigma_err(L, G, w):
    X = L.freqresp(w) @ G.freqresp(w)
    return np.linalg.norm(np.eye(X.shape[1]) - X, ord=2, axis=(1, 2))


# ------------------------------------------------------------------ minimum phase: L G = I
@pytest.mark.parametrize("route", ["auto", "smith"])
@pytest.mark.parametrize("n,p,seed", [(12, 2, 0), (14, 2, 5), (9, 3, 1), (12, 3, 2)])
def test_minimum_phase_inverse(n, p, seed, route):
    g = minphase_model(n, p, seed)
    d = design_mimo_zpetc(g, route=route)
    assert d.stable and d.filter.is_stable()
    assert d.unstable_zeros.size == 0
    assert np.max(_sigma_err(d.filter, g, W)) <= 1e-8
    assert d.route == ("state-space" if route == "auto" else "smith")
    assert d.smith_exact or route == "auto"  # no Smith form on the state-space route


def test_different_delays_cb_rank_deficient():
    g0 = minphase_model(10, 2, 3)
    delays = StateSpaceModel.delay(1, 1, 1.0).append(StateSpaceModel.delay(2, 1, 1.0))
    g = (delays @ g0).minimal()
    assert np.linalg.matrix_rank(g.C @ g.B, tol=1e-10) < 2
    d = design_mimo_zpetc(g, route="smith")
    assert d.preview >= 2
    assert np.max(_sigma_err(d.filter, g, W)) <= 1e-8
    assert np.all(np.abs(d.zeros_from_smith) < 1.0)


def test_3x3_with_delays():
    g0 = minphase_model(9, 3, 4)
    dl = StateSpaceModel.delay(1, 1, 1.0).append(StateSpaceModel.delay(3, 1, 1.0)).append(
        StateSpaceModel.gain([[1.0]], 1.0))
    g = (g0 @ dl).minimal()  # input delays 1, 3, 0
    d = design_mimo_zpetc(g)
    assert np.max(_sigma_err(d.filter, g, W)) <= 1e-8


def test_mfd_routes_agree():
    g = minphase_model(8, 2, 6)
    a = design_mimo_zpetc(g, mfd_method="toeplitz", route="smith")
    b = design_mimo_zpetc(g, mfd_method="tb03ad", route="smith")
    w = np.linspace(0, np.pi, 200)
    La, Lb = a.filter.freqresp(w), b.filter.freqresp(w)
    assert np.max(np.abs(La - Lb)) <= 1e-7 * np.max(np.abs(La))


def test_zeros_from_smith_agree_with_ab08nd():
    from scipy.optimize import linear_sum_assignment

    g = minphase_model(12, 2, 7)
    d = design_mimo_zpetc(g, route="smith")
    a, b = d.zeros_from_smith, g.zeros()
    assert a.size == b.size
    C = np.abs(a[:, None] - b[None, :])
    r, c = linear_sum_assignment(C)
    assert np.max(C[r, c]) < 1e-8


# ------------------------------------------------------------------ SISO: reduces to E9
def test_siso_reduces_to_zpetc():
    from mimoilc.inversion.zpetc import design_zpetc

    z = control.tf([1, 0], [1], 1.0)
    g = as_model(0.2 * (z - 1.5) * (z - 0.5) / ((z - 0.8) * (z - 0.3) * (z + 0.2) * z))
    d = design_mimo_zpetc(g)
    ref = design_zpetc(g)
    w = np.linspace(0, np.pi, 400)
    np.testing.assert_allclose(d.filter.freqresp(w), ref.filter.freqresp(w), rtol=1e-8, atol=1e-10)
    lg = d.lg(w)[:, 0, 0]
    assert np.max(np.abs(lg.imag)) < 1e-9 * np.max(np.abs(lg))       # zero phase
    assert np.min(lg.real) > -1e-9 and abs(lg[0] - 1) < 1e-9          # >= 0, 1 at w = 0
    np.testing.assert_allclose(d.unstable_zeros, [1.5], rtol=1e-12)


# ------------------------------------------------------------------ Example 7
def test_example7_zero_invisible_in_elements():
    g = _example7()
    d = design_mimo_zpetc(g)
    assert d.unstable_zeros.size == 1
    z0 = d.unstable_zeros[0]
    assert abs(z0 - 1.1025) < 1e-3 and abs(z0.imag) < 1e-12
    assert abs(np.log(z0.real) / np.pi - 0.031) < 1e-3  # the published ln z = 0.031 pi
    for i in range(2):
        for j in range(2):
            assert np.all(np.abs(g.subsystem(i, j).zeros()) < 1.0)
    assert d.stable
    # L G = I at w = 0 and the realised filter matches the factor formula
    w = np.linspace(0.0, 0.1, 50)
    np.testing.assert_allclose(d.lg_error(w), d.designed_lg_error(w), rtol=1e-2, atol=1e-3)
    assert d.lg_error([0.0])[0] < 1e-3


def test_example7_mimo_beats_multiloop_below_zero_frequency():
    g = _example7()
    d = design_mimo_zpetc(g)
    # multi-loop SISO ZPETC: the diagonal elements are minimum phase, L_i = 1 / G_ii
    w = np.linspace(1e-3, 0.3 * np.log(1.1025), 40)
    Gf = g.freqresp(w)
    Lml = np.zeros_like(Gf)
    Lml[:, 0, 0] = 1 / Gf[:, 0, 0]
    Lml[:, 1, 1] = 1 / Gf[:, 1, 1]
    ml = np.linalg.norm(np.eye(2) - Lml @ Gf, ord=2, axis=(1, 2))
    mimo = d.lg_error(w)
    assert np.all(mimo < ml)


# ------------------------------------------------------------------ bad input
def test_refuses_continuous_time():
    with pytest.raises(ContinuousTimeError):
        design_mimo_zpetc(control.ss(-np.eye(2), np.eye(2), np.eye(2), np.zeros((2, 2))))


def test_refuses_unstable():
    g = StateSpaceModel(np.diag([1.2, 0.5]), np.eye(2), np.eye(2), np.zeros((2, 2)), 1.0)
    with pytest.raises(UnstableSystemError):
        design_mimo_zpetc(g)


def test_refuses_improper():
    tf = control.tf([[[1, 0, 0], [1]], [[0], [1]]], [[[1, 0.5], [1, 0.2]], [[1], [1, 0.1]]], 1.0)
    with pytest.raises(ImproperSystemError):
        design_mimo_zpetc(tf)


def test_refuses_non_square():
    g = StateSpaceModel(0.5 * np.eye(2), np.ones((2, 1)), np.eye(2), np.zeros((2, 1)), 1.0)
    with pytest.raises(NotSquareError, match="square"):
        design_mimo_zpetc(g)


def test_refuses_rank_deficient():
    # G = [g; g] [1 1]: rank one at every z
    g1 = StateSpaceModel([[0.5]], [[1.0]], [[1.0]], [[0.0]], 1.0)
    g = StateSpaceModel(g1.A, np.array([[1.0, 1.0]]), np.array([[1.0], [1.0]]), np.zeros((2, 2)), 1.0)
    with pytest.raises(DesignError):
        design_mimo_zpetc(g)
