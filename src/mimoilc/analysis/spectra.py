"""Spectra of recorded trials: the periodogram of an error and frequency bands over its bins.

Used to compare a measured or simulated error spectrum with the stationary noise floor of
:mod:`mimoilc.analysis.noise` (frequencies in rad/sample, signals ``(n_samples, channels)``).
"""

from __future__ import annotations

import numpy as np

from mimoilc import _validate

__all__ = ["periodogram", "band_edges"]


def periodogram(x: np.ndarray, window: str = "hann") -> tuple[np.ndarray, np.ndarray]:
    """Windowed periodogram on the DFT bins in ``[0, pi]``, an estimate of ``Phi(w)``.

    ``|sum_t h_t x_t e^{-jw t}|^2 / sum_t h_t^2``: unbiased for white noise; the Hann window
    keeps the leakage from strong bands small for coloured noise.

    Parameters
    ----------
    x : ndarray, shape (..., N, p)
    window : {"hann", "rectangular"}

    Returns
    -------
    w : ndarray, shape (N // 2 + 1,)
        Bin frequencies [rad/sample].
    P : ndarray, shape (..., N // 2 + 1, p)

    Examples
    --------
    A constant has all its power in the DC bin (``N`` with the rectangular window):

    >>> w, P = periodogram(np.ones((8, 1)), "rectangular")
    >>> w.size, P[:, 0].round(12).tolist()
    (5, [8.0, 0.0, 0.0, 0.0, 0.0])
    """
    N = x.shape[-2]
    _validate.choice(window, ("hann", "rectangular"), "window")
    h = np.hanning(N) if window == "hann" else np.ones(N)
    X = np.fft.rfft(x * h[:, None], axis=-2)
    return 2 * np.pi * np.arange(X.shape[-2]) / N, np.abs(X) ** 2 / np.sum(h ** 2)


def band_edges(n_bins: int, n_bands: int, skip: int = 1) -> list[slice]:
    """``n_bands`` contiguous slices of the bins ``skip`` to ``n_bins - 1`` (for band averages).

    Parameters
    ----------
    n_bins : int
    n_bands : int
    skip : int
        Bins left out at the start (default 1: the DC bin).

    Returns
    -------
    list of slice

    Examples
    --------
    >>> [(int(b.start), int(b.stop)) for b in band_edges(10, 3)]
    [(1, 4), (4, 7), (7, 10)]
    """
    e = np.linspace(skip, n_bins, n_bands + 1).astype(int)
    return [slice(a, b) for a, b in zip(e[:-1], e[1:], strict=True)]
