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
import scipy.fft

__all__ = ["BlockToeplitz"]


class BlockToeplitz:
    """Lower-triangular block Toeplitz ``H_N`` of Markov parameters ``h`` shaped ``(N, p, q)``.

    ``H_N @ x`` for ``x`` shaped ``(N, q, m)`` (``m`` columns) is :meth:`__call__`, ``H_N^T @ y``
    (``y`` shaped ``(N, p, m)``) is :meth:`transpose_apply`. The FFTs run along contiguous
    rows (time last internally).
    """

    def __init__(self, h: np.ndarray) -> None:
        h = np.asarray(h, dtype=float)
        self.N = h.shape[0]
        self.nfft = scipy.fft.next_fast_len(2 * self.N - 1, real=True)
        self.H = scipy.fft.rfft(np.ascontiguousarray(np.moveaxis(h, 0, -1)), n=self.nfft,
                                axis=-1)  # (p, q, F)
        self.HT = np.ascontiguousarray(np.swapaxes(self.H, 0, 1))

    def _conv(self, H, x):
        X = scipy.fft.rfft(np.ascontiguousarray(np.moveaxis(x, 0, -1)), n=self.nfft,
                           axis=-1)  # (q, m, F)
        Y = H[:, 0, None] * X[0]  # small q: q products of (p, m, F), no einsum
        for j in range(1, H.shape[1]):
            Y += H[:, j, None] * X[j]
        y = scipy.fft.irfft(Y, n=self.nfft, axis=-1)[..., : self.N]
        return np.moveaxis(y, -1, 0)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return self._conv(self.H, x)

    def transpose_apply(self, y: np.ndarray) -> np.ndarray:
        return self._conv(self.HT, y[::-1])[::-1]
