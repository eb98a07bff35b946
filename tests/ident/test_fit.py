"""Vector fitting with a common pole set: exact recovery, stability, order choice, noise floor."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import direct_freqresp, random_stable_model

import mimoilc as mi
from mimoilc import FRF
from mimoilc.ident.fit import fit_frf

TS = 1e-3


def test_exact_recovery_mimo(rng):
    g = random_stable_model(rng, 8, 2, 2, Ts=TS, radius=0.95)
    w = np.linspace(0.01, 3.1, 300)
    fit = fit_frf(FRF.from_model(g, w), 8)
    assert fit.max_rel_error < 1e-8
    assert fit.model.is_stable()
    # the common poles are the system's poles
    np.testing.assert_allclose(np.sort_complex(fit.poles), np.sort_complex(g.poles()),
                               atol=1e-6)
    # independent evaluation of the fitted model off the fitting grid
    wo = np.linspace(0.02, 3.0, 37)
    m = fit.model
    np.testing.assert_allclose(direct_freqresp(m.A, m.B, m.C, m.D, wo), g.freqresp(wo),
                               atol=1e-7 * np.abs(g.freqresp(wo)).max())


def test_stable_poles_enforced_for_unstable_data():
    # data of an unstable pole (1.2): the fit reflects it and stays stable
    un = mi.StateSpaceModel([[1.2]], [[1.0]], [[1.0]], [[0.0]], TS)
    w = np.linspace(0.01, 3.1, 200)
    fit = fit_frf(FRF(w, un.freqresp(w), TS), 1)
    assert fit.model.is_stable() and np.max(np.abs(fit.poles)) < 1
    # no stable model of order 1 matches the unstable response: the error is reported, large
    assert fit.max_rel_error > 0.1


def test_auto_order_reaches_noise_floor(rng):
    g = random_stable_model(rng, 6, 2, 2, Ts=TS, radius=0.9)
    w = np.linspace(0.01, 3.1, 250)
    H = g.freqresp(w)
    std = 1e-3 * np.abs(H).max(axis=(1, 2))[:, None, None] * np.ones((1, 2, 2))
    noisy = H + std * (rng.standard_normal(H.shape) + 1j * rng.standard_normal(H.shape)) / np.sqrt(2)
    fit = fit_frf(FRF(w, noisy, TS, std))
    orders = [o for o, _ in fit.tried]
    assert orders == sorted(orders) and orders[0] == 2
    assert fit.max_rel_error <= 3 * np.median(fit.rel_std) or fit.order == orders[-1]
    s = fit.summary()
    assert s["fraction_within_3_std"] >= 0.9
    # errors decrease with order up to the chosen one
    assert fit.tried[-1][1] < fit.tried[0][1]


def test_plot_written_atomically(rng, tmp_path):
    pytest.importorskip("matplotlib")
    g = random_stable_model(rng, 2, 1, 1, Ts=TS, radius=0.8)
    w = np.linspace(0.01, 3.1, 50)
    fit = fit_frf(FRF(w, g.freqresp(w), TS, np.full((50, 1, 1), 1e-3)), 2)
    fit.plot(tmp_path / "fit.png")
    assert [p.name for p in tmp_path.iterdir()] == ["fit.png"]
