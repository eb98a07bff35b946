"""Small numerical helpers shared by every layer: singular values over frequency, grids.

Frequency grids are in rad/sample on ``[0, pi]``; frequency responses are ``(n_freq, p, q)``.
"""

from __future__ import annotations

import numpy as np

from mimoilc.errors import ShapeError

__all__ = ["sigma_max", "default_grid", "enriched_grid"]


def default_grid(n: int = 4000) -> np.ndarray:
    """A grid on ``[0, pi]`` rad/sample, log-spaced below ``1e-2 pi`` and linear above.

    Parameters
    ----------
    n : int
        Number of points (about; ``0`` and ``pi`` are both included).

    Returns
    -------
    ndarray, shape (n + 1,)
        Strictly increasing, from ``0`` to ``pi`` [rad/sample].
    """
    lo = np.logspace(-5, -2, n // 4, endpoint=False) * np.pi
    hi = np.linspace(1e-2 * np.pi, np.pi, n - n // 4)
    return np.r_[0.0, lo, hi]


def sigma_max(X: np.ndarray) -> np.ndarray:
    """Largest singular value of each matrix of a ``(n_freq, m, k)`` stack, shape ``(n_freq,)``.

    Parameters
    ----------
    X : ndarray, shape (n_freq, m, k)
        Frequency response (complex).

    Returns
    -------
    ndarray, shape (n_freq,)
    """
    X = np.asarray(X)
    if X.ndim != 3:
        raise ShapeError(f"frequency response must be (n_freq, p, q); got {X.shape}")
    if X.shape[1] == 1 or X.shape[2] == 1:
        return np.sqrt(np.sum(np.abs(X) ** 2, axis=(1, 2)))
    if X.shape[1:] == (2, 2):
        return _sigma_max_2x2(X)
    return np.linalg.svd(X, compute_uv=False)[:, 0]


def _sigma_max_2x2(X: np.ndarray) -> np.ndarray:
    """Closed form for 2x2 blocks: ``sigma_max^2 = (f + sqrt(f^2 - 4 |det|^2)) / 2`` with
    ``f = ||X||_F^2`` (no cancellation for the largest root; ``f^2 - 4|det|^2`` is written as
    ``(|a|^2 + |b|^2 - |c|^2 - |d|^2)^2 + 4 |a conj(c) + b conj(d)|^2`` (rows ``(a, b)``,
    ``(c, d)``), a sum of squares, so no rounding makes it negative)."""
    flat = np.abs(X.reshape(X.shape[0], -1).view(float) if np.iscomplexobj(X)
                  else X.reshape(X.shape[0], -1))
    scale = flat.max(axis=1)
    if scale.size and (scale.max() > 1e100 or 0 < scale[scale > 0].min(initial=1.0) < 1e-100):
        scale = np.where(scale > 0, scale, 1.0)  # squares would overflow or underflow
        return scale * _sigma_max_2x2(X / scale[:, None, None])
    a, b, c, d = X[:, 0, 0], X[:, 0, 1], X[:, 1, 0], X[:, 1, 1]
    r1 = a.real**2 + a.imag**2 + b.real**2 + b.imag**2
    r2 = c.real**2 + c.imag**2 + d.real**2 + d.imag**2
    x = a * c.conj() + b * d.conj()
    disc = np.sqrt((r1 - r2) ** 2 + 4.0 * (x.real**2 + x.imag**2))
    return np.sqrt(0.5 * (r1 + r2 + disc))


def enriched_grid(n_grid: int = 2000, poles: np.ndarray | None = None) -> np.ndarray:
    """Dense grid on ``[0, pi]`` [rad/sample], enriched near 0 and near lightly damped poles.

    Parameters
    ----------
    n_grid : int
        Number of uniformly spaced points.
    poles : ndarray, optional
        Poles (complex); for each with ``0.9 < |pole|`` points are added at its angle
        ``+- k (1 - |pole|)`` for a few ``k``.

    Returns
    -------
    ndarray, shape (n,)
        Sorted, unique.
    """
    parts = [np.linspace(0.0, np.pi, int(n_grid)), np.geomspace(1e-6, 1e-1, 200)]
    if poles is not None and np.size(poles):
        poles = np.atleast_1d(np.asarray(poles, dtype=complex))
        near = poles[np.abs(poles) > 0.9]
        if near.size:
            ang = np.abs(np.angle(near))
            damp = np.maximum(np.abs(1.0 - np.abs(near)), 1e-12)
            k = np.r_[-np.geomspace(8.0, 0.05, 8), 0.0, np.geomspace(0.05, 8.0, 8)]
            parts.append((ang[:, None] + damp[:, None] * k[None, :]).ravel())
    w = np.concatenate(parts)
    w = w[(w >= 0.0) & (w <= np.pi)]
    return np.unique(w)
