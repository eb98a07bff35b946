"""The source's numerical example (THEORY section 6), checked against exact arithmetic.

The transmission zeros are recomputed with sympy from the closed form
det G = G11^2 - G12^2 = (G11 - G12)(G11 + G12), whose numerator zeros are the roots of
k1 (z - 0.73)^2 = +-k2 (z - 0.97)^2 with exact rationals k1 = 1/9, k2 = -173/197.
"""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from conftest import sort_roots

from mimoilc import (
    IlcProblem,
    ZeroPhaseFilter,
    default_grid,
    design_multiloop_zpetc,
    e3,
    e6,
    e8,
    run_trials,
    sigma_max,
    tune_q,
)
from mimoilc.studies.example7.model import (
    K1,
    K2,
    PUBLISHED_CUTOFF,
    example7_plant,
    example7_reference,
)

W = default_grid(4000)


@pytest.fixture(scope="module")
def g():
    return example7_plant()


@pytest.fixture(scope="module")
def L(g):
    return design_multiloop_zpetc(g).filter


def _exact_zeros():
    z = sp.symbols("z")
    k1, k2 = sp.Rational(3, 27), sp.Rational(-173, 197)
    a, b = sp.Rational(73, 100), sp.Rational(97, 100)
    roots = []
    for sgn in (1, -1):
        poly = sp.Poly(k1 * (z - a) ** 2 - sgn * k2 * (z - b) ** 2, z)
        roots += [complex(r) for r in sp.Poly(poly).nroots(n=30)]
    return np.array(roots)


def test_gains_normalise_g11_at_1_and_g12_at_minus_1(g):
    assert K1 == pytest.approx(1 / 9, rel=1e-14)
    assert K2 == pytest.approx(-173 / 197, rel=1e-14)
    G = g.freqresp([0.0, np.pi])
    assert G[0, 0, 0].real == pytest.approx(1.0, rel=1e-10)
    assert G[1, 0, 1].real == pytest.approx(1.0, rel=1e-10)
    np.testing.assert_allclose(G.imag, 0.0, atol=1e-12)
    # the realisation is the stated transfer matrix, elementwise
    w = np.linspace(0.01, 3.1, 200)
    z = np.exp(1j * w)
    G = g.freqresp(w)
    g11 = K1 * (z - 0.73) / (z * (z - 0.97))
    g12 = K2 * (z - 0.97) / (z * (z - 0.73))
    for (i, j), ref in {(0, 0): g11, (1, 1): g11, (0, 1): g12, (1, 0): g12}.items():
        np.testing.assert_allclose(G[:, i, j], ref, rtol=1e-9)


def test_transmission_zeros_match_exact_arithmetic(g):
    exact = _exact_zeros()
    np.testing.assert_allclose(sort_roots(g.zeros()), sort_roots(exact), rtol=1e-8, atol=1e-9)
    zu = g.unstable_zeros()
    assert zu.size == 1
    assert zu[0].real == pytest.approx(1.1025, abs=5e-4) and abs(zu[0].imag) < 1e-12
    assert np.log(zu[0].real) / np.pi == pytest.approx(0.031, abs=5e-4)
    assert exact[np.abs(exact) > 1].size == 1


def test_unstable_zero_is_invisible_in_every_element(g):
    for i in range(2):
        for j in range(2):
            zi = g.subsystem(i, j).zeros()
            assert zi.size == 1 and np.all(np.abs(zi) < 1)
            assert zi[0].real == pytest.approx(0.73 if i == j else 0.97, abs=1e-9)


def test_multiloop_q_identity_meets_e6_but_not_e3(g, L):
    c6, c3 = e6(g, L, None, W), e3(g, L, None, W)
    assert c6.holds and c6.max < 1e-9
    assert not c3.holds and c3.max > 5
    # sigma_max(I - L G) crosses 1 at low frequency, near the unstable zero (~0.031 pi)
    base = sigma_max(np.eye(2) - L.freqresp(W) @ g.freqresp(W))
    first = W[np.argmax(base >= 1)] / np.pi
    assert 0.01 < first < 0.05


def test_multiloop_q_identity_diverges(g, L):
    h = run_trials(IlcProblem(g, example7_reference(200)), L, None, n_trials=40)
    assert h.diverged_at_trial is not None
    assert np.all(np.isfinite(h.error_norm))


def test_published_cutoff_cannot_satisfy_e8(g, L):
    q = ZeroPhaseFilter.butterworth(2, PUBLISHED_CUTOFF, 2, g.Ts)
    assert not e8(g, L, q, W).holds
    t = tune_q(g, L, 2, criterion="E8", w=W)
    assert t.cutoff < PUBLISHED_CUTOFF / 2
    assert e8(g, L, t.filter, W).holds
    h = run_trials(IlcProblem(g, example7_reference(200)), L, t.filter, n_trials=20)
    assert not h.diverged and h.error_norm[-1] < 0.05 * h.error_norm[0]


@pytest.mark.slow
def test_example7_study_complete(example7_cli_run):
    """The full study (multi-loop, MIMO ZPETC, H-inf): figures, summary and the source's claims.

    MIMO beats multi-loop below the zero's frequency (THEORY section 6), the published cut-off is
    reported beside the derived ones, and every reported cut-off passed the finite-trial check.
    The session's ``mimoilc example7 --out DIR --trials 8 --json`` run (tests/conftest.py).
    """
    import json

    import numpy as np

    tmp_path, s, _ = example7_cli_run
    for f in ("fig2_sigma_I_minus_LG.png", "fig3_error_norms.png", "summary.json"):
        assert (tmp_path / f).stat().st_size > 0
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    assert set(on_disk["designs"]) >= {"multiloop_q_identity", "multiloop_robust", "mimo_zpetc"}
    assert on_disk["published_q_cutoff_rad_per_sample"] == pytest.approx(0.2 * np.pi)
    d = s["designs"]
    assert d["multiloop_q_identity"]["diverged_at_trial"] is not None
    for name in ("multiloop_robust", "mimo_zpetc"):
        assert d[name]["criterion_holds"]
        assert d[name]["finite_trial_spectral_radius"] < 1
        assert d[name]["q_cutoff_rad_per_sample"] <= d[name][
            "q_cutoff_e_criterion_rad_per_sample"] * (1 + 1e-12)
        assert d[name]["diverged_at_trial"] is None
    # the H-infinity check (MIMO ZPETC's Q as it is): proved, or the dense accuracy and the
    # Stein certificate both tried and the basis says so (never a verdict without a proof)
    h = d["mimo_hinf_same_q"]
    assert h["finite_trial_converges"] is True or (
        h["finite_trial_converges"] is None and "no Stein certificate" in h["finite_trial_basis"])
    data = np.load(tmp_path / "example7_data.npz")
    w = data["w"]
    band = (w > 0) & (w < 0.3 * 0.0311 * np.pi * 3)  # below the zero's frequency
    assert np.all(data["MIMO_ZPETC_(E10)"][band] < data["multi-loop_ZPETC"][band])
