"""The guard's floor: growth below GUARD_FLOOR x the first trial's error (a noise-free
simulation's round-off) does not trip the guard nor make the verdict "diverging"; the same
growth above the floor trips it, overall and per channel (numbers from numpy, not the store)."""

from __future__ import annotations

import numpy as np
from campaign_support import MatrixLaw

from mimoilc.learning.campaign import Campaign
from mimoilc.learning.history import GUARD_FLOOR

N = 40


def _run(tmp_path, errors, name="c"):
    es = iter(errors)
    c = Campaign.create(tmp_path / name, MatrixLaw(np.zeros((2, 2))), N, guard=2.0)
    return c, c.run(lambda f: next(es), len(errors))


def test_growth_at_the_floor_does_not_trip(tmp_path):
    base = np.column_stack([np.ones(N), 3.0 * np.ones(N)])
    norm0 = np.linalg.svd(base, compute_uv=False)[0]
    tiny = base * (0.1 * GUARD_FLOOR)          # 10x below the floor
    c, h = _run(tmp_path, [base, tiny, 5.0 * tiny])  # 5x the best: above 2x, below the floor
    assert 5.0 * 0.1 * GUARD_FLOOR * norm0 < GUARD_FLOOR * norm0
    assert not h.guard_tripped.any()
    st = c.status()
    assert st.verdict == "not improving"
    assert "below the guard's floor" in st.verdict_reason


def test_the_same_growth_above_the_floor_trips(tmp_path):
    base = np.column_stack([np.ones(N), 3.0 * np.ones(N)])
    small = base * (10.0 * GUARD_FLOOR)        # above the floor
    c, h = _run(tmp_path, [base, small, 5.0 * small])
    assert h.guard_tripped.tolist() == [False, False, True]
    assert c.status().verdict == "diverging"


def test_a_channel_at_its_floor_does_not_trip_but_above_it_does(tmp_path):
    base = np.column_stack([np.ones(N), 1e3 * np.ones(N)])
    # channel 0 drops to 1e-8 of its first RMS and triples; channel 1 unchanged (overall flat)
    at_floor = [base, base * [1e-8, 1.0], base * [3e-8, 1.0]]
    c, h = _run(tmp_path, at_floor, "a")
    assert not h.guard_tripped.any()
    above = [base, base * [1e-4, 1.0], base * [3e-4, 1.0]]
    c, h = _run(tmp_path, above, "b")
    assert h.guard_tripped.tolist() == [False, False, True]
    assert c.status().guard_events[0]["channels"] == [0]
