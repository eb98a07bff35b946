"""IIR filter design in second-order sections, in ``scipy.signal``'s conventions, without it.

The few pieces of ``scipy.signal`` that mimoilc uses to build filters, in closed form:
the digital Butterworth low-pass in sections (:func:`butter_sos`, equal to
``scipy.signal.butter(order, wn, output="sos")`` to rounding: the same prototype poles,
pre-warping, bilinear transform, pole-zero pairing, section order and gain placement, since
stored ``Q`` files and printed cut-offs depend on them), the pairing itself (:func:`zpk2sos`,
``pairing="nearest"``), :func:`tf2sos`, :func:`sos2tf` and the controllable canonical
realisation :func:`tf2ss` of a SISO section. Importing ``scipy.signal`` takes over a second
(its array-API decorators parse every docstring, and it pulls in ``scipy.stats``); the
pairing rules below follow its BSD-licensed ``zpk2sos``.
"""

from __future__ import annotations

import numpy as np

from mimoilc.errors import ImproperSystemError, OptionError, ShapeError

__all__ = ["butter_sos", "zpk2sos", "tf2sos", "sos2tf", "tf2ss", "sos_ss"]


def _poly(roots) -> np.ndarray:
    """``prod (x - r)``, coefficients highest first; real when the roots are conjugate-closed
    (``scipy.signal``'s rule: exactly mirrored imaginary parts)."""
    r = np.atleast_1d(np.asarray(roots))
    if r.size == 0:
        return np.ones(1)
    c = np.ones(1, dtype=r.dtype)
    for x in r:
        c = np.convolve(c, np.array([1.0, -x], dtype=r.dtype))
    if np.iscomplexobj(c):
        im = np.asarray(r, dtype=complex).imag
        if np.all(np.sort(im) == np.sort(-im)):
            c = c.real.copy()
    return c


def _cplxreal(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One of each conjugate pair (the upper, averaged with its partner) and the real values,
    each sorted as ``scipy.signal``'s ``_cplxreal`` sorts them."""
    z = np.atleast_1d(z)
    if z.size == 0:
        return z, z
    tol = 100 * np.finfo((1.0 * z).dtype).eps
    z = z[np.lexsort((abs(z.imag), z.real))]
    real = abs(z.imag) <= tol * abs(z)
    zr = z[real].real
    if zr.size == z.size:
        return np.array([]), zr
    z = z[~real]
    zp, zn = z[z.imag > 0], z[z.imag < 0]
    if zp.size != zn.size:
        raise ShapeError("complex roots must come in conjugate pairs")
    same_real = np.diff(zp.real) <= tol * abs(zp[:-1])
    diffs = np.diff(np.concatenate(([0], same_real, [0])))
    for start, stop in zip(np.nonzero(diffs > 0)[0], np.nonzero(diffs < 0)[0] + 1, strict=True):
        for chunk in (zp[start:stop], zn[start:stop]):
            chunk[...] = chunk[np.lexsort([abs(chunk.imag)])]
    if np.any(abs(zp - zn.conj()) > tol * abs(zn)):
        raise ShapeError("complex roots must come in conjugate pairs")
    return (zp + zn.conj()) / 2, zr


def _nearest(fro: np.ndarray, to, which: str) -> int:
    order = np.argsort(np.abs(fro - to))
    if which == "any":
        return int(order[0])
    mask = np.isreal(fro[order])
    if which == "complex":
        mask = ~mask
    return int(order[np.nonzero(mask)[0][0]])


def _section(z, p) -> np.ndarray:
    sos = np.zeros(6)
    b, a = _poly(z), _poly(p)
    sos[3 - b.size:3] = b
    sos[6 - a.size:6] = a
    return sos


def zpk2sos(z, p, k) -> np.ndarray:
    """Second-order sections of a digital ``k prod(z - z_i) / prod(z - p_i)``.

    ``scipy.signal.zpk2sos(z, p, k)`` (``pairing="nearest"``, digital): the poles closest to the
    unit circle go last, each pole pair with its nearest zeros, the gain into the first section.

    Parameters
    ----------
    z, p : array_like, shapes (nz,), (np,)
        Zeros and poles (complex ones in conjugate pairs).
    k : float
        Gain.

    Returns
    -------
    ndarray, shape (max(nz, np) + 1) // 2, 6)
        Rows ``[b0, b1, b2, a0, a1, a2]``.

    Raises
    ------
    ShapeError
        Unpaired complex roots, or a complex gain.

    Examples
    --------
    >>> zpk2sos([-1.0], [0.5], 2.0)   # one first-order section, padded with z = p = 0
    array([[ 2. ,  2. ,  0. ,  1. , -0.5,  0. ]])
    """
    z, p = np.atleast_1d(np.asarray(z)), np.atleast_1d(np.asarray(p))
    if not np.isreal(k):
        raise ShapeError("the gain k must be real")
    k = float(np.real(k))
    if z.size == p.size == 0:
        return np.array([[k, 0.0, 0.0, 1.0, 0.0, 0.0]])
    p = np.concatenate((p, np.zeros(max(z.size - p.size, 0))))
    z = np.concatenate((z, np.zeros(max(p.size - z.size, 0))))
    n_sections = (max(p.size, z.size) + 1) // 2
    if p.size % 2 == 1:
        p, z = np.concatenate((p, [0.0])), np.concatenate((z, [0.0]))
    z, p = np.concatenate(_cplxreal(z)), np.concatenate(_cplxreal(p))

    def worst(x):  # closest to the unit circle
        return int(np.argmin(np.abs(1 - np.abs(x))))

    sos = np.zeros((n_sections, 6))
    for si in range(n_sections - 1, -1, -1):
        i = worst(p)
        p1 = p[i]
        p = np.delete(p, i)
        if np.isreal(p1) and np.isreal(p).sum() == 0:  # the last real pole
            j = _nearest(z, p1, "real")
            sos[si] = _section([z[j], 0], [p1, 0])
            z = np.delete(z, j)
        elif (p.size + 1 == z.size and not np.isreal(p1) and np.isreal(p).sum() == 1
              and np.isreal(z).sum() == 1):  # one real pole and zero left: a complex zero here
            j = _nearest(z, p1, "complex")
            sos[si] = _section([z[j], z[j].conj()], [p1, p1.conj()])
            z = np.delete(z, j)
        else:
            if np.isreal(p1):
                reals = np.flatnonzero(np.isreal(p))
                i2 = int(reals[worst(p[reals])])
                p2 = p[i2]
                p = np.delete(p, i2)
            else:
                p2 = p1.conj()
            if z.size:
                j = _nearest(z, p1, "any")
                z1 = z[j]
                z = np.delete(z, j)
                if not np.isreal(z1):
                    sos[si] = _section([z1, z1.conj()], [p1, p2])
                elif z.size:
                    j = _nearest(z, p1, "real")
                    sos[si] = _section([z1, z[j]], [p1, p2])
                    z = np.delete(z, j)
                else:
                    sos[si] = _section([z1], [p1, p2])
            else:
                sos[si] = _section([], [p1, p2])
    sos[0][:3] *= k
    return sos


def butter_sos(order: int, wn: float) -> np.ndarray:
    """Digital Butterworth low-pass: ``scipy.signal.butter(order, wn, output="sos")``.

    Analogue prototype poles ``-exp(j pi m / (2 order))``, ``m = -order+1, -order+3, ...``,
    scaled to the pre-warped cut-off ``4 tan(pi wn / 2)``, mapped by the bilinear transform
    (``fs = 2``) with all zeros at ``z = -1``, paired by :func:`zpk2sos`.

    Parameters
    ----------
    order : int
        Filter order, ``>= 1``.
    wn : float
        Cut-off as a fraction of the Nyquist frequency, in ``(0, 1)`` (``cutoff / pi`` for a
        cut-off in rad/sample); ``|q_c|^2 = 1/2`` there.

    Returns
    -------
    ndarray, shape ((order + 1) // 2, 6)

    Raises
    ------
    OptionError
        ``order < 1`` or ``wn`` outside ``(0, 1)``.

    Examples
    --------
    >>> import numpy as np
    >>> sos = butter_sos(2, 0.5)          # half the Nyquist frequency
    >>> (sos.round(6) + 0.0).tolist()     # (+ 0.0: a1 is -0.0 here)
    [[0.292893, 0.585786, 0.292893, 1.0, 0.0, 0.171573]]
    >>> b, a = sos2tf(sos)
    >>> z = np.exp(0.5j * np.pi)          # the cut-off: |q_c|^2 = 1/2
    >>> round(abs(np.polyval(b, z) / np.polyval(a, z)) ** 2, 12)
    0.5
    """
    if int(order) != order or order < 1:
        raise OptionError(f"Butterworth order must be an integer >= 1, got {order!r}")
    wn = float(wn)
    if not 0.0 < wn < 1.0:
        raise OptionError(f"Butterworth cut-off must be in (0, 1) of the Nyquist frequency, "
                          f"got {wn!r}")
    n = int(order)
    m = np.arange(-n + 1, n, 2, dtype=float)
    p = -np.exp(1j * np.pi * m / (2 * n))  # prototype; the middle pole exactly real
    warped = 4.0 * np.tan(np.pi * wn / 2.0)  # 2 fs tan(pi wn / fs), fs = 2
    p = warped * p
    k = 1.0 * warped ** n
    pz = (4.0 + p) / (4.0 - p)
    zz = -np.ones(n)
    kz = k * np.real(1.0 / np.prod(4.0 - p))
    return zpk2sos(zz, pz, kz)


def _normalize(b, a) -> tuple[np.ndarray, np.ndarray]:
    """``scipy.signal.normalize`` for SISO: leading zeros of ``a`` trimmed, ``a[0] = 1``, and
    leading numerator coefficients below ``1e-14`` dropped."""
    b = np.atleast_1d(np.asarray(b, dtype=float))
    a = np.atleast_1d(np.asarray(a, dtype=float))
    if b.ndim != 1 or a.ndim != 1:
        raise ShapeError("b and a must be 1-D coefficient arrays")
    if not np.any(a != 0):
        raise ShapeError("the denominator must have a nonzero coefficient")
    a = np.trim_zeros(a, "f")
    b, a = b / a[0], a / a[0]
    lead = 0
    while lead < b.size - 1 and abs(b[lead]) <= 1e-14:
        lead += 1
    return b[lead:], a


def tf2sos(b, a) -> np.ndarray:
    """Second-order sections of ``b(z^-1) / a(z^-1)``: ``scipy.signal.tf2sos(b, a)``.

    The roots of ``b`` and ``a`` (``numpy.roots``) paired by :func:`zpk2sos`. Meant for the
    low orders of ILC filters: the roots of a high-order expanded polynomial lose digits.

    Parameters
    ----------
    b, a : array_like, shapes (nb,), (na,)
        Numerator and denominator, powers of ``z^-1``.

    Returns
    -------
    ndarray, shape (n_sections, 6)

    Examples
    --------
    >>> tf2sos([1.0, 1.0], [1.0, -0.5])
    array([[ 1. ,  1. ,  0. ,  1. , -0.5,  0. ]])
    """
    b, a = _normalize(b, a)
    k = b[0]
    return zpk2sos(np.roots(b / b[0]), np.roots(a), k)


def sos2tf(sos) -> tuple[np.ndarray, np.ndarray]:
    """``(b, a)`` of a cascade of sections: the products of their polynomials.

    Parameters
    ----------
    sos : array_like, shape (n_sections, 6)

    Returns
    -------
    b, a : ndarray, shapes (2 n_sections + 1,)

    Examples
    --------
    >>> b, a = sos2tf([[1.0, 1.0, 0.0, 1.0, -0.5, 0.0], [1.0, 0.0, 0.0, 1.0, 0.5, 0.0]])
    >>> b.tolist(), a.tolist()
    ([1.0, 1.0, 0.0, 0.0, 0.0], [1.0, 0.0, -0.25, 0.0, 0.0])
    """
    sos = np.atleast_2d(np.asarray(sos, dtype=float))
    if sos.ndim != 2 or sos.shape[1] != 6:
        raise ShapeError(f"sos must be shaped (n_sections, 6), got {sos.shape}")
    b, a = np.ones(1), np.ones(1)
    for sec in sos:
        b, a = np.convolve(b, sec[:3]), np.convolve(a, sec[3:])
    return b, a


def tf2ss(num, den) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Controllable canonical realisation of a SISO ``num / den``: ``scipy.signal.tf2ss``.

    Parameters
    ----------
    num, den : array_like, shapes (m,), (n,)
        Polynomials in descending powers (of ``z``, or of ``z^-1`` with equal lengths),
        ``m <= n`` after normalisation.

    Returns
    -------
    A, B, C, D : ndarray, shapes (n - 1, n - 1), (n - 1, 1), (1, n - 1), (1, 1)
        For ``n = 1`` a static gain realised with one zero state, as scipy does.

    Raises
    ------
    ImproperSystemError
        ``num`` longer than ``den``.

    Examples
    --------
    >>> A, B, C, D = tf2ss([1.0, 0.5], [1.0, -0.5])
    >>> A.tolist(), B.tolist(), C.tolist(), D.tolist()
    ([[0.5]], [[1.0]], [[1.0]], [[1.0]])
    """
    num, den = _normalize(num, den)
    M, K = num.size, den.size
    if M > K:
        raise ImproperSystemError("improper transfer function: num is longer than den")
    num = np.r_[np.zeros(K - M), num]
    D = np.array([[num[0]]])
    if K == 1:
        return np.zeros((1, 1)), np.zeros((1, 1)), np.zeros((1, 1)), D
    A = np.r_[-den[None, 1:], np.eye(K - 2, K - 1)]
    B = np.eye(K - 1, 1)
    C = num[None, 1:] - num[0] * den[None, 1:]
    return A, B, C, D


def sos_ss(sos) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Realisation of a cascade of sections: each by :func:`tf2ss` (two states), in series.

    Parameters
    ----------
    sos : array_like, shape (n_sections, 6)

    Returns
    -------
    A, B, C, D : ndarray, shapes (2 s, 2 s), (2 s, 1), (1, 2 s), (1, 1)
        ``s = n_sections``; block lower triangular ``A`` (section ``i`` feeds section ``i+1``).

    Examples
    --------
    >>> import numpy as np
    >>> sos = butter_sos(3, 0.2)
    >>> A, B, C, D = sos_ss(sos)
    >>> b, a = sos2tf(sos)
    >>> z = np.exp(0.4j)
    >>> H = (C @ np.linalg.solve(z * np.eye(A.shape[0]) - A, B) + D)[0, 0]
    >>> A.shape, bool(np.isclose(H, np.polyval(b, z) / np.polyval(a, z), rtol=1e-12))
    ((4, 4), True)
    """
    sos = np.atleast_2d(np.asarray(sos, dtype=float))
    if sos.ndim != 2 or sos.shape[1] != 6:
        raise ShapeError(f"sos must be shaped (n_sections, 6), got {sos.shape}")
    A, B, C, D = np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.ones((1, 1))
    for sec in sos:
        a2, b2, c2, d2 = tf2ss(sec[:3], sec[3:])
        n1 = A.shape[0]
        A = np.block([[A, np.zeros((n1, a2.shape[0]))], [b2 @ C, a2]])
        B = np.vstack([B, b2 @ D])
        C = np.hstack([d2 @ C, c2])
        D = d2 @ D
    return A, B, C, D
