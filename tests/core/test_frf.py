"""FRF: construction from a model and from measured data in Hz, and validation of bad data."""

from __future__ import annotations

import control
import numpy as np
import pytest
from conftest import direct_freqresp

from mimoilc import FRF, ContinuousTimeError, NonFiniteError, SamplingTimeError, ShapeError
from mimoilc.core.frf import response_on


def test_from_model_equals_direct_evaluation(mimo14):
    w = np.linspace(0, np.pi, 101)
    f = FRF.from_model(mimo14, w)
    assert f.shape == (2, 2) and f.Ts == mimo14.Ts
    np.testing.assert_allclose(f.data, direct_freqresp(mimo14.A, mimo14.B, mimo14.C, mimo14.D, w),
                               rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(f.freqresp(w), f.data)


def test_from_model_accepts_python_control():
    Ts = 1e-3
    tf = control.tf([0.1], [1.0, -0.9], Ts)
    w = np.linspace(0.01, 3.0, 50)
    f = FRF.from_model(tf, w)
    z = np.exp(1j * w)
    np.testing.assert_allclose(f.data[:, 0, 0], 0.1 / (z - 0.9), rtol=1e-10)


def test_from_hz_converts_grid_and_back():
    Ts = 2e-3
    hz = np.array([0.0, 1.0, 10.0, 100.0, 250.0])  # 250 Hz = Nyquist for Ts = 2 ms
    data = np.arange(5) + 1j
    f = FRF.from_hz(hz, data, Ts)
    np.testing.assert_allclose(f.w, 2 * np.pi * hz * Ts)
    assert f.w[-1] == pytest.approx(np.pi)
    np.testing.assert_allclose(f.freq_hz, hz)
    assert f.data.shape == (5, 1, 1)  # 1-D data read as SISO


def test_frf_is_evaluated_only_on_its_own_grid():
    f = FRF([0.1, 0.2], [1.0, 2.0], 1.0)
    with pytest.raises(ShapeError):
        f.freqresp([0.1, 0.25])
    w, d, ts = response_on(f)
    assert ts == 1.0 and d.shape == (2, 1, 1)
    with pytest.raises(SamplingTimeError):
        response_on(f, Ts=2.0)
    with pytest.raises(ShapeError):
        response_on(control.tf([1.0], [1.0, -0.5], 1.0))  # a model needs a grid


@pytest.mark.parametrize("w, data, Ts, err", [
    ([0.1, 0.2], np.ones((3, 1, 1)), 1.0, ShapeError),        # length mismatch
    ([[0.1, 0.2]], np.ones((2, 1, 1)), 1.0, ShapeError),      # 2-D grid
    ([0.2, 0.1], np.ones((2, 1, 1)), 1.0, ShapeError),        # not increasing
    ([0.1, 0.1], np.ones((2, 1, 1)), 1.0, ShapeError),        # repeated
    ([-0.1, 0.1], np.ones((2, 1, 1)), 1.0, ShapeError),       # below 0
    ([0.1, 3.5], np.ones((2, 1, 1)), 1.0, ShapeError),        # above pi
    ([], np.ones((0, 1, 1)), 1.0, ShapeError),                # empty
    ([0.1, 0.2], [1.0, np.nan], 1.0, NonFiniteError),
    ([0.1, np.inf], [1.0, 1.0], 1.0, NonFiniteError),
    ([0.1, 0.2], [1.0, 1.0], 0.0, ContinuousTimeError),
    ([0.1, 0.2], [1.0, 1.0], -1.0, SamplingTimeError),
])
def test_frf_validation(w, data, Ts, err):
    with pytest.raises(err):
        FRF(w, data, Ts)


def test_frf_is_immutable():
    f = FRF([0.1, 0.2], [1.0, 2.0], 1.0)
    with pytest.raises(ValueError):
        f.data[0, 0, 0] = 3.0
