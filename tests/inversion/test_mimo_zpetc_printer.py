"""MIMO ZPETC (E10) on the printer case study's design model SP^ (2x2, 16 states, Ts = 1 ms,
two unstable zeros near z = -1.44, poles near z = 1), and scaling invariance."""

import numpy as np
import pytest
from conftest import minphase_model
from scipy.optimize import linear_sum_assignment

from mimoilc import analysis
from mimoilc.core.filters import ZeroPhaseFilter
from mimoilc.core.systems import StateSpaceModel
from mimoilc.inversion.mimo_zpetc import design_mimo_zpetc

#: the printer case-study regressions are slow (deselect with -m "not slow")
pytestmark = pytest.mark.slow

TS = 1e-3
W = np.linspace(0.0, np.pi, 4001)
HZ = W / (2 * np.pi * TS)


@pytest.fixture(scope="module")
def sp_hat():
    from mimoilc.studies.printer.study import printer_setup

    return printer_setup().sp_model


@pytest.fixture(scope="module", params=["auto", "smith"])
def design(sp_hat, request):
    """The default design (the state-space route, L = phi_r G^-1) and the Smith route's."""
    d = design_mimo_zpetc(sp_hat, route=request.param)
    assert d.route == ("state-space" if request.param == "auto" else "smith")
    return d


def test_design_succeeds_stable_small_preview(design):
    assert design.stable and design.filter.is_stable()
    assert design.filter.lbar.spectral_radius() < 1.0
    # L = phi_r N_R^-1: preview = deg(D_R adj N_R) - deg eps_r + deg eps_ru = 15 - 14 + 2
    assert design.preview == 3
    if design.route == "smith":
        assert design.smith_exact


@pytest.mark.parametrize("method", ["toeplitz", "tb03ad"])
def test_both_mfd_routes_reproduce_sp_hat(sp_hat, method):
    from mimoilc.inversion.mfd import right_mfd

    m = right_mfd(sp_hat, method=method)
    assert m.check(sp_hat.minimal()) < 1e-6
    assert m.det_degree() == 16


def test_unstable_zeros_match_ab08nd(design):
    zu = design.unstable_zeros
    assert zu.size == 2
    assert np.all(np.abs(zu + 1.44) < 0.01) and np.all(np.abs(zu.imag) < 1e-12)
    ref = design.zeros_ab08nd
    ref = ref[np.abs(ref) > 1.0]
    C = np.abs(zu[:, None] - ref[None, :])
    r, c = linear_sum_assignment(C)
    assert np.max(C[r, c]) < 1e-7
    if design.route != "smith":
        return
    # all finite zeros
    a, b = design.zeros_from_smith, design.zeros_ab08nd
    assert a.size == b.size
    C = np.abs(a[:, None] - b[None, :])
    r, c = linear_sum_assignment(C)
    assert np.max(C[r, c]) < 1e-6


def test_error_attains_zero_phase_bound(design):
    """sigma_max(I - L SP^) = |1 - phi_r| (L G = phi_r I), the least any zero-phase
    factorisation of the invariant factors allows; small at low frequency."""
    e = design.lg_error(W)
    b = design.zero_phase_bound(W)
    assert np.max(np.abs(e - b)) < 1e-4
    assert np.max(e[HZ <= 5.0]) < 1e-3
    assert np.max(e[HZ <= 1.0]) < 1e-4
    assert np.max(e[HZ <= 10.0]) < 3e-3
    assert np.max(e[(HZ >= 10.0) & (HZ <= 50.0)]) < 0.06
    # low frequency: 1 - phi ~ c w^2 with c = 2 a / (1 + a)^2 per zero at -a
    a = -design.unstable_zeros.real
    c = np.sum(a / (1 + a) ** 2)
    w1 = 2 * np.pi * 1.0 * TS
    assert b[np.argmin(np.abs(HZ - 1.0))] == pytest.approx(c * W[np.argmin(np.abs(HZ - 1.0))] ** 2,
                                                          rel=1e-2)
    assert c * w1 ** 2 < 2e-5


def test_lg_zero_phase(design):
    """L G = phi_r I: Hermitian positive semidefinite on the unit circle (zero phase)."""
    w = np.linspace(0.0, np.pi, 301)
    X = design.lg(w)
    assert np.max(np.abs(X - np.conj(np.swapaxes(X, 1, 2)))) < 1e-4
    ev = np.linalg.eigvalsh((X + np.conj(np.swapaxes(X, 1, 2))) / 2)
    assert np.min(ev) > -1e-4 and np.max(ev) < 1.0 + 1e-4


@pytest.mark.parametrize("order,cutoff_hz", [(4, 23.5), (1, 35.0), (4, 200.0)])
def test_e3_with_q_squared_butterworth(design, sp_hat, order, cutoff_hz):
    q = ZeroPhaseFilter.butterworth(order, 2 * np.pi * cutoff_hz * TS, 2, TS)
    res = analysis.e3(sp_hat, design.filter, q.squared(), w=W)
    assert res.holds
    assert analysis.e3(sp_hat, design.filter, None, w=W).max < 1.0  # even with Q = I


def test_per_factor_option_still_available(sp_hat):
    d = design_mimo_zpetc(sp_hat, zero_phase="per-factor")
    assert d.stable and d.zero_phase == "per-factor"


# ------------------------------------------------------------------ scaling invariance
@pytest.mark.parametrize("c", [1e-3, 3.7, 2.0 ** 20])
def test_scaling_invariance_minimum_phase(c):
    g = minphase_model(12, 2, 11)
    gc = StateSpaceModel(g.A, g.B, c * g.C, c * g.D, g.Ts)
    d, dc = design_mimo_zpetc(g), design_mimo_zpetc(gc)
    w = np.linspace(0.0, np.pi, 400)
    L, Lc = d.filter.freqresp(w), dc.filter.freqresp(w)
    assert np.max(np.abs(c * Lc - L)) <= 1e-8 * np.max(np.abs(L))
    assert dc.preview == d.preview
    Gf = gc.freqresp(w)
    assert np.max(np.linalg.norm(np.eye(2) - Lc @ Gf, ord=2, axis=(1, 2))) < 1e-8
