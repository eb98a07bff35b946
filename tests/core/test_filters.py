"""PreviewFilter (L = z^p Lbar) and ZeroPhaseFilter (Q = |q_c|^2): time domain vs frequency domain.

Independent references: scipy.signal.freqz for |q_c|^2, a Toeplitz matrix built with
scipy.linalg.toeplitz from lfilter's impulse response for the finite-trial operator T^T T, and
steady-state sinusoids on long signals (away from the edges) for the frequency responses.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
import scipy.signal

from mimoilc import (
    ContinuousTimeError,
    DesignError,
    NonFiniteError,
    OptionError,
    PreviewFilter,
    SamplingTimeError,
    ShapeError,
    StateSpaceModel,
    ZeroPhaseFilter,
)

N_LONG = 6000
MID = slice(2000, 4000)  # far from both edges: transients of the filters below are ~1e-8 there


def _sinusoid_fit(y, w0, k):
    """Least-squares amplitude*exp(j phase) of y[k] ~ Re(c e^{j w0 k})."""
    X = np.column_stack([np.cos(w0 * k), -np.sin(w0 * k)])
    a, b = np.linalg.lstsq(X, y, rcond=None)[0]
    return a + 1j * b


@pytest.fixture
def lbar():
    # a stable, proper, non-trivial causal part with complex poles
    return StateSpaceModel.from_zpk([0.4, -0.6], [0.7 + 0.2j, 0.7 - 0.2j, 0.3], 0.8, 1e-3)


# ----------------------------------------------------------------------------- PreviewFilter
@pytest.mark.parametrize("preview", [0, 1, 4])
@pytest.mark.parametrize("w0", [0.05, 0.7, 2.5])
def test_preview_filter_sinusoid_matches_freqresp(lbar, preview, w0):
    L = PreviewFilter(lbar, preview)
    k = np.arange(N_LONG)
    y = L.apply(np.cos(w0 * k))[:, 0]
    c = _sinusoid_fit(y[MID], w0, k[MID])
    np.testing.assert_allclose(c, L.freqresp([w0])[0, 0, 0], rtol=1e-8, atol=1e-10)
    # and the samples themselves (not just the fit)
    ref = np.real(L.freqresp([w0])[0, 0, 0] * np.exp(1j * w0 * k[MID]))
    np.testing.assert_allclose(y[MID], ref, atol=1e-8)


def test_preview_filter_shifts_and_zero_pads_the_tail(lbar, rng):
    p = 3
    e = rng.standard_normal((40, 1))
    y = PreviewFilter(lbar, p).apply(e)
    causal = lbar.simulate(e)
    np.testing.assert_allclose(y[:-p], causal[p:], atol=1e-14)
    np.testing.assert_array_equal(y[-p:], 0.0)
    # preview longer than the trial: everything is padding
    np.testing.assert_array_equal(PreviewFilter(lbar, 50).apply(e), 0.0)


def test_preview_filter_freqresp_is_phase_advance(lbar):
    w = np.linspace(0, np.pi, 33)
    np.testing.assert_allclose(PreviewFilter(lbar, 5).freqresp(w),
                               np.exp(5j * w)[:, None, None] * lbar.freqresp(w), rtol=1e-12)


def test_preview_filter_diagonal_keeps_each_loop(lbar, rng):
    l2 = StateSpaceModel.from_zpk([], [0.5], 0.5, 1e-3)
    L1, L2 = PreviewFilter(lbar, 1), PreviewFilter(l2, 3)
    D = PreviewFilter.diagonal([L1, L2])
    assert D.preview == 3 and D.shape == (2, 2)
    w = np.linspace(0, np.pi, 65)
    F = D.freqresp(w)
    np.testing.assert_allclose(F[:, 0, 0], L1.freqresp(w)[:, 0, 0], rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(F[:, 1, 1], L2.freqresp(w)[:, 0, 0], rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(F[:, 0, 1], 0.0, atol=1e-14)
    np.testing.assert_allclose(F[:, 1, 0], 0.0, atol=1e-14)
    # in the time domain: equal per channel except the tail padding of the larger preview
    e = rng.standard_normal((60, 2))
    y = D.apply(e)
    np.testing.assert_allclose(y[:, 1], L2.apply(e[:, 1])[:, 0], atol=1e-13)
    np.testing.assert_allclose(y[:-3, 0], L1.apply(e[:, 0])[:-3, 0], atol=1e-13)
    np.testing.assert_array_equal(y[-3:, 0], 0.0)


def test_preview_filter_validation(lbar):
    for bad in (-1, 1.5):
        with pytest.raises(ShapeError):
            PreviewFilter(lbar, bad)
    with pytest.raises(ShapeError):
        PreviewFilter.diagonal([])
    L = PreviewFilter(lbar, 1)
    with pytest.raises(ShapeError):
        L.apply(np.ones((10, 2)))
    with pytest.raises(NonFiniteError):
        L.apply(np.array([1.0, np.inf]))
    assert L.is_stable()
    assert not PreviewFilter(StateSpaceModel([[1.1]], [[1]], [[1]], [[0]], 1e-3)).is_stable()


# ----------------------------------------------------------------------------- ZeroPhaseFilter
@pytest.mark.parametrize("order, wc", [(1, 0.3), (2, 0.05 * np.pi), (4, 1.5)])
def test_zero_phase_response_is_freqz_magnitude_squared(order, wc):
    Q = ZeroPhaseFilter.butterworth(order, wc, 2, 1e-3)
    w = np.linspace(0, np.pi, 513)
    b, a = scipy.signal.butter(order, wc / np.pi)
    _, h = scipy.signal.freqz(b, a, worN=w)
    F = Q.freqresp(w)
    assert F.shape == (513, 2, 2)
    np.testing.assert_allclose(F[:, 0, 0], np.abs(h) ** 2, rtol=1e-9, atol=1e-14)
    np.testing.assert_allclose(F[:, 0, 1], 0.0)
    # zero phase: real and non-negative
    assert np.all(np.abs(F.imag) == 0.0) and np.all(F.real[:, 0, 0] >= 0)
    np.testing.assert_allclose(Q.causal_response(w), h, rtol=1e-9, atol=1e-14)
    # Butterworth |q_c|^2 = 1/2 at the cut-off (Q is -6 dB there)
    assert Q.scalar_response([wc])[0] == pytest.approx(0.5, rel=1e-9)


def test_zero_phase_apply_equals_t_transpose_t(rng):
    Q = ZeroPhaseFilter.butterworth(3, 0.4, 2, 1.0)
    N = 120
    imp = np.zeros(N)
    imp[0] = 1.0
    h = scipy.signal.lfilter(Q.b, Q.a, imp)
    T = scipy.linalg.toeplitz(h, np.zeros(N))  # lower triangular Toeplitz of q_c
    x = rng.standard_normal((N, 2))
    np.testing.assert_allclose(Q.apply(x), (T.T @ T) @ x, rtol=1e-11, atol=1e-13)


@pytest.mark.parametrize("w0", [0.02, 0.25, 0.6])
def test_zero_phase_long_sinusoid_gain(w0):
    Q = ZeroPhaseFilter.butterworth(2, 0.3, 1, 1.0)
    k = np.arange(N_LONG)
    y = Q.apply(np.sin(w0 * k))[:, 0]
    g = Q.scalar_response([w0])[0]
    np.testing.assert_allclose(y[MID], g * np.sin(w0 * k[MID]), atol=1e-9)


def test_zero_phase_squared_and_identity(rng):
    Q = ZeroPhaseFilter.butterworth(2, 0.2, 1, 1.0)
    w = np.linspace(0, np.pi, 100)
    np.testing.assert_allclose(Q.squared().scalar_response(w), Q.scalar_response(w) ** 2,
                               rtol=1e-9, atol=1e-15)
    # finite trial: q_c^2 forward then backward is (T T)^T (T T), not (T^T T)^2
    N = 30
    imp = np.zeros(N)
    imp[0] = 1.0
    T = scipy.linalg.toeplitz(scipy.signal.lfilter(Q.b, Q.a, imp), np.zeros(N))
    x = rng.standard_normal((N, 1))
    np.testing.assert_allclose(Q.squared().apply(x), (T @ T).T @ (T @ T) @ x,
                               rtol=1e-9, atol=1e-12)
    I = ZeroPhaseFilter.identity(3, 1.0)
    np.testing.assert_array_equal(I.apply(np.ones((5, 3))), 1.0)
    np.testing.assert_array_equal(I.freqresp([0.3])[0], np.eye(3))


def test_zero_phase_to_model_is_causal_part():
    Q = ZeroPhaseFilter.butterworth(2, 0.4, 2, 1e-3)
    w = np.linspace(0, np.pi, 50)
    G = Q.to_model().freqresp(w)
    np.testing.assert_allclose(G[:, 1, 1], Q.causal_response(w), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(G[:, 0, 1], 0.0, atol=1e-12)
    assert Q.cutoff_hz == pytest.approx(0.4 / (2 * np.pi * 1e-3))


@pytest.mark.parametrize("order, wc", [(0, 0.3), (2.5, 0.3), (-1, 0.3), (2, 0.0), (2, np.pi),
                                       (2, -0.1), (2, np.nan), (2, 4.0)])
def test_butterworth_argument_errors(order, wc):
    with pytest.raises((OptionError, NonFiniteError)):  # option values, not shapes
        ZeroPhaseFilter.butterworth(order, wc, 1, 1.0)


def test_butterworth_cutoff_in_hz_is_the_same_filter():
    Ts = 1e-3
    a = ZeroPhaseFilter.butterworth(3, 2 * np.pi * 40.0 * Ts, 2, Ts)
    b = ZeroPhaseFilter.butterworth(3, n_channels=2, Ts=Ts, cutoff_hz=40.0)
    np.testing.assert_allclose(b.sos, a.sos, rtol=1e-14, atol=0)
    assert b.cutoff_hz == pytest.approx(40.0, rel=1e-14)
    with pytest.raises(OptionError):
        ZeroPhaseFilter.butterworth(3, 0.3, 2, Ts, cutoff_hz=40.0)  # both
    with pytest.raises(OptionError):
        ZeroPhaseFilter.butterworth(3, n_channels=2, Ts=Ts, cutoff_hz=600.0)  # above Nyquist


def test_zero_phase_validation():
    with pytest.raises(DesignError):
        ZeroPhaseFilter([1.0], [1.0, -1.5], 1, 1.0)  # unstable q_c
    with pytest.raises(NonFiniteError):
        ZeroPhaseFilter([np.nan], [1.0], 1, 1.0)
    with pytest.raises(ShapeError):
        ZeroPhaseFilter([1.0], [0.0, 1.0], 1, 1.0)
    with pytest.raises(ShapeError):
        ZeroPhaseFilter([1.0], [1.0], 0, 1.0)
    with pytest.raises(ContinuousTimeError):
        ZeroPhaseFilter([1.0], [1.0], 1, 0.0)
    with pytest.raises(SamplingTimeError):
        ZeroPhaseFilter([1.0], [1.0], 1, -1.0)
    Q = ZeroPhaseFilter.butterworth(2, 0.3, 2, 1.0)
    with pytest.raises(ShapeError):
        Q.apply(np.ones((10, 3)))


@pytest.mark.parametrize("order", [1, 2, 3, 4])
@pytest.mark.parametrize("cutoff", [0.005, 0.2, 2.0])
def test_butterworth_gain_closed_form_matches_freqz(order, cutoff):
    """The closed-form |q_c|^2 used by Q tuning equals scipy's freqz of butter (sos form)."""
    import scipy.signal

    from mimoilc.core.filters import butterworth_gain

    w = np.linspace(0.0, np.pi, 513)
    sos = scipy.signal.butter(order, cutoff / np.pi, output="sos")
    _, h = scipy.signal.sosfreqz(sos, worN=w)
    assert np.allclose(butterworth_gain(order, cutoff, w), np.abs(h) ** 2, atol=1e-10)


def test_backward_forward_passes_equal_t_t_transpose_and_same_response():
    """passes="backward-forward" applies T T^T on a trial; |Q| on the circle is unchanged."""
    import scipy.linalg
    import scipy.signal

    from mimoilc import ZeroPhaseFilter

    N = 120
    fb = ZeroPhaseFilter.butterworth(3, 0.2, 1, 1e-3)
    bf = fb.with_passes("backward-forward")
    imp = np.zeros(N)
    imp[0] = 1.0
    h = scipy.signal.lfilter(*scipy.signal.butter(3, 0.2 / np.pi), imp)
    T = scipy.linalg.toeplitz(h, np.r_[h[0], np.zeros(N - 1)])
    X = np.random.default_rng(3).standard_normal((N, 1))
    assert np.allclose(bf.apply(X), T @ T.T @ X, atol=1e-12)
    assert np.allclose(fb.apply(X), T.T @ T @ X, atol=1e-12)
    assert not np.allclose(T @ T.T, T.T @ T)  # the two orders differ at the edges
    w = np.linspace(0, np.pi, 50)
    assert np.allclose(bf.freqresp(w), fb.freqresp(w))
    assert bf.squared().passes == "backward-forward"
    with pytest.raises(ShapeError):
        fb.with_passes("sideways")
