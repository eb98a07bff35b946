"""The running sums' noise gain for long trials without an N-sized array.

``design --trial-length 10000000000`` on an integrating loop allocated 75 GiB to quote the
noise gain and stopped with "out of memory". Beyond a million samples the gain comes from the
exact polynomial of the sum; checked against the direct sum (the array route) and against the
independent closed forms ``sqrt(N)`` and ``sqrt(N (N + 1) (2 N + 1) / 6)``.
"""

from __future__ import annotations

import math
import tracemalloc

import numpy as np
import pytest

from mimoilc.core import integrators
from mimoilc.core.integrators import running_sum_noise_gain


@pytest.mark.parametrize("order", [1, 2, 3, 4])
def test_polynomial_equals_the_direct_sum(order):
    for n in (1, 2, 3, 10, 257, 10_000):
        h = np.ones(n)
        for _ in range(order - 1):
            h = np.cumsum(h)
        ref = math.sqrt(float(np.sum(h ** 2)))
        assert integrators._noise_gain_polynomial(n, order) == pytest.approx(ref, rel=1e-12)


def test_closed_forms_at_ten_billion_samples_in_little_memory():
    n = 10 ** 10
    tracemalloc.start()
    try:
        g1 = running_sum_noise_gain(n, 1)
        g2 = running_sum_noise_gain(n, 2)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert g1 == pytest.approx(math.sqrt(n), rel=1e-14)
    assert g2 == pytest.approx(math.sqrt(n * (n + 1) * (2 * n + 1) / 6), rel=1e-14)
    assert peak < 1_000_000  # bytes: no N-sized array


def test_just_above_the_direct_limit_is_continuous():
    n = integrators._DIRECT_MAX
    assert running_sum_noise_gain(n + 1, 2) > running_sum_noise_gain(n, 2)
    assert running_sum_noise_gain(n + 1, 1) == pytest.approx(math.sqrt(n + 1), rel=1e-14)
