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
    """Complex Schur form ``A = Z T Z^H``; returns ``(T, Z^H B, C Z)``."""
    T, Z = scipy.linalg.schur(A.astype(complex), output="complex")
    return T, Z.conj().T @ B, C @ Z


def simulate_schur(T: np.ndarray, Zb: np.ndarray, CZ: np.ndarray, D: np.ndarray,
                   u: np.ndarray) -> np.ndarray:
    """Response ``y`` (shape ``(N, p)``) to ``u`` (shape ``(N, q)``) from zero initial state.

    ``(T, Zb, CZ)`` is the output of :func:`schur_form`; ``n = T.shape[0] >= 1``.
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
