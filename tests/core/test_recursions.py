"""The linear recursions of :mod:`mimoilc.core.recursions` against ``scipy.signal`` and naive loops.

``first_order``, ``iir_filter`` and ``sos_filter`` replace ``scipy.signal.lfilter``/``sosfilt``
(whose import costs over a second). They are compared with scipy on random stable filters:
orders 1..8, real and complex poles, poles within 1e-6 of the unit circle (in sections), several
signals at once, initial conditions, lengths 1..10^5, signal units 1e-9..1e9. Rounding in a
linear recursion is a perturbation of each step of about ``eps`` times the signals there,
amplified by the l1 norm of the impulse response from that point on; the stated tolerance is
``1e-13`` of that bound (:func:`_bound`; observed: below 2e-16).
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

from mimoilc.core import recursions
from mimoilc.core.recursions import first_order, iir_filter, sos_filter
from mimoilc.errors import ShapeError

TOL = 1e-13  # relative to l1(impulse response) * max|input|
LENGTHS = [1, 2, 3, 7, 1000, 100_000]


def _poles(rng, order: int, near: bool) -> list:
    """``order`` stable poles, conjugate pairs and real ones; ``near``: within 1e-6..1e-1 of
    the unit circle, else radius below 0.95."""
    out, n = [], order
    while n > 0:
        r = 1 - 10 ** rng.uniform(-6, -1) if near else rng.uniform(0.0, 0.95)
        if n >= 2 and rng.random() < 0.6:
            th = rng.uniform(0.01, np.pi - 0.01)
            out += [r * np.exp(1j * th), r * np.exp(-1j * th)]
            n -= 2
        else:
            out.append(r * rng.choice([-1.0, 1.0]))
            n -= 1
    return out


def _random_sos(rng, order: int, near: bool) -> np.ndarray:
    zeros = rng.standard_normal(order)
    return scipy.signal.zpk2sos(zeros, _poles(rng, order, near), rng.uniform(0.1, 10.0))


def _bound(sos: np.ndarray, x: np.ndarray) -> float:
    """``sum_i (prod_{j >= i} l1_j) max(|s_{i-1}|, |s_i|)``: ``s_i`` the signal after section
    ``i`` (``s_0 = x``), ``l1_j`` the l1 norm of section ``j``'s impulse response over the
    trial. Rounding in section ``i`` is of the size of its signals and is amplified by it and
    the sections after it."""
    N = x.shape[0]
    imp = np.zeros(N)
    imp[0] = 1.0
    l1 = [np.abs(scipy.signal.sosfilt(sec[None], imp)).sum() for sec in sos]
    sig = [x]
    for sec in sos:
        sig.append(scipy.signal.sosfilt(sec[None], sig[-1], axis=0))
    return sum(np.prod(l1[i:]) * max(np.abs(sig[i]).max(), np.abs(sig[i + 1]).max())
               for i in range(len(sos)))


def _naive(b, a, x):
    """Direct loop over samples: ``a0 y[k] = sum b_j x[k-j] - sum_{i>0} a_i y[k-i]``."""
    b, a, x = np.asarray(b), np.asarray(a), np.asarray(x)
    y = np.zeros(len(x), dtype=np.result_type(b, a, x, float))
    for k in range(len(x)):
        acc = sum(b[j] * x[k - j] for j in range(len(b)) if k - j >= 0)
        acc -= sum(a[i] * y[k - i] for i in range(1, len(a)) if k - i >= 0)
        y[k] = acc / a[0]
    return y


# ------------------------------------------------------------------------- first order
@pytest.mark.parametrize("seed", range(6))
def test_first_order_matches_lfilter_with_initial_state(seed):
    rng = np.random.default_rng(seed)
    for N in LENGTHS:
        r = 1 - 10 ** rng.uniform(-6, 0)  # up to 1e-6 from the unit circle
        a = r * np.exp(1j * rng.uniform(0, np.pi)) if seed % 2 else r * rng.choice([-1, 1])
        scale = 10 ** rng.uniform(-9, 9)
        m = int(rng.integers(1, 4))
        v = rng.standard_normal((N, m)) * scale
        if seed % 3 == 0:
            v = v + 1j * rng.standard_normal((N, m)) * scale
        x0 = rng.standard_normal(m) * scale
        y = first_order(a, v, x0=x0, axis=0)
        ref = scipy.signal.lfilter([1.0], [1.0, -a], v, axis=0, zi=(a * x0)[None, :])[0]
        bound = np.sum(np.abs(a) ** np.arange(N)) * max(np.abs(v).max(), np.abs(x0).max())
        assert y.shape == v.shape and y.dtype == ref.dtype
        assert np.abs(y - ref).max() <= TOL * bound, (N, a)


def test_first_order_rows_along_the_last_axis_and_a_3d_batch():
    rng = np.random.default_rng(7)
    v = rng.standard_normal((2, 3, 50)) + 1j * rng.standard_normal((2, 3, 50))
    a = 0.9 * np.exp(0.3j)
    y = first_order(a, v)  # axis=-1
    np.testing.assert_allclose(y, scipy.signal.lfilter([1.0], [1.0, -a], v, axis=-1),
                               rtol=1e-14, atol=1e-14)
    y1 = first_order(a, np.moveaxis(v, -1, 1), axis=1)
    np.testing.assert_array_equal(np.moveaxis(y1, 1, -1), y)


def test_first_order_is_the_loop():
    # the forward substitution performs the recursion's operations (up to fused multiply-adds)
    rng = np.random.default_rng(8)
    v = rng.standard_normal(300)
    x, out = 0.0, np.empty(300)
    for k in range(300):
        x = v[k] + 0.97 * x
        out[k] = x
    np.testing.assert_allclose(first_order(0.97, v), out, rtol=0, atol=1e-14 * 34 * 3)


def test_first_order_leaves_its_input_alone_and_handles_empty_signals():
    v = np.ones((4, 2))
    v.setflags(write=False)
    y = first_order(0.5, v, axis=0)
    assert np.all(v == 1.0) and y[-1, 0] == 1.875
    assert first_order(0.5, np.zeros((0, 3)), axis=0).shape == (0, 3)
    assert first_order(0.5, np.zeros((3, 0)), axis=0).shape == (3, 0)


# ------------------------------------------------------------------------- IIR (b, a)
@pytest.mark.parametrize("order", range(1, 9))
def test_iir_filter_matches_lfilter(order):
    rng = np.random.default_rng(100 + order)
    for N in LENGTHS:
        p = _poles(rng, order, near=False)
        a = np.real(np.poly(p)) * rng.uniform(0.5, 2.0)  # a[0] != 1: normalised inside
        b = rng.standard_normal(int(rng.integers(1, order + 2)))
        scale = 10 ** rng.uniform(-9, 9)
        x = rng.standard_normal((N, 2)) * scale
        y = iir_filter(b, a, x, axis=0)
        ref = scipy.signal.lfilter(b, a, x, axis=0)
        imp = np.zeros(N)
        imp[0] = 1.0
        bound = (np.abs(b).sum() / abs(a[0]) * np.abs(scipy.signal.lfilter([1.0], a / a[0], imp))
                 .sum() * np.abs(x).max())
        assert np.abs(y - ref).max() <= TOL * bound, (order, N)


@pytest.mark.parametrize("seed", range(4))
def test_iir_filter_initial_state_is_lfilter_zi(seed):
    rng = np.random.default_rng(200 + seed)
    order = seed + 2
    a = np.real(np.poly(_poles(rng, order, near=False)))
    b = rng.standard_normal(order + 1 - seed % 2)
    for N in (1, 2, order, 500):  # also shorter than the state
        x = rng.standard_normal((N, 3))
        zi = rng.standard_normal((max(a.size, b.size) - 1, 3))
        ref = scipy.signal.lfilter(b, a, x, axis=0, zi=zi)[0]
        np.testing.assert_allclose(iir_filter(b, a, x, axis=0, zi=zi), ref, rtol=1e-12,
                                   atol=1e-12 * np.abs(ref).max())


def test_iir_filter_complex_coefficients_and_the_naive_loop():
    rng = np.random.default_rng(9)
    b = rng.standard_normal(3) + 1j * rng.standard_normal(3)
    a = np.array([1.0, -0.5 + 0.4j, 0.1j])
    x = rng.standard_normal(40)
    y = iir_filter(b, a, x)
    np.testing.assert_allclose(y, _naive(b, a, x), rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(y, scipy.signal.lfilter(b, a, x), rtol=1e-13, atol=1e-13)
    # FIR only, and a numerator longer than the signal
    np.testing.assert_allclose(iir_filter([1.0, 2.0, 3.0, 4.0], [2.0], [1.0, 1.0]), [0.5, 1.5])


def test_iir_filter_refuses_bad_coefficients():
    with pytest.raises(ShapeError, match="a\\[0\\]"):
        iir_filter([1.0], [0.0, 1.0], np.ones(3))
    with pytest.raises(ShapeError, match="non-empty"):
        iir_filter([], [1.0], np.ones(3))
    with pytest.raises(ShapeError, match="zi"):
        iir_filter([1.0, 1.0], [1.0, 0.5], np.ones((3, 2)), axis=0, zi=np.zeros(2))


# ------------------------------------------------------------------------- sections
@pytest.mark.parametrize("order", range(1, 9))
@pytest.mark.parametrize("near", [False, True])
def test_sos_filter_matches_sosfilt(order, near):
    rng = np.random.default_rng(300 + order + 50 * near)
    for N in LENGTHS:
        sos = _random_sos(rng, order, near)
        scale = 10 ** rng.uniform(-9, 9)
        x = rng.standard_normal((N, int(rng.integers(1, 4)))) * scale
        y = sos_filter(sos, x, axis=0)
        ref = scipy.signal.sosfilt(sos, x, axis=0)
        assert y.shape == x.shape
        assert np.abs(y - ref).max() <= TOL * _bound(sos, x), (order, near, N)


def test_sos_filter_butterworth_low_cutoff_and_time_last():
    # a Butterworth near z = 1 as the printer's Q uses it (cut-off 1e-4 of Nyquist)
    sos = scipy.signal.butter(6, 1e-4, output="sos")
    rng = np.random.default_rng(10)
    x = rng.standard_normal((3, 20_000))
    y = sos_filter(sos, x)  # axis=-1
    ref = scipy.signal.sosfilt(sos, x)
    assert np.abs(y - ref).max() <= TOL * _bound(sos, x.T)
    # the DC gain is reached: a step settles to 1
    step = sos_filter(sos, np.ones(200_000))
    assert abs(step[-1] - 1.0) < 1e-6


def test_sos_filter_first_order_section_and_errors():
    sos = np.array([[2.0, 1.0, 0.0, 1.0, -0.25, 0.0]])
    x = np.random.default_rng(11).standard_normal(30)
    np.testing.assert_allclose(sos_filter(sos, x), _naive([2.0, 1.0], [1.0, -0.25], x),
                               rtol=1e-14, atol=1e-14)
    with pytest.raises(ShapeError, match="sos"):
        sos_filter(np.ones((2, 5)), x)
    with pytest.raises(ShapeError, match="a\\[0\\]"):
        sos_filter([[1.0, 0, 0, 0.0, 1.0, 0.0]], x)
    # an all-zero numerator gives zeros
    np.testing.assert_array_equal(sos_filter([[0.0, 0, 0, 1.0, 0.5, 0]], x), 0.0)


@pytest.mark.parametrize("N", [2048, 2049, 4097, 2 * 2048 + 3])
def test_block_boundaries(monkeypatch, N):
    # blocks of 2048 samples (the smallest): the state crosses each boundary, the last block
    # may be shorter than the filter's order
    from mimoilc.core import recursions

    monkeypatch.setattr(recursions, "BLOCK", 2048)
    rng = np.random.default_rng(400 + N)
    x = rng.standard_normal((N, 3))
    a = np.real(np.poly(_poles(rng, 8, near=False)))
    b = rng.standard_normal(9)
    imp = np.zeros(N)
    imp[0] = 1.0
    bound = np.abs(b).sum() * np.abs(scipy.signal.lfilter([1.0], a, imp)).sum() * np.abs(x).max()
    ref = scipy.signal.lfilter(b, a, x, axis=0)
    assert np.abs(iir_filter(b, a, x, axis=0) - ref).max() <= TOL * bound
    sos = _random_sos(rng, 6, near=True)
    ref = scipy.signal.sosfilt(sos, x, axis=0)
    assert np.abs(sos_filter(sos, x, axis=0) - ref).max() <= TOL * _bound(sos, x)
    p = (1 - 1e-6) * np.exp(0.2j)
    x0 = rng.standard_normal(3)
    ref = scipy.signal.lfilter([1.0], [1.0, -p], x, axis=0, zi=(p * x0)[None, :])[0]
    y = first_order(p, x, x0=x0, axis=0)
    assert np.abs(y - ref).max() <= TOL * N * max(np.abs(x).max(), np.abs(x0).max())


# ------------------------------------------------------------------------- routes
# Trials up to CASCADE_MAX samples: blocks through the whole cascade, per section one FIR
# pass and one banded solve, real signals two at a time as the parts of one complex signal;
# longer ones section by section in place. Odd and even channel counts, complex signals and coefficients, lengths
# on both sides of the block size.
def _l1(b, a, N):
    imp = np.zeros(N)
    imp[0] = 1.0
    return np.abs(scipy.signal.lfilter(b, a, imp)).sum()


@pytest.mark.parametrize("channels", [1, 2, 3, 4, 5])
@pytest.mark.parametrize("N", [1, 2, 3, 200, 2001, recursions.CASCADE_MAX,
                               recursions.CASCADE_MAX + 1, recursions.BLOCK + 1])
def test_sections_every_channel_count_and_length(channels, N):
    rng = np.random.default_rng(channels * 1000 + N)
    sos = _random_sos(rng, 4, near=bool(N % 2))
    x = rng.standard_normal((N, channels)) * 10 ** rng.uniform(-6, 6)
    y = sos_filter(sos, x, axis=0)
    ref = scipy.signal.sosfilt(sos, x, axis=0)
    assert y.shape == x.shape and y.dtype == np.float64
    assert np.abs(y - ref).max() <= TOL * _bound(sos, x)


def test_packed_pairs_equal_each_signal_alone():
    """Two signals filtered as the parts of one complex signal give what each gives alone
    (the real solve of the odd one out): the same recursion, to rounding."""
    rng = np.random.default_rng(5)
    sos = scipy.signal.butter(4, 0.05, output="sos")
    x = rng.standard_normal((3, 2001))
    together = sos_filter(sos, x)
    alone = np.array([sos_filter(sos, row) for row in x])
    np.testing.assert_allclose(together, alone, rtol=0, atol=1e-13 * _bound(sos, x.T))
    np.testing.assert_array_equal(together[2], alone[2])  # the odd one: the same route


@pytest.mark.parametrize("N", [300, recursions.BLOCK + 7])
def test_complex_signals_and_complex_coefficients(N):
    rng = np.random.default_rng(N)
    sos = _random_sos(rng, 4, near=False)
    x = rng.standard_normal((N, 2)) + 1j * rng.standard_normal((N, 2))
    y = sos_filter(sos, x, axis=0)  # real sections on complex signals: real products
    ref = scipy.signal.sosfilt(sos, x, axis=0)
    assert y.dtype == complex and np.abs(y - ref).max() <= TOL * 2 * _bound(sos, np.abs(x))
    csos = sos.astype(complex)
    csos[:, 1] += 0.1j
    csos[:, 4] += 0.01j
    assert all(np.abs(np.roots(sec[3:])).max() < 1 for sec in csos)  # still stable
    y = sos_filter(csos, x, axis=0)
    ref = scipy.signal.sosfilt(csos, x, axis=0)
    assert np.abs(y - ref).max() <= 1e-12 * np.abs(ref).max()


def test_the_cached_plan_follows_the_length():
    """The same filter on trials of different lengths (the plan is cached per length)."""
    rng = np.random.default_rng(3)
    sos = scipy.signal.butter(3, 0.2, output="sos")
    for N in (50, 51, 50, 4000, 49):
        x = rng.standard_normal((N, 2))
        np.testing.assert_allclose(sos_filter(sos, x, axis=0),
                                   scipy.signal.sosfilt(sos, x, axis=0), rtol=0,
                                   atol=1e-13 * _bound(sos, x))


@pytest.mark.parametrize("b, a", [([1.0, -0.3, 0.2, 0.1, 0.05], [1.0, -0.5]),
                                  ([0.0, 0.0], [1.0, -0.9, 0.2]),
                                  ([0.5, 0.25], [2.0]),
                                  ([0.0, 1.0, 0.0], [1.0, -1.2, 0.5, -0.1])])
@pytest.mark.parametrize("channels", [1, 2, 3])
def test_iir_filter_routes(b, a, channels):
    rng = np.random.default_rng(channels)
    for N in (1, 5, 2001, recursions.BLOCK + 3):
        x = rng.standard_normal((channels, N))
        y = iir_filter(b, a, x)
        ref = scipy.signal.lfilter(b, a, x)
        bound = np.abs(b).sum() / abs(a[0]) * _l1([1.0], np.asarray(a) / a[0], N) \
            * np.abs(x).max()
        assert np.abs(y - ref).max() <= TOL * max(bound, 1e-300), (b, a, N)


def test_input_left_alone_and_batches_along_any_axis():
    rng = np.random.default_rng(9)
    sos = scipy.signal.butter(2, 0.3, output="sos")
    x = rng.standard_normal((3, 700, 2))
    x.setflags(write=False)
    y = sos_filter(sos, x, axis=1)
    np.testing.assert_allclose(y, scipy.signal.sosfilt(sos, x, axis=1), rtol=0,
                               atol=1e-13 * _bound(sos, x.reshape(-1, 700).T))
    assert y.shape == x.shape
    v = rng.standard_normal(20)
    before = v.copy()
    sos_filter(sos, v)
    np.testing.assert_array_equal(v, before)


@pytest.mark.parametrize("N", [63, 64, 65, 1000, 1001])
@pytest.mark.parametrize("channels", [1, 2, 3])
def test_cascade_blocks_carry_the_state(monkeypatch, N, channels):
    """Blocks of 64 samples: every signal's last samples cross each boundary (sections with
    their FIR inputs and outputs, an IIR filter of order 6), as in one pass."""
    monkeypatch.setattr(recursions, "CASCADE_BLOCK", 64)
    rng = np.random.default_rng(N + 10 * channels)
    x = rng.standard_normal((N, channels))
    sos = _random_sos(rng, 5, near=True)
    ref = scipy.signal.sosfilt(sos, x, axis=0)
    assert np.abs(sos_filter(sos, x, axis=0) - ref).max() <= TOL * _bound(sos, x)
    a = np.real(np.poly(_poles(rng, 6, near=False)))
    b = rng.standard_normal(4)
    ref = scipy.signal.lfilter(b, a, x, axis=0)
    bound = np.abs(b).sum() * _l1([1.0], a, N) * np.abs(x).max()
    assert np.abs(iir_filter(b, a, x, axis=0) - ref).max() <= TOL * bound

