"""Small numerical helpers shared by every layer: singular values over frequency, grids.

Frequency grids are in rad/sample on ``[0, pi]``; frequency responses are ``(n_freq, p, q)``.
"""

from __future__ import annotations

import numpy as np

from mimoilc.errors import ShapeError

__all__ = ["sigma_max", "loop_sigma_max", "loop_sigma_entries", "default_grid",
           "enriched_grid", "sigma_max_two_columns"]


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

    Examples
    --------
    >>> import numpy as np
    >>> w = default_grid(100)
    >>> float(w[0]), float(w[-1]) == np.pi, bool(np.all(np.diff(w) > 0))
    (0.0, True, True)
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

    Examples
    --------
    >>> import numpy as np
    >>> sigma_max(np.array([np.diag([3.0, 4.0]), [[3.0, 4.0], [0.0, 0.0]]]))   # 4 and |(3, 4)|
    array([4., 5.])
    """
    X = np.asarray(X)
    if X.ndim != 3:
        raise ShapeError(f"frequency response must be (n_freq, p, q); got {X.shape}")
    if X.shape[1] == 1 or X.shape[2] == 1:
        return np.sqrt(np.sum(np.abs(X) ** 2, axis=(1, 2)))
    if X.shape[1:] == (2, 2):
        return _sigma_max_2x2(X)
    if X.shape[1:] == (3, 3):
        return _sigma_max_3x3(X)
    return np.linalg.svd(X, compute_uv=False)[:, 0]


def loop_sigma_max(Qd: np.ndarray | None, Ld: np.ndarray, G: np.ndarray) -> np.ndarray:
    """``sigma_max(Q (I - L G))`` per frequency (E3; E8 with ``Q = None``), shape ``(n_freq,)``.

    For 2x2 loops the products are written out entry by entry on the frequency axis and the
    closed form of :func:`sigma_max` is applied to the four entries: no stacked ``(n, 2, 2)``
    temporaries or batched matrix products. Other shapes use the plain expression.

    Parameters
    ----------
    Qd : ndarray, shape (n_freq, q, q), or None
        Robustness filter response; ``None`` for the identity.
    Ld : ndarray, shape (n_freq, q, p)
        Learning filter response.
    G : ndarray, shape (n_freq, p, q)
        Process sensitivity response.

    Returns
    -------
    ndarray, shape (n_freq,)

    Examples
    --------
    >>> import numpy as np
    >>> L = np.broadcast_to(np.eye(2) * 0.5, (3, 2, 2))
    >>> loop_sigma_max(None, L, np.broadcast_to(np.eye(2), (3, 2, 2)))
    array([0.5, 0.5, 0.5])
    """
    Ld, G = np.asarray(Ld), np.asarray(G)
    q = G.shape[2]
    if not (Ld.shape[1:] == G.shape[1:] == (2, 2) and (Qd is None or Qd.shape[1:] == (2, 2))):
        X = np.eye(q) - Ld @ G
        return sigma_max(X if Qd is None else Qd @ X)
    l00, l01, l10, l11 = Ld[:, 0, 0], Ld[:, 0, 1], Ld[:, 1, 0], Ld[:, 1, 1]
    g00, g01, g10, g11 = G[:, 0, 0], G[:, 0, 1], G[:, 1, 0], G[:, 1, 1]
    m00 = 1.0 - (l00 * g00 + l01 * g10)
    m01 = -(l00 * g01 + l01 * g11)
    m10 = -(l10 * g00 + l11 * g10)
    m11 = 1.0 - (l10 * g01 + l11 * g11)
    if Qd is not None:
        q00, q01, q10, q11 = Qd[:, 0, 0], Qd[:, 0, 1], Qd[:, 1, 0], Qd[:, 1, 1]
        m00, m01, m10, m11 = (q00 * m00 + q01 * m10, q00 * m01 + q01 * m11,
                              q10 * m00 + q11 * m10, q10 * m01 + q11 * m11)
    return _sigma2(m00, m01, m10, m11)


def loop_sigma_entries(qgain: np.ndarray | None, Le: np.ndarray, G: np.ndarray,
                       shape: tuple[int, int]) -> np.ndarray:
    """``|q|^2 sigma_max(I - L SP)`` from entry rows (E3 with ``Q = q I``; E8), ``(n_freq,)``.

    The entry layout of :func:`mimoilc.core.evaluate.response_entries`: one contiguous row
    per entry, so the 2x2 loop is a few vectorised products per entry and the closed form of
    :func:`sigma_max`; ``Q = q I`` is a non-negative real scalar, so it multiplies
    ``sigma_max`` (no matrix product).

    Parameters
    ----------
    qgain : ndarray, shape (n_freq,), or None
        ``|q_c|^2 >= 0`` per frequency; ``None`` for ``Q = I``.
    Le : ndarray of complex, shape (q p, n_freq)
        Learning filter entries (row ``i p + j`` is ``L_ij``).
    G : ndarray of complex, shape (p q, n_freq)
        Process sensitivity entries (row ``i q + j`` is ``SP_ij``).
    shape : (int, int)
        ``(p, q)`` of ``SP``.

    Returns
    -------
    ndarray, shape (n_freq,)

    Examples
    --------
    >>> import numpy as np
    >>> G = np.array([[1.0], [0.2], [0.0], [1.0]]) * np.ones((1, 3))   # [[1, 0.2], [0, 1]]
    >>> L = np.array([[1.0], [0.0], [0.0], [1.0]]) * np.ones((1, 3))   # I
    >>> loop_sigma_entries(None, L.astype(complex), G.astype(complex), (2, 2))
    array([0.2, 0.2, 0.2])
    """
    p, q = shape
    nz = G.shape[1]
    if (p, q) == (2, 2):
        l00, l01, l10, l11 = Le
        g00, g01, g10, g11 = G
        m00 = l00 * g00
        m00 += l01 * g10
        m00 -= 1.0
        m01 = l00 * g01
        m01 += l01 * g11
        m10 = l10 * g00
        m10 += l11 * g10
        m11 = l10 * g01
        m11 += l11 * g11
        m11 -= 1.0
        out = _sigma2(m00, m01, m10, m11)  # sigma_max(-X) = sigma_max(X)
    else:
        Ld = Le.T.reshape(nz, q, p)
        X = np.eye(q) - Ld @ G.T.reshape(nz, p, q)
        out = sigma_max(X)
    if qgain is not None:
        out *= qgain
    return out


def _sigma2(a, b, c, d):
    """Closed-form ``sigma_max`` of ``[[a, b], [c, d]]`` entry arrays. Rows whose squares
    overflow or lose digits (finite entries beyond ``1e+-100``) are recomputed scaled by
    their largest entry."""
    with np.errstate(over="ignore", invalid="ignore"):
        r1 = a.real**2 + a.imag**2 + b.real**2 + b.imag**2
        r2 = c.real**2 + c.imag**2 + d.real**2 + d.imag**2
        tot = r1 + r2
        x = a * np.conj(c) + b * np.conj(d)
        disc = np.sqrt((r1 - r2) ** 2 + 4.0 * (x.real**2 + x.imag**2))
        out = np.sqrt(0.5 * (tot + disc))
        if tot.size and not (tot.max() <= 1e200 and tot.min() >= 1e-200) and not (
                tot.max() <= 1e200 and tot[tot > 0].min(initial=1.0) >= 1e-200):
            bad = ~((tot <= 1e200) & ((tot >= 1e-200) | (tot == 0)))
            bad &= np.isfinite(a) & np.isfinite(b) & np.isfinite(c) & np.isfinite(d)
            if np.any(bad):
                e = [np.asarray(v)[bad] for v in (a, b, c, d)]
                scale = np.max([np.maximum(np.abs(v.real), np.abs(v.imag)) for v in e], axis=0)
                scale = np.where(scale > 0, scale, 1.0)
                out[bad] = scale * _sigma2(*(v / scale for v in e))
    return out


def _sigma_max_2x2(X: np.ndarray) -> np.ndarray:
    """Closed form for 2x2 blocks: ``sigma_max^2 = (f + sqrt(f^2 - 4 |det|^2)) / 2`` with
    ``f = ||X||_F^2`` (no cancellation for the largest root; ``f^2 - 4|det|^2`` is written as
    ``(|a|^2 + |b|^2 - |c|^2 - |d|^2)^2 + 4 |a conj(c) + b conj(d)|^2`` (rows ``(a, b)``,
    ``(c, d)``), a sum of squares, so no rounding makes it negative)."""
    X = np.asarray(X, dtype=complex)
    return _sigma2(X[:, 0, 0], X[:, 0, 1], X[:, 1, 0], X[:, 1, 1])


#: Rows of the 3x3 closed form whose two largest singular values are this close (``1 + r``,
#: see :func:`_sigma_max_3x3`) are recomputed by SVD: there ``arccos`` amplifies rounding.
CLOSED_FORM_3X3_GAP = 1e-6


def _abs2(x):
    return x.real * x.real + x.imag * x.imag


def _sigma_max_3x3(X: np.ndarray) -> np.ndarray:
    """Closed form for 3x3 blocks: the largest eigenvalue of the Hermitian ``M = X^H X`` by the
    trigonometric solution of its characteristic cubic,
    ``lambda_max = m + 2 p cos(arccos(r) / 3)`` with ``m = tr M / 3``,
    ``p = sqrt(||M - m I||_F^2 / 6)``, ``r = det((M - m I) / p) / 2`` (each matrix scaled by
    its largest entry first, so the squares neither overflow nor underflow).

    ``arccos`` is ill-conditioned at ``r = -1`` (two equal largest singular values): rows with
    ``1 + r`` below :data:`CLOSED_FORM_3X3_GAP` (plus the rounding of ``r`` when the three
    eigenvalues nearly coincide) are recomputed by ``numpy.linalg.svd``; so are rows that are
    not finite. Accuracy: relative ``1e-12`` against SVD (``tests/core/test_linalg_fast.py``).
    """
    X = np.ascontiguousarray(X, dtype=complex)  # the float view needs contiguous rows
    n = X.shape[0]
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        v = X.reshape(n, 9).view(float)
        scale = np.abs(v).max(axis=1)
        scale = np.where(scale > 0, scale, 1.0)
        Y = X * (1.0 / scale)[:, None, None]
        c0, c1, c2 = Y[:, :, 0], Y[:, :, 1], Y[:, :, 2]  # columns (n, 3)
        m00 = _abs2(c0).sum(axis=1)
        m11 = _abs2(c1).sum(axis=1)
        m22 = _abs2(c2).sum(axis=1)
        m01 = (np.conj(c0) * c1).sum(axis=1)
        m02 = (np.conj(c0) * c2).sum(axis=1)
        m12 = (np.conj(c1) * c2).sum(axis=1)
        m = (m00 + m11 + m22) / 3.0
        a, b, c = m00 - m, m11 - m, m22 - m
        off = _abs2(m01) + _abs2(m02) + _abs2(m12)
        p = np.sqrt((a * a + b * b + c * c + 2.0 * off) / 6.0)
        pinv = np.where(p > 0, 1.0 / p, 0.0)
        a, b, c = a * pinv, b * pinv, c * pinv
        x01, x02, x12 = m01 * pinv, m02 * pinv, m12 * pinv
        det = (a * b * c + 2.0 * (x01 * x12 * np.conj(x02)).real
               - a * _abs2(x12) - b * _abs2(x02) - c * _abs2(x01))
        r = np.clip(0.5 * det, -1.0, 1.0)
        lam = m + 2.0 * p * np.cos(np.arccos(r) / 3.0)
        out = scale * np.sqrt(np.maximum(lam, 0.0))
        # rounding of r: about eps * m / p (the shift by m cancels when p << m)
        gap = CLOSED_FORM_3X3_GAP + 1e3 * np.finfo(float).eps * m * pinv
        bad = ~np.isfinite(out) | ((1.0 + r < gap) & (p > 1e-12 * m))
    if np.any(bad):
        idx = np.flatnonzero(bad & np.all(np.isfinite(X.reshape(n, 9)), axis=1))
        if idx.size:
            out[idx] = np.linalg.svd(X[idx], compute_uv=False)[:, 0]
    return out


#: :func:`enriched_grid`'s fixed parts (formed once, read-only): 200 log-spaced points near 0
#: [rad/sample] and the offsets, in units of ``1 - |pole|``, placed around each pole's angle.
_LOG_POINTS = np.geomspace(1e-6, 1e-1, 200)
_POLE_OFFSETS = np.r_[-np.geomspace(8.0, 0.05, 8), 0.0, np.geomspace(0.05, 8.0, 8)]
_LOG_POINTS.setflags(write=False)
_POLE_OFFSETS.setflags(write=False)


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

    Examples
    --------
    >>> import numpy as np
    >>> w = enriched_grid(200, np.array([0.99 * np.exp(0.3j)]))   # a resonance at 0.3 rad/sample
    >>> float(w[0]), float(w[-1]) == np.pi, w.size > 200
    (0.0, True, True)
    """
    parts = [np.linspace(0.0, np.pi, int(n_grid)), _LOG_POINTS]
    if poles is not None and np.size(poles):
        poles = np.atleast_1d(np.asarray(poles, dtype=complex))
        near = poles[np.abs(poles) > 0.9]
        if near.size:
            ang = np.abs(np.angle(near))
            damp = np.maximum(np.abs(1.0 - np.abs(near)), 1e-12)
            parts.append((ang[:, None] + damp[:, None] * _POLE_OFFSETS[None, :]).ravel())
    w = np.concatenate(parts)
    w = w[(w >= 0.0) & (w <= np.pi)]
    return np.unique(w)


def sigma_max_two_columns(M: np.ndarray) -> np.ndarray:
    """Largest singular value of each ``(m, 2)`` matrix of a stack, shape ``(n,)``.

    ``sigma_max^2`` is the largest eigenvalue of the 2x2 Gram matrix ``[[a, b], [b*, d]]``,
    ``(a + d) / 2 + hypot((a - d) / 2, |b|)`` (a sum of non-negative terms: no cancellation
    for the largest root; ``hypot`` does not square the squares); a batched SVD of the 4x2
    stacks costs ten times more.

    Parameters
    ----------
    M : ndarray of complex, shape (n, m, 2)

    Returns
    -------
    ndarray, shape (n,)

    Examples
    --------
    >>> import numpy as np
    >>> M = np.array([[[3.0, 0.0], [0.0, 4.0]]])
    >>> sigma_max_two_columns(M)
    array([4.])
    """
    c0, c1 = M[:, :, 0], M[:, :, 1]
    a = np.sum(c0.real ** 2 + c0.imag ** 2, axis=1)
    d = np.sum(c1.real ** 2 + c1.imag ** 2, axis=1)
    b = np.abs(np.sum(np.conj(c0) * c1, axis=1))
    return np.sqrt(0.5 * (a + d) + np.hypot(0.5 * (a - d), b))
