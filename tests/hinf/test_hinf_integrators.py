"""H-infinity (E11) for integrating loops (issue 10 item 6).

With a PID per loop, ``SP(1) = 0`` forces ``||Q (z^-p I - Lbar SP)|| >= |Q(1)| = 1`` for every
stable ``Lbar``; the design solves E11 for ``G~ = D^-1 SP`` and appends ``D^-1`` (a documented
reformulation). Checked here: the bound that makes the reformulation necessary (independently,
from ``SP(1)``), the reformulated design's E3 on ``SP`` (recomputed by ``e3`` in factored form,
and against the separate product away from ``w = 0``), and learning on the exact model.
An integrating 3x3 chain whose hold puts a transmission zero at ``z = -1``: with ``Q = I`` the
failure names the zero, the bound (checked independently) and the remedy, which is checked too;
``--q-tune`` starts Q from the ZPETC inverse and learns.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import pid_motion_stage, point_to_point_reference

import mimoilc as mi
from mimoilc.analysis.qtuning import tune_q
from mimoilc.hinf.design import HinfAccuracyWarning


@pytest.fixture(scope="module")
def stage():
    return pid_motion_stage()


@pytest.fixture(scope="module")
def tuned_q(stage):
    """Q from the tool's own tuning (E3 of the MIMO ZPETC filter, Q designed first as E11 asks)."""
    d = mi.design(stage.SP, "mimo-zpetc")
    return tune_q(stage.SP, d.filter, 2, criterion="E3", cutoff_range=(1e-3, 0.3 * np.pi))


@pytest.fixture(scope="module")
def hinf(stage, tuned_q):
    return mi.design(stage.SP, "hinf", preview=5, Q=tuned_q.filter)


def test_e11_as_posed_cannot_learn(stage):
    # SP(1) = 0: at w = 0 the cost is |Q(1)| |1 - Lbar(1) SP(1)| = 1 for every stable Lbar
    assert np.max(np.abs(stage.SP.evaluate(1.0)[0])) < 1e-12


def test_reformulated_design_is_reported(hinf):
    assert hinf.filter.integrators.multiplicity == (1, 1)
    assert "G~ = D^-1 SP" in hinf.info["reformulation"]
    assert hinf.achieved_norm < 0.1


def test_achieved_norm_is_e3_on_sp(stage, hinf, tuned_q):
    r = mi.e3(stage.SP, hinf.filter, tuned_q.filter)
    assert np.all(np.isfinite(r.values))
    assert r.max == pytest.approx(hinf.achieved_norm, rel=1e-3)
    # away from w = 0 the factored form equals the separate product Q (I - L(e^jw) SP(e^jw))
    w = np.linspace(1e-3, np.pi, 300)
    X = tuned_q.filter.freqresp(w) @ (np.eye(2) - hinf.filter.freqresp(w) @ stage.SP.freqresp(w))
    np.testing.assert_allclose(mi.e3(stage.SP, hinf.filter, tuned_q.filter, w).values,
                               np.linalg.norm(X, 2, axis=(1, 2)), rtol=1e-6, atol=1e-7)


def test_hinf_learns_100x(stage, hinf, tuned_q):
    prob = mi.IlcProblem.from_loop(stage, point_to_point_reference())
    h = mi.run_trials(prob, hinf.filter, tuned_q.filter, 15)
    assert not h.diverged
    assert h.error_norm[0] / h.error_norm[-1] >= 100


def test_preview_below_the_delay_is_refused(stage):
    with pytest.raises(mi.OptionError, match="at least 1 samples"):
        mi.design(stage.SP, "hinf", preview=0)


def test_convex_preview_below_the_delay_is_refused():
    sp = mi.StateSpaceModel.from_zpk([], [0.5, 0.2], 1.0, 1e-3)  # two samples of delay
    with pytest.raises(mi.OptionError, match="at least 2 samples"):
        mi.design(sp, "hinf-convex", preview=1)


def _pid_chain_loop(Ts=1e-3):
    """A 3x3 chain of masses (1, 1.5, 2 kg, springs 5e3 N/m, free ends: a rigid-body mode),
    force actuators and position sensors behind a zero-order hold, and a PID with an integrator
    per loop (Tustin), as a user would build it: ``(P, C)`` as python-control systems."""
    import control

    m = np.array([1.0, 1.5, 2.0])
    k, c = 5e3, 5.0
    K = np.array([[k, -k, 0], [-k, 2 * k, -k], [0, -k, k]])
    Mi = np.diag(1 / m)
    Ac = np.block([[np.zeros((3, 3)), np.eye(3)], [-Mi @ K, -(c / k) * Mi @ K]])
    P = control.sample_system(control.ss(Ac, np.vstack([np.zeros((3, 3)), Mi]),
                                         np.hstack([np.eye(3), np.zeros((3, 3))]), 0), Ts, "zoh")
    s = control.tf("s")
    blocks = []
    for mi_, fc in zip(m, (10.0, 8.0, 6.0), strict=True):
        wc = 2 * np.pi * fc
        pid = mi_ * wc ** 2 / 3 * (1 + wc / 5 / s) * (1 + s / (wc / 3)) / (1 + s / (3 * wc))
        blocks.append(control.ss(control.sample_system(pid, Ts, method="tustin")))
    return P, control.append(*blocks)


@pytest.fixture(scope="module")
def pid_chain():
    P, C = _pid_chain_loop()
    return mi.closed_loop(mi.as_model(P), mi.as_model(C)).SP


def test_zero_on_the_circle_is_explained(pid_chain):
    """Integrating 3x3 loop whose hold puts a transmission zero at z = -1: with Q = I no
    filter does better than 1 at w = pi, SB10DD fails at every level, and the message says why
    and what to do instead of only 'no admissible controller'."""
    sp = pid_chain
    S = sp.evaluate(-1.0)[0]
    sv = np.linalg.svd(S, compute_uv=False)
    assert sv[-1] <= 1e-9 * sv[0]  # SP(-1) is singular: the zero at -1 (independent check)
    # the bound the message states: sigma_max((-1)^p I - Lb SP(-1)) >= 1 for any Lb
    rng = np.random.default_rng(1)
    for _ in range(20):
        Lb = rng.standard_normal((3, 3)) * 10.0 ** rng.uniform(-3, 9)
        assert np.linalg.norm(-np.eye(3) - Lb @ S, 2) >= 1.0 - 1e-6
    with pytest.raises(mi.DesignError) as exc:
        mi.design(sp, "hinf", preview=5)
    msg = str(exc.value)
    assert msg.startswith("SB10DD found no admissible controller up to gamma = ")
    assert "transmission zero on the unit circle at z = -1 (w = 3.14159 rad/sample)" in msg
    assert "at least |Q| = 1 for every filter" in msg and "--q-cutoff" in msg


def test_zero_on_the_circle_with_a_q_that_vanishes_there(pid_chain):
    """The remedy the message names: a Butterworth Q (Q(-1) = 0) is solved (two-block route)
    and learns: E3 on SP, recomputed by ``e3``, below 1 and equal to ``achieved_norm``."""
    q = mi.ZeroPhaseFilter.butterworth(2, 0.2, 3, pid_chain.Ts)
    d = mi.design(pid_chain, "hinf", preview=5, Q=q)
    assert d.info["route"] == "two-block" and d.filter.integrators is not None
    r = mi.e3(pid_chain, d.filter, q)
    assert r.max < 1e-3
    assert r.max == pytest.approx(d.achieved_norm, rel=1e-3)


def test_q_tune_starts_from_the_zpetc_rule(pid_chain):
    """``--q-tune`` with hinf on the chain with the zero at ``z = -1`` starts from the E3 rule on
    the MIMO ZPETC inverse (``hinf.qrule.start_q``): that ``Q`` vanishes at ``z = -1``, where
    ``Q = I`` made E11's bound 1, and meets E3 with the inverse (recomputed at its worst
    frequency by dense solves and scipy's Butterworth). The whole CLI run on this chain (E11
    with that Q, then Q re-tuned: E3 0.987) takes minutes (SB10DD gives up on the two-block
    problem and the convex fallback solves it), so the suite checks the CLI's sequence on the
    belt drive (tests/cli/test_hinf_qtune.py) and this start here."""
    import scipy.signal

    from mimoilc.hinf.qrule import start_q
    from mimoilc.inversion.mimo_zpetc import design_mimo_zpetc

    t = start_q(pid_chain, 2)
    assert t.filter.scalar_response(np.array([np.pi]))[0] == pytest.approx(0.0, abs=1e-12)
    wc = t.cutoff
    b, a = scipy.signal.butter(2, wc / np.pi)
    w = float(t.criterion.worst_w)
    q = np.abs(scipy.signal.freqz(b, a, worN=[w])[1][0]) ** 2
    z = np.exp(1j * w)

    def resp(m):
        return m.C @ np.linalg.solve(z * np.eye(m.A.shape[0]) - m.A, m.B) + m.D

    L = design_mimo_zpetc(pid_chain).filter
    E = np.eye(3) - z ** L.preview * resp(L.lbar) @ resp(pid_chain)
    assert q * np.linalg.norm(E, 2) == pytest.approx(t.criterion.max, rel=1e-6)
    assert t.criterion.max < 1.0


def test_zero_on_the_circle_warning_names_it():
    """Without integrators (lead controllers) SB10DD returns a filter at a level near the bound
    on the same kind of plant: the filter cannot beat 1 (E3 recomputed at w = pi) and the
    warning says why, with the achieved value's digits (not rounded to 1)."""
    from conftest import mass_chain_sp

    sp = mass_chain_sp()
    with pytest.warns(HinfAccuracyWarning, match="unit circle at z = -1") as rec:
        d = mi.design(sp, "hinf", preview=5)
    # at w = pi directly: sigma_max(I - L SP) with the filter's and the plant's responses
    E = np.eye(3) - d.filter.freqresp(np.array([np.pi]))[0] @ sp.freqresp(np.array([np.pi]))[0]
    assert np.linalg.norm(E, 2) >= 1.0 - 1e-9 and d.achieved_norm >= 1.0 - 1e-9
    assert f"achieves {d.weighted_norm:.7g}" in str(rec[0].message)
