"""Diagonal lead feedback on the printer: crossovers, stability, the NMP zeros of SP^ and the
interaction that defeats multi-loop ILC (THEORY sections 2 and 6).

SP is computed here independently of :mod:`mimoilc.closedloop`: on the frequency grid as
``(I + P C)^-1 P`` with numpy, and as a model with ``control.feedback``.
"""

from __future__ import annotations

import control
import numpy as np
import pytest

from mimoilc.core.feedback import lead_controller, lead_filter, loop_properties
from mimoilc.core.systems import StateSpaceModel, as_model
from mimoilc.errors import DesignError, NotSquareError, ShapeError
from mimoilc.studies.printer.feedback import PRINTER_CROSSOVER_HZ, printer_feedback
from mimoilc.studies.printer.model import perturbed_parameters, printer_plant

TS = 1e-3
W = np.linspace(1e-4, np.pi, 12000)  # rad/sample, dense enough for the ~2 % damped modes


@pytest.fixture(scope="module")
def loops():
    P = printer_plant()
    Ph = printer_plant(perturbed_parameters())
    C = printer_feedback()
    return P, Ph, C


def sp_model(P, C):
    """SP = P (I + C P)^-1 = (I + P C)^-1 P as a model, via python-control."""
    return as_model(control.feedback(P.to_control(), C.to_control()))


def sp_grid(P, C, w=W):
    Pf, Cf = P.freqresp(w), C.freqresp(w)
    return np.linalg.solve(np.eye(2) + Pf @ Cf, Pf)


def zero_phase_gain(sys_ii, w):
    """|B_u(e^jw)|^2 / B_u(1)^2 from the unstable zeros of a SISO element (ZPETC's L G, E9)."""
    zu = sys_ii.unstable_zeros()
    z = np.exp(1j * w)[:, None]
    return np.prod(np.abs(z - zu) ** 2, axis=1) / np.prod(np.abs(1 - zu) ** 2)


# ----------------------------------------------------------------- controller structure
def test_controller_is_diagonal_discrete_lead_without_integrator(loops):
    P, _, C = loops
    assert C.shape == (2, 2) and C.Ts == TS and C.n_states == 2
    Cf = C.freqresp(W)
    assert np.max(np.abs(Cf[:, 0, 1])) == 0 and np.max(np.abs(Cf[:, 1, 0])) == 0
    assert C.is_stable()
    assert np.all(np.abs(C.poles() - 1) > 0.05)  # no integrator: finite gain at z = 1
    dc = C.evaluate([1.0])[0].diagonal()
    assert np.all(np.isfinite(dc)) and np.all(np.abs(dc) < np.abs(Cf[200].diagonal()))
    # lead: the gain rises with frequency and the phase is positive
    assert np.all(np.abs(Cf[-1].diagonal()) > np.abs(Cf[0].diagonal()))
    assert np.all(np.angle(Cf[200].diagonal()) > 0)


@pytest.mark.parametrize("i, fc", [(0, 6.0), (1, 5.5)])
def test_lead_phase_at_crossover_equals_design(loops, i, fc):
    _, _, C = loops
    wc = 2 * np.pi * fc * TS
    ph = np.degrees(np.angle(C.freqresp([wc])[0, i, i]))
    assert ph == pytest.approx(50.0, abs=1e-6)  # Tustin prewarped at the crossover


# ----------------------------------------------------------------- crossovers
def test_crossovers_are_6_and_5_5_hz(loops):
    P, _, C = loops
    lp = loop_properties(P, C)
    np.testing.assert_allclose(lp.crossover_hz, PRINTER_CROSSOVER_HZ, rtol=1e-6)
    assert np.all((lp.phase_margin_deg > 40) & (lp.phase_margin_deg < 60))
    assert lp.mimo_sensitivity_peak < 2.5


@pytest.mark.parametrize("i, fc", [(0, 6.0), (1, 5.5)])
def test_crossover_checked_with_python_control(loops, i, fc):
    """|P_ii C_i| by python-control's own evaluation: 1 at fc, > 1 just below, < 1 just above."""
    P, _, C = loops
    Lii = control.ss(P.A, P.B[:, [i]], P.C[[i]], P.D[[i]][:, [i]], TS) * \
        control.ss(C.A, C.B[:, [i]], C.C[[i]], C.D[[i]][:, [i]], TS)
    f = np.array([0.97, 1.0, 1.03]) * fc
    mag = np.abs(control.frequency_response(Lii, 2 * np.pi * f).complex).ravel()
    assert mag[1] == pytest.approx(1.0, rel=1e-9)
    assert mag[0] > 1 > mag[2]


def test_crossovers_on_the_other_plant_within_a_few_percent(loops):
    P, Ph, C = loops
    np.testing.assert_allclose(loop_properties(Ph, C).crossover_hz, PRINTER_CROSSOVER_HZ,
                               rtol=0.06)
    Ch = lead_controller(Ph)  # tuned on the design model instead
    np.testing.assert_allclose(loop_properties(Ph, Ch).crossover_hz, PRINTER_CROSSOVER_HZ,
                               rtol=1e-6)
    np.testing.assert_allclose(loop_properties(P, Ch).crossover_hz, PRINTER_CROSSOVER_HZ,
                               rtol=0.06)


# ----------------------------------------------------------------- closed loop
@pytest.mark.parametrize("tuned_on", ["true", "model"])
def test_closed_loop_stable_on_true_plant_and_design_model(loops, tuned_on):
    P, Ph, C = loops
    if tuned_on == "model":
        C = lead_controller(Ph)
    for plant in (P, Ph):
        cl = control.feedback(plant.to_control(), C.to_control())
        assert np.max(np.abs(cl.poles())) < 0.999
        assert cl.nstates == 16


def test_sp_model_matches_frequency_formula(loops):
    P, Ph, C = loops
    for plant in (P, Ph):
        SP = sp_model(plant, C)
        ref = sp_grid(plant, C, W[::50])
        err = np.abs(SP.freqresp(W[::50]) - ref)
        assert np.max(err / np.abs(ref).max(axis=(1, 2), keepdims=True)) < 1e-6


def test_sp_hat_has_two_unstable_zeros_near_minus_1_44(loops):
    _, Ph, C = loops
    SPh = sp_model(Ph, C)
    assert SPh.is_stable()
    z = SPh.unstable_zeros()
    assert z.size == 2
    np.testing.assert_allclose(z.imag, 0, atol=1e-6)
    assert np.all(np.abs(z + 1.44) < 0.1)
    # they are the sampling zeros of the delayed ZOH, already zeros of P^ itself
    zp = Ph.unstable_zeros()
    np.testing.assert_allclose(np.sort(z.real), np.sort(zp.real), atol=1e-6)


# ----------------------------------------------------------------- interaction (E6, E7)
def test_multiloop_inverse_meets_e6_on_model_but_e7_fails_on_true_plant(loops):
    """L = diag(SP^_ii)^-1: E6 is trivial on the model, sigma_max(I - L SP) > 1 on P."""
    P, Ph, C = loops
    SP, SPh = sp_grid(P, C), sp_grid(Ph, C)
    L = np.zeros_like(SPh)
    L[:, 0, 0], L[:, 1, 1] = 1 / SPh[:, 0, 0], 1 / SPh[:, 1, 1]
    e6_model = np.abs(1 - np.einsum("kii->ki", L) * np.einsum("kii->ki", SPh))
    assert np.max(e6_model) < 1e-9
    sig = np.linalg.svd(np.eye(2) - L @ SP, compute_uv=False)[:, 0]
    assert np.max(sig) > 1.5


def test_multiloop_zero_phase_design_diverges_on_true_plant(loops):
    """ZPETC-type multi-loop L (E9 per loop on SP^_ii), Q = I: spectral radius > 1 on P.

    The spectral radius of ``I - L SP`` above 1 at some frequency means long trials diverge,
    not only that the sufficient condition fails. With L built from the *true* diagonal the
    radius still exceeds 1: the interaction alone defeats the multi-loop design.
    """
    P, Ph, C = loops
    SP = sp_grid(P, C)
    for design in (sp_model(Ph, C), sp_model(P, C)):
        Sd = design.freqresp(W)
        L = np.zeros_like(Sd)
        for i in range(2):
            L[:, i, i] = zero_phase_gain(design.subsystem(i, i), W) / Sd[:, i, i]
        # E6 on the design itself: 0 <= L_i SP_ii <= 1, so |1 - L_i SP_ii| <= 1
        lg = np.einsum("kii->ki", L) * np.einsum("kii->ki", Sd)
        assert np.max(np.abs(lg.imag)) < 1e-6 and np.all(lg.real > -1e-9)
        assert np.max(np.abs(1 - lg)) <= 1 + 1e-9
        rho = np.max(np.abs(np.linalg.eigvals(np.eye(2) - L @ SP)), axis=1)
        assert np.max(rho) > 1.05


# ----------------------------------------------------------------- generic lead filter
def test_lead_filter_on_a_double_integrator():
    G = as_model(control.sample_system(control.tf([1.0], [1.0, 0.0, 0.0]), TS, "zoh"))
    C = lead_filter(G, 10.0, 40.0)
    wc = 2 * np.pi * 10.0 * TS
    L = G.freqresp([wc])[0, 0, 0] * C.freqresp([wc])[0, 0, 0]
    assert abs(L) == pytest.approx(1.0, rel=1e-12)
    assert np.degrees(np.angle(C.freqresp([wc])[0, 0, 0])) == pytest.approx(40.0, abs=1e-6)
    Clp = lead_filter(G, 10.0, 40.0, lowpass_hz=100.0)
    assert Clp.n_states == 2
    assert abs(G.freqresp([wc])[0, 0, 0] * Clp.freqresp([wc])[0, 0, 0]) == pytest.approx(1.0)


def test_bad_inputs():
    P = printer_plant()
    with pytest.raises(ShapeError):
        lead_controller(P, crossover_hz=(6.0,))
    with pytest.raises(DesignError):
        lead_controller(P, phase_lead_deg=95.0)
    with pytest.raises(DesignError):
        lead_controller(P, crossover_hz=(600.0, 5.5))
    with pytest.raises(DesignError):
        lead_controller(P, crossover_hz=(-6.0, 5.5))
    with pytest.raises(DesignError):
        lead_controller(P, lowpass_hz=-1.0)
    rect = StateSpaceModel(P.A, P.B[:, :1], P.C, P.D[:, :1], TS)
    with pytest.raises(NotSquareError):
        lead_controller(rect)
    with pytest.raises(NotSquareError):
        lead_filter(P, 6.0)
