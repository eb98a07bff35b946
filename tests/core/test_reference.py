"""Fourth-order (snap-limited) profiles: bounds, end position, closed-form segments, and the
printer's reference."""

from __future__ import annotations

from math import factorial

import numpy as np
import pytest

from mimoilc.core.reference import design_fourth_order, fourth_order_profile
from mimoilc.errors import DesignError, NonFiniteError, OptionError, SamplingTimeError, ShapeError
from mimoilc.studies.printer.reference import PRINTER_MOVES, printer_reference

TS = 1e-3

# (distance, v_max, a_max, j_max, s_max): each case makes a different bound active
CASES = [
    (0.30, 0.5, 3.0, 100.0, 5e3),     # all four bounds reached
    (2e-3, 5e-3, 0.05, 2.0, 100.0),   # the printer's phi move
    (1e-4, 0.5, 3.0, 100.0, 5e3),     # short move: distance limits everything (snap only)
    (0.30, 10.0, 3.0, 100.0, 5e3),    # velocity bound never reached
    (0.30, 0.5, 30.0, 100.0, 5e3),    # acceleration bound never reached
    (0.30, 0.5, 3.0, 1e4, 5e3),       # jerk bound never reached
    (-0.30, 0.5, 3.0, 100.0, 5e3),    # negative move
]


def truncated_power_position(prof, t):
    """Independent evaluation: x(t) = sum_k ds_k (t - t_k)_+^4 / 4! from the snap steps."""
    times, steps = prof.switching()
    tau = np.clip(np.asarray(t)[:, None] - times, 0.0, None)
    return np.sum(steps * tau ** 4, axis=1) / factorial(4)


@pytest.mark.parametrize("case", CASES)
def test_bounds_hold_and_end_position_exact(case):
    D, v, a, j, s = case
    prof = design_fourth_order(*case)
    t = np.linspace(0, prof.duration, 40001)
    bounds = (v, a, j, s)
    for k, bound in enumerate(bounds, start=1):
        peak = np.max(np.abs(prof.evaluate(t, k)))
        assert peak <= bound * (1 + 1e-9)
    assert prof.evaluate(prof.duration) == pytest.approx(D, rel=1e-12)
    assert prof.evaluate(t[-2]) == pytest.approx(D, rel=1e-6)
    for k in range(1, 4):  # v, a, j vanish at the end (the snap switches off there)
        end_value = prof.evaluate(prof.duration * (1 - 1e-9), k)
        assert end_value == pytest.approx(0.0, abs=1e-6 * bounds[k - 1])
    # at least one bound is active (time-optimal by level)
    active = [np.max(np.abs(prof.evaluate(t, k))) >= bounds[k - 1] * (1 - 1e-6)
              for k in range(1, 5)]
    assert any(active)
    assert prof.evaluate(np.array([-1.0]))[0] == 0.0


def test_all_bounds_active_in_the_full_case():
    prof = design_fourth_order(*CASES[0])
    assert min(prof.t_s, prof.t_j, prof.t_a, prof.t_v) > 0
    assert prof.velocity == pytest.approx(0.5)
    assert prof.acceleration == pytest.approx(3.0)
    assert prof.jerk == pytest.approx(100.0)
    assert prof.snap == pytest.approx(5e3)
    # closed form: t_s = j/s, t_j = a/j - t_s, t_a = v/a - (2 t_s + t_j), T = 8ts+4tj+2ta+tv
    assert prof.t_s == pytest.approx(0.02)
    assert prof.t_j == pytest.approx(0.01)
    assert prof.t_a == pytest.approx(0.5 / 3 - 0.05)
    assert prof.duration == pytest.approx(0.30 / 0.5 + 0.5 / 3 + 3 / 100 + 100 / 5e3)


@pytest.mark.parametrize("case", CASES)
def test_closed_form_matches_truncated_powers(case):
    prof = design_fourth_order(*case)
    t = np.linspace(-0.1, prof.duration + 0.1, 3001)
    np.testing.assert_allclose(prof.evaluate(t), truncated_power_position(prof, t),
                               atol=1e-10 * abs(case[0]))


@pytest.mark.parametrize("case", CASES[:2])
def test_derivatives_are_consistent(case):
    """Each evaluated derivative is the numerical derivative of the one below."""
    prof = design_fourth_order(*case)
    t = np.linspace(0, prof.duration, 20001)
    dt = t[1] - t[0]
    for k in range(3):
        lower, upper = prof.evaluate(t, k), prof.evaluate(t, k + 1)
        np.testing.assert_allclose(np.gradient(lower, dt)[5:-5], upper[5:-5],
                                   atol=2e-3 * np.max(np.abs(upper)))


def test_sampled_profile_finite_differences_respect_bounds():
    """The k-th difference / Ts^k is an average of the k-th derivative, so it obeys the bound."""
    D, v, a, j, s = CASES[0]
    x = fourth_order_profile(D, v, a, j, s, TS, 2001, t_start=0.1)
    assert x.shape == (2001,)
    assert x[0] == 0 and x[-1] == pytest.approx(D, rel=1e-12)
    for k, bound in enumerate((v, a, j, s), start=1):
        assert np.max(np.abs(np.diff(x, k))) / TS ** k <= bound * (1 + 1e-5)
    assert np.all(x[: int(0.1 / TS) + 1] == 0)


def test_printer_reference():
    r = printer_reference()
    assert r.shape == (2001, 2)
    x, phi = r[:, 0], r[:, 1]
    assert np.max(x) == pytest.approx(PRINTER_MOVES["x"]["distance"])
    assert 0.2 <= np.max(x) <= 0.5
    assert 1e-3 <= np.max(phi) <= 1e-2  # a few mrad
    # at rest (and at the start position) at both ends of the trial
    for col in (x, phi):
        assert col[0] == 0 and abs(col[-1]) < 1e-12
        assert np.all(np.abs(np.diff(col[-50:])) < 1e-15)
        assert np.all(np.diff(col[:50]) == 0)
    for axis, col in (("x", x), ("phi", phi)):
        m = PRINTER_MOVES[axis]
        for k, key in enumerate(("v_max", "a_max", "j_max", "s_max"), start=1):
            assert np.max(np.abs(np.diff(col, k))) / TS ** k <= m[key] * (1 + 1e-5)


def test_zero_distance_is_rest():
    np.testing.assert_array_equal(fourth_order_profile(0.0, 1, 1, 1, 1, TS, 10), np.zeros(10))


def test_bad_inputs():
    with pytest.raises(OptionError):  # an option value, not a failed design
        design_fourth_order(0.3, -0.5, 3, 100, 5e3)
    with pytest.raises(OptionError):
        design_fourth_order(0.3, 0.5, 3, 100, 0.0)
    with pytest.raises(NonFiniteError):
        design_fourth_order(float("nan"), 0.5, 3, 100, 5e3)
    with pytest.raises(SamplingTimeError):
        fourth_order_profile(0.3, 0.5, 3, 100, 5e3, 0.0, 2001)
    with pytest.raises(ShapeError):
        fourth_order_profile(0.3, 0.5, 3, 100, 5e3, TS, 0)
    with pytest.raises(DesignError, match="does not end"):
        fourth_order_profile(0.3, 0.5, 3, 100, 5e3, TS, 500)  # 0.5 s trial, 0.82 s move
    with pytest.raises(DesignError):
        fourth_order_profile(0.3, 0.5, 3, 100, 5e3, TS, 2001, t_start=-0.1)
    with pytest.raises(DesignError):
        printer_reference(n_samples=1500)
    with pytest.raises(ShapeError):
        design_fourth_order(0.3, 0.5, 3, 100, 5e3).evaluate([0.0], derivative=5)
