"""Products with finite block lower-triangular Toeplitz matrices by FFT (the finite-trial
operators of :mod:`mimoilc.analysis.trialmap`).

A causal system over ``N`` samples from zero state is the block lower-triangular Toeplitz matrix
of its Markov parameters ``h[0..N-1]`` (:mod:`mimoilc.analysis.lifted`). Its product with a
signal is the linear convolution ``y[k] = sum_{j <= k} h[k - j] x[j]`` truncated to ``N``
samples, computed *exactly* (up to the FFT's rounding, about ``eps log N`` relative to
``||h||_1 ||x||``) by a real FFT of length ``>= 2N - 1``: no wrap-around reaches the kept
samples. The transpose runs the transposed kernel on the time-reversed signal. Cost
``O(N log N)`` per product and ``O(N)`` memory for the kernel's spectrum.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from mimoilc.core.fftlen import next_fast_len
from mimoilc.core.recursions import first_order
from mimoilc.core.sections import sos_ss, tf2sos

__all__ = ["BlockToeplitz"]  # and the private helpers of mimoilc.analysis.trialmap


class BlockToeplitz:
    """Lower-triangular block Toeplitz ``H_N`` of Markov parameters ``h`` shaped ``(N, p, q)``.

    ``H_N @ x`` for ``x`` shaped ``(N, q, m)`` (``m`` columns) is :meth:`__call__`, ``H_N^T @ y``
    (``y`` shaped ``(N, p, m)``) is :meth:`transpose_apply`. The FFTs run along contiguous
    rows (time last internally).

    Parameters
    ----------
    h : ndarray, shape (N, p, q)
        Markov parameters ``h[k]`` (response at sample ``k`` to a unit impulse at 0).

    Examples
    --------
    >>> import numpy as np
    >>> T = BlockToeplitz(np.array([1.0, 0.5, 0.25])[:, None, None])
    >>> T(np.array([1.0, 1.0, 1.0])[:, None, None]).ravel().round(12).tolist()
    [1.0, 1.5, 1.75]
    """

    def __init__(self, h: np.ndarray) -> None:
        h = np.asarray(h, dtype=float)
        self.N = h.shape[0]
        self.nfft = next_fast_len(2 * self.N - 1)
        self.H = np.fft.rfft(np.ascontiguousarray(np.moveaxis(h, 0, -1)), n=self.nfft,
                             axis=-1)  # (p, q, F)
        self.HT = np.ascontiguousarray(np.swapaxes(self.H, 0, 1))

    def _conv(self, H, x):
        X = np.fft.rfft(np.ascontiguousarray(np.moveaxis(x, 0, -1)), n=self.nfft,
                        axis=-1)  # (q, m, F)
        Y = H[:, 0, None] * X[0]  # small q: q products of (p, m, F), no einsum
        for j in range(1, H.shape[1]):
            Y += H[:, j, None] * X[j]
        y = np.fft.irfft(Y, n=self.nfft, axis=-1)[..., : self.N]
        return np.moveaxis(y, -1, 0)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return self._conv(self.H, x)

    def transpose_apply(self, y: np.ndarray) -> np.ndarray:
        return self._conv(self.HT, y[::-1])[::-1]


def _schur_run(A, B, U, x0=None, keep_states=False):
    """States of ``x[k+1] = A x[k] + B u[k]`` for a batch of inputs.

    ``U`` is ``(N, n_in, m)`` (``m`` independent columns), ``x0`` ``(n, m)`` or ``None``. Returns
    ``(X, x_N)``: ``X`` the states ``x[0..N-1]``, shape ``(N, n, m)`` (real part; only when
    ``keep_states``, else ``None``) and ``x_N`` ``(n, m)``. Complex Schur form, one first-order
    filter per state (exact up to rounding, Jordan blocks included).
    """
    N, _, m = U.shape
    n = A.shape[0]
    if n == 0:
        return (np.zeros((N, 0, m)) if keep_states else None), np.zeros((0, m))
    T, Z = scipy.linalg.schur(A.astype(complex), output="complex")
    V = ((Z.conj().T @ B) @ np.moveaxis(U, 1, 0).reshape(B.shape[1], N * m)).reshape(n, N, m)
    z0 = np.zeros((n, m), dtype=complex) if x0 is None else Z.conj().T @ x0
    X = np.empty((n, N, m), dtype=complex)  # x[0..N-1]
    zN = np.empty((n, m), dtype=complex)
    for i in range(n - 1, -1, -1):
        v = V[i]
        if i < n - 1:
            v = v + (T[i, i + 1:] @ X[i + 1:].reshape(n - i - 1, -1)).reshape(N, m)
        # x[k+1] = t x[k] + v[k] from x[0] = z0: out[k] = x[k+1] (a banded triangular solve)
        out = first_order(T[i, i], v, x0=z0[i], axis=0)
        X[i, 0] = z0[i]
        X[i, 1:] = out[:-1]
        zN[i] = out[-1]
    xN = (Z @ zN).real
    if not keep_states:
        return None, xN
    return np.moveaxis(np.tensordot(Z, X, axes=(1, 0)).real, 0, 1), xN


def _small_run(sys, U, x0=None):
    """Outputs ``(N, n_out, m)`` and final state of a small ``sys = (A, B, C, D)`` on ``U``.

    ``U`` is ``(N, n_in, m)``, ``x0`` ``(n, m)`` or ``None``. The powers ``A^k`` (``k <= N``)
    come from the Schur recursion, the zero-state response from an FFT convolution with the
    Markov parameters: ``O(N n^2 + N log N)``, no loop over samples.
    """
    A, B, C, D = sys
    N, _, m = U.shape
    n = A.shape[0]
    if n == 0:
        return np.matmul(D, U), np.zeros((0, m))
    P, AN = _schur_run(A, np.zeros((n, 1)), np.zeros((N, 1, n)), np.eye(n), keep_states=True)
    CP = np.matmul(C, P)  # (N, n_out, n): C A^k
    h = np.empty((N, C.shape[0], B.shape[1]))
    h[0] = D
    h[1:] = np.matmul(CP[:-1], B)
    y = BlockToeplitz(h)(U)
    # sum_k A^(N-1-k) B u[k] as one product over (k, input)
    xN = np.moveaxis(np.matmul(P[::-1], B), 1, 0).reshape(n, -1) @ U.reshape(-1, m)
    if x0 is not None:
        y += np.matmul(CP, x0)
        xN += AN @ x0
    return y, xN


def _qc_realisation(Q, q):
    """Block-diagonal ``(A, B, C, D)`` of the causal part ``q_c I`` (or ``diag(q_i)``)."""
    if Q is None:
        return (np.zeros((0, 0)), np.zeros((0, q)), np.zeros((q, 0)), np.eye(q))
    channels = Q.channels if hasattr(Q, "channels") else [Q] * Q.n_channels
    blocks = []
    for ch in channels:
        sos = ch.sos if ch.sos is not None else tf2sos(ch.b, ch.a)
        blocks.append(sos_ss(sos))  # sections realised on their own, in series
    return tuple(scipy.linalg.block_diag(*[b[i] for b in blocks]) for i in range(4))


def _gramian_columns(A, B, N):
    """``out[k] = (A^(N-1-k) B)^T``-arranged: ``out[k, j, i] = (A^(N-1-k) B)[i, j]``, shape
    ``(N, q, n)``: the functional ``x -> x_N = sum_k A^(N-1-k) B x[k]`` (state at ``N``)."""
    n, q = B.shape
    if n == 0:
        return np.zeros((N, q, 0))
    X, _ = _schur_run(A, np.zeros((n, 1)), np.zeros((N, 1, q)), B, keep_states=True)
    # X[j] = A^j B, (N, n, q); column block k needs j = N - 1 - k
    return np.transpose(X[::-1], (0, 2, 1))


def _stein(A1, A2, C):
    """``Z`` with ``Z = A1 Z A2 + C`` (``A1`` small): complex Schur form of ``A1``, then one
    linear solve of ``A2``'s size per row (Bartels-Stewart)."""
    n1, n2 = C.shape
    T, U = scipy.linalg.schur(A1.astype(complex), output="complex")
    Cu = U.conj().T @ C
    Y = np.zeros((n1, n2), dtype=complex)
    eye = np.eye(n2)
    for i in range(n1 - 1, -1, -1):
        rhs = Cu[i] + (T[i, i + 1:] @ Y[i + 1:]) @ A2
        # y_i (I - T_ii A2) = rhs
        Y[i] = np.linalg.solve((eye - T[i, i] * A2).T, rhs)
    return (U @ Y).real
