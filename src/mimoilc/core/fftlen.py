"""FFT lengths for real transforms by :mod:`numpy.fft` (no :mod:`scipy.fft` import).

:func:`next_fast_len` is ``scipy.fft.next_fast_len(target, real=True)``: the smallest 5-smooth
number ``2^a 3^b 5^c >= target``, the lengths pocketfft (numpy's and scipy's FFT) transforms
fastest. The library's convolutions (:mod:`mimoilc.core.simulate`,
:mod:`mimoilc.analysis._toeplitz`, :mod:`mimoilc.learning.frf_inverse`) use it with
:func:`numpy.fft.rfft`, which gives the same transforms as :func:`scipy.fft.rfft` without
importing ``scipy.fft`` and ``scipy.special`` (about 0.18 s at start-up).
"""

from __future__ import annotations

import operator

from mimoilc.errors import OptionError

__all__ = ["next_fast_len"]


def next_fast_len(target: int) -> int:
    """Smallest ``n = 2^a 3^b 5^c >= target`` (``scipy.fft.next_fast_len(target, real=True)``).

    Parameters
    ----------
    target : int
        Least length, ``>= 0`` (``0`` gives ``0``, as scipy's).

    Returns
    -------
    int
        The length: ``target`` itself when it is 5-smooth.

    Raises
    ------
    OptionError
        ``target`` is negative or not an integer.

    Examples
    --------
    >>> next_fast_len(4001), next_fast_len(4050), next_fast_len(7)
    (4050, 4050, 8)
    """
    try:
        target = operator.index(target)
    except TypeError:
        raise OptionError(f"FFT length must be an integer, got {target!r}") from None
    if target < 0:
        raise OptionError(f"FFT length must be >= 0, got {target}")
    if target <= 6:  # 0 (as scipy) and 1..6 are all 5-smooth
        return target
    best = 1 << (target - 1).bit_length()  # the power of two >= target
    p5 = 1
    while p5 < best:
        p35 = p5
        while p35 < best:
            # the least power of two p2 with p2 * p35 >= target
            n = p35 << (-(-target // p35) - 1).bit_length()
            if n == target:
                return n
            best = min(best, n)
            p35 *= 3
        p5 *= 5
    return best
