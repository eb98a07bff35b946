"""The frf-inverse learning law: regularised inverse, FFT application, law file, trials."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import random_stable_model

import mimoilc as mi
from mimoilc import FRF
from mimoilc.errors import MimoIlcError, OptionError
from mimoilc.learning.frf_inverse import FrfInverseLaw, design_frf_inverse, regularised_inverse
from mimoilc.learning.lawfile import load_law, save_law

TS = 1e-3


def test_regularised_inverse_against_svd(rng):
    G = rng.standard_normal((5, 3, 2)) + 1j * rng.standard_normal((5, 3, 2))
    np.testing.assert_allclose(regularised_inverse(G, rel=0.0), np.linalg.pinv(G), atol=1e-12)
    rel, ab = 0.3, 0.2
    L = regularised_inverse(G, rel=rel, abs_=ab, alpha=0.7)
    for k in range(5):
        U, s, Vh = np.linalg.svd(G[k], full_matrices=False)
        lam2 = (rel * s[0]) ** 2 + ab ** 2
        ref = 0.7 * Vh.conj().T @ np.diag(s / (s ** 2 + lam2)) @ U.conj().T
        np.testing.assert_allclose(L[k], ref, atol=1e-12)
        assert np.linalg.norm(L[k], 2) <= 0.7 / (2 * ab) + 1e-12


def test_constant_filter_is_a_matrix_gain(rng):
    w = np.linspace(0.0, np.pi, 50)
    K = rng.standard_normal((2, 3))
    law = FrfInverseLaw(w, np.broadcast_to(K, (50, 2, 3)), TS)
    e = rng.standard_normal((300, 3))
    np.testing.assert_allclose(law.apply_l(e), e @ K.T, atol=1e-12)


def test_zero_outside_band_and_sinusoid_inside(rng):
    w = np.linspace(0.2, 1.0, 200)
    law = FrfInverseLaw(w, np.full((200, 1, 1), 2.0 + 0j) * np.exp(-1j * w)[:, None, None], TS)
    n = np.arange(4000)
    # inside the band: gain 2 and a delay of one sample, away from the edges
    x = np.sin(0.5 * n)[:, None]
    y = law.apply_l(x)
    mid = slice(1000, 3000)
    np.testing.assert_allclose(y[mid, 0], 2 * np.sin(0.5 * (n[mid] - 1)), atol=2e-2)
    # outside the band: nothing
    x = np.sin(2.0 * n)[:, None]
    assert np.max(np.abs(law.apply_l(x)[mid])) < 2e-2


def test_law_file_round_trip(tmp_path, rng):
    sp = random_stable_model(rng, 3, 2, 2, Ts=TS, radius=0.7)
    w = np.linspace(0.01, 3.0, 80)
    Q = mi.ZeroPhaseFilter.butterworth(2, 0.8, 2, TS)
    d = design_frf_inverse(FRF.from_model(sp, w), Q, rel=0.05, pad=17)
    p = save_law(tmp_path / "law.npz", d.law)
    law = load_law(p)
    assert isinstance(law, FrfInverseLaw)
    np.testing.assert_array_equal(law.L, d.law.L)
    assert law.pad == 17 and law.provenance["rel"] == 0.05
    f = rng.standard_normal((200, 2))
    e = rng.standard_normal((200, 2))
    np.testing.assert_allclose(law.update(f, e, 0), d.law.update(f, e, 0), atol=1e-13)


def test_trials_on_the_true_plant_converge(rng):
    """Designed on a noisy FRF of the plant, the law drives the error down on the plant."""
    sp = mi.StateSpaceModel(np.diag([0.9, 0.7]), np.array([[1.0, 0.4], [0.3, 1.0]]),
                            np.eye(2), np.zeros((2, 2)), TS)
    w = np.linspace(0.0, np.pi, 600)
    H = sp.freqresp(w)
    noisy = FRF(w, H * (1 + 0.02 * rng.standard_normal(H.shape)), TS)
    d = design_frf_inverse(noisy, None, rel=1e-2)
    assert d.e3_max < 1
    n = np.arange(1500)
    r = np.stack([np.sin(2 * np.pi * n / 1500) ** 2, np.sin(2 * np.pi * n / 750) ** 3], 1)
    e0 = r
    f = np.zeros_like(r)
    norms = []
    for j in range(15):
        e = e0 - sp.simulate(f)
        norms.append(np.linalg.norm(e))
        f = d.law.update(f, e, j)
    assert norms[-1] < 0.05 * norms[0]


def test_design_registry_and_refusals(rng):
    sp = random_stable_model(rng, 3, 1, 1, Ts=TS, radius=0.7)
    frf = FRF.from_model(sp, np.linspace(0.01, 3.0, 50))
    spec = mi.methods.method_spec("frf-inverse")
    assert spec.accepts_frf and not spec.lti
    d = mi.design(frf, "frf-inverse", rel=0.01)
    assert d.filter is None and d.finite_trial_checked is False
    assert "frf-inverse" in mi.available_methods()
    with pytest.raises(MimoIlcError):
        mi.design(sp, "frf-inverse")
    with pytest.raises(OptionError):
        design_frf_inverse(frf, alpha=1.5)
    with pytest.raises(OptionError, match="singular"):
        design_frf_inverse(FRF([0.1, 0.2], np.zeros((2, 1, 1)), TS), rel=0.0)
