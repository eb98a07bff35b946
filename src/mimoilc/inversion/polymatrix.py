"""Polynomial matrices in ``z``: a floating-point type and an exact-rational counterpart.

The MIMO ZPETC filter (E10; theory pages: MIMO ZPETC) is assembled from polynomial matrices: the
right matrix fraction ``G = N_R D_R^-1``, the unimodular ``U, V`` of the Smith form
``U N_R V = S`` and the learning filter ``L = D_R V L_S U``.

* :class:`PolyMatrix` stores ``P(z) = sum_k P_k z^k`` as one array of coefficients shaped
  ``(degree + 1, p, q)`` in **ascending** powers of ``z`` and evaluates it at many points at once
  (result ``(n_z, p, q)``, a Horner loop over the degree, never over the points).
* :class:`ExactPolyMatrix` holds the same object with exact rational entries
  (``flint.fmpq_poly``). Every float is an exact rational (``x = m 2^e``), so
  :meth:`PolyMatrix.to_exact` loses nothing and exact algorithms (determinants, Smith forms)
  work on *exactly* the given coefficients; :meth:`ExactPolyMatrix.to_float` rounds each
  coefficient once, correctly.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from mimoilc.errors import NonFiniteError, ShapeError

__all__ = ["PolyMatrix", "ExactPolyMatrix", "fmpq_from_float", "poly_to_float",
           "poly_from_float", "poly_bits"]


# --------------------------------------------------------------------------- scalar helpers
def fmpq_from_float(x: float):
    """The exact rational value of the float ``x`` (as ``flint.fmpq``).

    Parameters
    ----------
    x : float

    Examples
    --------
    The float 0.1 is not one tenth:

    >>> fmpq_from_float(0.5), fmpq_from_float(0.1)
    (1/2, 3602879701896397/36028797018963968)
    >>> fmpq_from_float(0.1).q == 2 ** 55
    True
    """
    from flint import fmpq

    num, den = float(x).as_integer_ratio()
    return fmpq(num, den)


def poly_from_float(c: Iterable[float]):
    """``flint.fmpq_poly`` with the exact values of the float coefficients ``c`` (ascending).

    Parameters
    ----------
    c : iterable of float
        Coefficients in ascending powers.

    Examples
    --------
    >>> f = poly_from_float([0.5, 0.25])
    >>> f, poly_to_float(f).tolist()
    (1/4*x + 1/2, [0.5, 0.25])
    """
    from flint import fmpq_poly

    return fmpq_poly([fmpq_from_float(v) for v in c])


def poly_to_float(f) -> np.ndarray:
    """Coefficients of an ``fmpq_poly`` rounded to floats (ascending), shape ``(deg + 1,)``.

    The zero polynomial gives ``[0.0]``. Each coefficient is rounded once (Python's
    ``int / int`` is correctly rounded).

    Parameters
    ----------
    f : flint.fmpq_poly

    Examples
    --------
    >>> poly_to_float(poly_from_float([1.0, -0.5, 2.0])).tolist()
    [1.0, -0.5, 2.0]
    >>> poly_to_float(poly_from_float([])).tolist()
    [0.0]
    """
    # from the common-denominator form: the same rational per coefficient, hence the same
    # correctly rounded float, without reducing each coefficient (a gcd per coefficient is what
    # made ``coeffs()`` slow on thousand-bit U, V)
    cs = f.numer().coeffs()
    if not cs:
        return np.zeros(1)
    d = int(f.denom())
    return np.array([int(c) / d for c in cs], dtype=float)


def poly_bits(f) -> int:
    """Bits of the largest numerator or denominator among the coefficients of ``f``.

    Parameters
    ----------
    f : flint.fmpq_poly

    Examples
    --------
    ``1/4 z + 1/2``: the largest is the denominator 4 (3 bits); the float 0.1 is
    ``3602879701896397 / 2^55`` (56 bits):

    >>> poly_bits(poly_from_float([0.5, 0.25])), poly_bits(poly_from_float([0.1]))
    (3, 56)
    """
    bits = 0
    for c in f.coeffs():
        bits = max(bits, int(c.p).bit_length(), int(c.q).bit_length())
    return bits


# --------------------------------------------------------------------------- float type
@dataclass(frozen=True, eq=False)
class PolyMatrix:
    """Polynomial matrix ``P(z) = sum_{k=0}^{d} P_k z^k`` with float (or complex) coefficients.

    Parameters
    ----------
    coeffs : array_like, shape (d + 1, p, q)
        ``coeffs[k]`` is the coefficient matrix of ``z^k`` (ascending powers). Trailing
        all-zero coefficient matrices are dropped (the zero matrix keeps one).

    Raises
    ------
    ShapeError
        ``coeffs`` is not 3-D or has no coefficient.
    NonFiniteError
        NaN or inf coefficients.

    Examples
    --------
    ``diag(1 + 2 z, 1 + z)``; the trailing zero coefficient is dropped:

    >>> P = PolyMatrix(np.array([[[1.0, 0.0], [0.0, 1.0]], [[2.0, 0.0], [0.0, 1.0]],
    ...                          [[0.0, 0.0], [0.0, 0.0]]]))
    >>> P.degree, P.shape, np.round(P.det(), 12).tolist()
    (1, (2, 2), [1.0, 3.0, 2.0])

    Coefficients that are not shaped ``(d + 1, p, q)`` are refused:

    >>> from mimoilc.errors import MimoIlcError, ShapeError
    >>> try:
    ...     PolyMatrix(np.ones((2, 2)))
    ... except ShapeError as exc:
    ...     print(isinstance(exc, MimoIlcError))
    True
    """

    coeffs: np.ndarray

    def __post_init__(self) -> None:
        c = np.asarray(self.coeffs)
        if not np.iscomplexobj(c):
            c = c.astype(float)
        if c.ndim != 3 or c.shape[0] == 0:
            raise ShapeError(f"coefficients must be shaped (degree + 1, p, q), got {c.shape}")
        if not np.all(np.isfinite(c)):
            raise NonFiniteError("polynomial matrix coefficients contain NaN or inf")
        nz = np.flatnonzero(np.any(c.reshape(c.shape[0], -1) != 0, axis=1))
        last = int(nz[-1]) if nz.size else 0
        c = np.array(c[: last + 1], copy=True)
        c.setflags(write=False)
        object.__setattr__(self, "coeffs", c)

    # ------------------------------------------------------------ constructors
    @staticmethod
    def constant(M: Any) -> PolyMatrix:
        """The constant polynomial matrix ``M`` (shape ``(p, q)``)."""
        M = np.atleast_2d(np.asarray(M))
        return PolyMatrix(M[None])

    @staticmethod
    def identity(n: int) -> PolyMatrix:
        """``I_n``."""
        return PolyMatrix(np.eye(n)[None])

    @staticmethod
    def shift(n: int) -> PolyMatrix:
        """``z I_n``."""
        c = np.zeros((2, n, n))
        c[1] = np.eye(n)
        return PolyMatrix(c)

    # ------------------------------------------------------------ sizes
    @property
    def degree(self) -> int:
        """Highest power of ``z`` with a nonzero coefficient (0 for a constant or zero matrix)."""
        return self.coeffs.shape[0] - 1

    @property
    def shape(self) -> tuple[int, int]:
        """``(p, q)``."""
        return self.coeffs.shape[1], self.coeffs.shape[2]

    def __repr__(self) -> str:
        p, q = self.shape
        return f"PolyMatrix(p={p}, q={q}, degree={self.degree})"

    # ------------------------------------------------------------ evaluation
    def evaluate(self, z: Any) -> np.ndarray:
        """``P(z)`` at the points ``z``, by Horner's rule vectorised over the points.

        Parameters
        ----------
        z : array_like of complex, shape (n_z,)

        Returns
        -------
        ndarray of complex, shape (n_z, p, q)
        """
        z = np.atleast_1d(np.asarray(z, dtype=complex)).ravel()
        c = self.coeffs
        out = np.broadcast_to(c[-1].astype(complex), (z.size,) + self.shape).copy()
        zz = z[:, None, None]
        for k in range(c.shape[0] - 2, -1, -1):
            out *= zz
            out += c[k]
        return out

    def freqresp(self, w: Any) -> np.ndarray:
        """``P(e^{jw})`` on the grid ``w`` [rad/sample], shape ``(n_freq, p, q)``."""
        return self.evaluate(np.exp(1j * np.atleast_1d(np.asarray(w, dtype=float))))

    # ------------------------------------------------------------ algebra
    def __matmul__(self, other: PolyMatrix) -> PolyMatrix:
        if not isinstance(other, PolyMatrix):
            return NotImplemented
        if self.shape[1] != other.shape[0]:
            raise ShapeError(f"cannot multiply {self.shape} by {other.shape} polynomial matrix")
        a, b = self.coeffs, other.coeffs
        out = np.zeros((a.shape[0] + b.shape[0] - 1, self.shape[0], other.shape[1]),
                       dtype=np.result_type(a, b))
        for i in range(a.shape[0]):
            out[i: i + b.shape[0]] += np.einsum("ij,kjl->kil", a[i], b)
        return PolyMatrix(out)

    def _padded(self, d: int) -> np.ndarray:
        c = self.coeffs
        if c.shape[0] >= d:
            return c
        return np.concatenate([c, np.zeros((d - c.shape[0],) + c.shape[1:], dtype=c.dtype)])

    def __add__(self, other: PolyMatrix) -> PolyMatrix:
        if not isinstance(other, PolyMatrix):
            return NotImplemented
        if self.shape != other.shape:
            raise ShapeError(f"cannot add {self.shape} and {other.shape} polynomial matrices")
        d = max(self.coeffs.shape[0], other.coeffs.shape[0])
        return PolyMatrix(self._padded(d) + other._padded(d))

    def __sub__(self, other: PolyMatrix) -> PolyMatrix:
        return self + other.scaled(-1.0)

    def scaled(self, gain: complex) -> PolyMatrix:
        """``gain * P``."""
        return PolyMatrix(gain * self.coeffs)

    def transpose(self) -> PolyMatrix:
        """``P(z)^T``."""
        return PolyMatrix(np.transpose(self.coeffs, (0, 2, 1)))

    def column(self, j: int) -> PolyMatrix:
        """Column ``j`` as a ``(p, 1)`` polynomial matrix."""
        return PolyMatrix(self.coeffs[:, :, j: j + 1])

    # ------------------------------------------------------------ structure
    def column_degrees(self, tol: float = 0.0) -> np.ndarray:
        """Degree of each column, shape ``(q,)``; ``-1`` for a zero column.

        Parameters
        ----------
        tol : float
            Coefficients with ``|c| <= tol * max|P|`` count as zero.
        """
        c = np.abs(self.coeffs)
        thr = tol * (c.max() if c.size else 0.0)
        nz = np.any(c > thr, axis=1)  # (d + 1, q)
        degs = np.full(self.shape[1], -1, dtype=int)
        for j in range(self.shape[1]):
            idx = np.flatnonzero(nz[:, j])
            if idx.size:
                degs[j] = int(idx[-1])
        return degs

    def leading_column_matrix(self, tol: float = 0.0) -> np.ndarray:
        """Leading column coefficient matrix ``P_hc``: column ``j`` is the coefficient of
        ``z^{deg col j}`` in column ``j`` (zero for a zero column), shape ``(p, q)``."""
        degs = self.column_degrees(tol)
        out = np.zeros(self.shape, dtype=self.coeffs.dtype)
        for j, d in enumerate(degs):
            if d >= 0:
                out[:, j] = self.coeffs[d, :, j]
        return out

    def is_column_reduced(self, rtol: float = 1e-10) -> bool:
        """True if ``P_hc`` has full column rank (for square ``P``: ``deg det P = sum`` of the
        column degrees)."""
        H = self.leading_column_matrix()
        if H.size == 0:
            return True
        s = np.linalg.svd(H, compute_uv=False)
        return bool(s.size == self.shape[1] and s[-1] > rtol * max(s[0], np.finfo(float).tiny))

    def det(self) -> np.ndarray:
        """Coefficients of ``det P(z)`` (ascending), for square ``P``, shape ``(deg + 1,)``.

        Computed by evaluating ``det P`` at ``m + 1`` roots of unity (``m`` = sum of the column
        degrees, an upper bound of ``deg det P``) and an inverse FFT: exact interpolation,
        accurate for moderate degrees. Use :meth:`ExactPolyMatrix.det` for exact results.
        """
        p, q = self.shape
        if p != q:
            raise ShapeError(f"determinant of a non-square {self.shape} polynomial matrix")
        degs = self.column_degrees()
        if np.any(degs < 0):
            return np.zeros(1)
        m = int(degs.sum())
        z = np.exp(2j * np.pi * np.arange(m + 1) / (m + 1))
        vals = np.linalg.det(self.evaluate(z))
        # vals_k = sum_j c_j e^{+2 pi i jk/N} = N ifft(c)_k, hence c = fft(vals) / N.
        c = np.fft.fft(vals) / (m + 1)
        if not np.iscomplexobj(self.coeffs):
            c = c.real
        return c

    # ------------------------------------------------------------ exact
    def to_exact(self) -> ExactPolyMatrix:
        """The same matrix with exact rational coefficients (lossless; real coefficients only)."""
        if np.iscomplexobj(self.coeffs):
            raise ShapeError("only real polynomial matrices have an exact-rational counterpart")
        p, q = self.shape
        return ExactPolyMatrix(tuple(
            tuple(poly_from_float(self.coeffs[:, i, j]) for j in range(q)) for i in range(p)
        ))


# --------------------------------------------------------------------------- exact type
@dataclass(frozen=True, eq=False)
class ExactPolyMatrix:
    """Polynomial matrix with exact rational entries (``flint.fmpq_poly``).

    Parameters
    ----------
    entries : sequence of sequences of fmpq_poly
        Row-major entries, ``p`` rows of ``q`` polynomials.

    Examples
    --------
    ``diag(1 + 2 z, 1 + z)`` (coefficient lists in ascending powers): its determinant, and a
    round trip through floats:

    >>> E = ExactPolyMatrix.from_rows([[[1, 2], [0]], [[0], [1, 1]]])
    >>> E.shape, E.det()
    ((2, 2), 2*x^2 + 3*x + 1)
    >>> E.to_float().to_exact().equals(E)
    True
    """

    entries: tuple

    def __post_init__(self) -> None:
        from flint import fmpq_poly

        rows = tuple(tuple(fmpq_poly(e) for e in row) for row in self.entries)
        if not rows or not rows[0] or any(len(r) != len(rows[0]) for r in rows):
            raise ShapeError("an exact polynomial matrix needs p >= 1 rows of q >= 1 entries")
        object.__setattr__(self, "entries", rows)

    @staticmethod
    def identity(n: int) -> ExactPolyMatrix:
        """``I_n``."""
        from flint import fmpq_poly

        return ExactPolyMatrix(tuple(
            tuple(fmpq_poly([1]) if i == j else fmpq_poly([]) for j in range(n)) for i in range(n)
        ))

    @staticmethod
    def from_rows(rows: Sequence[Sequence[Any]]) -> ExactPolyMatrix:
        """From nested lists of ``fmpq_poly`` (or anything ``fmpq_poly`` accepts)."""
        return ExactPolyMatrix(tuple(tuple(r) for r in rows))

    @property
    def shape(self) -> tuple[int, int]:
        """``(p, q)``."""
        return len(self.entries), len(self.entries[0])

    @property
    def degree(self) -> int:
        """Largest degree of an entry (``-1`` for the zero matrix)."""
        return max(e.degree() for row in self.entries for e in row)

    def __getitem__(self, ij: tuple[int, int]):
        i, j = ij
        return self.entries[i][j]

    def __matmul__(self, other: ExactPolyMatrix) -> ExactPolyMatrix:
        if not isinstance(other, ExactPolyMatrix):
            return NotImplemented
        p, k = self.shape
        k2, q = other.shape
        if k != k2:
            raise ShapeError(f"cannot multiply {self.shape} by {other.shape} polynomial matrix")
        from flint import fmpq_poly

        out = []
        for i in range(p):
            row = []
            for j in range(q):
                acc = fmpq_poly([])
                for m in range(k):
                    a, b = self.entries[i][m], other.entries[m][j]
                    if not a.is_zero() and not b.is_zero():
                        acc += a * b
                row.append(acc)
            out.append(tuple(row))
        return ExactPolyMatrix(tuple(out))

    def __sub__(self, other: ExactPolyMatrix) -> ExactPolyMatrix:
        if self.shape != other.shape:
            raise ShapeError("shape mismatch")
        return ExactPolyMatrix(tuple(
            tuple(a - b for a, b in zip(ra, rb)) for ra, rb in zip(self.entries, other.entries)
        ))

    def equals(self, other: ExactPolyMatrix) -> bool:
        """Exact equality of every entry."""
        return self.shape == other.shape and all(
            a == b for ra, rb in zip(self.entries, other.entries) for a, b in zip(ra, rb)
        )

    def is_zero(self) -> bool:
        """True if every entry is the zero polynomial."""
        return all(e.is_zero() for row in self.entries for e in row)

    def column_degrees(self) -> np.ndarray:
        """Degree of each column, shape ``(q,)`` (``-1`` for a zero column)."""
        p, q = self.shape
        return np.array([max(self.entries[i][j].degree() for i in range(p)) for j in range(q)])

    def det(self):
        """``det P(z)`` exactly, as an ``fmpq_poly`` (fraction-free Bareiss elimination)."""
        from flint import fmpq_poly

        p, q = self.shape
        if p != q:
            raise ShapeError(f"determinant of a non-square {self.shape} polynomial matrix")
        M = [list(r) for r in self.entries]
        n = p
        sign = 1
        prev = fmpq_poly([1])
        for k in range(n - 1):
            if M[k][k].is_zero():
                swap = next((i for i in range(k + 1, n) if not M[i][k].is_zero()), None)
                if swap is None:
                    return fmpq_poly([])
                M[k], M[swap] = M[swap], M[k]
                sign = -sign
            for i in range(k + 1, n):
                for j in range(k + 1, n):
                    num = M[i][j] * M[k][k] - M[i][k] * M[k][j]
                    M[i][j] = num // prev  # exact by Sylvester's identity
                M[i][k] = fmpq_poly([])
            prev = M[k][k]
        return sign * M[n - 1][n - 1]

    def max_bits(self) -> int:
        """Largest bit length of a numerator or denominator of any coefficient."""
        return max(poly_bits(e) for row in self.entries for e in row)

    def to_float(self) -> PolyMatrix:
        """Round every coefficient to the nearest float."""
        p, q = self.shape
        d = max(self.degree, 0)
        c = np.zeros((d + 1, p, q))
        for i in range(p):
            for j in range(q):
                v = poly_to_float(self.entries[i][j])
                c[: v.size, i, j] = v
        return PolyMatrix(c)

    def evaluate(self, z: Any) -> np.ndarray:
        """``P(z)`` in floating point (coefficients rounded first), shape ``(n_z, p, q)``."""
        return self.to_float().evaluate(z)
