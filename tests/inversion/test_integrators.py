"""Integrating loops (issue 10 item 6): zeros of SP at z = 1 are inverted exactly.

The plant is a 2x2 motion stage (two masses, coupling spring and damper, 1 kHz) with a discrete
PID per loop, closed with ``closed_loop`` (``conftest.pid_motion_stage``); the reference is a
pair of fourth-order point-to-point moves. Q comes from the tool's own tuning (``tune_q``).
References: the factor ``D = diag(1 - z^-1)`` is checked against a direct evaluation of
``SP / (1 - z^-1)``; learning is checked by simulating 15 trials on the exact model.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import pid_motion_stage, point_to_point_reference

import mimoilc as mi
from mimoilc.analysis.qtuning import tune_q
from mimoilc.cli import main
from mimoilc.core.integrators import (
    IntegratorFactor,
    deflate,
    running_sum_noise_gain,
    split_integrators,
)

W = np.linspace(1e-4, np.pi, 513)  # w = 0 excluded where L and SP are evaluated separately


@pytest.fixture(scope="module")
def stage():
    return pid_motion_stage()


@pytest.fixture(scope="module")
def stage_lag():
    """The same stage with a 200 Hz actuator lag: the sampling zero leaves the unit circle."""
    return pid_motion_stage(actuator_hz=200.0)


def _learn(loop, L, Q, n_trials=15):
    prob = mi.IlcProblem.from_loop(loop, point_to_point_reference())
    h = mi.run_trials(prob, L, Q, n_trials)
    assert not h.diverged
    return h.error_norm[0] / h.error_norm[-1]


# ------------------------------------------------------------------------- the factor D
def test_stage_has_one_zero_at_one_per_loop(stage):
    gt, f = split_integrators(stage.SP)
    assert f.multiplicity == (1, 1)
    # G~ = SP / (1 - z^-1) row by row, against the direct division (independent of the formula)
    d = 1 - np.exp(-1j * W)
    np.testing.assert_allclose(gt.freqresp(W) * d[:, None, None], stage.SP.freqresp(W),
                               rtol=1e-8, atol=1e-10 * np.abs(stage.SP.freqresp(W)).max())
    # G~(1) is finite and invertible: the loop gain of the PID's integrator is cancelled
    assert np.linalg.cond(gt.evaluate(1.0)[0]) < 1e6
    assert gt.n_states == stage.SP.n_states  # no states added


def test_no_integrator_no_factor(siso_loop):
    gt, f = split_integrators(siso_loop)
    assert f.is_trivial and gt is siso_loop


def test_deflate_refuses_a_plant_without_the_zero(siso_loop):
    assert deflate(siso_loop, IntegratorFactor((1,), siso_loop.Ts)) is None


def test_running_sum_noise_gain_against_simulation():
    # closed form sqrt(N) for one running sum; the double sum against the lifted matrix
    assert running_sum_noise_gain(400) == pytest.approx(20.0)
    N = 50
    T = np.tril(np.ones((N, N)))
    assert running_sum_noise_gain(N, 2) == pytest.approx(np.linalg.norm((T @ T)[-1]))


# ------------------------------------------------------------------ multi-loop ZPETC
def test_multiloop_zpetc_inverts_the_integrators(stage):
    d = mi.design(stage.SP, "multiloop-zpetc")
    assert [x.integrators for x in d.loops] == [1, 1]
    rep = d.zero_report()
    assert rep["integrating_loops"] == [0, 1]
    assert all(abs(z - 1) > 1e-3 for lp in rep["loops"]
               for z in lp["compensated_zeros"]["zeros"])  # z = 1 not compensated
    # L_ii SP_ii = the designed zero-phase product (here 1: no zero of SP_ii left outside)
    for i, lp in enumerate(d.loops):
        lg = lp.filter.freqresp(W)[:, 0, 0] * stage.SP.subsystem(i, i).freqresp(W)[:, 0, 0]
        np.testing.assert_allclose(lg, lp.lg(W), rtol=1e-4)  # a zero at -0.993 is inverted
    # criteria in factored form: finite at w = 0 and equal to the separate product elsewhere
    e6 = mi.e6(stage.SP, d.filter, w=np.r_[0.0, W])
    assert np.all(np.isfinite(e6.values)) and e6.values[0] < 1e-6


def test_multiloop_zpetc_learns_100x(stage):
    d = mi.design(stage.SP, "multiloop-zpetc")
    t = tune_q(stage.SP, d.filter, 2, criterion="E8")
    assert t.criterion.max < 1
    assert _learn(stage, d.filter, t.filter) >= 100


def test_compensating_the_integrator_would_not_learn(stage):
    """The old treatment (zero at z = 1 zero-phase compensated) as the control experiment."""
    d = mi.design(stage.SP, "multiloop-zpetc")
    L_old = mi.PreviewFilter(d.filter.lbar_tilde, d.filter.preview)  # L~ only: L SP -> 0 at DC
    w = np.array([2 * np.pi * 1e-3 * 1.0])  # 1 Hz
    lsp = np.abs(L_old.freqresp(w) @ stage.SP.freqresp(w))[0]
    assert np.max(np.diag(lsp)) < 0.01  # |L SP| at 1 Hz: nothing learnt
    assert _learn(stage, L_old, None, 5) < 2


# ------------------------------------------------------------------------ MIMO ZPETC
def test_mimo_zpetc_learns_100x(stage):
    d = mi.design(stage.SP, "mimo-zpetc")
    assert d.filter.integrators.multiplicity == (1, 1)
    assert all(abs(z - 1) > 1e-3 for z in d.unstable_zeros)
    # L SP = L~ G~ is the designed zero-phase product; I - L SP small at low frequency
    lg0 = d.lg(np.array([0.0]))[0]
    # exact in theory; the Smith-form route realises L to about 1e-7 here (not a 0 * inf)
    np.testing.assert_allclose(lg0, np.eye(2), atol=1e-5)
    t = tune_q(stage.SP, d.filter, 2, criterion="E3")
    assert _learn(stage, d.filter, t.filter) >= 100


# -------------------------------------------------------------------------- ZMETC
def test_zmetc_refuses_the_zero_on_the_circle(stage):
    # the ZOH puts a transmission zero on the unit circle near z = -1: ZMETC cannot mirror it
    # (its own limit, stated in its docstring); the zeros at z = 1 are no longer the obstacle
    with pytest.raises(mi.DesignError, match="unit circle"):
        mi.design(stage.SP, "mimo-zmetc")


def test_zmetc_learns_on_the_stage_with_actuator_lag(stage_lag):
    d = mi.design(stage_lag.SP, "mimo-zmetc")
    assert d.filter.integrators.multiplicity == (1, 1)
    # L SP = psi_r I with |psi_r| = 1: the phase error of the all-pass is ZMETC's own limit; with
    # the NMP sampling zero near -2.8 it is small below ~100 Hz, so Q can stay high
    lg = d.lg(np.r_[0.0, W])
    np.testing.assert_allclose(np.abs(lg[:, 0, 0]), 1.0, rtol=1e-4)  # realisation accuracy
    t = tune_q(stage_lag.SP, d.filter, 2, criterion="E3")
    assert _learn(stage_lag, d.filter, t.filter) >= 100


def test_siso_zmetc_inverts_the_integrator(stage_lag):
    g = stage_lag.SP.subsystem(0, 0)
    d = mi.design_zmetc(g)
    assert d.filter.integrators.multiplicity == (1,)
    np.testing.assert_allclose(np.abs(d.lg(W)), 1.0, rtol=1e-6)


# --------------------------------------------------------------------------- the CLI
def test_cli_design_pid_loop_with_e8_tuning(stage, tmp_path, capsys):
    """The command of the issue, on a loop file: it failed with "E8 cannot be met ... at w = 0"."""
    P, C = stage.P, stage.C
    path = tmp_path / "loop.npz"
    np.savez(path, P_A=P.A, P_B=P.B, P_C=P.C, P_D=P.D, C_A=C.A, C_B=C.B, C_C=C.C, C_D=C.D,
             Ts=P.Ts)
    code = main(["design", str(path), "--method", "multiloop-zpetc", "--q-order", "2",
                 "--q-tune", "--criterion", "E8", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0
    assert out["criterion_max"] < 1
    assert out["integrators"]["integrating_channels"] == [0, 1]
    assert [lp["inverted_zeros"]["at_z_1"] for lp in out["loops"]] == [1, 1]
    assert out["integrator_noise_gain_1000_samples"] == pytest.approx(np.sqrt(1000))
    # L has poles at z = 1 (the running sums): not "stable"; L~ is, and says so separately
    assert out["stable"] is False and out["stable_apart_from_integrators"] is True


@pytest.mark.parametrize("method", ["mimo-zpetc", "mimo-zmetc"])
def test_zero_at_one_not_in_one_loop_is_refused(method):
    # G = T diag((z - 1)/((z - .5)(z - .2)), 1/(z - .3)) T^-1: the zero at z = 1 lies in the
    # direction [1, 1], no row of G vanishes there: a per-channel running sum cannot invert it
    Ts = 1e-3
    a = mi.StateSpaceModel.from_zpk([1.0], [0.5, 0.2], 1.0, Ts)
    b = mi.StateSpaceModel.from_zpk([], [0.3], 1.0, Ts)
    T = np.array([[1.0, 1.0], [1.0, -1.0]])
    G = mi.StateSpaceModel.gain(T, Ts) @ a.append(b) @ mi.StateSpaceModel.gain(np.linalg.inv(T),
                                                                             Ts)
    assert np.linalg.svd(G.evaluate(1.0)[0], compute_uv=False)[-1] < 1e-12
    with pytest.raises(mi.DesignError, match="not the integral action of one loop"):
        mi.design(G, method)


def test_filter_without_its_factor_is_evaluated_by_the_limit(stage, tmp_path):
    """A saved filter keeps only A, B, C, D: at w = 0 the criteria take the limit w -> 0."""
    d = mi.design(stage.SP, "mimo-zpetc")
    bare = mi.PreviewFilter(d.filter.lbar, d.filter.preview)  # as loaded from a file
    assert bare.integrators is None
    w = np.r_[0.0, W]
    Q = tune_q(stage.SP, d.filter, 2).filter
    exact = mi.e3(stage.SP, d.filter, Q, w).values
    limit = mi.e3(stage.SP, bare, Q, w).values
    assert np.isfinite(limit[0])
    np.testing.assert_allclose(limit, exact, atol=1e-6)
