"""Criteria maxima on the grid's endpoints: DC (``w = 0``) and Nyquist (``w = pi``).

Closed form on a 9-point grid. With the FIR process sensitivities ``G = (1 +- z^-1) / 2`` and
``L = 3`` (``Q = I``), ``|1 - L G(e^{jw})| = sqrt(2.5 +- 1.5 cos w)``: strictly monotone in ``w``,
with its maximum 2 at ``w = 0`` (lowpass ``G``) or at ``w = pi`` (highpass ``G``). Dropping
either endpoint from the maximum gives ``sqrt(2.5 + 1.5 cos(pi / 8)) = 1.971`` instead.
"""

from __future__ import annotations

import numpy as np
import pytest

from mimoilc import PreviewFilter, StateSpaceModel, ZeroPhaseFilter, default_grid, e3, e6, e7, e8

TS = 1e-3
W9 = np.linspace(0.0, np.pi, 9)


def _fir(sign, n_channels=1, c=0.5):
    """``(1 / 2 + sign c z^-1) I``: one delay state per channel."""
    n = n_channels
    return StateSpaceModel(np.zeros((n, n)), np.eye(n), sign * c * np.eye(n),
                           0.5 * np.eye(n), TS)


def _gain(k, n_channels=1):
    return PreviewFilter(StateSpaceModel.gain(k * np.eye(n_channels), TS), 0)


def _closed_form(sign, w):
    return np.sqrt(2.5 + sign * 1.5 * np.cos(w))


@pytest.mark.parametrize("criterion", [e3, e6, e7, e8])
@pytest.mark.parametrize("n_channels", [1, 2])
@pytest.mark.parametrize("sign,worst", [(1.0, 0.0), (-1.0, np.pi)])
def test_maximum_on_an_endpoint(criterion, n_channels, sign, worst):
    res = criterion(_fir(sign, n_channels), _gain(3.0, n_channels), None, W9)
    np.testing.assert_allclose(res.values, _closed_form(sign, W9), rtol=1e-12)
    assert res.max == pytest.approx(2.0, rel=1e-12)
    assert res.worst_w == worst
    assert res.worst_hz == pytest.approx(worst / (2 * np.pi * TS), rel=1e-12, abs=1e-12)
    assert res.margin == pytest.approx(-1.0, rel=1e-12)
    assert not res.holds


def test_scalar_q_keeps_the_dc_maximum():
    # |q(1)|^2 = 1 for a Butterworth q: the DC maximum is unchanged by Q, the Nyquist end is 0
    q = ZeroPhaseFilter.butterworth(2, 0.5 * np.pi, 1, TS)
    for res in (e3(_fir(1.0), _gain(3.0), q, W9), e8(_fir(1.0), _gain(3.0), q, W9)):
        assert res.max == pytest.approx(2.0, rel=1e-12)
        assert res.worst_w == 0.0
        assert res.values[-1] == pytest.approx(0.0, abs=1e-12)


def test_holds_when_below_one_everywhere():
    # G = 1/2 + z^-1 / 4, L = 1: |1/2 - e^{-jw} / 4| rises from 1/4 at DC to 3/4 at Nyquist
    res = e3(_fir(1.0, c=0.25), _gain(1.0), None, W9)
    np.testing.assert_allclose(res.values, np.abs(0.5 - 0.25 * np.exp(-1j * W9)), rtol=1e-12)
    assert res.max == pytest.approx(0.75, rel=1e-12)
    assert res.worst_w == np.pi
    assert res.holds and res.margin == pytest.approx(0.25, rel=1e-12)


@pytest.mark.parametrize("n", [9, 100, 4000])
def test_default_grid_contains_both_endpoints(n):
    w = default_grid(n)
    assert w[0] == 0.0 and w[-1] == np.pi
    assert np.all(np.diff(w) > 0)
