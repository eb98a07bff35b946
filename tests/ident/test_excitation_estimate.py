"""Excitation design and FRF estimation on simulated experiments with known noise."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import direct_freqresp, naive_simulate, random_stable_model

from mimoilc import StateSpaceModel
from mimoilc.errors import OptionError, ShapeError
from mimoilc.ident import NonPeriodicError, estimate_frf, multisine, orthogonal_matrix

TS = 1e-3


def _experiments(g, ex, sigma, rng):
    out = []
    for e in range(ex.u.shape[0]):
        y = naive_simulate(g.A, g.B, g.C, g.D, ex.u[e])
        out.append((ex.u[e], y + sigma * rng.standard_normal(y.shape)))
    return out


@pytest.mark.parametrize("q,n_exp,kind", [(2, 2, "hadamard"), (3, 3, "dft"), (2, 3, "dft"),
                                          (3, 4, "hadamard")])
def test_orthogonal_matrix_rows(q, n_exp, kind):
    T, k = orthogonal_matrix(q, n_exp)
    assert k == kind
    assert T.shape == (q, n_exp)
    np.testing.assert_allclose(T @ T.conj().T, n_exp * np.eye(q), atol=1e-12)
    np.testing.assert_allclose(np.abs(T), 1.0)


@pytest.mark.parametrize("kind", ["random", "schroeder"])
def test_multisine_lines_rms_and_orthogonal_experiments(kind):
    ex = multisine(TS, 3, 200, 2, band=(10.0, 200.0), amplitude=[1.0, 0.5, 2.0], kind=kind)
    # power only on the excited lines, in the band
    X = np.fft.rfft(ex.u[:, :200, :], axis=1)
    k_all = np.flatnonzero(np.sum(np.abs(X) ** 2, axis=(0, 2)) > 1e-18)
    np.testing.assert_array_equal(k_all, ex.lines)
    f = ex.freq_hz
    assert f.min() >= 10.0 - 1e-9 and f.max() <= 200.0 + 1e-9
    # RMS per channel as asked, in every experiment
    for e in range(3):
        np.testing.assert_allclose(np.sqrt(np.mean(ex.u[e] ** 2, axis=0)), [1.0, 0.5, 2.0])
    # the experiments' line spectra are orthogonal: U(k) U(k)^H is diagonal
    U = np.transpose(X[:, ex.lines, :], (1, 2, 0))            # (K, q, E)
    UU = U @ np.conj(np.swapaxes(U, 1, 2))
    off = UU - np.einsum("kii->ki", UU)[:, :, None] * np.eye(3)
    assert np.max(np.abs(off)) < 1e-9 * np.max(np.abs(UU))
    # periodic: periods identical
    np.testing.assert_allclose(ex.u[:, :200], ex.u[:, 200:])


def test_schroeder_crest_factor_lower_than_worst_case():
    ex = multisine(TS, 1, 1000, 1, band=(1.0, 400.0), kind="schroeder")
    u = ex.u[0, :, 0]
    assert np.max(np.abs(u)) / np.sqrt(np.mean(u ** 2)) < 2.0   # all-phases-equal would be ~28


def test_identification_error_within_three_reported_std(rng):
    g = random_stable_model(rng, 6, 2, 3, Ts=TS, radius=0.8)
    ex = multisine(TS, 3, 128, 12, band=(5.0, 450.0), amplitude=[1.0, 2.0, 0.5],
                   detection_every=5)
    sigma = 0.05
    est = estimate_frf(_experiments(g, ex, sigma, rng), 128, TS, transient_periods=2)
    G0 = direct_freqresp(g.A, g.B, g.C, g.D, est.frf.w)
    z = np.abs(est.frf.data - G0) / est.frf.data_std
    assert np.mean(z < 3.0) >= 0.90
    # the std is calibrated, not just large: mean squared normalised error about 1
    assert 0.6 < np.mean(z ** 2) < 1.6
    # noise level: white noise sigma per sample
    np.testing.assert_allclose(est.noise_rms, sigma, rtol=0.1)
    # lines left out on purpose are reported and carry only noise (linear system)
    assert "not excited" in est.dropped_reason
    assert est.unexcited_ratio is not None and est.unexcited_ratio < 3.0
    np.testing.assert_array_equal(est.lines, np.setdiff1d(ex.lines, []))


def test_nonlinearity_shows_on_unexcited_lines(rng):
    g = random_stable_model(rng, 4, 1, 1, Ts=TS, radius=0.7)
    ex = multisine(TS, 1, 256, 6, band=(5.0, 300.0), detection_every=3)
    y = naive_simulate(g.A, g.B, g.C, g.D, ex.u[0])
    y = y + 0.3 * y ** 3 + 1e-4 * rng.standard_normal(y.shape)
    est = estimate_frf([(ex.u[0], y)], 256, TS)
    assert est.unexcited_ratio > 10
    assert any("nonlinearity" in n for n in est.notes)


def test_negate_gives_minus_map(rng):
    g = random_stable_model(rng, 3, 1, 1, Ts=TS, radius=0.6)
    ex = multisine(TS, 1, 64, 4)
    u = ex.u[0]
    e = -naive_simulate(g.A, g.B, g.C, g.D, u)        # e = r - y with r = 0
    est = estimate_frf([(u, e)], 64, TS, negate=True)
    np.testing.assert_allclose(est.frf.data, direct_freqresp(g.A, g.B, g.C, g.D, est.frf.w),
                               atol=1e-9)


def test_other_periodic_excitation_and_more_experiments(rng):
    g = random_stable_model(rng, 4, 2, 2, Ts=TS, radius=0.7)
    N = 100
    exps = []
    for _ in range(3):   # three random periodic inputs (not ours), least squares over them
        one = rng.standard_normal((N, 2))
        u = np.tile(one, (4, 1))
        exps.append((u, naive_simulate(g.A, g.B, g.C, g.D, u)))
    est = estimate_frf(exps, N, TS)
    np.testing.assert_allclose(est.frf.data, direct_freqresp(g.A, g.B, g.C, g.D, est.frf.w),
                               atol=1e-8)


def test_fewer_experiments_than_inputs_refused(rng):
    g = random_stable_model(rng, 3, 2, 2, Ts=TS)
    ex = multisine(TS, 2, 64, 4)
    with pytest.raises(OptionError, match="at least 2 experiments"):
        estimate_frf([(ex.u[0], g.simulate(ex.u[0]))], 64, TS)


def test_same_input_twice_is_ill_conditioned(rng):
    g = random_stable_model(rng, 3, 2, 2, Ts=TS)
    ex = multisine(TS, 2, 64, 4)
    with pytest.raises(OptionError, match="ill-conditioned|rank"):
        estimate_frf([(ex.u[0], g.simulate(ex.u[0]))] * 2, 64, TS)


def test_non_periodic_data_detected(rng):
    g = random_stable_model(rng, 3, 1, 1, Ts=TS, radius=0.5)
    u = rng.standard_normal((512, 1))                 # random, not periodic
    with pytest.raises(NonPeriodicError, match="input is not periodic"):
        estimate_frf([(u, g.simulate(u))], 64, TS)
    # periodic input but the wrong period given
    ex = multisine(TS, 1, 100, 6)
    u = ex.u[0][:500]
    with pytest.raises(NonPeriodicError):
        estimate_frf([(u, g.simulate(u))], 50, TS, transient_periods=0)


@pytest.mark.parametrize("bad,match", [
    (lambda u, y: (u, y[:-1]), "input samples but"),
    (lambda u, y: (u[:-2], y[:-2]), "does not divide"),
    (lambda u, y: (np.where(np.arange(u.size).reshape(u.shape) == 7, np.nan, u), y), "NaN"),
])
def test_bad_experiments(bad, match):
    g = StateSpaceModel([[0.5]], [[1.0]], [[1.0]], [[0.0]], TS)
    ex = multisine(TS, 1, 64, 4)
    u, y = bad(ex.u[0], g.simulate(ex.u[0]))
    with pytest.raises((ShapeError, OptionError, ValueError), match=match):
        estimate_frf([(u, y)], 64, TS)


def test_too_few_periods_refused():
    ex = multisine(TS, 1, 64, 2)
    with pytest.raises(OptionError, match="at least 2"):
        estimate_frf([(ex.u[0], ex.u[0])], 64, TS, transient_periods=1)
