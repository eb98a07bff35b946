"""Tests of the irreducible right MFD G = N_R D_R^-1 (THEORY section 4, step 1)."""

import control
import numpy as np
import pytest

from mimoilc.core.systems import StateSpaceModel, as_model
from mimoilc.errors import ShapeError
from mimoilc.inversion.mfd import controllability_indices, right_mfd


def _drss(n, p, q, seed):
    np.random.seed(seed)
    s = control.drss(n, p, q)
    s.dt = 1.0
    return as_model(s)


# square only: StateSpaceModel.minimal() (TB01PD call) does not pad B/C for p != q yet
CASES = [(12, 2, 2, 0), (9, 3, 3, 1), (30, 2, 2, 2), (20, 4, 4, 3)]


@pytest.mark.parametrize("n,p,q,seed", CASES)
@pytest.mark.parametrize("method", ["toeplitz", "tb03ad"])
def test_mfd_reproduces_g_and_has_mcmillan_degree(n, p, q, seed, method):
    g = _drss(n, p, q, seed)
    mfd = right_mfd(g, method=method)
    w = np.linspace(0, np.pi, 300)
    assert mfd.check(g, w) < 1e-9
    nmin = g.minimal().n_states
    assert mfd.mcmillan_degree == nmin
    assert mfd.det_degree() == nmin
    assert int(np.sum(mfd.column_degrees)) == nmin
    assert mfd.D.is_column_reduced()


def test_both_routes_give_same_normalised_fraction():
    # equal controllability indices: the monic D_R is unique, so the two routes must agree
    g = _drss(8, 2, 2, 7)
    a, b = right_mfd(g, method="toeplitz"), right_mfd(g, method="tb03ad")
    np.testing.assert_array_equal(a.column_degrees, [4, 4])
    z = np.exp(1j * np.linspace(0, np.pi, 50))
    np.testing.assert_allclose(a.D.evaluate(z), b.D.evaluate(z), rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(a.N.evaluate(z), b.N.evaluate(z), rtol=1e-8, atol=1e-8)


def test_controllability_indices_of_brunovsky_form():
    # two chains of length 3 and 1: indices (3, 1)
    A = np.zeros((4, 4))
    A[1, 0] = A[2, 1] = 1.0
    B = np.zeros((4, 2))
    B[0, 0] = B[3, 1] = 1.0
    Q, _ = np.linalg.qr(np.random.default_rng(0).standard_normal((4, 4)))
    mu = controllability_indices(Q @ A @ Q.T, Q @ B)
    assert sorted(mu.tolist(), reverse=True) == [3, 1]


def test_delays_lower_numerator_degrees():
    # G = diag(z^-1, z^-3): N_R = I, D_R = diag(z, z^3)
    g = StateSpaceModel.delay(1, 1, 1.0).append(StateSpaceModel.delay(3, 1, 1.0))
    mfd = right_mfd(g)
    assert sorted(mfd.column_degrees.tolist()) == [1, 3]
    assert mfd.check(g) < 1e-12
    c = np.abs(mfd.N.coeffs)
    assert np.max(c[1:]) < 1e-12 * np.max(c[0])  # N_R constant up to rounding


def test_static_gain():
    g = StateSpaceModel.gain([[1.0, 2.0], [3.0, 4.0]], 0.1)
    mfd = right_mfd(g)
    np.testing.assert_allclose(mfd.freqresp([0.3])[0], g.D)


def test_unknown_method():
    with pytest.raises(ShapeError):
        right_mfd(_drss(3, 2, 2, 0), method="nope")
