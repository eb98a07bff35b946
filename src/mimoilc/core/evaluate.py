"""Transfer-matrix evaluation ``C (zI - A)^-1 B + D`` at many points, vectorised over the points.

:meth:`mimoilc.core.systems.StateSpaceModel.evaluate` (and so ``freqresp``) delegates here.
Three routes, tried in this order when a model is first evaluated (the form is cached):

1. **Modal**: a well-conditioned eigenvector basis of ``A`` (condition number at most
   :data:`MAX_BASIS_COND`) gives ``C V diag(1/(z - lambda)) V^-1 B``, a sum of first-order
   terms.
2. **Block-modal**: otherwise ``A`` is balanced (exact power-of-two scaling), brought to complex
   Schur form, its eigenvalues are grouped into clusters (equal or within a relative
   :data:`CLUSTER_TOL`), the clusters are made contiguous (LAPACK ``ztrexc``, which moves
   diagonal entries exactly) and decoupled by triangular Sylvester equations (``ztrsyl``). The
   accumulated transformation must again have condition number at most
   :data:`MAX_BASIS_COND`. Each block then has a closed form: a first-order term (one
   eigenvalue); ``r_a, r_b, t r_a r_b`` for a 2x2 block ``[[a, t], [0, b]]``; and for a cluster
   of *exactly* equal eigenvalues ``mu`` (a Jordan structure, e.g. a delay chain at 0) the
   finite sum ``sum_k C N^k B / (z - mu)^(k+1)`` with ``N`` strictly upper triangular
   (nilpotent in floating point: its powers vanish exactly). Larger clusters with unequal
   eigenvalues are solved per point (triangular, size of the cluster).
3. **Schur**: if the guard refuses both, a triangular solve on the complex Schur form
   (:func:`evaluate_schur`, ``O(n^2 q)`` per point, backward stable).

Routes 1 and 2 evaluate as one matrix product ``R(z) W`` per chunk of points, ``R`` holding the
scalar functions (``1/(z - lambda)``, products, powers) and ``W`` the ``p q`` coefficients, so
no temporary of size ``(n_z, n, ...)`` beyond ``R`` is formed. Tests compare every route with a
dense solve per point (``tests/core/test_evaluate_fast.py``).
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
import threadpoolctl
from scipy.linalg import lapack

__all__ = ["MAX_BASIS_COND", "MAX_CHECKED_COND", "CHECK_RTOL", "CLUSTER_TOL", "NEAR_ZERO", "ModalForm", "modal_form", "evaluate_modal",
           "evaluate_schur"]

#: Largest condition number of the (block-)eigenvector basis the modal routes accept.
MAX_BASIS_COND = 1e6

#: Block-modal forms with a basis condition between :data:`MAX_BASIS_COND` and this are used
#: only after an a posteriori check against the Schur route (:data:`CHECK_RTOL`).
MAX_CHECKED_COND = 1e12

#: Relative agreement with the Schur route that the a posteriori check demands.
CHECK_RTOL = 1e-6

#: Eigenvalues closer than this (relative to ``max(1, |lambda|)``) form one cluster.
CLUSTER_TOL = 1e-5

#: Eigenvalues within this radius join an exact zero cluster (a delay chain), evaluated as a
#: convergent series in ``1/z`` (valid on and outside the unit circle).
NEAR_ZERO = 0.02


@dataclass
class ModalForm:
    """Sum-of-terms form of a transfer matrix (see the module docstring).

    Attributes
    ----------
    lam : ndarray, shape (n1,)
        Simple poles: the columns ``1 / (z - lam_i)`` of ``R``.
    pairs : ndarray of int, shape (n2, 2)
        Indices ``(i, j)`` into ``lam``: columns ``1 / ((z - lam_i)(z - lam_j))``.
    powers : list of (complex, int)
        ``(mu, K)``: columns ``(z - mu)^-k``, ``k = 1..K``.
    W : ndarray, shape (n1 + n2 + sum K, p q)
        Coefficients of the columns, in the order above.
    solves : list of (T, B, C)
        Blocks evaluated by a triangular solve per point.
    cond : float
        Condition number of the basis transformation (``1`` for unitary).

    Examples
    --------
    >>> import numpy as np
    >>> A, B = np.array([[0.5, 0.1], [0.0, 0.2]]), np.array([[1.0], [0.5]])
    >>> C, D = np.array([[1.0, 0.0]]), np.zeros((1, 1))
    >>> form = modal_form(A, B, C)
    >>> isinstance(form, ModalForm), sorted(form.lam.real.round(6).tolist())   # the poles of A
    (True, [0.2, 0.5])
    """

    lam: np.ndarray
    pairs: np.ndarray
    powers: list
    W: np.ndarray
    solves: list = field(default_factory=list)
    cond: float = 1.0

    def __iter__(self):
        """Unpacks to itself alone: ``evaluate_modal(*form, D, z)`` (the tuple-era call) works."""
        return iter((self,))

    @property
    def n_columns(self) -> int:
        """Columns of ``R`` (scalar functions evaluated per point)."""
        return self.W.shape[0]


_CONTROLLER = []


def _one_blas_thread():
    """One BLAS thread for the tall-skinny products (a threaded ``zgemm`` of this shape is
    slower, more so on a loaded machine); a no-op context if threadpoolctl fails."""
    try:
        if not _CONTROLLER:
            _CONTROLLER.append(threadpoolctl.ThreadpoolController())
        return _CONTROLLER[0].limit(limits=1, user_api="blas")
    except Exception:  # pragma: no cover - threadpoolctl cannot inspect the libraries
        return contextlib.nullcontext()


def _residues(CV: np.ndarray, VB: np.ndarray) -> np.ndarray:
    """Rank-one coefficient rows ``CV[:, i] VB[i, :]``, flattened to ``(n, p q)``."""
    return (CV.T[:, :, None] * VB[:, None, :]).reshape(CV.shape[1], -1)


def modal_form(A: np.ndarray, B: np.ndarray, C: np.ndarray) -> ModalForm | None:
    """The modal or block-modal form of ``(A, B, C)``, or ``None`` (use the Schur route).

    Parameters
    ----------
    A, B, C : ndarray, shapes (n, n), (n, q), (p, n)
        Real state-space matrices, ``n >= 1``.

    Returns
    -------
    ModalForm or None
        ``None`` when no basis with condition number at most :data:`MAX_BASIS_COND` was
        found.

    Examples
    --------
    >>> import numpy as np
    >>> A, B = np.array([[0.5, 0.1], [0.0, 0.2]]), np.array([[1.0], [0.5]])
    >>> C, D = np.array([[1.0, 0.0]]), np.zeros((1, 1))
    >>> modal_form(A, B, C).lam.shape   # two distinct poles: diagonal form
    (2,)
    """
    try:
        lam, V = np.linalg.eig(A)
        c = np.linalg.cond(V)
        if c <= MAX_BASIS_COND:
            CV = C @ V
            VB = np.linalg.solve(V, B.astype(complex))
            return ModalForm(lam, np.zeros((0, 2), dtype=int), [], _residues(CV, VB), [],
                             float(c))
    except np.linalg.LinAlgError:
        pass
    try:
        return _block_modal_form(A, B, C)
    except (np.linalg.LinAlgError, ValueError):
        return None


def _clusters(d: np.ndarray) -> list[np.ndarray]:
    """Indices of ``d`` grouped into clusters (single linkage within :data:`CLUSTER_TOL`)."""
    n = d.size
    parent = np.arange(n)

    def find(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    scale = np.maximum(1.0, np.abs(d))
    close = np.abs(d[:, None] - d[None, :]) <= CLUSTER_TOL * np.maximum(scale[:, None],
                                                                         scale[None, :])
    for i, j in zip(*np.nonzero(np.triu(close, 1))):
        ri, rj = find(i), find(j)
        if ri != rj:
            parent[max(ri, rj)] = min(ri, rj)
    roots = np.array([find(i) for i in range(n)])
    return [np.flatnonzero(roots == r) for r in dict.fromkeys(roots)]


def _block_modal_form(A: np.ndarray, B: np.ndarray, C: np.ndarray) -> ModalForm | None:
    n = A.shape[0]
    # with permute=False scipy casts LAPACK's unused permutation output to int, which can warn
    # "invalid value encountered in cast"; only the scaling is used here
    with np.errstate(invalid="ignore"):
        Ab, (s, _) = scipy.linalg.matrix_balance(A, permute=False, scale=True, separate=True)
    T, Z = scipy.linalg.schur(Ab.astype(complex), output="complex")
    groups = _clusters(np.diag(T))
    # eigenvalues near an exact zero cluster (a delay chain) join it: decoupling them from a
    # long nilpotent chain is ill-conditioned (its resolvent at lambda grows as lambda^-m)
    zero = [k for k, g in enumerate(groups) if g.size > 1 and np.all(np.diag(T)[g] == 0)]
    if zero:
        near = [k for k, g in enumerate(groups)
                if k != zero[0] and np.abs(np.diag(T)[g]).max() <= NEAR_ZERO]
        if near:
            merged = np.concatenate([groups[zero[0]]] + [groups[k] for k in near])
            groups = [g for k, g in enumerate(groups) if k not in near and k != zero[0]]
            groups.append(merged)
    order = np.concatenate(groups)
    cur = list(range(n))
    for j, lab in enumerate(order):  # make every cluster contiguous (exact diagonal moves)
        i = cur.index(lab)
        if i != j:
            T, Z, info = lapack.ztrexc(T, Z, i + 1, j + 1)
            if info != 0:
                return None
            cur.insert(j, cur.pop(i))
    Bt = Z.conj().T @ (B / s[:, None])
    Ct = (C * s[None, :]) @ Z
    S = np.eye(n, dtype=complex)
    bounds = np.cumsum([0] + [g.size for g in groups])
    for a, b in zip(bounds[:-2], bounds[1:-1]):  # decouple block [a, b) from [b, n)
        X, scale, info = lapack.ztrsyl(T[a:b, a:b], T[b:, b:], -T[a:b, b:], isgn=-1)
        if info < 0 or not scale > 0:
            return None
        X = X / scale
        if not np.all(np.isfinite(X)):
            return None
        Bt[a:b] -= X @ Bt[b:]
        Ct[:, b:] += Ct[:, a:b] @ X
        S[:, b:] += S[:, a:b] @ X
        T[a:b, b:] = 0.0
    cond = float(np.linalg.cond(S))
    if not cond <= MAX_CHECKED_COND:
        return None
    lam, res, pairs, pair_w, powers, pow_w, solves = [], [], [], [], [], [], []
    for a, b in zip(bounds[:-1], bounds[1:]):
        Tb, Bb, Cb = T[a:b, a:b], Bt[a:b], Ct[:, a:b]
        d = np.diag(Tb)
        m = b - a
        if m == 1 or (m == 2 and d[0] != d[1]):
            k = len(lam)
            lam.extend(d)
            res.extend(_residues(Cb, Bb))
            if m == 2:
                pairs.append((k, k + 1))
                pair_w.append(Tb[0, 1] * np.outer(Cb[:, 0], Bb[1]).ravel())
        elif np.all(d == d[0]) or (d[0] == 0 and np.abs(d).max() <= NEAR_ZERO):
            Ms = _power_series(Tb - d[0] * np.eye(m), Bb, Cb)
            if Ms is None:
                return None
            if Ms:
                powers.append((complex(d[0]), len(Ms)))
                pow_w.extend(Ms)
        else:
            solves.append((Tb.copy(), Bb.copy(), Cb.copy()))
    pq = B.shape[1] * C.shape[0]
    W = np.array(res + pair_w + pow_w, dtype=complex).reshape(-1, pq)
    form = ModalForm(np.array(lam, dtype=complex), np.array(pairs, dtype=int).reshape(-1, 2),
                     powers, W, solves, cond)
    if cond > MAX_BASIS_COND and not _agrees_with_schur(form, A, B, C):
        return None
    return form


def _agrees_with_schur(form: ModalForm, A: np.ndarray, B: np.ndarray, C: np.ndarray) -> bool:
    """A posteriori check of a form whose basis condition exceeds :data:`MAX_BASIS_COND`:
    on the unit circle (64 uniform points plus the angles of the poles, where the response
    peaks) it must agree with the backward-stable Schur route to :data:`CHECK_RTOL` of the
    largest response there."""
    lam = np.linalg.eigvals(A)
    w = np.unique(np.r_[np.linspace(0.0, np.pi, 64), np.abs(np.angle(lam))])
    z = np.exp(1j * w)
    T, Z = scipy.linalg.schur(A.astype(complex), output="complex")
    D0 = np.zeros((C.shape[0], B.shape[1]))
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        ref = evaluate_schur(T, Z.conj().T @ B, C @ Z, D0, z)
        got = evaluate_modal(form, D0, z)
    ok = np.all(np.isfinite(ref), axis=(1, 2))
    if not np.any(ok):
        return False
    scale = np.abs(ref[ok]).max()
    return bool(np.all(np.isfinite(got[ok]))
                and np.abs(got[ok] - ref[ok]).max() <= CHECK_RTOL * scale)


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


def evaluate_modal(form: ModalForm, D: np.ndarray, z: np.ndarray) -> np.ndarray:
    """``C (zI - A)^-1 B + D`` at the points ``z`` from a :class:`ModalForm`, ``(n_z, p, q)``.

    Parameters
    ----------
    form : ModalForm
        From :func:`modal_form`.
    D : ndarray, shape (p, q)
    z : ndarray of complex, shape (n_z,)

    Returns
    -------
    ndarray of complex, shape (n_z, p, q)

    Examples
    --------
    >>> import numpy as np
    >>> A, B = np.array([[0.5, 0.1], [0.0, 0.2]]), np.array([[1.0], [0.5]])
    >>> C, D = np.array([[1.0, 0.0]]), np.zeros((1, 1))
    >>> z = np.exp(1j * np.array([0.0, 0.5]))
    >>> H = evaluate_modal(modal_form(A, B, C), D, z)
    >>> ref = [C @ np.linalg.solve(zk * np.eye(2) - A, B) + D for zk in z]
    >>> H.shape, bool(np.allclose(H, ref))
    ((2, 1, 1), True)
    """
    p, q = D.shape
    z = np.asarray(z, dtype=complex).ravel()
    out = np.empty((z.size, p * q), dtype=complex)
    n1 = form.lam.size
    ncol = form.n_columns
    chunk = max(256, 2**18 // max(ncol, 1))
    # column-major: every scalar function of the points is one contiguous column
    R = np.empty((ncol, min(chunk, z.size)), dtype=complex).T
    d = D.astype(complex).ravel()
    with np.errstate(divide="ignore", invalid="ignore"), _one_blas_thread():
        for s in range(0, z.size, chunk):
            zz = z[s:s + chunk]
            r = R[:zz.size]
            np.subtract(zz[:, None], form.lam[None, :], out=r[:, :n1])
            np.reciprocal(r[:, :n1], out=r[:, :n1])
            k = n1
            for i, j in form.pairs:
                np.multiply(r[:, i], r[:, j], out=r[:, k])
                k += 1
            for mu, K in form.powers:
                np.subtract(zz, mu, out=r[:, k])
                np.reciprocal(r[:, k], out=r[:, k])
                for j in range(1, K):
                    np.multiply(r[:, k + j - 1], r[:, k], out=r[:, k + j])
                k += K
            if ncol:
                np.matmul(r, form.W, out=out[s:s + chunk])
                out[s:s + chunk] += d
            else:
                out[s:s + chunk] = d
    out = out.reshape(z.size, p, q)
    for Tb, Bb, Cb in form.solves:
        out += evaluate_schur(Tb, Bb, Cb, np.zeros((p, q)), z)
    return out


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
