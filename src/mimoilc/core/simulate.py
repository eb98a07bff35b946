"""Exact simulation of a discrete-time state-space model by its complex Schur form.

:meth:`mimoilc.core.systems.StateSpaceModel.simulate` delegates here. With ``A = Z T Z^H``
(``T`` upper triangular), the states ``x~ = Z^H x`` obey a triangular recursion solved state by
state from the last, each as a first-order filter (``scipy.signal.lfilter``): ``n`` filter calls
plus ``O(n^2 N)`` vector operations, no Python loop over samples; Jordan blocks (repeated poles,
e.g. delay chains) are handled exactly.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
import scipy.signal

__all__ = ["SIM_BLOCK", "schur_form", "simulate_schur"]

#: States per block in :func:`simulate_schur` (coupling between blocks: one product).
SIM_BLOCK = 16


def schur_form(A: np.ndarray, B: np.ndarray, C: np.ndarray):
    """Complex Schur form ``A = Z T Z^H``; returns ``(T, Z^H B, C Z)``.

    Parameters
    ----------
    A, B, C : ndarray, shapes (n, n), (n, q), (p, n)
        Real state-space matrices, ``n >= 1``.

    Returns
    -------
    T : ndarray of complex, shape (n, n)
        Upper triangular, the eigenvalues of ``A`` on its diagonal.
    Zb : ndarray of complex, shape (n, q)
        ``Z^H B``.
    CZ : ndarray of complex, shape (p, n)
        ``C Z``.

    Examples
    --------
    >>> import numpy as np
    >>> A = np.array([[0.5, 0.1], [0.0, 0.2]])
    >>> B, C, D = np.array([[1.0], [0.5]]), np.array([[1.0, 0.0]]), np.zeros((1, 1))
    >>> T, Zb, CZ = schur_form(A, B, C)
    >>> sorted(np.diag(T).real.round(6).tolist()), bool(np.allclose(np.triu(T), T))
    ([0.2, 0.5], True)
    """
    T, Z = scipy.linalg.schur(A.astype(complex), output="complex")
    return T, Z.conj().T @ B, C @ Z


def simulate_schur(T: np.ndarray, Zb: np.ndarray, CZ: np.ndarray, D: np.ndarray,
                   u: np.ndarray) -> np.ndarray:
    """Response ``y`` (shape ``(N, p)``) to ``u`` (shape ``(N, q)``) from zero initial state.

    ``(T, Zb, CZ)`` is the output of :func:`schur_form`; ``n = T.shape[0] >= 1``.

    Parameters
    ----------
    T, Zb, CZ : ndarray of complex, shapes (n, n), (n, q), (p, n)
        From :func:`schur_form`.
    D : ndarray, shape (p, q)
        Feedthrough.
    u : ndarray, shape (N, q)
        Input samples.

    Returns
    -------
    ndarray, shape (N, p)
        The real output ``y``.

    Examples
    --------
    The impulse response ``D, C B, C A B, ...``:

    >>> import numpy as np
    >>> A = np.array([[0.5, 0.1], [0.0, 0.2]])
    >>> B, C, D = np.array([[1.0], [0.5]]), np.array([[1.0, 0.0]]), np.zeros((1, 1))
    >>> u = np.zeros((4, 1))
    >>> u[0] = 1.0
    >>> simulate_schur(*schur_form(A, B, C), D, u).ravel().round(6).tolist()
    [0.0, 1.0, 0.55, 0.285]
    """
    y = u @ D.T
    n = T.shape[0]
    V = np.einsum("nq,kq->nk", Zb, u)  # (n, N): input to each Schur state, rows contiguous
    X = np.empty_like(V)
    # states in blocks of SIM_BLOCK from the last: the coupling to all later blocks is one
    # matrix product per block; inside a block, state by state (einsum, not BLAS: a threaded
    # gemv of this size is dominated by thread wake-up)
    for hi in range(n, 0, -SIM_BLOCK):
        lo = max(0, hi - SIM_BLOCK)
        if hi < n:
            V[lo:hi] += T[lo:hi, hi:] @ X[hi:]
        for i in range(hi - 1, lo - 1, -1):
            v = V[i]
            if i < hi - 1:
                v = v + np.einsum("k,kn->n", T[i, i + 1:hi], X[i + 1:hi])
            X[i] = scipy.signal.lfilter([0.0, 1.0], [1.0, -T[i, i]], v)
    y += np.einsum("pn,nk->kp", CZ, X).real
    return y
