"""Smith form ``U N V = S`` of a polynomial matrix in exact rational arithmetic (theory pages: MIMO ZPETC, step 2).

Elementary-operation Smith algorithms are unstable in floating point (they pivot on powers of
``z``, and a rounding-level leading coefficient becomes a spurious root near infinity). Here
the numerator's float coefficients are taken as the exact rationals they are
(:meth:`mimoilc.polymatrix.PolyMatrix.to_exact`) and every operation is done exactly with
python-flint's ``fmpq_poly``, so ``U N V = S`` holds *exactly* for the given ``N``; the only
approximation left is the float model itself.

Choice of ``U`` and ``V`` (they are not unique). The elimination is Euclidean: at each step the
pivot is the nonzero entry of least degree (ties: fewest coefficient bits), the other entries of
its row and column are reduced by polynomial division, and a row is added when the pivot does not
divide the rest. Pivoting on least degree gives the *Bezout coefficients of least degree*, so the
unimodular factors have the smallest degrees this greedy elimination can reach; low degrees keep
the McMillan degree and the preview of ``L = D_R V L_S U`` (E10) small and limit the coefficient
growth. Afterwards :func:`reduce_uv` lowers the degree of the columns of ``V`` (and rows of ``U``)
further with the operations that leave ``S`` unchanged. A frequency-dependent choice, which
reduces the conditioning of ``D_R V`` in ``L G = D_R V (L_S S) V^-1 D_R^-1`` on non-minimum-phase
plants, is made on top of this in :mod:`mimoilc.mimo_zpetc`.

References
----------
T. Kailath, *Linear Systems*, Prentice-Hall, 1980, section 6.3.2 (Smith form).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mimoilc.errors import DesignError, ShapeError
from mimoilc.inversion.polymatrix import (
    ExactPolyMatrix,
    PolyMatrix,
    fmpq_from_float,
    poly_bits,
    poly_to_float,
)

__all__ = ["SmithForm", "smith_form", "transmission_zeros_from_smith"]


def _zero():
    from flint import fmpq_poly

    return fmpq_poly([])


def _one():
    from flint import fmpq_poly

    return fmpq_poly([1])


@dataclass(frozen=True, eq=False)
class SmithForm:
    """Smith form ``U N V = S = diag(eps_1, ..., eps_r, 0, ...)`` computed exactly.

    Attributes
    ----------
    N : ExactPolyMatrix
        The reduced matrix (exact rational copy of the float numerator), shape ``(p, q)``.
    U : ExactPolyMatrix
        Unimodular, shape ``(p, p)``.
    V : ExactPolyMatrix
        Unimodular, shape ``(q, q)``.
    invariant_factors : tuple of fmpq_poly
        ``eps_1 | eps_2 | ... | eps_r``, monic.
    rank : int
        Normal rank ``r``.

    Examples
    --------
    ``[[z, 1], [0, z - 2]]`` has ``S = diag(1, z (z - 2))``:

    >>> from mimoilc.inversion.polymatrix import ExactPolyMatrix
    >>> sf = smith_form(ExactPolyMatrix.from_rows([[[0, 1], [1]], [[0], [-2, 1]]]))
    >>> sf.invariant_factors, sf.rank
    ((1, x^2 + (-2)*x), 2)
    >>> sf.is_exact(), sf.is_unimodular(), sf.divisibility_holds()
    (True, True, True)
    """

    N: ExactPolyMatrix
    U: ExactPolyMatrix
    V: ExactPolyMatrix
    invariant_factors: tuple
    rank: int

    @property
    def S(self) -> ExactPolyMatrix:
        """``S`` as an exact ``(p, q)`` polynomial matrix."""
        p, q = self.N.shape
        rows = []
        for i in range(p):
            rows.append(tuple(self.invariant_factors[i] if (i == j and i < self.rank) else _zero()
                              for j in range(q)))
        return ExactPolyMatrix(tuple(rows))

    def is_exact(self) -> bool:
        """True if ``U N V == S`` holds exactly (rational arithmetic)."""
        return (self.U @ self.N @ self.V).equals(self.S)

    def unimodular_determinants(self) -> tuple:
        """Exact ``(det U, det V)`` (both must be nonzero constants)."""
        return self.U.det(), self.V.det()

    def is_unimodular(self) -> bool:
        """True if ``det U`` and ``det V`` are nonzero constants (exact check)."""
        du, dv = self.unimodular_determinants()
        return du.degree() == 0 and dv.degree() == 0

    def divisibility_holds(self) -> bool:
        """True if ``eps_i`` divides ``eps_{i+1}`` exactly and every ``eps_i`` is monic."""
        f = self.invariant_factors
        monic = all(e.leading_coefficient() == 1 for e in f)
        return monic and all((f[i + 1] % f[i]).is_zero() for i in range(len(f) - 1))

    def float_residual(self) -> float:
        """``max|U N V - S| / (max|U| max|N| max|V|)`` with every factor rounded to floats.

        The exact identity holds by construction; this measures how well the *rounded* factors
        satisfy it, relative to the coefficient size (coefficient-wise max norm of the product
        of the coefficient sequences).
        """
        Uf, Nf, Vf, Sf = (self.U.to_float(), self.N.to_float(), self.V.to_float(),
                          self.S.to_float())
        R = (Uf @ Nf @ Vf) - _pad_like(Sf, (Uf @ Nf @ Vf).degree)
        scale = (np.abs(Uf.coeffs).max() * np.abs(Nf.coeffs).max() * np.abs(Vf.coeffs).max())
        return float(np.abs(R.coeffs).max() / max(scale, np.finfo(float).tiny))

    def coefficient_bits(self) -> int:
        """Largest numerator/denominator bit length in ``U`` and ``V`` (coefficient growth)."""
        return max(self.U.max_bits(), self.V.max_bits())

    def input_bits(self) -> int:
        """Largest numerator/denominator bit length in ``N`` (the float coefficients)."""
        return self.N.max_bits()

    def invariant_factors_float(self) -> list[np.ndarray]:
        """Invariant factors as float coefficient arrays (ascending powers of ``z``)."""
        return [poly_to_float(e) for e in self.invariant_factors]


def _pad_like(P: PolyMatrix, degree: int) -> PolyMatrix:
    c = P.coeffs
    if c.shape[0] - 1 >= degree:
        return P
    return PolyMatrix(np.concatenate([c, np.zeros((degree + 1 - c.shape[0],) + c.shape[1:])]))


def _size(f) -> tuple[int, int]:
    return (f.degree(), poly_bits(f))


def smith_form(N: ExactPolyMatrix | PolyMatrix) -> SmithForm:
    """Smith form of a polynomial matrix, exactly, with least-degree Euclidean pivoting.

    Parameters
    ----------
    N : ExactPolyMatrix or PolyMatrix
        Shape ``(p, q)``. A float matrix is converted exactly (every float is a rational).

    Returns
    -------
    SmithForm
        With ``U N V = S`` holding exactly.

    Examples
    --------
    ``diag(2 z - 1, 2 z - 1)`` has the monic invariant factors ``z - 1/2`` twice:

    >>> from mimoilc.inversion.polymatrix import ExactPolyMatrix
    >>> sf = smith_form(ExactPolyMatrix.from_rows([[[-1, 2], [0]], [[0], [-1, 2]]]))
    >>> sf.invariant_factors, sf.is_exact()
    ((x + (-1/2), x + (-1/2)), True)
    """
    if isinstance(N, PolyMatrix):
        N = N.to_exact()
    p, q = N.shape
    M = [list(r) for r in N.entries]
    U = [list(r) for r in ExactPolyMatrix.identity(p).entries]
    V = [list(r) for r in ExactPolyMatrix.identity(q).entries]

    def swap_rows(i, j):
        M[i], M[j] = M[j], M[i]
        U[i], U[j] = U[j], U[i]

    def swap_cols(i, j):
        for row in M:
            row[i], row[j] = row[j], row[i]
        for row in V:
            row[i], row[j] = row[j], row[i]

    def row_axpy(dst, src, c):  # row_dst += c row_src  (M and U)
        M[dst] = [a + c * b for a, b in zip(M[dst], M[src])]
        U[dst] = [a + c * b for a, b in zip(U[dst], U[src])]

    def col_axpy(dst, src, c):  # col_dst += c col_src  (M and V)
        for row in M:
            row[dst] = row[dst] + c * row[src]
        for row in V:
            row[dst] = row[dst] + c * row[src]

    rank = 0
    for k in range(min(p, q)):
        cands = [(_size(M[i][j]), i, j) for i in range(k, p) for j in range(k, q)
                 if not M[i][j].is_zero()]
        if not cands:
            break
        _, i0, j0 = min(cands)
        swap_rows(k, i0)
        swap_cols(k, j0)
        while True:
            dirty = False
            for i in range(k + 1, p):
                if not M[i][k].is_zero():
                    qt = M[i][k] // M[k][k]
                    if not qt.is_zero():
                        row_axpy(i, k, -qt)
                    if not M[i][k].is_zero():
                        dirty = True
            for j in range(k + 1, q):
                if not M[k][j].is_zero():
                    qt = M[k][j] // M[k][k]
                    if not qt.is_zero():
                        col_axpy(j, k, -qt)
                    if not M[k][j].is_zero():
                        dirty = True
            if dirty:
                # a nonzero remainder has lower degree than the pivot: make it the pivot
                cands = [(_size(M[i][k]), i, k) for i in range(k + 1, p) if not M[i][k].is_zero()]
                cands += [(_size(M[k][j]), k, j) for j in range(k + 1, q)
                          if not M[k][j].is_zero()]
                _, i1, j1 = min(cands)
                if j1 == k:
                    swap_rows(k, i1)
                else:
                    swap_cols(k, j1)
                continue
            # row and column k are clear; the pivot must divide everything that is left
            bad = next(((i, j) for i in range(k + 1, p) for j in range(k + 1, q)
                        if not (M[i][j] % M[k][k]).is_zero()), None)
            if bad is None:
                break
            row_axpy(k, bad[0], _one())
        lc = M[k][k].leading_coefficient()
        if lc != 1:
            inv = 1 / lc
            M[k] = [a * inv for a in M[k]]
            U[k] = [a * inv for a in U[k]]
        rank += 1
    eps = tuple(M[i][i] for i in range(rank))
    out = SmithForm(N, ExactPolyMatrix.from_rows(U), ExactPolyMatrix.from_rows(V), eps, rank)
    return reduce_uv(out)


def reduce_uv(sf: SmithForm) -> SmithForm:
    """Lower the column degrees of ``V`` with operations that keep ``U N V = S``.

    For ``i < j``, ``col_i(V) += c col_j(V)`` together with
    ``row_j(U) -= c (eps_j / eps_i) row_i(U)`` leaves ``S`` unchanged for any polynomial ``c``
    (``S W^-1 S^-1`` stays polynomial). ``c`` is chosen as minus the polynomial quotient that
    reduces the highest-degree entry of ``col_i(V)`` by the entry of ``col_j(V)`` in the same row,
    and the step is kept only if the column degree of ``V`` drops and that of ``U`` does not grow
    past its previous maximum. Columns ``i >= rank`` (null space part) are left alone.
    """
    U = [list(r) for r in sf.U.entries]
    V = [list(r) for r in sf.V.entries]
    q = len(V)
    r = sf.rank
    eps = sf.invariant_factors
    changed = True
    n_iter = 0
    while changed and n_iter < 4 * q * q:
        changed = False
        n_iter += 1
        for i in range(r):
            for j in range(i + 1, r):
                coli = [V[m][i] for m in range(q)]
                colj = [V[m][j] for m in range(q)]
                di = max(c.degree() for c in coli)
                # row of V where col_j has its highest degree: reduce col_i there
                m = max(range(q), key=lambda t: colj[t].degree())
                if colj[m].is_zero() or coli[m].degree() < colj[m].degree():
                    continue
                c = -(coli[m] // colj[m])
                if c.is_zero():
                    continue
                new_col = [a + c * b for a, b in zip(coli, colj)]
                if max(e.degree() for e in new_col) >= di:
                    continue
                ratio = eps[j] // eps[i]
                new_uj = [a - c * ratio * b for a, b in zip(U[j], U[i])]
                old_u = max(e.degree() for row in U for e in row)
                if max(e.degree() for e in new_uj) > old_u:
                    continue
                for mm in range(q):
                    V[mm][i] = new_col[mm]
                U[j] = new_uj
                changed = True
    return SmithForm(sf.N, ExactPolyMatrix.from_rows(U), ExactPolyMatrix.from_rows(V),
                     sf.invariant_factors, sf.rank)


def transmission_zeros_from_smith(sf: SmithForm, dps: int = 40) -> np.ndarray:
    """Roots of the invariant factors (finite transmission zeros), with multiplicity.

    Roots are isolated by flint's certified complex root finder at ``dps`` decimal digits and
    rounded to complex doubles.

    Parameters
    ----------
    sf : SmithForm
    dps : int
        Decimal digits of the root isolation.

    Returns
    -------
    ndarray of complex, shape (sum deg eps_i,)

    Examples
    --------
    The zeros of ``[[z, 1], [0, z - 2]]`` are 0 and 2:

    >>> from mimoilc.inversion.polymatrix import ExactPolyMatrix
    >>> sf = smith_form(ExactPolyMatrix.from_rows([[[0, 1], [1]], [[0], [-2, 1]]]))
    >>> transmission_zeros_from_smith(sf).tolist()
    [0j, (2+0j)]
    """
    out = []
    for e in sf.invariant_factors:
        out.extend(poly_roots(e, dps))
    return np.sort_complex(np.array(out, dtype=complex))


def poly_roots(f, dps: int = 40) -> list[complex]:
    """Roots of an ``fmpq_poly`` with multiplicity, as complex doubles (flint, ``dps`` digits)."""
    import flint

    if f.degree() < 1:
        return []
    old = flint.ctx.dps
    try:
        flint.ctx.dps = dps
        roots = f.complex_roots()
        out = []
        for r, mult in roots:
            val = complex(float(r.real.mid()), float(r.imag.mid()))
            out.extend([val] * int(mult))
    finally:
        flint.ctx.dps = old
    return out


def check_square_full_rank(sf: SmithForm) -> None:
    """Raise :class:`DesignError` unless the reduced matrix is square with full normal rank."""
    p, q = sf.N.shape
    if p != q:
        raise ShapeError(f"expected a square matrix, got {p} x {q}")
    if sf.rank < p:
        raise DesignError(f"normal rank {sf.rank} < {p}: the system is not invertible")


# ------------------------------------------------------------------------------- U, V choice
def _condition_uv(sf: SmithForm, D_R: PolyMatrix, i0: int, w: np.ndarray, weight: np.ndarray,
                  degree: int, n_pass: int = 3) -> SmithForm:
    """Least-squares choice of ``B, C`` (:mod:`mimoilc.inversion.mimo_zpetc`, ``uv="conditioned"``) of polynomial degree ``<= degree``.

    Alternating passes: ``B`` minimises ``sum_w weight(w) ||Y(w)||_F^2 ||X'(w)||_F^2`` with ``Y``
    fixed, then ``C`` minimises ``sum_w weight(w) ||X(w)||_F^2 ||Y'(w)||_F^2`` with ``X`` fixed;
    each pass is a linear least-squares problem in the (real) polynomial coefficients, and each
    update is applied to ``U, V`` exactly.
    """
    from flint import fmpq_poly  # python-flint: a slow import, on the exact route only
    p = sf.rank
    eps = sf.invariant_factors
    J = list(range(i0, p))
    K = list(range(i0))
    z = np.exp(1j * w)
    Uex = [list(r) for r in sf.U.entries]
    Vex = [list(r) for r in sf.V.entries]

    def T_of(Vrows):
        return (D_R @ ExactPolyMatrix.from_rows(Vrows).to_float()).evaluate(z)

    for _ in range(n_pass):
        # ---- B: X' = X + sum_{k in K, j in J, l} b_kjl z^l (eps_j/eps_k) T[:, k] e_j^T
        T = T_of(Vex)
        Ti = np.linalg.inv(T)
        X = T[:, :, J]
        wy = np.sqrt(weight * np.sum(np.abs(Ti[:, J, :]) ** 2, axis=(1, 2)))[:, None, None]
        basis, idx = [], []
        for k in K:
            for b, j in enumerate(J):
                rz = np.polyval(poly_to_float(eps[j] // eps[k])[::-1], z)
                for l in range(degree + 1):
                    Bm = np.zeros_like(X)
                    Bm[:, :, b] = (z ** l * rz)[:, None] * T[:, :, k]
                    basis.append((wy * Bm).ravel())
                    idx.append((k, j, l))
        coef = _real_lstsq(np.array(basis).T, -(wy * X).ravel())
        for (k, j, l), c in zip(idx, coef):
            cq = fmpq_from_float(float(c))
            if cq == 0:
                continue
            bkj = fmpq_poly([0] * l + [cq])
            full = bkj * (eps[j] // eps[k])
            for m in range(len(Vex)):  # V[:, j] += V[:, k] * full
                Vex[m][j] = Vex[m][j] + Vex[m][k] * full
            Uex[k] = [a - bkj * bb for a, bb in zip(Uex[k], Uex[j])]  # U[k] -= b U[j]
        # ---- C: Y' = Y - C Y1 with Y = T^-1[J], Y1 = T^-1[K]
        T = T_of(Vex)
        Ti = np.linalg.inv(T)
        Y = Ti[:, J, :]
        wx = np.sqrt(weight * np.sum(np.abs(T[:, :, J]) ** 2, axis=(1, 2)))[:, None, None]
        basis, idx = [], []
        for a, j in enumerate(J):
            for k in K:
                for l in range(degree + 1):
                    Cm = np.zeros_like(Y)
                    Cm[:, a, :] = -(z ** l)[:, None] * Ti[:, k, :]
                    basis.append((wx * Cm).ravel())
                    idx.append((j, k, l))
        coef = _real_lstsq(np.array(basis).T, -(wx * Y).ravel())
        for (j, k, l), c in zip(idx, coef):
            cq = fmpq_from_float(float(c))
            if cq == 0:
                continue
            cjk = fmpq_poly([0] * l + [cq])
            for m in range(len(Vex)):  # V[:, k] += V[:, j] c
                Vex[m][k] = Vex[m][k] + Vex[m][j] * cjk
            ratio = eps[j] // eps[k]
            Uex[j] = [a - cjk * ratio * bb for a, bb in zip(Uex[j], Uex[k])]
    return SmithForm(sf.N, ExactPolyMatrix.from_rows(Uex), ExactPolyMatrix.from_rows(Vex),
                     sf.invariant_factors, sf.rank)


def _real_lstsq(Mc: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Real least squares ``min ||Mc x - rhs||`` for complex ``Mc, rhs`` and real ``x``.

    Columns are scaled to unit norm; a zero column gets exactly a zero coefficient (it is left
    out of the solve: an SVD-based solver returns round-off there, not 0).
    """
    A = np.vstack([Mc.real, Mc.imag])
    b = np.r_[rhs.real, rhs.imag]
    scale = np.linalg.norm(A, axis=0)
    keep = scale > 0
    x = np.zeros(A.shape[1])
    if keep.any():
        x[keep] = np.linalg.lstsq(A[:, keep] / scale[keep], b, rcond=1e-12)[0] / scale[keep]
    return x
