"""The printer Monte Carlo reports the finite-trial verdict with what it rests on.

Each machine's radius comes with ``radius_check`` and the verdict ``finite_trial_converges``
of :func:`mimoilc.lifted_convergence` (recomputed here on the same drawn machine); the fraction
counts machines *shown* to converge, so a radius below 1 that is not certified is not counted.
"""

from __future__ import annotations

import pytest

import mimoilc as mi
from mimoilc.core.closedloop import closed_loop
from mimoilc.studies.printer import monte_carlo as mc
from mimoilc.studies.printer.feedback import printer_feedback
from mimoilc.studies.printer.model import perturbed_parameters, printer_parameters, printer_plant


@pytest.fixture(scope="module")
def result():
    return mc.printer_monte_carlo(2, seed=1, trial_length=20)


def test_each_radius_carries_its_basis_and_verdict(result):
    draws = mc.draw_parameters(2, 1)
    C = printer_feedback(printer_plant(printer_parameters()))
    for d in result.laws.values():
        assert d["n_evaluated"] == 2
        assert set(d["radius_check"]) <= {"dense", "structure", "bound", "estimate"}
        shown = [c for c in d["finite_trial_converges"] if c is True]
        assert d["fraction_finite_trial_converges"] == len(shown) / 2
        assert d["n_finite_trial_not_certified"] == sum(
            c is None for c in d["finite_trial_converges"])
    L, Q = _laws(result)["mimo-zpetc (E3, nominal)"]
    sp = mc._machine_sp(draws[0], C)
    lc = mi.lifted_convergence(sp, L, Q, 20)
    d = result.laws["mimo-zpetc (E3, nominal)"]
    assert d["radius_check"][0] == lc.radius_check
    assert d["finite_trial_converges"][0] == lc.converges
    assert d["spectral_radius"][0] == pytest.approx(lc.spectral_radius, rel=1e-9)


def _laws(result):
    """The nominal MIMO ZPETC law as the study builds it (design model, E3-tuned Q)."""
    C = printer_feedback(printer_plant(printer_parameters()))
    sp_hat = closed_loop(printer_plant(perturbed_parameters()), C).SP
    mz = mi.design_mimo_zpetc(sp_hat).filter
    t = mi.tune_q(sp_hat, mz, 3, criterion="E3", margin=0.05)
    assert float(t.filter.cutoff_hz) == pytest.approx(
        result.laws["mimo-zpetc (E3, nominal)"]["q_cutoff_hz"], rel=1e-12)
    return {"mimo-zpetc (E3, nominal)": (mz, t.filter)}
