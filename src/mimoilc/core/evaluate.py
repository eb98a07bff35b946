"""Transfer-matrix evaluation ``C (zI - A)^-1 B + D`` at many points, vectorised over the points.

:meth:`mimoilc.core.systems.StateSpaceModel.evaluate` (and so ``freqresp``) delegates here. Two
routes: with a well-conditioned eigenvector basis of ``A`` the modal form
``C V diag(1/(z - lambda)) V^-1 B`` (:func:`evaluate_modal`, ``O(n p q)`` per point); otherwise
(Jordan blocks such as delay chains, or eigenvector condition number above ``1e6``) a triangular
solve on the complex Schur form (:func:`evaluate_schur`, ``O(n^2 q)`` per point, backward stable).
"""

from __future__ import annotations

import numpy as np

__all__ = ["modal_form", "evaluate_modal", "evaluate_schur"]


def modal_form(A: np.ndarray, B: np.ndarray, C: np.ndarray):
    """``(lambda, C V, V^-1 B)`` if ``A`` has a well-conditioned eigenbasis, else ``None``."""
    try:
        lam, V = np.linalg.eig(A)
        if np.linalg.cond(V) > 1e6:
            return None
        return lam, C @ V, np.linalg.solve(V, B.astype(complex))
    except np.linalg.LinAlgError:
        return None


def evaluate_modal(lam: np.ndarray, CV: np.ndarray, VB: np.ndarray, D: np.ndarray,
                   z: np.ndarray) -> np.ndarray:
    """``D + C V diag(1/(z - lambda)) V^-1 B`` at the points ``z``, shape ``(n_z, p, q)``."""
    p, q = D.shape
    n = lam.size
    out = np.broadcast_to(D.astype(complex), (z.size, p, q)).copy()
    chunk = max(1, 4_000_000 // (n * (p * q + 1)))
    for s in range(0, z.size, chunk):
        r = 1.0 / (z[s:s + chunk, None] - lam[None, :])  # (nz, n)
        out[s:s + chunk] += np.einsum("pn,fn,nq->fpq", CV, r, VB, optimize=True)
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
    for s in range(0, z.size, chunk):
        zz = z[s:s + chunk]
        nz = zz.size
        # states x (inputs, points): the points contiguous, so the coupling to the later
        # states is one matrix-vector product per state
        X = np.empty((n, q, nz), dtype=complex)
        for i in range(n - 1, -1, -1):
            rhs = np.broadcast_to(Zb[i][:, None], (q, nz))
            if i < n - 1:
                rhs = rhs + (T[i, i + 1:] @ X[i + 1:].reshape(n - i - 1, q * nz)).reshape(q, nz)
            X[i] = rhs / (zz - T[i, i])[None, :]
        out[s:s + chunk] += (CZ @ X.reshape(n, q * nz)).reshape(p, q, nz).transpose(2, 0, 1)
    return out
