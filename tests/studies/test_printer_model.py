"""The printer surrogate: its published properties (THEORY section 6), the exact delayed ZOH
discretisation, the perturbed design model and the simulated FRF measurement."""

from __future__ import annotations

from dataclasses import replace

import control
import numpy as np
import pytest
import scipy.integrate

from mimoilc.errors import DesignError, NonFiniteError, SamplingTimeError, ShapeError
from mimoilc.studies.printer.model import (
    PERTURBATIONS,
    PrinterParameters,
    continuous_plant,
    measured_frf,
    mechanical_matrices,
    perturbed_parameters,
    printer_modes,
    printer_parameters,
    printer_plant,
    zoh_with_input_delay,
)

TS = 1e-3


@pytest.fixture(scope="module")
def plant():
    return printer_plant()


# ----------------------------------------------------------------- structure / physics
def test_twelve_continuous_states_and_io():
    sys = continuous_plant()
    assert sys.nstates == 12
    assert (sys.noutputs, sys.ninputs) == (2, 2)
    assert sys.isctime()


def test_discrete_plant_order_ts_and_shape(plant):
    assert plant.Ts == TS
    assert plant.shape == (2, 2)
    # 12 mechanical states + one held previous input per channel (delay 0.1 Ts)
    assert plant.n_states == 14
    assert np.all(plant.D == 0)


def test_mass_stiffness_damping_matrices_are_physical():
    M, D, K, B_q, C_q = mechanical_matrices()
    for X in (M, D, K):
        np.testing.assert_allclose(X, X.T, atol=0)
    assert np.all(np.linalg.eigvalsh(M) > 0)
    assert np.all(np.linalg.eigvalsh(D) >= -1e-9)
    # K is positive semidefinite with exactly two rigid-body modes (x and phi)
    ev = np.linalg.eigvalsh(K)
    assert np.all(ev > -1e-6 * ev.max())
    assert np.sum(ev < 1e-9 * ev.max()) == 2
    p = printer_parameters()
    # total mass seen in rigid translation: r = all points move 1 m (x1, x2, x_g, x_c)
    r = np.array([1.0, 1, 1, 0, 1, 0])
    assert r @ M @ r == pytest.approx(p.total_mass)
    # common-mode current pushes both drives, differential makes a torque (i1 = ix - iphi)
    np.testing.assert_allclose(B_q[:2], [[p.motor_constant_1, -p.motor_constant_1],
                                         [p.motor_constant_2, p.motor_constant_2]])


def test_rigid_body_low_frequency_gain_matches_newton():
    """Below the modes, x'' = F / m_tot and the coupling follows the off-centre carriage mass."""
    p = replace(printer_parameters(), guide_friction=0.0)
    sys = continuous_plant(p)
    s = 2j * np.pi * 0.5  # 0.5 Hz: far below every mode
    G = sys(s) * s ** 2  # acceleration per ampere
    # rigid body in coordinates (x, phi) of the whole machine about the gantry centre
    m, mc, yc, L = p.total_mass, p.carriage_mass, p.carriage_offset, p.span
    J = p.gantry_yaw_inertia + 2 * p.drive_mass * (L / 2) ** 2 + mc * yc ** 2
    Mr = np.array([[m, mc * yc], [mc * yc, J]])
    km1, km2 = p.motor_constant_1, p.motor_constant_2
    Fr = np.array([[km1 + km2, km2 - km1], [(km2 - km1) * L / 2, (km1 + km2) * L / 2]])
    np.testing.assert_allclose(G.real, np.linalg.solve(Mr, Fr), rtol=2e-3, atol=1e-6)


def test_flexible_modes_in_tens_of_hz_to_about_100hz():
    f, zeta = printer_modes()
    assert f.shape == (4,)
    assert 25 < f[0] and f[-1] < 150
    assert np.all((zeta > 0.005) & (zeta < 0.1))


def test_interaction_has_a_physical_cause():
    """A centred carriage and equal motors decouple x from phi exactly (by symmetry)."""
    sym = replace(printer_parameters(), carriage_offset=0.0, motor_constant_2=60.0)
    w = np.geomspace(1e-3, np.pi, 200)
    G = printer_plant(sym).freqresp(w)
    assert np.max(np.abs(G[:, 0, 1]) / np.abs(G[:, 0, 0])) < 1e-8
    assert np.max(np.abs(G[:, 1, 0]) / np.abs(G[:, 1, 1])) < 1e-8
    G = printer_plant().freqresp(w)
    assert np.max(np.abs(G[:, 0, 1] * G[:, 1, 0] / (G[:, 0, 0] * G[:, 1, 1]))) > 0.1


# ----------------------------------------------------------------- delayed ZOH
def test_plant_unstable_zeros_near_minus_1_44(plant):
    z = plant.unstable_zeros()
    assert z.size == 2
    np.testing.assert_allclose(z.imag, 0, atol=1e-6)
    assert np.all(np.abs(z + 1.44) < 0.1)


def test_zoh_delay_double_integrator_zeros_match_theory():
    """THEORY section 6: zeros of (1-a)^2 z^2 + (1 + 2a - 2a^2) z + a^2 for delay a Ts."""
    for alpha in (0.1, 0.3, 0.5):
        G = zoh_with_input_delay([[0, 1], [0, 0]], [[0], [1]], [[1, 0]], [[0]], TS, alpha * TS)
        assert G.n_states == 3
        z = np.sort(G.zeros().real)
        ref = np.sort(np.roots([(1 - alpha) ** 2, 1 + 2 * alpha - 2 * alpha ** 2, alpha ** 2]).real)
        np.testing.assert_allclose(z, ref, rtol=1e-7)
    z = np.roots([0.81, 1.18, 0.01])
    assert np.min(z.real) == pytest.approx(-1.448, abs=1e-3)


def test_zoh_delay_matches_direct_integration():
    """Sampled output of the continuous printer under a held, delayed input, by ODE solver."""
    p = printer_parameters()
    sysc = continuous_plant(p)
    A, B, C = sysc.A, sysc.B, sysc.C
    P = printer_plant(p)
    rng = np.random.default_rng(3)
    n_k = 12
    u = rng.standard_normal((n_k, 2))
    y_d = P.simulate(u)
    tau = p.loop_delay

    def u_of_t(t):
        k = int(np.floor((t - tau) / TS + 1e-12))
        return u[k] if 0 <= k < n_k else np.zeros(2)

    x = np.zeros(12)
    y_c = [C @ x]
    # integrate piecewise between input switching instants k Ts + tau
    breaks = sorted({0.0, *[k * TS + tau for k in range(n_k)], *[k * TS for k in range(1, n_k)]})
    breaks = [b for b in breaks if b <= (n_k - 1) * TS + 1e-15]
    t_now = 0.0
    for t_next in breaks[1:] + [(n_k - 1) * TS]:
        if t_next <= t_now:
            continue
        uu = u_of_t(0.5 * (t_now + t_next))
        sol = scipy.integrate.solve_ivp(lambda t, xx, uu=uu: A @ xx + B @ uu, (t_now, t_next), x,
                                        rtol=1e-12, atol=1e-18, method="DOP853")
        x = sol.y[:, -1]
        t_now = t_next
        if abs(t_now / TS - round(t_now / TS)) < 1e-9:
            y_c.append(C @ x)
    y_c = np.array(y_c)
    assert y_c.shape[0] == n_k
    np.testing.assert_allclose(y_d[: y_c.shape[0]], y_c, rtol=1e-6, atol=1e-6 * np.abs(y_c).max())


def test_discrete_response_matches_continuous_with_delay_at_low_frequency(plant):
    """P_d(e^{jwTs}) ~ P_c(jw) e^{-jw(tau + Ts/2)} well below Nyquist (ZOH ~ half-sample delay)."""
    sysc = continuous_plant()
    f = np.array([0.5, 2.0, 10.0, 30.0])
    wd = 2 * np.pi * f * TS
    Pd = plant.freqresp(wd)
    Pc = np.stack([sysc(2j * np.pi * fi) for fi in f])
    lag = np.exp(-2j * np.pi * f * (1e-4 + TS / 2))[:, None, None]
    rel = np.abs(Pd - Pc * lag) / np.abs(Pc).max(axis=(1, 2), keepdims=True)
    assert np.all(rel < 1e-2)


def test_zoh_without_delay_equals_control_sample_system():
    sysc = continuous_plant()
    G = zoh_with_input_delay(sysc.A, sysc.B, sysc.C, sysc.D, TS, 0.0)
    ref = control.sample_system(sysc, TS, "zoh")
    np.testing.assert_allclose(G.A, ref.A, atol=1e-12)
    np.testing.assert_allclose(G.B, ref.B, atol=1e-14)


def test_integer_plus_fractional_delay():
    G = zoh_with_input_delay([[0, 1], [0, 0]], [[0], [1]], [[1, 0]], [[0]], TS, 2.1 * TS)
    G1 = zoh_with_input_delay([[0, 1], [0, 0]], [[0], [1]], [[1, 0]], [[0]], TS, 0.1 * TS)
    assert G.n_states == G1.n_states + 2
    h, h1 = G.markov(30), G1.markov(30)
    np.testing.assert_allclose(h[2:], h1[:-2], atol=1e-15)
    np.testing.assert_allclose(h[:2], 0, atol=0)


# ----------------------------------------------------------------- design model
def test_perturbed_parameters_differ_as_stated():
    true, model = printer_parameters(), perturbed_parameters()
    for name, factor in PERTURBATIONS.items():
        assert getattr(model, name) == pytest.approx(factor * getattr(true, name))
        assert 0.75 <= factor <= 1.25
    assert model.motor_constant_2 == true.motor_constant_1 != true.motor_constant_2
    assert model.span == true.span and model.carriage_offset == true.carriage_offset
    assert model.loop_delay == true.loop_delay


def test_design_model_differs_from_true_plant(plant):
    Ph = printer_plant(perturbed_parameters())
    assert Ph.n_states == plant.n_states and Ph.Ts == plant.Ts
    w = 2 * np.pi * TS * np.array([1.0, 20.0, 50.0])
    rel = np.abs(Ph.freqresp(w) - plant.freqresp(w)) / np.abs(plant.freqresp(w))
    assert np.all(rel[0] > 0.02)  # rigid-body masses differ by about 10 %
    assert np.max(rel[1:]) > 0.3   # the modes have moved
    f_true, _ = printer_modes()
    f_model, _ = printer_modes(perturbed_parameters())
    assert np.max(np.abs(f_model / f_true - 1)) > 0.03


# ----------------------------------------------------------------- FRF measurement
def test_measured_frf_is_close_to_true_response_within_noise(plant):
    noise = 0.02
    frf = measured_frf(n_freq=300, noise=noise, seed=1)
    assert frf.shape == (2, 2) and frf.data.shape == (300, 2, 2) and frf.Ts == TS
    assert frf.freq_hz[0] == pytest.approx(0.5) and frf.freq_hz[-1] == pytest.approx(500.0)
    H = plant.freqresp(frf.w)
    scale = np.max(np.abs(H), axis=2, keepdims=True)
    err = np.abs(frf.data - H) / scale
    assert np.max(err) < 6 * noise           # complex Gaussian: P(|e| > 6 sigma) ~ e^-36
    rms = np.sqrt(np.mean(err ** 2))
    assert 0.8 * noise < rms < 1.2 * noise   # the stated noise level, not more, not less


def test_measured_frf_is_deterministic_and_noise_free_option(plant):
    a, b = measured_frf(seed=5), measured_frf(seed=5)
    np.testing.assert_array_equal(a.data, b.data)
    assert not np.array_equal(a.data, measured_frf(seed=6).data)
    exact = measured_frf(noise=0.0, n_freq=50)
    np.testing.assert_allclose(exact.data, plant.freqresp(exact.w), rtol=1e-12)


def test_measured_frf_of_design_model_parameters():
    Ph = printer_plant(perturbed_parameters())
    frf = measured_frf(perturbed_parameters(), noise=0.0, n_freq=20)
    np.testing.assert_allclose(frf.data, Ph.freqresp(frf.w), rtol=1e-12)


# ----------------------------------------------------------------- bad input
@pytest.mark.parametrize("name, value", [
    ("drive_mass", -1.0), ("gantry_mass", 0.0), ("carriage_mass", -15.0),
    ("drive_stiffness", 0.0), ("motor_constant_1", -60.0), ("span", 0.0),
    ("drive_damping", -1.0), ("loop_delay", -1e-4), ("carriage_offset", 1.3),
])
def test_bad_parameters_raise_design_error(name, value):
    with pytest.raises(DesignError, match=name):
        replace(printer_parameters(), **{name: value})


def test_nonfinite_parameter_raises():
    with pytest.raises(NonFiniteError):
        PrinterParameters(gantry_mass=float("nan"))


@pytest.mark.parametrize("Ts", [0.0, -1e-3])
def test_bad_sampling_time(Ts):
    with pytest.raises(SamplingTimeError):
        printer_plant(Ts=Ts)


def test_bad_frf_arguments():
    with pytest.raises(ShapeError):
        measured_frf(n_freq=1)
    with pytest.raises(DesignError):
        measured_frf(noise=-0.1)
    with pytest.raises(ShapeError):
        measured_frf(f_max_hz=800.0)


def test_parameters_are_frozen():
    p = printer_parameters()
    with pytest.raises(AttributeError):
        p.gantry_mass = 1.0  # type: ignore[misc]
