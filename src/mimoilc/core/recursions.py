"""Linear recursions on signals: first-order filters, IIR filters and second-order sections.

Every filter of mimoilc that runs over a trial is a linear recursion
``a(z^-1) y = b(z^-1) x`` from rest (or from given initial conditions). Over ``N`` samples it is
a banded lower-triangular Toeplitz system ``T_a y = T_b x``: the FIR part ``T_b x`` is a strided
sum of ``len(b)`` shifted signals, and ``T_a`` (unit diagonal after ``a[0] = 1``, bandwidth
``kd = len(a) - 1``) is solved by LAPACK's banded triangular solve ``?tbtrs`` (``uplo='L'``,
``diag='U'``): forward substitution in compiled code, ``O(kd N)`` per signal. The operations
are the recursion's own (fused multiply-adds where the BLAS uses them), so the results agree
with ``scipy.signal.lfilter`` and ``sosfilt`` to rounding, without importing ``scipy.signal``
(over a second of start-up).

Memory: the output is the only array of the signal's size. Both passes run in place in blocks of
:data:`BLOCK` samples: the FIR pass from the last block back (a block reads only unchanged
inputs), the solve forward, each block of each signal in place with the band of one block,
``(kd + 1) x BLOCK`` (Toeplitz: the same for every block; the last few are cached), the outputs
before a block entering its first ``kd`` right-hand sides. Speed (one core): a first-order
recursion about as fast as ``lfilter``; second-order sections 2-3 times ``sosfilt``'s time (one
pass per section and for its FIR part instead of one pass for the cascade).

Initial conditions enter the first right-hand-side entries: ``x[k] = a x[k-1] + v[k]`` with
``x[-1] = x0`` is the zero-state recursion with ``v[0] + a x0``; for an IIR filter, the
transposed direct-form state ``zi`` of ``scipy.signal.lfilter`` adds ``zi[k]`` to equation ``k``.

Signals are real or complex (``float64``/``complex128``); the time axis is an argument, every
other axis is a batch of independent signals.
"""

from __future__ import annotations

import functools

import numpy as np
from scipy.linalg import lapack

from mimoilc.errors import ShapeError

__all__ = ["first_order", "iir_filter", "sos_filter", "BLOCK"]

#: Samples per block of the in-place passes: the solves and products run block by block (the
#: band of one block is reused), so that a long trial needs no temporaries of its own size.
BLOCK = 1 << 14


def _as_rows(x: np.ndarray, axis: int, dtype) -> tuple[np.ndarray, tuple, int]:
    """``x`` with the time axis last as a C-contiguous ``(M, N)`` array of ``dtype`` (a copy
    when needed), with the moved shape and the axis for :func:`_from_rows`."""
    x = np.asarray(x)
    axis = axis % x.ndim
    moved = np.moveaxis(x, axis, -1)
    rows = np.array(moved.reshape(int(np.prod(moved.shape[:-1])), moved.shape[-1]), dtype=dtype,
                    order="C", copy=True)
    return rows, moved.shape, axis


def _from_rows(rows: np.ndarray, shape: tuple, axis: int) -> np.ndarray:
    return np.moveaxis(rows.reshape(shape), -1, axis)


def _band(a: np.ndarray, N: int) -> np.ndarray:
    """LAPACK band storage ``(kd + 1, N)`` of the lower-triangular Toeplitz matrix of ``a``,
    Fortran-ordered (filled as its C-ordered transpose, so that f2py passes it without a copy)."""
    t = np.empty((N, a.size), dtype=a.dtype)
    t[:] = a
    return t.T


@functools.lru_cache(maxsize=8)
def _cached_band(coefficients: bytes, dtype: str, n: int) -> np.ndarray:
    """:func:`_band` of one block, kept for the next call with the same filter (repeated
    trials, Krylov iterations): at most 8 bands of ``(kd + 1) x n`` values, read-only."""
    band = _band(np.frombuffer(coefficients, dtype=dtype).copy(), n)
    band.setflags(write=False)
    return band


def _band_solve(band: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Solve ``T y = rows^T`` in place: ``T`` unit lower triangular, banded, ``band`` its LAPACK
    band storage ``(kd + 1, N)``; ``rows`` C-contiguous ``(M, N)`` (each row one signal)."""
    if rows.size == 0 or band.shape[0] == 1:
        return rows
    solve = lapack.ztbtrs if np.iscomplexobj(rows) else lapack.dtbtrs
    out, info = solve(band, rows.T, uplo="L", diag="U", overwrite_b=1)
    if info != 0:  # pragma: no cover - only for an invalid argument (a programming error)
        raise RuntimeError(f"LAPACK ?tbtrs failed with info = {info}")
    return out.T


def first_order(a, v, x0=None, axis: int = -1) -> np.ndarray:
    """``x[k] = a x[k-1] + v[k]`` for ``k = 0..N-1`` with ``x[-1] = x0``.

    The recursion of one pole ``a`` (real or complex) applied to a batch of signals at once:
    banded triangular solves (LAPACK ``?tbtrs``, bandwidth 1), ``O(N)`` per signal. In
    ``scipy.signal`` terms ``lfilter([1], [1, -a], v, axis, zi=a * x0)[0]``.

    Parameters
    ----------
    a : complex or float
        The pole; any value (``|a| >= 1`` grows, as the recursion does).
    v : array_like, shape (..., N, ...)
        Input signals, time along ``axis``.
    x0 : array_like, optional
        The state before the first sample, shaped like ``v`` without the time axis
        (broadcast); default zero.
    axis : int
        The time axis of ``v``.

    Returns
    -------
    ndarray, shape of ``v``
        ``x``; complex if ``a``, ``v`` or ``x0`` is, else real.

    Examples
    --------
    >>> import numpy as np
    >>> first_order(0.5, np.array([1.0, 0.0, 0.0, 1.0]))
    array([1.   , 0.5  , 0.25 , 1.125])
    >>> first_order(0.5, np.zeros(3), x0=2.0)   # the free response from x[-1] = 2
    array([1.  , 0.5 , 0.25])
    """
    complex_ = (np.iscomplexobj(a) or np.iscomplexobj(v)
                or (x0 is not None and np.iscomplexobj(x0)))
    dtype = complex if complex_ else float
    rows, shape, axis = _as_rows(v, axis, dtype)
    N = shape[-1]
    if N == 0:
        return _from_rows(rows, shape, axis)
    if x0 is not None:
        rows[:, 0] += a * np.broadcast_to(np.asarray(x0, dtype=dtype), shape[:-1]).ravel()
    return _from_rows(_all_pole(np.array([1.0, -a], dtype=dtype), rows), shape, axis)


def _degree(c: np.ndarray) -> int:
    """Index of the last nonzero coefficient (``-1`` if none); short arrays, no temporaries."""
    n = c.size - 1
    while n >= 0 and c[n] == 0:
        n -= 1
    return n


def _chunk(rows: np.ndarray) -> int:
    """Samples per block of the in-place FIR pass (about ``BLOCK`` values per block)."""
    return max(1, min(rows.shape[1], max(2048, BLOCK // max(1, rows.shape[0]))))


def _fir(b: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """``x[k] <- sum_j b[j] x[k - j]`` (zero before the start) of every row, in place.

    Blocks of samples from the last one back: a block reads only inputs of itself and of the
    blocks before it, which are still unchanged; the temporaries are one block each.
    """
    nb = _degree(b) + 1
    M, N = rows.shape
    if nb == 0:
        rows[:] = 0.0
        return rows
    if nb == 1:
        rows *= b[0]
        return rows
    C = _chunk(rows)
    T = np.empty((M, C), dtype=rows.dtype)
    P = np.empty((M, C), dtype=rows.dtype)
    for s in range(((N - 1) // C) * C, -1, -C):
        e = min(s + C, N)
        t, p = T[:, :e - s], P[:, :e - s]
        np.multiply(rows[:, s:e], b[0], out=t)
        for j in range(1, nb):
            lo = max(0, j - s)  # samples s + i < j have no input j samples earlier
            if b[j] != 0 and lo < e - s:
                np.multiply(rows[:, s + lo - j:e - j], b[j], out=p[:, lo:])
                t[:, lo:] += p[:, lo:]
        rows[:, s:e] = t
    return rows


def _all_pole(a: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Solve ``a(z^-1) y = rows`` (``a[0] = 1``) in place, row by row and block by block.

    One banded triangular solve per block of samples of a row, in place (a block of a row is
    contiguous), with the band of one block (the matrix is Toeplitz: the same band for every
    block, cached between calls); the outputs before a block enter its first ``kd``
    right-hand sides, subtracted in the order the solve itself would (furthest first).
    """
    kd = _degree(a)
    if kd <= 0:
        return rows
    M, N = rows.shape
    C = min(N, BLOCK)
    a = a[:kd + 1].astype(rows.dtype)
    band = _cached_band(a.tobytes(), a.dtype.str, C)
    for s in range(0, N, C):
        e = min(s + C, N)
        if s > 0:
            for i in range(min(kd, e - s)):
                for j in range(kd, i, -1):
                    rows[:, s + i] -= a[j] * rows[:, s + i - j]
        for r in range(M):
            t = rows[r:r + 1, s:e]
            out = _band_solve(band[:, :e - s], t)
            if not np.may_share_memory(out, t):  # pragma: no cover - f2py made a copy
                t[:] = out
    return rows


def _normalised(b, a) -> tuple[np.ndarray, np.ndarray]:
    b = np.atleast_1d(np.asarray(b))
    a = np.atleast_1d(np.asarray(a))
    if b.ndim != 1 or a.ndim != 1 or b.size == 0 or a.size == 0:
        raise ShapeError("filter coefficients b and a must be non-empty 1-D arrays")
    if a[0] == 0:
        raise ShapeError("a[0] must be nonzero")
    return b / a[0], a / a[0]


def iir_filter(b, a, x, axis: int = -1, zi=None) -> np.ndarray:
    """``y`` with ``a(z^-1) y = b(z^-1) x`` along ``axis``: ``scipy.signal.lfilter(b, a, x)``.

    The FIR part ``b`` is a strided sum, the recursive part banded triangular solves of
    bandwidth ``len(a) - 1`` (LAPACK ``?tbtrs``): ``O((len(a) + len(b)) N)`` per signal.

    Parameters
    ----------
    b : array_like, shape (nb,)
        Numerator coefficients in powers of ``z^-1``.
    a : array_like, shape (na,)
        Denominator coefficients, ``a[0] != 0``.
    x : array_like, shape (..., N, ...)
        Signals, time along ``axis``.
    axis : int
        The time axis.
    zi : array_like, shape (..., max(na, nb) - 1, ...), optional
        Initial state in ``scipy.signal.lfilter``'s convention (transposed direct form II,
        the state axis at ``axis``); default zero (from rest).

    Returns
    -------
    ndarray, shape of ``x``
        Complex if any input is complex, else real. (Unlike ``lfilter``, the final state is
        not returned.)

    Raises
    ------
    ShapeError
        Empty or multi-dimensional coefficients, ``a[0] = 0``, or a ``zi`` of the wrong shape.

    Examples
    --------
    >>> import numpy as np
    >>> iir_filter([1.0, 1.0], [1.0, -0.5], np.array([1.0, 0.0, 0.0, 0.0]))
    array([1.   , 1.5  , 0.75 , 0.375])
    """
    b, a = _normalised(b, a)
    complex_ = any(np.iscomplexobj(v) for v in (b, a, x)) or (
        zi is not None and np.iscomplexobj(zi))
    dtype = complex if complex_ else float
    rows, shape, axis = _as_rows(x, axis, dtype)
    out = _fir(b.astype(dtype), rows)
    if zi is not None:
        n = max(a.size, b.size) - 1
        z = np.moveaxis(np.asarray(zi, dtype=dtype), axis, -1)
        if z.shape != shape[:-1] + (n,):
            raise ShapeError(f"zi must be shaped {shape[:-1] + (n,)} with the state axis at "
                             f"axis {axis}, got {np.shape(zi)}")
        k = min(n, shape[-1])
        out[:, :k] += z.reshape(-1, n)[:, :k]
    return _from_rows(_all_pole(a.astype(dtype), out), shape, axis)


def sos_filter(sos, x, axis: int = -1) -> np.ndarray:
    """A cascade of second-order sections from rest: ``scipy.signal.sosfilt(sos, x, axis)``.

    Each section ``[b0, b1, b2, 1, a1, a2]`` is three strided products and one banded
    triangular solve of bandwidth 2 (1 for a first-order section, ``a2 = 0``) per signal.

    Parameters
    ----------
    sos : array_like, shape (n_sections, 6)
        Sections in ``scipy.signal``'s convention (``a0`` of each section nonzero).
    x : array_like, shape (..., N, ...)
        Signals, time along ``axis``.
    axis : int
        The time axis.

    Returns
    -------
    ndarray, shape of ``x``

    Raises
    ------
    ShapeError
        ``sos`` not shaped ``(n_sections, 6)`` or a section with ``a0 = 0``.

    Examples
    --------
    >>> import numpy as np
    >>> sos = [[1.0, 0.0, 0.0, 1.0, -0.5, 0.0], [1.0, 1.0, 0.0, 1.0, 0.0, 0.0]]
    >>> sos_filter(sos, np.array([1.0, 0.0, 0.0, 0.0]))   # (1 + z^-1) / (1 - 0.5 z^-1)
    array([1.   , 1.5  , 0.75 , 0.375])
    """
    sos = np.atleast_2d(np.asarray(sos))
    if sos.ndim != 2 or sos.shape[1] != 6:
        raise ShapeError(f"sos must be shaped (n_sections, 6), got {sos.shape}")
    dtype = complex if np.iscomplexobj(sos) or np.iscomplexobj(x) else float
    rows, shape, axis = _as_rows(x, axis, dtype)
    for sec in sos:
        b, a = _normalised(sec[:3], sec[3:])
        rows = _all_pole(a, _fir(b, rows))
    return _from_rows(rows, shape, axis)
