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

Second-order sections and IIR filters from rest (:func:`_cascade`) on trials up to
:data:`CASCADE_MAX` samples run block by block (:data:`CASCADE_BLOCK` samples), each block
through all sections: per section and block one FIR pass (shifted products) and one banded
solve per signal, the last samples of every signal kept for the next block (they enter its
first right-hand sides, furthest first, as the solve itself subtracts). Real filters on real
signals take the signals in pairs as the real and imaginary parts of one complex signal: the
complex solve runs both recursions in one pass (real coefficients times a complex signal are
the products of each part). Longer trials, ``first_order`` and ``iir_filter`` with ``zi`` run
the FIR pass and the solve section by section in place, in blocks of :data:`BLOCK` samples
(memory: the output is the only array of the signal's size). The banded solve is in its dot
product form (``uplo='U'``, ``trans='T'``, about 15 % faster than the column updates).

Speed (CPU time, one core, best of several, interleaved with ``scipy.signal.sosfilt`` in the
same run on a loaded machine): Butterworth sections at ``N = 200..2001`` and 1..4 signals
take 0.9-2.6 times ``sosfilt``'s time (the previous version: 1.2-3.9 times, in two runs); at
``N = 10^4..10^5`` 1.1-3.3 times (previous: 1.4-3.6). The floor is the solve itself, 9-16 ns per sample and section
in LAPACK against 7-13 ns for a whole section in ``sosfilt``. Faster routes that change the
representation (a block's impulse response and state transition as matrix products; roots and
partial fractions) move the poles by rounding: near the unit circle they lose digits that the
recursion keeps, so they are not used.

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
    """``x`` with the time axis last as a C-contiguous ``(M, N)`` array of ``dtype`` (a copy),
    with the moved shape and the axis for :func:`_from_rows` (one copy, no reshuffling calls
    for 1-D and 2-D signals)."""
    x = np.asarray(x)
    axis = axis % x.ndim
    if x.ndim == 1:
        return np.array(x, dtype=dtype).reshape(1, -1), x.shape, 0
    if x.ndim == 2:
        moved = x.T if axis == 0 else x
        return np.array(moved, dtype=dtype, order="C"), moved.shape, axis
    moved = np.moveaxis(x, axis, -1)
    rows = np.array(moved.reshape(int(np.prod(moved.shape[:-1])), moved.shape[-1]), dtype=dtype,
                    order="C", copy=True)
    return rows, moved.shape, axis


def _from_rows(rows: np.ndarray, shape: tuple, axis: int) -> np.ndarray:
    if len(shape) == 1:
        return rows.reshape(shape)
    if len(shape) == 2:
        return rows.T if axis == 0 else rows
    return np.moveaxis(rows.reshape(shape), -1, axis)


def _band(a: np.ndarray, N: int) -> np.ndarray:
    """LAPACK band storage ``(kd + 1, N)`` of the transpose (upper triangular) of the
    lower-triangular Toeplitz matrix of ``a``, Fortran-ordered (filled as its C-ordered
    transpose, so that f2py passes it without a copy): :func:`_band_solve` solves with its
    transpose, a dot product per sample (measured 15 % faster than the lower form's updates)."""
    t = np.empty((N, a.size), dtype=a.dtype)
    t[:] = a[::-1]
    return t.T


@functools.lru_cache(maxsize=8)
def _cached_band(coefficients: bytes, dtype: str, n: int) -> np.ndarray:
    """:func:`_band` of one block, kept for the next call with the same filter (repeated
    trials, Krylov iterations): at most 8 bands of ``(kd + 1) x n`` values, read-only."""
    band = _band(np.frombuffer(coefficients, dtype=dtype).copy(), n)
    band.setflags(write=False)
    return band


def _band_solve(band: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Solve ``T y = rows^T`` in place: ``T`` unit lower triangular, banded, ``band`` the LAPACK
    band storage ``(kd + 1, N)`` of ``T^T`` (:func:`_band`); ``rows`` C-contiguous ``(M, N)``
    (each row one signal)."""
    if rows.size == 0 or band.shape[0] == 1:
        return rows
    solve = lapack.ztbtrs if rows.dtype.kind == "c" else lapack.dtbtrs
    out, info = solve(band, rows.T, uplo="U", trans="T", diag="U", overwrite_b=1)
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


#: Samples per block of :func:`_cascade` (work buffers of a few hundred kB per signal pair).
CASCADE_BLOCK = 8192

#: Longest trial filtered by :func:`_cascade`'s blocks; longer ones section by section in place
#: (measured faster there: 10^4..10^5 samples, 1.1-1.5x).
CASCADE_MAX = 8192


@functools.lru_cache(maxsize=32)
def _plan(key: bytes, sizes: tuple, coef_dtype: str, data_dtype: str, n: int) -> tuple:
    """Per section of a normalised cascade (``key``: its coefficients ``b, a`` one section
    after the other, ``sizes`` their lengths): the FIR coefficients and the recursion's
    ``a[1:]`` as numbers, whether ``b`` is complex, and the band of ``a`` over ``n`` samples in
    ``data_dtype`` (``None`` for ``a = 1``). Cached: trials and Krylov iterations filter with
    the same sections."""
    flat = np.frombuffer(key, dtype=coef_dtype)
    out, o = [], 0
    for nb, na in zip(sizes[0::2], sizes[1::2], strict=True):
        b, a = flat[o:o + nb], flat[o + nb:o + nb + na].astype(data_dtype)
        o += nb + na
        band = None if na <= 1 else _band(a, n)
        if band is not None:
            band.setflags(write=False)
        out.append((tuple(b.tolist()), bool(np.iscomplexobj(b)), tuple(a[1:].tolist()), band))
    return tuple(out)


def _section_block(sec, src, dst, tmp, H: int, L: int, f: int,
                   first_block: bool = False) -> None:
    """One section on one block: ``src[:, H:H+L]`` (its input, the ``H`` samples before it in
    ``src[:, :H]``) into ``dst[:, H:H+L]`` (``dst[:, :H]``: the ``H`` outputs before it).

    The FIR part is a sum of shifted products (real products on the real views when the
    signal is complex and ``b`` real, ``f = 2`` values per sample); the outputs before the
    block enter the first right-hand sides, furthest first (as the solve itself subtracts);
    then one banded triangular solve per row, in place.
    """
    b, cplx_b, a1, band = sec
    if f == 2 and cplx_b:
        f = 1
    sv = src.view(float) if f == 2 else src
    dv = dst.view(float) if f == 2 else dst
    tv = tmp.view(float) if f == 2 else tmp
    lo, hi = f * H, f * (H + L)
    out = dv[:, lo:hi]
    if not b:
        out[:] = 0.0
    else:
        np.multiply(sv[:, lo:hi], b[0], out=out)
        t = tv[:, :hi - lo]
        for j in range(1, len(b)):
            if b[j] != 0:
                np.multiply(sv[:, lo - f * j:hi - f * j], b[j], out=t)
                out += t
    if band is None:
        return
    kd = len(a1)
    for i in range(0 if first_block else min(kd, L)):
        for j in range(kd, i, -1):  # a_j times y[i - j], a sample before the block
            dst[:, H + i] -= a1[j - 1] * dst[:, H + i - j]
    for r in range(dst.shape[0]):
        row = dst[r:r + 1, H:H + L]
        res = _band_solve(band[:, :L], row)
        if not np.may_share_memory(res, row):  # pragma: no cover - f2py made a copy
            row[:] = res


def _cascade(secs, rows: np.ndarray) -> np.ndarray:
    """Sections ``(b, a)`` (``a[0] = 1``) in series on every row of ``rows`` from rest, in
    place, block by block (:data:`CASCADE_BLOCK` samples): each block through all sections
    while it is in the cache, the last samples of every signal kept for the next block.

    Real filters on real signals take the rows in pairs as the real and imaginary parts of one
    complex signal (the complex solve runs the two recursions in one pass, about 1.5 times the
    speed of two real ones; the products of real coefficients are those of each part).
    """
    M, N = rows.shape
    if N == 0 or M == 0:
        return rows
    if N > CASCADE_MAX:
        for b, a in secs:
            rows = _all_pole(a, _fir(b, rows))
        return rows
    coef = [c for sec in secs for c in sec]
    key = np.concatenate(coef)
    real_coef = key.dtype.kind != "c"
    H = max(1, max(c.size for c in coef) - 1)
    C = min(N, CASCADE_BLOCK)
    groups = [(slice(0, M), rows.dtype, False)]
    if real_coef and rows.dtype.kind != "c" and M >= 2:
        P = M // 2
        groups = [(slice(0, 2 * P), np.dtype(complex), True)]
        if M % 2:
            groups.append((slice(M - 1, M), rows.dtype, False))
    for sl, dtype, packed in groups:
        R = rows[sl]
        m = (R.shape[0] + 1) // 2 if packed else R.shape[0]
        plan = _plan(key.tobytes(), tuple(c.size for c in coef), key.dtype.str,
                     np.dtype(dtype).str, C)
        f = 2 if dtype.kind == "c" and real_coef else 1
        bufs = [np.zeros((m, H + C), dtype=dtype) for _ in range(2)]
        tmp = np.empty((m, C), dtype=dtype)
        hist = [np.zeros((m, H), dtype=dtype) for _ in range(len(secs) + 1)]
        for s in range(0, N, C):
            L = min(C, N - s)
            if L < C:  # the last, shorter block: contiguous rows of its own length
                bufs = [np.zeros((m, H + L), dtype=dtype) for _ in range(2)]
                tmp = tmp[:, :L].copy()
            src = bufs[0]
            if packed:
                v = src.view(float)
                v[:, 2 * H:2 * (H + L):2] = R[0::2, s:s + L]
                v[:, 2 * H + 1:2 * (H + L):2] = R[1::2, s:s + L]
            else:
                src[:, H:H + L] = R[:, s:s + L]
            src[:, :H] = hist[0]
            for i, sec in enumerate(plan):
                dst = bufs[(i + 1) % 2]
                dst[:, :H] = hist[i + 1]
                _section_block(sec, src, dst, tmp, H, L, f, s == 0)
                hist[i] = src[:, L:L + H].copy()
                src = dst
            hist[-1] = src[:, L:L + H].copy()
            if packed:
                v = src.view(float)
                R[0::2, s:s + L] = v[:, 2 * H:2 * (H + L):2]
                R[1::2, s:s + L] = v[:, 2 * H + 1:2 * (H + L):2]
            else:
                R[:, s:s + L] = src[:, H:H + L]
    return rows


@functools.lru_cache(maxsize=32)
def _sections_of(key: bytes, dtype: str, n: int) -> tuple:
    """Normalised sections ``(b, a)`` of an ``(n, 6)`` sos array, trailing zeros trimmed."""
    sos = np.frombuffer(key, dtype=dtype).reshape(n, 6)
    out = []
    for sec in sos:
        b, a = _normalised(sec[:3], sec[3:])
        b, a = b[:_degree(b) + 1].copy(), a[:_degree(a) + 1].copy()
        b.setflags(write=False)
        a.setflags(write=False)
        out.append((b, a))
    return tuple(out)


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
    if zi is None:
        sec = (b[:_degree(b) + 1], a[:_degree(a) + 1])
        return _from_rows(_cascade([sec], rows), shape, axis)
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

    Each section ``[b0, b1, b2, 1, a1, a2]`` is three shifted products and one banded
    triangular solve of bandwidth 2 (1 for a first-order section, ``a2 = 0``), block by block,
    real signals two at a time as the parts of one complex signal (see the module).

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
    sos = np.ascontiguousarray(sos, dtype=complex if np.iscomplexobj(sos) else float)
    secs = _sections_of(sos.tobytes(), sos.dtype.str, sos.shape[0])
    rows, shape, axis = _as_rows(x, axis, dtype)
    return _from_rows(_cascade(secs, rows), shape, axis)
