"""Zero-phase filters on the paths the main filter tests do not take: diagonal ``Q``,
validation of coefficients, ``squared``/``identity``/``to_model``, and ``PreviewFilter.diagonal``.

References: scipy's ``lfilter`` run forward then backward on each channel by hand, ``freqz``
for responses, and the defining formulas. Added for mutants of ``core/filters.py`` that
survived the earlier suite (benchmarks/mutation).
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

from mimoilc import PreviewFilter, StateSpaceModel, ZeroPhaseFilter
from mimoilc.core.filters import DiagonalZeroPhaseFilter
from mimoilc.errors import DesignError, MimoIlcError, ShapeError

TS = 1e-3


def _zero_phase_by_hand(b, a, x, passes="forward-backward"):
    if passes == "forward-backward":
        return scipy.signal.lfilter(b, a, scipy.signal.lfilter(b, a, x)[::-1])[::-1]
    return scipy.signal.lfilter(b, a, scipy.signal.lfilter(b, a, x[::-1])[::-1])


@pytest.mark.parametrize("passes", ["forward-backward", "backward-forward"])
def test_diagonal_q_filters_each_channel_with_its_own_filter(rng, passes):
    Q = DiagonalZeroPhaseFilter.butterworth([1, 3], [0.2, 0.6], TS, passes)
    assert Q.n_channels == 2 and Q.shape == (2, 2) and Q.Ts == TS and Q.passes == passes
    assert not Q.is_squared
    x = rng.standard_normal((64, 2))
    y = Q.apply(x)
    for i, (order, wc) in enumerate([(1, 0.2), (3, 0.6)]):
        b, a = scipy.signal.butter(order, wc / np.pi)
        np.testing.assert_allclose(y[:, i], _zero_phase_by_hand(b, a, x[:, i], passes),
                                   rtol=1e-9, atol=1e-12)
    w = np.linspace(0.0, np.pi, 7)
    F = Q.freqresp(w)
    for i, (order, wc) in enumerate([(1, 0.2), (3, 0.6)]):
        b, a = scipy.signal.butter(order, wc / np.pi)
        np.testing.assert_allclose(F[:, i, i], np.abs(scipy.signal.freqz(b, a, w)[1]) ** 2,
                                   rtol=1e-9, atol=1e-14)
    assert np.all(F[:, 0, 1] == 0)
    other = "backward-forward" if passes == "forward-backward" else "forward-backward"
    assert Q.with_passes(other).passes == other


def test_diagonal_q_validation():
    with pytest.raises(ShapeError, match="2 orders for 3 cut-offs"):
        DiagonalZeroPhaseFilter.butterworth([1, 2], [0.1, 0.2, 0.3], TS)
    a = ZeroPhaseFilter.butterworth(1, 0.2, 1, TS)
    with pytest.raises(ShapeError, match="share Ts and the pass order"):
        DiagonalZeroPhaseFilter((a, a.with_passes("backward-forward")))
    with pytest.raises(ShapeError, match="share Ts"):
        DiagonalZeroPhaseFilter((a, ZeroPhaseFilter.butterworth(1, 0.2, 1, 2 * TS)))
    with pytest.raises(ShapeError, match="single-channel"):
        DiagonalZeroPhaseFilter((ZeroPhaseFilter.butterworth(1, 0.2, 2, TS),))
    assert DiagonalZeroPhaseFilter((a, a)).n_channels == 2  # equal channels are fine
    assert DiagonalZeroPhaseFilter.butterworth([2, 2], [0.1, 0.2], TS, squared=True).is_squared


def test_butterworth_needs_channels_and_ts():
    with pytest.raises(MimoIlcError, match="needs n_channels and Ts"):
        ZeroPhaseFilter.butterworth(2, 0.1, None, TS)
    with pytest.raises(MimoIlcError, match="needs n_channels and Ts"):
        ZeroPhaseFilter.butterworth(2, 0.1, 1, None)


def test_coefficients_are_normalised_and_checked(rng):
    # b, a given with a[0] = 2: stored divided by a[0]; response unchanged
    q = ZeroPhaseFilter([0.4, 0.2], [2.0, -1.0], 1, TS)
    np.testing.assert_allclose(q.a, [1.0, -0.5])
    np.testing.assert_allclose(q.b, [0.2, 0.1])
    x = rng.standard_normal((30, 1))
    np.testing.assert_allclose(q.apply(x)[:, 0],
                               _zero_phase_by_hand([0.2, 0.1], [1.0, -0.5], x[:, 0]), rtol=1e-12)
    w = np.linspace(0.0, np.pi, 9)  # the b, a route of the responses
    ref = scipy.signal.freqz([0.2, 0.1], [1.0, -0.5], w)[1]
    np.testing.assert_allclose(q.causal_response(w), ref, rtol=1e-12)
    np.testing.assert_allclose(q.scalar_response(w), np.abs(ref) ** 2, rtol=1e-12)
    np.testing.assert_allclose(q.freqresp(w)[:, 0, 0], np.abs(ref) ** 2, rtol=1e-12)
    # a pure gain (b, a of size 1) scales by b^2 (both passes)
    g = ZeroPhaseFilter([3.0], [1.0], 1, TS)
    np.testing.assert_allclose(g.apply(x), 9.0 * x)
    with pytest.raises(DesignError, match="stable"):
        ZeroPhaseFilter([1.0], [1.0, -1.0], 1, TS)  # pole at z = 1
    with pytest.raises(DesignError, match="stable"):
        ZeroPhaseFilter(None, None, 1, TS, sos=[[1.0, 0.0, 0.0, 1.0, -1.0, 0.0]])  # on the circle
    ZeroPhaseFilter(None, None, 1, TS, sos=[[1.0, 0.0, 0.0, 1.0, -0.999, 0.0]])  # inside: fine
    with pytest.raises(ShapeError, match="a\\[0\\]"):
        ZeroPhaseFilter([1.0], [0.0, 1.0], 1, TS)
    with pytest.raises(ShapeError, match="n_channels"):
        ZeroPhaseFilter([1.0], [1.0], 0, TS)


def test_identity_and_squared():
    x = np.arange(12.0).reshape(6, 2)
    np.testing.assert_array_equal(ZeroPhaseFilter.identity(2, TS).apply(x), x)
    q = ZeroPhaseFilter.butterworth(2, 0.3, 1, TS)
    q2 = q.squared()
    assert q2.is_squared and q2.order == 2 and q2.cutoff == 0.3
    w = np.linspace(0, np.pi, 9)
    np.testing.assert_allclose(q2.scalar_response(w), q.scalar_response(w) ** 2, rtol=1e-10,
                               atol=1e-15)
    q4 = q2.squared()  # squaring again: described by its coefficients only
    assert not q4.is_squared and q4.order is None and q4.cutoff is None
    np.testing.assert_allclose(q4.scalar_response(w), q.scalar_response(w) ** 4, rtol=1e-9,
                               atol=1e-15)
    # the b, a route of squared()
    p = ZeroPhaseFilter([0.5], [1.0, -0.5], 1, TS, order=1, cutoff=1.0)
    p2 = p.squared()
    assert p2.is_squared and p2.order == 1
    np.testing.assert_allclose(p2.a, [1.0, -1.0, 0.25])


@pytest.mark.parametrize("n", [1, 3])
def test_to_model_is_the_causal_part_per_channel(n):
    q = ZeroPhaseFilter.butterworth(2, 0.4, n, TS)
    m = q.to_model()
    assert m.shape == (n, n) and m.Ts == TS
    w = np.linspace(0, 3.0, 11)
    b, a = scipy.signal.butter(2, 0.4 / np.pi)
    ref = scipy.signal.freqz(b, a, w)[1]
    G = m.freqresp(w)
    for i in range(n):
        np.testing.assert_allclose(G[:, i, i], ref, rtol=1e-9, atol=1e-12)
    if n > 1:
        assert np.max(np.abs(G[:, 0, 1])) < 1e-12


def test_preview_filter_diagonal_combines_loops(rng):
    l1 = PreviewFilter(StateSpaceModel.from_zpk([], [0.5], 1.0, TS), 1)
    l2 = PreviewFilter(StateSpaceModel.gain(2.0, TS), 3)
    L = PreviewFilter.diagonal([l1, l2])
    assert L.shape == (2, 2) and L.preview == 3
    e = rng.standard_normal((50, 2))
    y = L.apply(e)
    # loop 1 is delayed to the common preview 3: equal except the zero-padded last 3 samples
    np.testing.assert_allclose(y[:-3, 0], l1.apply(e[:, :1])[:-3, 0], rtol=1e-10, atol=1e-12)
    np.testing.assert_array_equal(y[-3:], 0.0)
    np.testing.assert_allclose(y[:, 1], l2.apply(e[:, 1:])[:, 0], rtol=1e-10, atol=1e-12)
    w = np.linspace(0, np.pi, 5)
    F = L.freqresp(w)
    np.testing.assert_allclose(F[:, 0, 0], l1.freqresp(w)[:, 0, 0], rtol=1e-10)
    np.testing.assert_allclose(F[:, 1, 1], 2.0 * np.exp(3j * w), rtol=1e-10)
    with pytest.raises(ShapeError):
        PreviewFilter.diagonal([])
