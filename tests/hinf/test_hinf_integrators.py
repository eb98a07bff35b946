"""H-infinity (E11) for integrating loops (issue 10 item 6).

With a PID per loop, ``SP(1) = 0`` forces ``||Q (z^-p I - Lbar SP)|| >= |Q(1)| = 1`` for every
stable ``Lbar``; the design solves E11 for ``G~ = D^-1 SP`` and appends ``D^-1`` (a documented
reformulation). Checked here: the bound that makes the reformulation necessary (independently,
from ``SP(1)``), the reformulated design's E3 on ``SP`` (recomputed by ``e3`` in factored form,
and against the separate product away from ``w = 0``), and learning on the exact model.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import pid_motion_stage, point_to_point_reference

import mimoilc as mi
from mimoilc.analysis.qtuning import tune_q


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
