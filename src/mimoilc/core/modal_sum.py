"""The sum of scalar terms of a (block-)modal form, evaluated at many points (E3-E8 sweeps).

:mod:`mimoilc.core.evaluate` writes ``C (zI - A)^-1 B`` as ``sum_k W_k phi_k(z)`` with scalar
functions ``phi_k`` (first-order terms ``1/(z - lambda)``, products of two of them, powers
``(z - mu)^-k``) and constant coefficient rows ``W_k`` (``p q`` entries). This module compiles
that form once into a :class:`SumPlan` and evaluates it chunk by chunk, laid out so that every
elementwise operation runs over a contiguous row of points:

* ``Phi`` is ``(n_functions, chunk)``: one contiguous row per function, so ``z - lambda`` and
  its reciprocal are one vectorised complex operation over all simple modes;
* powers are recurrences (one complex product per power, no reciprocal), and on the unit
  circle ``1 / z = conj(z)``;
* terms with a real pole (or a power at a real ``mu``) and an exactly real coefficient row go
  into a real matrix product on the (re, im) pairs of their values (half the flops of a
  complex one). Coefficients that are real only in exact arithmetic are *not* rounded to
  their real part: in an ill-conditioned block-modal form the rounding errors of the terms
  cancel in the sum, and dropping a part of them costs digits;
* terms whose coefficient row is exactly zero are dropped.

The result is ``(p q, n_z)``: one contiguous row per entry, what the loop products of the
criteria (:func:`mimoilc.core.linalg.loop_sigma_max`) consume without transposing.
Tests: ``tests/core/test_modal_sum.py`` (against one dense solve per point).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mimoilc.core.threads import one_blas_thread

__all__ = ["SumPlan", "sum_plan", "evaluate_sum", "evaluate_schur", "unit_points"]


@dataclass
class SumPlan:
    """A compiled :class:`~mimoilc.core.evaluate.ModalForm` (see the module docstring).

    Examples
    --------
    >>> import numpy as np
    >>> from mimoilc.core.evaluate import ModalForm
    >>> form = ModalForm(np.array([0.5, 0.2j, -0.2j]), np.zeros((0, 2), int), [],
    ...                  np.array([[1.0 + 0j], [1.0j], [-1.0j]]))
    >>> plan = sum_plan(form)   # the real pole with a real coefficient: the real product
    >>> plan.lam_r.tolist(), plan.lam_c.size, plan.n_functions
    ([0.5], 2, 3)

    Attributes
    ----------
    lam_c : ndarray of complex, shape (k1,)
        Simple modes with complex coefficients; the first ``2 n_pairs`` are the two factors
        of the products (``lam_c[i]`` and ``lam_c[n_pairs + i]``).
    n_pairs : int
        Products ``1 / ((z - a)(z - b))`` (2x2 blocks of the block-modal form).
    powers_c, powers_r : list of (complex, int)
        ``(mu, K)``: the functions ``(z - mu)^-k``, ``k = 1..K``, with complex / real
        coefficients.
    lam_r : ndarray of float, shape (k2,)
        Simple real modes with exactly real coefficients.
    Wc : ndarray of complex, shape (p q, kc)
        Coefficients of the complex block ``[lam_c, products, powers_c]``.
    Wr : ndarray of float, shape (p q, kr)
        Coefficients of the real block ``[lam_r, powers_r]``.
    """

    lam_c: np.ndarray
    n_pairs: int
    powers_c: list
    lam_r: np.ndarray
    powers_r: list
    Wc: np.ndarray
    Wr: np.ndarray

    @property
    def n_functions(self) -> int:
        """Scalar functions evaluated per point."""
        return self.Wc.shape[1] + self.Wr.shape[1]


def _real_term(lam: complex, W: np.ndarray) -> bool:
    """A real pole with an exactly real coefficient: the real matrix product."""
    return lam.imag == 0.0 and not np.any(W.imag)


def sum_plan(form, skip_powers=frozenset()) -> SumPlan:
    """Compile a modal form (``lam, pairs, powers, W``) into a :class:`SumPlan`.

    Products keep their factors as the first ``2 n_pairs`` complex modes; terms whose
    coefficient row is exactly zero are left out (trailing zero powers too).

    Parameters
    ----------
    form : ModalForm
        From :func:`mimoilc.core.evaluate.modal_form`.
    skip_powers : set of int
        Indices into ``form.powers`` to leave out.

    Returns
    -------
    SumPlan

    Examples
    --------
    >>> import numpy as np
    >>> from mimoilc.core.evaluate import ModalForm
    >>> form = ModalForm(np.array([0.5]), np.zeros((0, 2), int), [(0j, 3)],
    ...                  np.array([[2.0], [1.0], [0.0], [0.0]]))   # 2/(z-0.5) + 1/z
    >>> sum_plan(form).powers_r   # the zero powers z^-2, z^-3 are not evaluated
    [(0j, 1)]
    """
    lam = np.asarray(form.lam, dtype=complex)
    W = np.asarray(form.W, dtype=complex)
    n1 = lam.size
    pairs = np.asarray(form.pairs, dtype=int).reshape(-1, 2)
    pq = W.shape[1]
    nonzero = np.any(W != 0, axis=1)
    if pairs.size and np.unique(pairs.ravel()).size != pairs.size:
        raise ValueError("a mode in two products")  # not produced by modal_form
    keep = np.flatnonzero(nonzero[n1:n1 + len(pairs)])  # products with a nonzero coefficient
    pair_rows = n1 + keep
    first, second = pairs[keep, 0], pairs[keep, 1]
    factors = set(first.tolist()) | set(second.tolist())
    others = [i for i in range(n1) if i not in factors and nonzero[i]]
    real_simple = [i for i in others if _real_term(lam[i], W[i:i + 1])]
    cplx_simple = [i for i in others if not _real_term(lam[i], W[i:i + 1])]
    order_c = list(first) + list(second) + cplx_simple
    cols_c = [W[order_c], W[pair_rows]]
    cols_r = [W[real_simple].real]
    powers_c, powers_r = [], []
    k = n1 + form.pairs.reshape(-1, 2).shape[0]
    for j, (mu, K) in enumerate(form.powers):
        M = W[k:k + K]
        k += K
        if j in skip_powers:
            continue
        used = np.flatnonzero(np.any(M != 0, axis=1))
        if not used.size:
            continue
        K = int(used[-1]) + 1  # trailing zero powers are not evaluated
        if _real_term(complex(mu), M[:K]):
            powers_r.append((complex(mu), K))
            cols_r.append(M[:K].real)
        else:
            powers_c.append((complex(mu), K))
            cols_c.append(M[:K])
    Wc = np.concatenate(cols_c, axis=0).T.copy() if cols_c else np.zeros((pq, 0), complex)
    Wr = np.concatenate(cols_r, axis=0).T.copy() if cols_r else np.zeros((pq, 0))
    return SumPlan(lam[order_c], len(first), powers_c, lam[real_simple].real, powers_r,
                   np.ascontiguousarray(Wc, dtype=complex), np.ascontiguousarray(Wr, dtype=float))


def _powers(Phi: np.ndarray, k: int, zz: np.ndarray, zc: np.ndarray | None, mu: complex,
            K: int) -> None:
    """Rows ``k .. k+K-1`` of ``Phi``: ``(z - mu)^-j``, ``j = 1..K`` (``zc = conj(z)`` on the
    unit circle, used for ``mu = 0``)."""
    row = Phi[k]
    if mu == 0 and zc is not None:
        row[:] = zc
    else:
        np.subtract(zz, mu, out=row)
        np.reciprocal(row, out=row)
    for j in range(1, K):
        np.multiply(Phi[k + j - 1], row, out=Phi[k + j])


def evaluate_sum(plan: SumPlan, d: np.ndarray, z: np.ndarray, unit: bool = False,
                 chunk: int | None = None) -> np.ndarray:
    """``d + sum_k W_k phi_k(z)`` for every point, shape ``(p q, n_z)`` (complex).

    Parameters
    ----------
    plan : SumPlan
    d : ndarray, shape (p q,)
        The constant term (``D`` flattened row by row).
    z : ndarray of complex, shape (n_z,)
    unit : bool
        True when every ``|z| = 1`` (a frequency response): ``1/z = conj(z)``.
    chunk : int, optional
        Points per chunk (default: ``Phi`` about 0.5 MB, in cache).

    Returns
    -------
    ndarray of complex, shape (p q, n_z)

    Examples
    --------
    >>> import numpy as np
    >>> from mimoilc.core.evaluate import ModalForm
    >>> form = ModalForm(np.array([0.5]), np.zeros((0, 2), int), [(0j, 1)],
    ...                  np.array([[2.0], [1.0]]))                  # 2/(z-0.5) + 1/z
    >>> z = np.exp(1j * np.array([0.0, 1.0]))
    >>> H = evaluate_sum(sum_plan(form), np.array([3.0]), z, unit=True)
    >>> bool(np.allclose(H[0], 3 + 2 / (z - 0.5) + 1 / z))
    True
    """
    z = np.ascontiguousarray(z, dtype=complex).ravel()
    pq = d.size
    kc, kr = plan.Wc.shape[1], plan.Wr.shape[1]
    nf = kc + kr
    out = np.empty((pq, z.size), dtype=complex)
    out[:] = np.asarray(d, dtype=complex).reshape(pq, 1)
    if nf == 0 or z.size == 0:
        return out
    if chunk is None:
        chunk = max(256, min(4096, 2**15 // nf))
    n1c, npair, n1r = plan.lam_c.size, plan.n_pairs, plan.lam_r.size
    Phi = np.empty((nf, min(chunk, z.size)), dtype=complex)
    tmp_c = np.empty((pq, Phi.shape[1]), dtype=complex)
    tmp_r = np.empty((pq, 2 * Phi.shape[1]))
    lam_c = plan.lam_c[:, None]
    lam_r = plan.lam_r[:, None].astype(complex)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        for s in range(0, z.size, chunk):
            zz = z[s:s + chunk]
            m = zz.size
            P = Phi[:, :m] if m == Phi.shape[1] else np.empty((nf, m), dtype=complex)
            zc = np.conj(zz) if unit else None
            if n1c:
                np.subtract(zz, lam_c, out=P[:n1c])
                np.reciprocal(P[:n1c], out=P[:n1c])
            k = n1c
            if npair:
                np.multiply(P[:npair], P[npair:2 * npair], out=P[k:k + npair])
                k += npair
            for mu, K in plan.powers_c:
                _powers(P, k, zz, zc, mu, K)
                k += K
            if n1r:
                np.subtract(zz, lam_r, out=P[k:k + n1r])
                np.reciprocal(P[k:k + n1r], out=P[k:k + n1r])
                k += n1r
            for mu, K in plan.powers_r:
                _powers(P, k, zz, zc, mu, K)
                k += K
            o = out[:, s:s + m]
            if kc:
                tc = tmp_c[:, :m] if m == tmp_c.shape[1] else np.empty((pq, m), complex)
                np.matmul(plan.Wc, P[:kc], out=tc)
                o += tc
            if kr:
                # real coefficients times complex functions: one real product on the
                # (re, im) pairs of the rows
                tr = tmp_r[:, :2 * m] if m == Phi.shape[1] else np.empty((pq, 2 * m))
                np.matmul(plan.Wr, P[kc:].view(float), out=tr)
                o += tr.view(complex)
    return out


def _clusters(d: np.ndarray, tol: float) -> list[np.ndarray]:
    """Indices of ``d`` grouped into clusters (single linkage: within ``tol`` relative to
    ``max(1, |d|)``; :data:`mimoilc.core.evaluate.CLUSTER_TOL`)."""
    n = d.size
    parent = np.arange(n)

    def find(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    scale = np.maximum(1.0, np.abs(d))
    close = np.abs(d[:, None] - d[None, :]) <= tol * np.maximum(scale[:, None],
                                                                         scale[None, :])
    for i, j in zip(*np.nonzero(np.triu(close, 1))):
        ri, rj = find(i), find(j)
        if ri != rj:
            parent[max(ri, rj)] = min(ri, rj)
    roots = np.array([find(i) for i in range(n)])
    return [np.flatnonzero(roots == r) for r in dict.fromkeys(roots)]


def _power_series(N: np.ndarray, B: np.ndarray, C: np.ndarray, tol: float = 1e-16):
    """Coefficients ``C N^k B`` (flattened) of ``C ((z - mu) I - N)^-1 B = sum_k C N^k B
    (z - mu)^-(k+1)``, truncated where the tail is below ``tol`` of their sum for
    ``|z - mu| >= 1``; ``None`` if that needs more than ``4 n + 16`` terms.

    Exact (finite) when ``N`` is strictly upper triangular. Otherwise the tail is bounded by
    writing ``k = m K + r``: ``||C N^k B|| <= ||C N^r|| delta^m ||B||`` with
    ``delta = ||N^K||_2 < 1``, so the tail after ``K`` terms is at most
    ``delta / (1 - delta) ||B|| sum_(r < K) ||C N^r||``.
    """
    n = N.shape[0]
    exact = not np.any(np.tril(N))
    Ms, P, CP = [], B, C
    total, c_sum, NK = 0.0, 0.0, np.eye(n, dtype=complex)
    bnorm = np.linalg.norm(B, 2)
    while len(Ms) < 4 * n + 16:
        if exact and not np.any(P != 0):
            return Ms
        M = C @ P
        Ms.append(M.ravel())
        total += np.linalg.norm(M, 2)
        c_sum += np.linalg.norm(CP, 2)
        P = N @ P
        CP = CP @ N
        NK = NK @ N
        if not exact:
            delta = np.linalg.norm(NK, 2)
            if delta < 0.5 and delta / (1 - delta) * bnorm * c_sum <= tol * total:
                return Ms
    return Ms if exact else None


#: One BLAS thread for the tall-skinny products (a threaded ``zgemm`` of this shape is slower,
#: more so on a loaded machine): the shared limiter, under its old name (evaluate imports it).
_one_blas_thread = one_blas_thread


def unit_points(w: np.ndarray) -> np.ndarray:
    """``e^{jw}`` as ``cos w + j sin w``, shape ``(n,)``.

    The same numbers as ``numpy.exp(1j w)`` to rounding, several times faster.

    Parameters
    ----------
    w : array_like, shape (n,)
        Frequencies [rad/sample].

    Returns
    -------
    ndarray of complex, shape (n,)

    Examples
    --------
    >>> import numpy as np
    >>> w = np.array([0.0, 0.5, np.pi])
    >>> bool(np.allclose(unit_points(w), np.exp(1j * w), rtol=0, atol=1e-15))
    True
    """
    w = np.asarray(w, dtype=float).ravel()
    z = np.empty(w.size, dtype=complex)
    np.cos(w, out=z.real)
    np.sin(w, out=z.imag)
    return z


def evaluate_schur(T: np.ndarray, Zb: np.ndarray, CZ: np.ndarray, D: np.ndarray,
                   z: np.ndarray) -> np.ndarray:
    """``D + C Z (zI - T)^-1 Z^H B`` by a triangular solve per point, shape ``(n_z, p, q)``.

    Parameters
    ----------
    T, Zb, CZ : ndarray of complex, shapes (n, n), (n, q), (p, n)
        The complex Schur form ``A = Z T Z^H`` with ``Zb = Z^H B`` and ``CZ = C Z``
        (:func:`mimoilc.core.simulate.schur_form`).
    D : ndarray, shape (p, q)
    z : ndarray of complex, shape (n_z,)
        Evaluation points (``e^{jw}`` on the unit circle for a frequency response).

    Returns
    -------
    ndarray of complex, shape (n_z, p, q)

    Examples
    --------
    Against ``C (zI - A)^-1 B + D`` solved directly:

    >>> import numpy as np
    >>> A = np.array([[0.5, 0.1], [0.0, 0.2]])
    >>> B, C, D = np.array([[1.0], [0.5]]), np.array([[1.0, 0.0]]), np.zeros((1, 1))
    >>> from mimoilc.core.simulate import schur_form
    >>> z = np.exp(1j * np.array([0.0, 0.5]))
    >>> H = evaluate_schur(*schur_form(A, B, C), D, z)
    >>> ref = [C @ np.linalg.solve(zk * np.eye(2) - A, B) + D for zk in z]
    >>> H.shape, bool(np.allclose(H, ref))
    ((2, 1, 1), True)
    """
    p, q = D.shape
    n = T.shape[0]
    out = np.broadcast_to(D.astype(complex), (z.size, p, q)).copy()
    chunk = max(1, 2_000_000 // (n * q))
    with _one_blas_thread():  # n small products per chunk: thread wake-ups would dominate
        for s in range(0, z.size, chunk):
            zz = z[s:s + chunk]
            nz = zz.size
            # states x (inputs, points): the points contiguous, so the coupling to the later
            # states is one matrix-vector product per state
            X = np.empty((n, q, nz), dtype=complex)
            for i in range(n - 1, -1, -1):
                rhs = np.broadcast_to(Zb[i][:, None], (q, nz))
                if i < n - 1:
                    rhs = rhs + (T[i, i + 1:] @ X[i + 1:].reshape(n - i - 1, q * nz)
                                 ).reshape(q, nz)
                X[i] = rhs / (zz - T[i, i])[None, :]
            out[s:s + chunk] += (CZ @ X.reshape(n, q * nz)).reshape(p, q, nz).transpose(2, 0, 1)
    return out
