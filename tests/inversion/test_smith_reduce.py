"""``smith.reduce_uv`` on a 3x3 cubic integer polynomial matrix (its correction step runs).

The matrix below was found by a search over random 3x3 matrices with integer coefficients in
``[-3, 3]`` and degree <= 3 for one on which the column-reduction step of ``reduce_uv``
(``col_i(V) += c col_j(V)`` with ``row_j(U) -= c (eps_j / eps_i) row_i(U)``) is taken. The
checks are independent of :meth:`SmithForm.is_exact`: the product ``U N V`` is formed entry by
entry with flint polynomials, and the invariant factors are compared with the gcd of the
entries (``eps_1``) and with ``det N`` computed by sympy (``eps_1 eps_2 eps_3 = det N / lc``).
"""

from __future__ import annotations

import flint
import pytest
import sympy as sp

from mimoilc.inversion import smith
from mimoilc.inversion.polymatrix import ExactPolyMatrix

fmpq_poly = flint.fmpq_poly

#: coefficients in ascending powers of z
ROWS = [[[3, -3, -3, -1], [1, 1, 3, -1], [3, 1, 1, -2]],
        [[2, -2, -3, 2], [-2, 1], [0, -3, -1, 1]],
        [[-1, 2, 3, -2], [-2, 1, -2, -1], [3, 3, 3, 2]]]


def _n():
    return ExactPolyMatrix.from_rows([[fmpq_poly(c) for c in row] for row in ROWS])


def _product(*mats):
    """Matrix product of nested lists of fmpq_poly, entry by entry."""
    out = [list(r) for r in mats[0]]
    for M in mats[1:]:
        out = [[sum((out[i][k] * M[k][j] for k in range(len(M))), fmpq_poly([]))
                for j in range(len(M[0]))] for i in range(len(out))]
    return out


def _rows(M):
    return [list(r) for r in M.entries]


@pytest.fixture(scope="module")
def forms():
    """The Smith form before and after ``reduce_uv`` (the unreduced one by calling
    ``smith_form`` with ``reduce_uv`` replaced by the identity)."""
    mp = pytest.MonkeyPatch()
    mp.setattr(smith, "reduce_uv", lambda sf: sf)
    raw = smith.smith_form(_n())
    mp.undo()
    return raw, smith.reduce_uv(raw), smith.smith_form(_n())


def test_unimodular_factors_satisfy_u_n_v_equal_s_exactly(forms):
    _, red, full = forms
    for sf in (red, full):
        assert sf.is_exact()
        prod = _product(_rows(sf.U), _rows(sf.N), _rows(sf.V))
        for i in range(3):
            for j in range(3):
                want = sf.invariant_factors[i] if i == j else fmpq_poly([])
                assert prod[i][j] == want, (i, j)
        du, dv = sf.unimodular_determinants()
        assert du.degree() == 0 and dv.degree() == 0 and not du.is_zero() and not dv.is_zero()


def test_reduction_step_runs_and_lowers_the_degree_of_v(forms):
    raw, red, full = forms
    assert _rows(raw.V) != _rows(red.V)  # the correction changed V (and U)
    assert _rows(raw.U) != _rows(red.U)
    assert sum(red.V.column_degrees()) < sum(raw.V.column_degrees())
    assert red.invariant_factors == raw.invariant_factors
    # smith_form applies the reduction
    assert [[str(e) for e in r] for r in _rows(full.V)] == [[str(e) for e in r]
                                                            for r in _rows(red.V)]


def test_invariant_factors_against_gcd_and_sympy_determinant(forms):
    _, red, _ = forms
    z = sp.symbols("z")
    M = sp.Matrix([[sum(c * z ** k for k, c in enumerate(e)) for e in row] for row in ROWS])
    det = sp.Poly(sp.expand(M.det()), z)
    eps = red.invariant_factors
    prod = eps[0] * eps[1] * eps[2]
    det_monic = [sp.Rational(c) / det.LC() for c in reversed(det.all_coeffs())]
    assert [sp.Rational(int(c.p), int(c.q)) for c in prod.coeffs()] == det_monic
    g = sp.Poly(sp.gcd_list(list(M)), z).monic()
    gc = [sp.Rational(c) for c in reversed(g.all_coeffs())]
    assert eps[0] == fmpq_poly([flint.fmpq(int(c.p), int(c.q)) for c in gc])
    assert red.divisibility_holds()
