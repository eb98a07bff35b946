"""Irreducible right matrix fraction descriptions ``G = N_R D_R^-1`` (theory pages: MIMO ZPETC, step 1).

From a minimal realisation ``(A, B, C, D)``: ``(zI - A)^-1 B = E_R D_R^-1`` holds exactly when
``[D_R; E_R]`` lies in the right null space of the pencil ``[-B, zI - A]``; a *minimal
polynomial basis* of that null space (column degrees = the controllability indices) gives a
right-coprime, column-reduced ``D_R`` and ``N_R = C E_R + D D_R``. Two routes:

``method="toeplitz"`` (default)
    The controllability indices ``mu_1 >= ... >= mu_q`` are read off an orthogonal staircase
    reduction of ``(A, B)``. The null space of the block Toeplitz matrix ``T_k`` of the pencil
    (``T_k v = 0`` <=> ``v(z) = sum_j v_j z^j`` of degree ``<= k`` is a null vector) has the
    known dimension ``sum_i max(0, k - mu_i + 1)``; it is computed by an SVD, and at each
    degree ``k = mu_i`` the new basis vectors are taken orthogonal to the shifts ``z^l b(z)`` of
    the lower-degree ones (Beelen & Van Dooren's block-Toeplitz approach). Only orthogonal
    transformations and SVDs are used.
``method="tb03ad"``
    SLICOT TB03AD (``leri='R'``) through slycot, which computes a relatively prime right
    polynomial matrix representation from the staircase form.

Both are checked against ``G`` on the unit circle by :meth:`RightMFD.check`.

References
----------
T. Kailath, *Linear Systems*, Prentice-Hall, 1980, section 6.3 (minimal bases, MFDs).
T. Beelen and P. Van Dooren, "A pencil approach for embedding a polynomial matrix into a
unimodular matrix", SIAM J. Matrix Anal. Appl. 9(1), 1988.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg

from mimoilc.core.systems import StateSpaceModel, as_model
from mimoilc.errors import DesignError, ShapeError
from mimoilc.inversion.polymatrix import PolyMatrix

__all__ = ["RightMFD", "right_mfd", "controllability_indices"]


@dataclass(frozen=True, eq=False)
class RightMFD:
    """Right matrix fraction ``G(z) = N(z) D(z)^-1``.

    Attributes
    ----------
    N : PolyMatrix
        Numerator ``N_R``, shape ``(p, q)``.
    D : PolyMatrix
        Denominator ``D_R``, shape ``(q, q)``, column reduced.
    column_degrees : ndarray of int, shape (q,)
        Column degrees of ``D_R`` (the controllability indices of the minimal realisation).
    mcmillan_degree : int
        Order of the minimal realisation the MFD was built from.
    method : str
        ``"toeplitz"`` or ``"tb03ad"``.
    Ts : float
        Sampling time [s].

    Examples
    --------
    Two first-order channels with poles at 0.5: ``det D_R = (z - 0.5)^2``, and ``N D^-1``
    reproduces the model:

    >>> from mimoilc import StateSpaceModel
    >>> g = StateSpaceModel.from_zpk([], [0.5], 0.5, 1e-3)
    >>> sp = StateSpaceModel.from_blocks([[g, g.scaled(0.3)],
    ...                                   [StateSpaceModel.gain(0.0, 1e-3), g]])
    >>> mfd = right_mfd(sp)
    >>> mfd.column_degrees.tolist(), mfd.det_degree(), np.round(mfd.D.det(), 12).tolist()
    ([1, 1], 2, [0.25, -1.0, 1.0])
    >>> mfd.check(sp) < 1e-12
    True
    """

    N: PolyMatrix
    D: PolyMatrix
    column_degrees: np.ndarray
    mcmillan_degree: int
    method: str
    Ts: float

    def evaluate(self, z: Any) -> np.ndarray:
        """``N(z) D(z)^-1`` at the points ``z``, shape ``(n_z, p, q)``."""
        z = np.atleast_1d(np.asarray(z, dtype=complex))
        Nz = self.N.evaluate(z)
        Dz = self.D.evaluate(z)
        # X D = N  <=>  D^T X^T = N^T
        return np.swapaxes(np.linalg.solve(np.swapaxes(Dz, 1, 2), np.swapaxes(Nz, 1, 2)), 1, 2)

    def freqresp(self, w: Any) -> np.ndarray:
        """``N D^-1`` on the grid ``w`` [rad/sample], shape ``(n_freq, p, q)``."""
        return self.evaluate(np.exp(1j * np.atleast_1d(np.asarray(w, dtype=float))))

    def det_degree(self) -> int:
        """``deg det D_R`` (equal to the McMillan degree for an irreducible MFD)."""
        d = self.D.det()
        scale = np.max(np.abs(d)) if d.size else 0.0
        nz = np.flatnonzero(np.abs(d) > 1e-9 * scale)
        return int(nz[-1]) if nz.size else -1

    def check(self, model: StateSpaceModel, w: Any | None = None) -> float:
        """``max_w ||N D^-1 - G||_2 / max_w ||G||_2`` on the grid ``w`` (default 512 points)."""
        w = np.linspace(0, np.pi, 512) if w is None else np.asarray(w, dtype=float)
        G = model.freqresp(w)
        err = np.linalg.norm(self.freqresp(w) - G, ord=2, axis=(1, 2))
        scale = max(np.max(np.linalg.norm(G, ord=2, axis=(1, 2))), np.finfo(float).tiny)
        return float(np.max(err) / scale)


def controllability_indices(A: np.ndarray, B: np.ndarray, tol: float | None = None) -> np.ndarray:
    """Controllability indices of ``(A, B)`` by an orthogonal staircase reduction.

    Parameters
    ----------
    A : ndarray, shape (n, n)
    B : ndarray, shape (n, q)
    tol : float, optional
        Relative rank tolerance (default ``n * eps``... ``1e3 * eps`` times the norms).

    Returns
    -------
    ndarray of int, shape (q,)
        ``mu_1 >= mu_2 >= ... >= mu_q`` (zeros for dependent inputs). Their sum is the
        dimension of the controllable subspace.

    Examples
    --------
    The first input reaches two modes, the second one:

    >>> A = np.diag([0.5, 0.4, 0.3])
    >>> B = np.array([[1.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    >>> controllability_indices(A, B).tolist()
    [2, 1]
    """
    n, q = B.shape
    scale = max(np.linalg.norm(A, 2), np.linalg.norm(B, 2), 1.0)
    tol = (1e3 * np.finfo(float).eps if tol is None else tol) * scale * max(n, 1)
    ranks = []
    Ar, Br = A.copy(), B.copy()
    while Ar.shape[0] > 0 and Br.size:
        Us, s, _ = np.linalg.svd(Br, full_matrices=True)
        r = int(np.sum(s > tol))
        if r == 0:
            break
        ranks.append(r)
        At = Us.T @ Ar @ Us
        Br = At[r:, :r]
        Ar = At[r:, r:]
    mu = np.zeros(q, dtype=int)
    for r in ranks:
        mu[:r] += 1
    return mu


def _toeplitz(A: np.ndarray, B: np.ndarray, k: int) -> np.ndarray:
    """Block Toeplitz matrix ``T_k`` of the pencil ``[-B, -A] + z [0, I]``,
    shape ``(n (k+2), (q+n)(k+1))``."""
    n, q = B.shape
    m = q + n
    M0 = np.hstack([-B, -A])
    M1 = np.hstack([np.zeros((n, q)), np.eye(n)])
    T = np.zeros((n * (k + 2), m * (k + 1)))
    for j in range(k + 1):
        T[n * j: n * (j + 1), m * j: m * (j + 1)] = M0
        T[n * (j + 1): n * (j + 2), m * j: m * (j + 1)] = M1
    return T


def _null_basis_toeplitz(A: np.ndarray, B: np.ndarray, mu: np.ndarray) -> list[np.ndarray]:
    """Minimal polynomial basis of the right null space of ``[-B, zI - A]``.

    Returns a list of coefficient arrays ``b_i`` shaped ``(mu_i + 1, q + n)`` (ascending).
    """
    n, q = B.shape
    m = q + n
    basis: list[np.ndarray] = []
    for k in sorted(set(int(v) for v in mu if v > 0)):
        n_new = int(np.sum(mu == k))
        nu_k = int(sum(max(0, k - int(v) + 1) for v in mu if v > 0))
        T = _toeplitz(A, B, k)
        # left singular vectors of T^T (the same subspace as the right ones of T; LAPACK is
        # several times faster on the tall matrix)
        Ut, _, _ = np.linalg.svd(T.T, full_matrices=True)
        W = Ut[:, Ut.shape[1] - nu_k:]  # (m (k+1), nu_k): orthonormal null basis
        # shifts of the lower-degree basis vectors span the part of W already accounted for
        shifts = []
        for b in basis:
            d = b.shape[0] - 1
            for sft in range(k - d + 1):
                v = np.zeros((k + 1, m))
                v[sft: sft + d + 1] = b
                shifts.append(v.ravel())
        if shifts:
            Q, _ = np.linalg.qr(np.array(shifts).T)
            W = W - Q @ (Q.T @ W)
        Uw, sw, _ = np.linalg.svd(W, full_matrices=False)
        new = Uw[:, :n_new]
        for i in range(n_new):
            basis.append(new[:, i].reshape(k + 1, m))
    # inputs with mu_i = 0 (B rank deficient): constant null vectors [v; 0] with B v = 0
    n_zero = int(np.sum(mu == 0))
    if n_zero:
        _, _, Vt = np.linalg.svd(B)
        for v in Vt[q - n_zero:]:
            b = np.zeros((1, m))
            b[0, :q] = v
            basis.append(b)
    return basis


def _balancing(A: np.ndarray, B: np.ndarray, C: np.ndarray):
    """State transformation ``(T, T^-1)`` to balanced coordinates (square-root method) for a
    stable ``A``; identity when ``A`` is not stable or a Gramian is numerically singular.

    The MFD does not depend on the state coordinates (``N_R = C E_R + D D_R`` with
    ``E_R -> T^-1 E_R``), but the accuracy of the block-Toeplitz null vectors does: on lightly
    damped plants with poles near ``z = 1`` and small ``B, C`` (printer SP^) the unbalanced
    realisation loses about two more digits.
    """
    n = A.shape[0]
    eye = np.eye(n)
    try:
        if np.max(np.abs(np.linalg.eigvals(A))) >= 1.0 - 1e-9:
            return eye, eye
        Wc = scipy.linalg.solve_discrete_lyapunov(A, B @ B.T)
        Wo = scipy.linalg.solve_discrete_lyapunov(A.T, C.T @ C)
        ec, Vc = np.linalg.eigh((Wc + Wc.T) / 2)
        eo, Vo = np.linalg.eigh((Wo + Wo.T) / 2)
        if ec.min() <= 1e-13 * ec.max() or eo.min() <= 1e-13 * eo.max():
            return eye, eye
        Lc = Vc * np.sqrt(ec)
        Lo = Vo * np.sqrt(eo)
        U, s, Vt = np.linalg.svd(Lo.T @ Lc)
        T = Lc @ Vt.T / np.sqrt(s)
        Ti = (U / np.sqrt(s)).T @ Lo.T
        if not np.all(np.isfinite(T)) or np.linalg.norm(Ti @ T - eye) > 1e-8:
            return eye, eye
        return T, Ti
    except (np.linalg.LinAlgError, ValueError):
        return eye, eye


def _mfd_toeplitz(A, B, C, D, mu):
    n, q = B.shape
    # balanced state coordinates and a power-of-two input scaling ||B|| ~ ||A|| (exact undo:
    # a null vector [D'; E] of [-cB, zI - A] gives D_R = c D')
    T, Ti = _balancing(A, B, C)
    A, B, C = Ti @ A @ T, Ti @ B, C @ T
    nb = np.linalg.norm(B, 2)
    c_in = 2.0 ** np.round(np.log2(max(np.linalg.norm(A, 2), 1.0) / nb)) if nb > 0 else 1.0
    basis = _null_basis_toeplitz(A, c_in * B, mu)
    for b in basis:
        b[:, :q] *= c_in
    dmax = max(b.shape[0] for b in basis) - 1
    DE = np.zeros((dmax + 1, q + n, q))
    for j, b in enumerate(basis):
        DE[: b.shape[0], :, j] = b
        # (zI - A)^-1 B is strictly proper: the top coefficient of E_R column j is exactly 0
        DE[b.shape[0] - 1, q:, j] = 0.0
    Dc = DE[:, :q, :]
    Ec = DE[:, q:, :]
    Nc = np.einsum("pn,knq->kpq", C, Ec) + np.einsum("pr,krq->kpq", D, Dc)
    degs = np.array([b.shape[0] - 1 for b in basis], dtype=int)
    return PolyMatrix(Nc), PolyMatrix(Dc), degs


def _fortran_quiet(fn, *args):
    """``fn(*args)`` with file descriptor 1 redirected: LAPACK's XERBLA prints its "illegal
    value" lines there, which would corrupt the CLI's JSON. Returns ``(result, printed_text)``."""
    import os
    import sys
    import tempfile

    sys.stdout.flush()
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        saved = os.dup(1)
        try:
            os.dup2(tmp.fileno(), 1)
            out = fn(*args)
        finally:
            os.dup2(saved, 1)
            os.close(saved)
        tmp.seek(0)
        return out, tmp.read().decode(errors="replace")


def _mfd_tb03ad(A, B, C, D):
    from slycot import tb03ad

    n, q = B.shape
    p = C.shape[0]
    mx = max(p, q)
    Bw = np.zeros((n, mx))
    Bw[:, :q] = B
    Cw = np.zeros((mx, n))
    Cw[:p] = C
    Dw = np.zeros((mx, mx))
    Dw[:p, :q] = D
    out, printed = _fortran_quiet(tb03ad, n, q, p, A.copy(), Bw, Cw, Dw, "R")
    if "illegal value" in printed:  # LAPACK's XERBLA: the result cannot be trusted
        raise DesignError(f"TB03AD failed inside LAPACK ({printed.strip()})")
    nr, index, pcoeff, qcoeff = out[3], np.asarray(out[4], dtype=int), out[5], out[6]
    if nr != n:
        raise DesignError(f"TB03AD found order {nr} for a minimal realisation of order {n}")
    dmax = int(index.max()) if index.size else 0
    Dc = np.zeros((dmax + 1, q, q))
    Nc = np.zeros((dmax + 1, p, q))
    # pcoeff[i, j, k] is the coefficient of z^(index[j] - k) (column-wise, descending).
    for j in range(q):
        for k in range(int(index[j]) + 1):
            Dc[index[j] - k, :, j] = pcoeff[:q, j, k]
            Nc[index[j] - k, :, j] = qcoeff[:p, j, k]
    return PolyMatrix(Nc), PolyMatrix(Dc), index.copy()


def _normalise(N: PolyMatrix, Dm: PolyMatrix, degs: np.ndarray) -> tuple[PolyMatrix, PolyMatrix]:
    """Right-multiply by the constant ``W`` that makes the leading column coefficient matrix of
    ``D_R`` the identity, when all column degrees are equal (then the normalised MFD is unique,
    so both routes give the same fraction). Otherwise only scale each column to unit leading norm.
    """
    H = Dm.leading_column_matrix()
    if degs.size and np.all(degs == degs[0]):
        W = np.linalg.inv(H)
    else:
        W = np.diag(1.0 / np.linalg.norm(H, axis=0))
    Wp = PolyMatrix.constant(W)
    return N @ Wp, Dm @ Wp


def right_mfd(model: Any, *, method: str = "toeplitz", normalise: bool = True) -> RightMFD:
    """Irreducible right MFD ``G = N_R D_R^-1`` of a discrete-time model.

    Parameters
    ----------
    model : StateSpaceModel or anything :func:`mimoilc.systems.as_model` accepts
        The system ``G`` (``p x q``). A minimal realisation is computed first (TB01PD).
    method : {"toeplitz", "tb03ad"}
        Minimal polynomial basis of the null space of ``[-B, zI - A]`` by the block-Toeplitz
        SVD method, or SLICOT TB03AD.
    normalise : bool
        Right-multiply by the constant that makes the leading column matrix of ``D_R`` the
        identity when all column degrees are equal (else scale each column to unit leading
        norm).

    Returns
    -------
    RightMFD
        ``D_R`` column reduced with column degrees the controllability indices,
        ``deg det D_R`` = McMillan degree.

    Raises
    ------
    ShapeError
        Unknown ``method``.
    DesignError
        The computed fraction is not column reduced or does not have the McMillan degree.

    Examples
    --------
    >>> from mimoilc import StateSpaceModel
    >>> g = StateSpaceModel.from_zpk([], [0.5], 0.5, 1e-3)
    >>> sp = StateSpaceModel.from_blocks([[g, g.scaled(0.3)],
    ...                                   [StateSpaceModel.gain(0.0, 1e-3), g]])
    >>> mfd = right_mfd(sp)
    >>> mfd.mcmillan_degree, mfd.det_degree(), mfd.check(sp) < 1e-12
    (2, 2, True)

    An unknown method is refused:

    >>> from mimoilc.errors import MimoIlcError, ShapeError
    >>> try:
    ...     right_mfd(sp, method="lu")
    ... except ShapeError as exc:
    ...     print(isinstance(exc, MimoIlcError))
    True
    """
    sys = as_model(model).minimal()
    A, B, C, D = sys.A, sys.B, sys.C, sys.D
    n, q = B.shape
    if n == 0:
        return RightMFD(PolyMatrix(D[None]), PolyMatrix.identity(q), np.zeros(q, dtype=int), 0,
                        method, sys.Ts)
    if method == "toeplitz":
        mu = controllability_indices(A, B)
        if int(mu.sum()) != n:
            raise DesignError(
                f"staircase reduction found a controllable subspace of dimension {mu.sum()} for a "
                f"minimal realisation of order {n}"
            )
        N, Dm, degs = _mfd_toeplitz(A, B, C, D, mu)
    elif method == "tb03ad":
        N, Dm, degs = _mfd_tb03ad(A, B, C, D)
    else:
        raise ShapeError(f"unknown MFD method {method!r}; use 'toeplitz' or 'tb03ad'")
    if normalise:
        N, Dm = _normalise(N, Dm, np.asarray(degs, dtype=int))
    mfd = RightMFD(N, Dm, np.asarray(degs, dtype=int), n, method, sys.Ts)
    if not Dm.is_column_reduced(rtol=1e-12):
        raise DesignError(f"{method}: the denominator D_R is not column reduced")
    return mfd
