"""Tests of the exact Smith form U N V = S (THEORY section 4, step 2)."""

import control
import flint
import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from mimoilc.core.systems import as_model
from mimoilc.inversion.mfd import right_mfd
from mimoilc.inversion.polymatrix import ExactPolyMatrix, PolyMatrix
from mimoilc.inversion.smith import smith_form, transmission_zeros_from_smith

fmpq_poly = flint.fmpq_poly


def _drss(n, p, seed):
    np.random.seed(seed)
    s = control.drss(n, p, p)
    s.dt = 1.0
    return as_model(s)


def _match(a, b):
    """Largest relative distance in an optimal one-to-one matching of two root sets."""
    C = np.abs(a[:, None] - b[None, :])
    r, c = linear_sum_assignment(C)
    return np.max(C[r, c] / np.maximum(1.0, np.abs(b[c])))


def test_textbook_example():
    # N = [[z, 0], [0, z - 1]]: gcd of entries 1, det z (z - 1)  ->  S = diag(1, z^2 - z)
    x = fmpq_poly([0, 1])
    N = ExactPolyMatrix.from_rows([[x, fmpq_poly([])], [fmpq_poly([]), x - 1]])
    sf = smith_form(N)
    assert sf.invariant_factors[0] == 1
    assert sf.invariant_factors[1] == x * x - x
    assert sf.is_exact() and sf.is_unimodular() and sf.divisibility_holds()


def test_repeated_factor_chain():
    # diag(z - 1, (z - 1)(z - 2)) is already in Smith form: eps = (z - 1, (z - 1)(z - 2))
    x = fmpq_poly([0, 1])
    a, b = x - 1, (x - 1) * (x - 2)
    M = ExactPolyMatrix.from_rows([[a, 0], [0, b]])
    W = ExactPolyMatrix.from_rows([[1, x], [0, 1]])  # unimodular scrambling on both sides
    W2 = ExactPolyMatrix.from_rows([[1, 0], [x * x + 3, 1]])
    sf = smith_form(W2 @ M @ W)
    assert list(sf.invariant_factors) == [a, b]
    assert sf.is_exact() and sf.is_unimodular()


@pytest.mark.parametrize("n,p,seed", [(12, 2, 0), (9, 3, 1), (16, 2, 2)])
def test_random_numerators_exact_unimodular_divisible(n, p, seed):
    g = _drss(n, p, seed)
    sf = smith_form(right_mfd(g).N)
    assert sf.is_exact()
    du, dv = sf.unimodular_determinants()
    assert du.degree() == 0 and dv.degree() == 0 and du != 0 and dv != 0
    assert sf.divisibility_holds()
    assert sf.float_residual() < 1e-14
    assert sf.coefficient_bits() >= sf.input_bits()  # growth is reported, not hidden


@pytest.mark.parametrize("n,p,seed", [(12, 2, 0), (9, 3, 1), (16, 2, 4)])
def test_smith_zeros_agree_with_ab08nd(n, p, seed):
    g = _drss(n, p, seed)
    sf = smith_form(right_mfd(g).N)
    zs = transmission_zeros_from_smith(sf)
    za = g.zeros()
    assert zs.size == za.size
    assert _match(zs, za) < 1e-8


def test_invariant_factors_match_sympy():
    import sympy  # a dependency of the test extra
    from sympy.matrices.normalforms import smith_normal_form

    z = sympy.symbols("z")
    rows = [[z ** 2 - 1, z + 1, 0], [z - 1, 2, z], [0, z, z ** 3 + z]]
    Ms = sympy.Matrix(rows)
    ref = smith_normal_form(Ms, domain=sympy.QQ[z])
    ref_monic = [sympy.Poly(ref[i, i], z).monic() for i in range(3)]

    def to_flint(e):
        c = sympy.Poly(e, z).all_coeffs()[::-1]
        return fmpq_poly([flint.fmpq(int(sympy.fraction(v)[0]), int(sympy.fraction(v)[1]))
                          for v in c])

    N = ExactPolyMatrix.from_rows([[to_flint(e) for e in r] for r in rows])
    sf = smith_form(N)
    assert sf.is_exact() and sf.is_unimodular()
    for ours, theirs in zip(sf.invariant_factors, ref_monic):
        ours_c = [sympy.Rational(int(c.p), int(c.q)) for c in ours.coeffs()]
        assert ours_c == theirs.all_coeffs()[::-1]


def test_rank_deficient_matrix_has_zero_invariant_factor():
    rng = np.random.default_rng(0)
    a = PolyMatrix(rng.integers(-3, 4, (2, 2, 1)).astype(float))
    b = PolyMatrix(rng.integers(-3, 4, (2, 1, 2)).astype(float))
    sf = smith_form(a @ b)  # rank one, exactly
    assert sf.rank == 1
    assert sf.is_exact()


def test_float_conversion_of_factors():
    x = fmpq_poly([0, 1])
    sf = smith_form(ExactPolyMatrix.from_rows([[x - flint.fmpq(1, 2), 0], [0, x + 2]]))
    f = sf.invariant_factors_float()
    np.testing.assert_allclose(f[1], [-1.0, 1.5, 1.0])
