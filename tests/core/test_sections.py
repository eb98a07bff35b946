"""Filter design in sections (:mod:`mimoilc.core.sections`) against ``scipy.signal``.

The Butterworth sections must equal ``scipy.signal.butter(order, wn, output="sos")`` to rounding,
section order, pole-zero pairing and gain placement included (stored ``Q`` files and printed
cut-offs depend on them); ``tf2sos``, ``tf2ss``, ``sos2tf`` likewise on random filters; the
realisation of a cascade against the transfer function evaluated directly.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import scipy.signal

from mimoilc.core.filters import ZeroPhaseFilter
from mimoilc.core.sections import butter_sos, sos2tf, sos_ss, tf2sos, tf2ss, zpk2sos
from mimoilc.errors import ImproperSystemError, OptionError, ShapeError

EPS = np.finfo(float).eps


def _close(x, ref, k: float = 4.0) -> bool:
    """Equal up to ``k`` ulps of the largest entry (in practice: bit for bit)."""
    x, ref = np.asarray(x), np.asarray(ref)
    return x.shape == ref.shape and np.abs(x - ref).max() <= k * EPS * np.abs(ref).max()


@pytest.mark.parametrize("order", range(1, 13))
def test_butter_sos_is_scipys(order):
    rng = np.random.default_rng(order)
    for wn in np.r_[1e-6, 1e-4, 0.01, 0.5, 0.9, 0.9999, rng.uniform(1e-5, 0.999, 40)]:
        ref = scipy.signal.butter(order, wn, output="sos")
        assert _close(butter_sos(order, wn), ref), (order, wn)


def test_zero_phase_filter_uses_scipys_sections():
    Q = ZeroPhaseFilter.butterworth(4, n_channels=2, Ts=1e-3, cutoff_hz=17.727806894727134)
    assert _close(Q.sos, scipy.signal.butter(4, Q.cutoff / np.pi, output="sos"))
    b, a = scipy.signal.sos2tf(Q.sos)
    assert _close(Q.b, b) and _close(Q.a, a)


def test_butter_sos_refuses_bad_arguments():
    for order, wn in [(0, 0.3), (2.5, 0.3), (2, 0.0), (2, 1.0), (2, -0.1), (2, np.nan)]:
        with pytest.raises(OptionError):
            butter_sos(order, wn)


def _random_tf(rng):
    nb, na = int(rng.integers(1, 9)), int(rng.integers(1, 9))
    b = rng.standard_normal(nb) * 10 ** rng.uniform(-3, 3)
    poles = rng.uniform(0.05, 0.99, na - 1) * np.exp(1j * rng.uniform(0, np.pi, na - 1))
    a = np.real(np.poly(np.r_[poles[: (na - 1) // 2], np.conj(poles[: (na - 1) // 2]),
                              poles.real[(na - 1) // 2 * 2:]]))
    return b, a * rng.uniform(0.5, 2.0)


def test_tf2sos_is_scipys_on_random_filters():
    rng = np.random.default_rng(20)
    for _ in range(400):
        b, a = _random_tf(rng)
        ref = scipy.signal.tf2sos(b, a)
        assert _close(tf2sos(b, a), ref), (b, a)


def test_zpk2sos_pairs_as_scipy_with_mixed_roots():
    rng = np.random.default_rng(21)
    for _ in range(300):
        nz, n_pairs, n_real = (int(v) for v in rng.integers(0, 5, 3))
        pc = rng.uniform(0.1, 0.999, n_pairs) * np.exp(1j * rng.uniform(0.01, 3.1, n_pairs))
        p = np.r_[pc, pc.conj(), rng.uniform(-0.99, 0.99, n_real)]
        zc = rng.standard_normal(nz // 2) + 1j * rng.standard_normal(nz // 2)
        z = np.r_[zc, zc.conj(), rng.standard_normal(nz % 2)]
        k = rng.uniform(-5, 5)
        ref = scipy.signal.zpk2sos(z, p, k)
        assert _close(zpk2sos(z, p, k), ref), (z, p, k)
    np.testing.assert_array_equal(zpk2sos([], [], 3.0), scipy.signal.zpk2sos([], [], 3.0))
    with pytest.raises(ShapeError, match="conjugate"):
        zpk2sos([], [0.5j], 1.0)


def test_sos2tf_is_scipys():
    rng = np.random.default_rng(22)
    for order in range(1, 9):
        sos = scipy.signal.butter(order, rng.uniform(0.01, 0.9), output="sos")
        b, a = sos2tf(sos)
        rb, ra = scipy.signal.sos2tf(sos)
        np.testing.assert_array_equal(b, rb)
        np.testing.assert_array_equal(a, ra)
    with pytest.raises(ShapeError):
        sos2tf(np.ones((1, 5)))


@pytest.mark.parametrize("num, den", [([1.0, 2.0, 1.0], [1.0, -1.5, 0.7]),
                                      ([0.0, 1.0, 0.5], [1.0, -0.5, 0.0]),
                                      ([2.0], [1.0]), ([3.0], [2.0, 0.4, 0.1]),
                                      ([1.0, 0.3], [1.0, -0.2, 0.1]),
                                      ([0.5, 0.25], [2.0, -1.0])])
def test_tf2ss_is_scipys(num, den):
    if num[0] == 0:  # scipy strips the leading zero of the numerator and says so
        with pytest.warns(scipy.signal.BadCoefficients, match="numerator"):
            ref = scipy.signal.tf2ss(num, den)
    else:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            ref = scipy.signal.tf2ss(num, den)
    out = tf2ss(num, den)
    for x, r in zip(out, ref, strict=True):
        np.testing.assert_array_equal(x, r)


def test_tf2ss_refuses_improper():
    with pytest.raises(ImproperSystemError):
        tf2ss([1.0, 0.0, 1.0], [1.0, 0.5])


@pytest.mark.parametrize("order", [1, 2, 3, 6])
def test_sos_ss_realises_the_cascade(order):
    sos = scipy.signal.butter(order, 0.07, output="sos")
    A, B, C, D = sos_ss(sos)
    w = np.linspace(0.0, np.pi, 30)
    ref = scipy.signal.sosfreqz(sos, w)[1]
    H = np.array([(C @ np.linalg.solve(np.exp(1j * x) * np.eye(A.shape[0]) - A, B) + D)[0, 0]
                  for x in w])
    np.testing.assert_allclose(H, ref, rtol=1e-9, atol=1e-12)
    assert A.shape == (2 * sos.shape[0],) * 2
