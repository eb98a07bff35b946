"""``core.fftlen.next_fast_len`` against ``scipy.fft.next_fast_len(real=True)``, and numpy's
real FFT against scipy's on the library's convolution shapes.

The library's convolutions moved from ``scipy.fft`` to ``numpy.fft`` (start-up time); these
tests show the lengths are scipy's and the transforms agree with scipy's to rounding.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.fft

from mimoilc.core.fftlen import next_fast_len
from mimoilc.errors import OptionError


def test_every_length_up_to_20000_is_scipys():
    got = [next_fast_len(t) for t in range(20001)]
    ref = [scipy.fft.next_fast_len(t, real=True) for t in range(20001)]
    assert got == ref


def test_large_random_lengths_are_scipys():
    rng = np.random.default_rng(12)
    targets = [int(t) for t in rng.integers(1, 10**15, size=2000)] + [2**40 + 1, 3**25 - 1]
    for t in targets:
        assert next_fast_len(t) == scipy.fft.next_fast_len(t, real=True), t


def test_result_is_5_smooth_and_minimal():
    for t in (7, 4001, 123457, 999983):
        n = next_fast_len(t)
        m = n
        for f in (2, 3, 5):
            while m % f == 0:
                m //= f
        assert m == 1 and n >= t
        assert all(not _smooth(k) for k in range(t, n))


def _smooth(k: int) -> bool:
    for f in (2, 3, 5):
        while k % f == 0:
            k //= f
    return k == 1


def test_numpy_integers_accepted():
    assert next_fast_len(np.int64(4001)) == 4050


@pytest.mark.parametrize("bad", [-1, 2.5, "8"])
def test_bad_target_is_a_typed_error(bad):
    with pytest.raises(OptionError):
        next_fast_len(bad)


@pytest.mark.parametrize("shape, axis", [((2001, 2), 0), ((3, 2, 2001), -1), ((101, 1), 0)])
def test_numpy_rfft_matches_scipy(shape, axis):
    x = np.random.default_rng(3).standard_normal(shape)
    n = next_fast_len(2 * shape[axis] - 1)
    X = np.fft.rfft(x, n=n, axis=axis)
    np.testing.assert_allclose(X, scipy.fft.rfft(x, n=n, axis=axis), rtol=0,
                               atol=1e-12 * np.abs(X).max())
    y = np.fft.irfft(X * 0.7, n=n, axis=axis)
    np.testing.assert_allclose(y, scipy.fft.irfft(X * 0.7, n=n, axis=axis), rtol=0,
                               atol=1e-12 * np.abs(y).max())
