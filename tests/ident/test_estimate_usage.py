"""Found by identifying a PID loop as a user: a transient left in the periods used inflated the
reported noise five-fold with no hint why; the estimate now says the output is still settling."""

from __future__ import annotations

import numpy as np

from mimoilc import StateSpaceModel
from mimoilc.ident.estimate import estimate_frf
from mimoilc.ident.excitation import multisine

PERIOD = 200


def _record(noise: float, seed: int = 0):
    g = StateSpaceModel([[0.99]], [[1.0]], [[0.01]], [[0.0]], 1e-3)   # tau = 100 samples
    ex = multisine(1e-3, 1, PERIOD, 10, seed=seed)
    u = ex.u[0]
    y = g.simulate(u) + noise * np.random.default_rng(seed).standard_normal((u.shape[0], 1))
    return u, y


def test_a_transient_in_the_periods_used_is_named():
    u, y = _record(0.0)
    est = estimate_frf([(u, y)], PERIOD, 1e-3, transient_periods=1)
    note = [n for n in est.notes if "still settling" in n]
    assert note and "raise --transient-periods (now 1)" in note[0]
    # the numbers in the note are those of the record: first and second-last period vs last
    yr = y[PERIOD:].reshape(-1, PERIOD, 1)
    first = np.sqrt(np.mean((yr[0] - yr[-1]) ** 2))
    assert f"{first:.3g}" in note[0]


def test_a_settled_noisy_record_has_no_such_note():
    u, y = _record(1e-2, seed=3)
    est = estimate_frf([(u, y)], PERIOD, 1e-3, transient_periods=4)
    assert not [n for n in est.notes if "still settling" in n]
