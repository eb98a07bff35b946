"""Modal sums on arcs of a uniform grid of the unit circle by shared power series (E3, E8).

On a uniform grid ``w_i = w_0 + i dw`` the points split into *arcs* of :data:`SPAN`
consecutive points (``SPAN`` odd) with centres ``z0 = e^{j w_c}`` and the same offsets
``theta_i = (i - h) dw``, ``h = (SPAN - 1)/2``, in every arc: ``z = z0 (1 + v_i)``,
``v_i = e^{j theta_i} - 1 = -2 sin^2(theta_i/2) + j sin(theta_i)``. Every function of a
:class:`~mimoilc.core.unit_sum.UnitPlan` is a power series in ``u = v / r``
(``r = max |v_i|``, so ``|u| <= 1``) around ``z0``:

* ``1/(z - lam) = sum_k f s^k u^k`` with ``f = 1/(z0 - lam)``, ``s = -r z0 f``;
* ``(z - mu)^-K = sum_k f^K binom(K+k-1, k) s^k u^k`` (``f = 1/(z0 - mu)``);
* ``1/((z - a)(z - b))``: the Cauchy product of the two first-order series (a recursion
  over ``k``);
* the row of ones (``D``): ``k = 0`` only.

With ``T = |s|`` (``max(|s_a|, |s_b|)`` for a product, multiplicity ``K = 2``) the
coefficients are at most ``|f(z0)| binom(K+k-1, k) T^k`` in modulus, so the series truncated
after degree ``P`` (:data:`DEGREE`) is off by at most ``|f(z0)| R_K(T)``,
``R_K(T) = sum_{k>P} binom(K+k-1, k) T^k <= binom(K+P, P+1) T^{P+1} / (1 - T (K+P+1)/(P+2))``
(:func:`tail_bound`; the ratio of consecutive terms is below ``T (K+P+1)/(P+2)`` beyond ``P``).
Since ``|f(z)| >= |f(z0)| / (1 + T)^K`` on the arc, a function whose ``T`` is at most
:func:`t_limit` ``(K, d)`` -- the largest ``T`` with ``R_K(T) (1 + T)^K <= 2^-54`` for degree
``d`` -- is truncated after ``u^d`` by less than a quarter of an ulp of its value at every
point of the arc: below the rounding of the direct evaluation (the entry
``sum_j W_j f_j(z)`` is rounded at the scale ``eps sum_j |W_j| |f_j(z)|`` in either way).
Each arc gets the lowest ``d <= P`` that holds for all its functions; an arc where none does
(a pole close to that arc: the lightly damped modes of a motion system) is left to the exact
evaluation (the caller's), and so are the points after the last whole arc.

The coefficients of all arcs and entries are products ``E[e, c, k] = sum_j W[e, j]
C[j, c, k]`` (one per degree), then the points of a chunk of arcs one more,
``(entries * arcs, d + 1) @ (d + 1, SPAN)`` with the shared basis ``U[k, i] = u_i^k`` and
``d`` the highest degree of the chunk's arcs (more terms than an arc needs only shorten its
tail).

Rounding of the ideal offsets: the series are evaluated at ``w_c + theta_i`` with
``theta_i = (i - h) dw``, not at the stored ``w_i``; :func:`uniform_step` accepts a grid only
when every ``w_i`` is within :data:`GRID_ULPS` ulps (of the grid's largest ``|w|``) of
``w_0 + i dw``, so the two frequencies differ by at most twice that (3.6e-15 rad on
``[0, pi]``; 1.8e-15 for ``numpy.linspace``, whose points are within 2 ulps). A function
changes by ``|f'| |dz| = |f| |delta w| / |z - lam|`` relative: up to 16-32 times what the
direct evaluation's rounding of ``e^{jw}`` (about 1.1e-16) does. The points for the preview
and ``Q`` are the same ideal ones (``z0 (1 + v)``), so the loop is evaluated at one frequency.
Measured on the printer's E3 at 200 random frequencies of 10^5, against 128-bit solves: the
same errors as the direct pass (norm-wise 2.5e-11 and 2.7e-11, pointwise median 3.0e-15 and
2.0e-15; both dominated by the rounding of the modal forms' sums).

Measured and not used (CPU time, interleaved runs on the printer's E3): the loop matrix
``Lbar SP - conj(z)^p I`` as a series (Cauchy products of the entries' series: 7.4 ms for the
printer's arcs, what they save in the 4-row product and the 2x2 product); the powers' series
as one product with a binomial table (slower); the coefficients copied to ``(entries, arcs,
degree)`` (page faults of the fresh array); arcs of 33-65 points (slower; 97-257 points with
degree 16-20 within noise of each other); the series below 16384 points (slower than the
direct pass: few arcs are far enough from the poles); chunks of 2048 points (slower) or
8192-16384 (within noise).

Tests: ``tests/core/test_arc_series.py`` (the bound against 128-bit arithmetic, entries
against dense solves per frequency, grids accepted and refused, E3 against the direct pass,
python-control and 128-bit solves).
"""

from __future__ import annotations

import math
from functools import cache, lru_cache

import numpy as np

__all__ = ["SPAN", "DEGREE", "GRID_ULPS", "uniform_step", "tail_bound", "t_limit",
           "ArcBasis", "arc_basis", "arc_coefficients", "arc_values",
           "arc_entries"]

#: Points per arc (odd; measured on the printer, see ``core.unit_sum``).
SPAN = 129
#: Degree ``P`` of the truncated series.
DEGREE = 18
#: Tolerance of :func:`uniform_step` in ulps of the grid's largest ``|w|``.
GRID_ULPS = 4
_TOL = 2.0 ** -54  # truncation against |f(z)|: a quarter of an ulp


def uniform_step(w: np.ndarray) -> float | None:
    """The step ``dw`` of a uniform increasing grid, ``None`` if ``w`` is not one.

    Parameters
    ----------
    w : ndarray of float, shape (n,)
        Frequencies [rad/sample].

    Returns
    -------
    float or None
        ``(w[-1] - w[0]) / (n - 1)`` when every ``w_i`` is within :data:`GRID_ULPS` ulps of
        ``w[0] + i dw`` (and ``dw > 0``), else ``None``.

    Examples
    --------
    >>> import numpy as np
    >>> uniform_step(np.linspace(0, np.pi, 5)) == np.pi / 4
    True
    >>> uniform_step(np.geomspace(1e-3, np.pi, 5)) is None
    True
    """
    w = np.asarray(w, dtype=float)
    if w.ndim != 1 or w.size < 3:
        return None
    step = (w[-1] - w[0]) / (w.size - 1)
    if not step > 0:
        return None
    ideal = np.arange(w.size, dtype=float)
    ideal *= step
    ideal += w[0]
    ideal -= w
    tol = GRID_ULPS * np.spacing(max(abs(w[0]), abs(w[-1])))
    return float(step) if np.abs(ideal).max() <= tol else None


def tail_bound(K: int, T: float, P: int = DEGREE) -> float:
    """Upper bound of ``sum_{k > P} binom(K+k-1, k) T^k`` (``inf`` where the bound fails).

    Parameters
    ----------
    K : int
        Multiplicity (1 for ``1/(z - lam)``, 2 for a product, ``K`` for ``(z - mu)^-K``).
    T : float
        ``|s|``, the ratio of the series, ``>= 0``.
    P : int
        Degree of the truncated series.

    Returns
    -------
    float

    Examples
    --------
    >>> t = tail_bound(1, 0.1, 16)        # geometric: 0.1^17 / 0.9 (and the rounding)
    >>> bool(0.1 ** 17 / 0.9 <= t < 0.1 ** 17 / 0.9 * (1 + 1e-11))
    True
    """
    q = T * (K + P + 1) / (P + 2)
    if q >= 1:
        return math.inf
    # enlarged by 2^-40 relative: more than the rounding of these few float operations
    return math.comb(K + P, P + 1) * T ** (P + 1) / (1 - q) * (1 + 2.0 ** -40)


@cache
def t_limit(K: int, P: int = DEGREE) -> float:
    """The largest ``T`` (to 1e-12, from below) with ``tail_bound(K, T, P) (1+T)^K <= 2^-54``.

    Parameters
    ----------
    K : int
    P : int

    Returns
    -------
    float

    Examples
    --------
    >>> bool(0.109 < t_limit(1, 16) < 0.1092)   # T^17 / (1 - T) (1 + T) = 2^-54
    True
    """
    lo, hi = 0.0, 1.0
    while hi - lo > 1e-12:
        mid = 0.5 * (lo + hi)
        if tail_bound(K, mid, P) * (1 + mid) ** K <= _TOL:
            lo = mid
        else:
            hi = mid
    return lo


class ArcBasis:
    """The offsets of one arc and the shared basis ``U[k, i] = (v_i / r)^k``.

    Parameters
    ----------
    step : float
        Grid step ``dw`` [rad/sample].
    span : int
        Points per arc (odd).
    degree : int
        ``P``.

    Attributes
    ----------
    v : ndarray of complex, shape (span,)
        ``e^{j theta_i} - 1``.
    r : float
        ``max_i |v_i|``.
    U : ndarray of complex, shape (degree + 1, span)

    Examples
    --------
    >>> b = ArcBasis(1e-3, 5, 4)
    >>> b.U.shape, bool(abs(b.r - 2 * np.sin(1e-3)) < 1e-18)
    ((5, 5), True)
    """

    def __init__(self, step: float, span: int = SPAN, degree: int = DEGREE):
        h = (span - 1) // 2
        theta = (np.arange(span) - h) * float(step)
        v = -2.0 * np.sin(theta / 2) ** 2 + 1j * np.sin(theta)
        self.span, self.degree, self.step = span, degree, float(step)
        self.v = v
        self.r = float(np.abs(v).max())
        u = v / self.r
        U = np.empty((degree + 1, span), dtype=complex)
        U[0] = 1.0
        for k in range(1, degree + 1):
            np.multiply(U[k - 1], u, out=U[k])
        self.U = U


@lru_cache(maxsize=8)
def arc_basis(step: float, span: int = SPAN, degree: int = DEGREE) -> ArcBasis:
    """:class:`ArcBasis`, cached by its arguments.

    Examples
    --------
    >>> arc_basis(1e-3) is arc_basis(1e-3)
    True
    """
    return ArcBasis(step, span, degree)


@lru_cache(maxsize=64)
def _binomials(K: int, P: int) -> np.ndarray:
    """``binom(k+i-1, i)`` for ``k = 1..K`` (rows), ``i = 0..P``."""
    return np.array([[math.comb(k + i - 1, i) for i in range(P + 1)] for k in range(1, K + 1)],
                    dtype=float)


@lru_cache(maxsize=64)
def _limits(K: int, P: int) -> np.ndarray:
    """``t_limit(K, d)`` for ``d = 0..P`` (increasing)."""
    return np.array([t_limit(K, d) for d in range(P + 1)])


def _degrees(K: int, P: int, T: np.ndarray) -> np.ndarray:
    """The lowest ``d`` with ``T <= t_limit(K, d)`` per entry, ``P + 1`` where none."""
    return np.searchsorted(_limits(K, P), T, side="left")


def arc_coefficients(up, z0: np.ndarray, r: float, P: int = DEGREE):
    """The series coefficients of the plan's entries on the arcs with centres ``z0``.

    Parameters
    ----------
    up : UnitPlan
        ``p q`` entries.
    z0 : ndarray of complex, shape (arcs,)
        Centres ``e^{j w_c}``.
    r : float
        ``max |v_i|`` of the arcs (:attr:`ArcBasis.r`).
    P : int
        Degree.

    Returns
    -------
    E : ndarray of complex, shape (p q, arcs, P + 1)
        ``E[e, c, k]``: entry ``e`` on arc ``c`` is ``sum_k E[e, c, k] u^k`` (a transposed
        view: unit stride along the arcs).
    degree : ndarray of int, shape (arcs,)
        Per arc, the lowest degree ``d <= P`` at which every function's ``T`` is within its
        :func:`t_limit` ``(K, d)`` (the terms after ``u^d`` may be dropped), or ``P + 1``:
        the arc is for the exact evaluation (its coefficients are not meaningful).

    Examples
    --------
    >>> import numpy as np
    >>> from mimoilc import StateSpaceModel
    >>> from mimoilc.core.unit_sum import unit_plan_of
    >>> up = unit_plan_of(StateSpaceModel.from_zpk([], [0.5], 0.5, 1.0))
    >>> E, degree = arc_coefficients(up, np.array([1j, 0.5 + 1e-3j]), 1e-3, 16)
    >>> bool(abs(E[0, 0, 0] - 0.5 / (1j - 0.5)) < 1e-16), degree.tolist()   # 1e-3 from 0.5
    (True, [5, 17])
    """
    nf, m1, npair = up.n_functions, up.lam.size, up.n_pairs
    na, pq = z0.size, up.W.shape[0]
    Ck = np.empty((nf + 1, na), dtype=complex)  # the coefficients of u^k, k = 0, 1, ...
    Ck[nf] = 1.0
    R = np.empty((nf, na), dtype=complex)  # per row, the ratio of u^k to u^(k-1) (no pairs)
    degree = np.zeros(na, dtype=int)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        if m1:
            F = Ck[:m1]
            np.subtract(z0, up.lam[:, None], out=F)
            np.reciprocal(F, out=F)
            T = np.abs(F)
            T *= r
            degree = np.maximum(degree, _degrees(1, P, T.max(axis=0)))
            S = R[:m1]
            np.multiply(F, z0, out=S)
            S *= -r
            if npair:
                Tp = np.maximum(T[:npair], T[npair:2 * npair]).max(axis=0)
                degree = np.maximum(degree, _degrees(2, P, Tp))
                Fb, Sb = F[npair:2 * npair].copy(), S[npair:2 * npair]
                np.multiply(F[:npair], Fb, out=Ck[m1:m1 + npair])
        row = m1 + npair
        # (z - mu)^-k = sum_i g^k binom(k+i-1, i) sig^i u^i: the rows g^k sig^i, the binomial
        # factors in the coefficients (Wk)
        Wk = np.repeat(up.W[None], P + 1, axis=0)
        for mu, K in up.powers:
            g = np.conj(z0) if mu == 0 else 1.0 / (z0 - mu)
            degree = np.maximum(degree, _degrees(K, P, r * np.abs(g)))
            G = Ck[row:row + K]  # g^k, k = 1..K
            G[0] = g
            for k in range(1, K):
                np.multiply(G[k - 1], g, out=G[k])
            sig = R[row]
            np.multiply(g, z0, out=sig)
            sig *= -r
            R[row + 1:row + K] = sig
            Wk[:, :, row:row + K] *= _binomials(K, P).T[:, None, :]
            row += K
    Ek = np.empty((P + 1, pq, na), dtype=complex)
    np.matmul(Wk[0], Ck, out=Ek[0])
    Ck = Ck[:nf]
    Wk = np.ascontiguousarray(Wk[:, :, :nf])
    a = m1 + npair
    for k in range(1, P + 1):
        if npair:  # (sum A_i u^i)(sum B_l u^l): c_k = A_k B_0 + s_b c_{k-1}
            Ck[:m1] *= R[:m1]
            Cp = Ck[m1:a]
            Cp *= Sb
            Cp += Ck[:npair] * Fb
            Ck[a:] *= R[a:]
        else:
            Ck *= R
        np.matmul(Wk[k], Ck, out=Ek[k])
    return Ek.transpose(1, 2, 0), degree  # a view: a copy costs more than the strides


def arc_values(E: np.ndarray, basis: ArcBasis, out: np.ndarray) -> np.ndarray:
    """The series ``E`` (:func:`arc_coefficients`, a slice of arcs) at the arcs' points.

    Parameters
    ----------
    E : ndarray of complex, shape (p q, arcs, d)
        The first ``d <= P + 1`` coefficients (a slice of arcs and degrees of
        :func:`arc_coefficients`' result; each ``E[e]`` with unit stride along one axis).
    basis : ArcBasis
    out : ndarray of complex, shape (p q, arcs * span), C-contiguous

    Returns
    -------
    ndarray
        ``out``: arc ``c``'s points are columns ``c span .. (c+1) span - 1``.

    Examples
    --------
    >>> import numpy as np
    >>> from mimoilc import StateSpaceModel
    >>> from mimoilc.core.unit_sum import unit_plan_of
    >>> up = unit_plan_of(StateSpaceModel.from_zpk([], [0.5], 0.5, 1.0))
    >>> b = arc_basis(1e-4, 5, 16)
    >>> E, degree = arc_coefficients(up, np.exp(1j * np.array([1.0])), b.r, 16)
    >>> out = arc_values(E, b, np.empty((1, 5), complex))
    >>> z = np.exp(1j * (1.0 + (np.arange(5) - 2) * 1e-4))
    >>> bool(np.abs(out[0] - 0.5 / (z - 0.5)).max() < 1e-15)
    True
    """
    pq, na, d = E.shape
    np.matmul(E, basis.U[:d], out=out.reshape(pq, na, basis.span))
    return out


def arc_entries(up, z0: np.ndarray, basis: ArcBasis, out: np.ndarray) -> np.ndarray:
    """:func:`arc_coefficients` and :func:`arc_values` in one call.

    Parameters
    ----------
    up : UnitPlan
    z0 : ndarray of complex, shape (arcs,)
    basis : ArcBasis
    out : ndarray of complex, shape (p q, arcs * span), C-contiguous

    Returns
    -------
    ndarray of bool, shape (arcs,)
        The arcs served by the series (``out`` is not meaningful on the others): degree
        at most ``basis.degree``.

    Examples
    --------
    >>> import numpy as np
    >>> from mimoilc import StateSpaceModel
    >>> from mimoilc.core.unit_sum import unit_plan_of
    >>> up = unit_plan_of(StateSpaceModel.from_zpk([], [0.5], 0.5, 1.0))
    >>> arc_entries(up, np.array([1j]), arc_basis(1e-4, 5, 16), np.empty((1, 5), complex))
    array([ True])
    """
    E, degree = arc_coefficients(up, z0, basis.r, basis.degree)
    arc_values(E, basis, out)
    return degree <= basis.degree
