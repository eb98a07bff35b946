"""Tests of the polynomial matrix types (float and exact rational)."""

import flint
import numpy as np
import pytest

from mimoilc.errors import NonFiniteError, ShapeError
from mimoilc.inversion.polymatrix import ExactPolyMatrix, PolyMatrix, fmpq_from_float, poly_to_float


def _rand(rng, d, p, q):
    return PolyMatrix(rng.standard_normal((d + 1, p, q)))


def test_evaluate_matches_direct_sum():
    rng = np.random.default_rng(0)
    P = _rand(rng, 4, 2, 3)
    z = np.exp(1j * np.linspace(0, np.pi, 7)) * 1.3
    direct = sum(P.coeffs[k][None] * z[:, None, None] ** k for k in range(5))
    assert P.evaluate(z).shape == (7, 2, 3)
    np.testing.assert_allclose(P.evaluate(z), direct, rtol=1e-13, atol=1e-13)


def test_product_is_pointwise_product():
    rng = np.random.default_rng(1)
    P, Q = _rand(rng, 3, 2, 3), _rand(rng, 2, 3, 2)
    z = np.array([0.3 + 0.4j, -1.2, 2.0j])
    np.testing.assert_allclose((P @ Q).evaluate(z), P.evaluate(z) @ Q.evaluate(z), rtol=1e-12)
    assert (P @ Q).degree == 5


def test_column_degrees_and_leading_matrix():
    c = np.zeros((3, 2, 2))
    c[0] = [[1, 2], [3, 4]]
    c[2, :, 0] = [5, 6]  # column 0 has degree 2, column 1 degree 0
    P = PolyMatrix(c)
    np.testing.assert_array_equal(P.column_degrees(), [2, 0])
    np.testing.assert_array_equal(P.leading_column_matrix(), [[5, 2], [6, 4]])
    assert P.is_column_reduced()
    # make the leading matrix singular: [5 10; 6 12]
    c[0, :, 1] = [10, 12]
    assert not PolyMatrix(c).is_column_reduced()


def test_det_float_and_exact_agree_with_pointwise_det():
    rng = np.random.default_rng(2)
    P = _rand(rng, 3, 3, 3)
    z = np.array([0.5 + 0.1j, -0.7, 1.1j])
    d = P.det()
    np.testing.assert_allclose(np.polyval(d[::-1], z), np.linalg.det(P.evaluate(z)), rtol=1e-10)
    de = poly_to_float(P.to_exact().det())
    np.testing.assert_allclose(de, d, rtol=1e-9, atol=1e-12)


def test_exact_roundtrip_is_lossless():
    rng = np.random.default_rng(3)
    P = PolyMatrix(rng.standard_normal((4, 2, 2)) * 10.0 ** rng.integers(-20, 20, (4, 2, 2)))
    np.testing.assert_array_equal(P.to_exact().to_float().coeffs, P.coeffs)
    assert fmpq_from_float(0.1) != flint.fmpq(1, 10)  # 0.1 is not exactly a tenth
    assert fmpq_from_float(0.5) == flint.fmpq(1, 2)


def test_exact_product_and_det_multiplicative():
    rng = np.random.default_rng(4)
    A = _rand(rng, 2, 2, 2).to_exact()
    B = _rand(rng, 1, 2, 2).to_exact()
    assert (A @ B).det() == A.det() * B.det()
    assert ExactPolyMatrix.identity(3).det() == 1


def test_bad_input():
    with pytest.raises(ShapeError):
        PolyMatrix(np.zeros((2, 2)))
    with pytest.raises(NonFiniteError):
        PolyMatrix(np.array([[[np.nan]]]))
    with pytest.raises(ShapeError):
        _rand(np.random.default_rng(0), 1, 2, 3) @ _rand(np.random.default_rng(0), 1, 2, 3)
    with pytest.raises(ShapeError):
        _rand(np.random.default_rng(0), 1, 2, 3).det()
