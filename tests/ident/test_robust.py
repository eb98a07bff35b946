"""Robust E3 over the uncertainty box, sets of FRFs, Q tuned to the worst case."""

from __future__ import annotations

import numpy as np
import pytest

import mimoilc as mi
from mimoilc import FRF
from mimoilc.analysis.criteria import e3, e6
from mimoilc.analysis.qtuning import tune_q
from mimoilc.analysis.robust import (
    check_frfs,
    coverage_probability,
    robust_criterion,
    tune_q_worst,
)
from mimoilc.core.linalg import sigma_max
from mimoilc.errors import DesignError

TS = 1e-3


def _setup(rng, n=60):
    """A 2x2 plant, an inexact inverse as L, an FRF with std and a Butterworth Q."""
    A = np.diag([0.6, 0.3])
    sp = mi.StateSpaceModel(A, np.array([[1.0, 0.3], [0.2, 1.0]]), np.eye(2), np.zeros((2, 2)),
                            TS)
    w = np.linspace(0.02, 3.0, n)
    H = sp.freqresp(w)
    std = 0.03 * np.abs(H) + 0.01
    L = mi.PreviewFilter(mi.StateSpaceModel.gain(0.3 * np.eye(2), TS), 0)
    Q = mi.ZeroPhaseFilter.butterworth(2, 1.0, 2, TS)
    return sp, FRF(w, H, TS, std), L, Q


def test_coverage_probability():
    pe, pj = coverage_probability(3.0, 100)
    assert pe == pytest.approx(1 - np.exp(-9))
    assert pj == pytest.approx(1 - 100 * np.exp(-9))
    # per-entry statement checked by sampling circular complex Gaussian errors
    rng = np.random.default_rng(1)
    e = (rng.standard_normal(200000) + 1j * rng.standard_normal(200000)) / np.sqrt(2)
    assert np.mean(np.abs(e) <= 1.5) == pytest.approx(coverage_probability(1.5)[0], abs=0.005)


def test_robust_bound_against_true_plants_inside_the_box(rng):
    sp, f, L, Q = _setup(rng)
    K = 2.0
    r = robust_criterion(f, L, Q, K=K)
    np.testing.assert_allclose(r.nominal.values, e3(f, L, Q).values)
    assert np.all(r.robust.values >= r.nominal.values)
    # plants drawn anywhere inside the entrywise box (also on its edge): E3 never exceeds the bound
    for _ in range(200):
        mag = K * f.data_std * np.sqrt(rng.random(f.data.shape)) ** 0.2   # mostly near the edge
        ph = np.exp(2j * np.pi * rng.random(f.data.shape))
        true = FRF(f.w, f.data + mag * ph, TS)
        assert np.all(e3(true, L, Q).values <= r.robust.values + 1e-12)
    # the bound is the tighter form: not above sigma(Q)(sigma(I - L SP^) + sigma(L) delta)
    qs = Q.scalar_response(f.w)
    Ld = L.freqresp(f.w)
    loose = qs * (sigma_max(np.eye(2) - Ld @ f.data) + sigma_max(Ld) * r.delta)
    assert np.all(r.robust.values <= loose + 1e-12)


def test_robust_verdict_can_fail_where_nominal_holds(rng):
    sp, f, L, Q = _setup(rng)
    big = FRF(f.w, f.data, TS, 10 * f.data_std)
    r = robust_criterion(big, L, Q, K=3.0)
    assert r.nominal.holds and not r.robust.holds
    assert "not shown" in r.describe()


def test_e6_robust_uses_diagonal_error_only(rng):
    sp, f, L, Q = _setup(rng)
    r = robust_criterion(f, L, Q, K=3.0, criterion="E6")
    np.testing.assert_allclose(r.nominal.values, e6(f, L, Q).values)
    np.testing.assert_allclose(r.delta, 3.0 * np.max(np.einsum("fii->fi", f.data_std), axis=1))


def test_no_std_gives_nominal_only(rng):
    sp, f, L, Q = _setup(rng)
    r = robust_criterion(FRF(f.w, f.data, TS), L, Q, K=3.0)
    assert r.robust is None and r.verdict is r.nominal


def test_check_frfs_worst_case_and_where(rng):
    sp, f, L, Q = _setup(rng)
    f2 = FRF(f.w, 1.8 * f.data, TS, f.data_std)
    m = check_frfs([f, f2], L, Q, K=2.0, names=["pos A", "pos B"])
    per = [r.verdict.max for r in m.results]
    assert m.worst_index == int(np.argmax(per))
    d = m.as_dict()
    assert d["worst_frf"] == ["pos A", "pos B"][m.worst_index]
    assert d["worst_max"] == max(per)


def test_tune_q_worst_single_frf_matches_tune_q(rng):
    sp, f, L, Q = _setup(rng)
    L2 = mi.PreviewFilter(mi.StateSpaceModel.gain(1.9 * np.eye(2), TS), 0)
    t = tune_q(f, L2, 2, margin=0.0, refine=False)
    t2, _ = tune_q_worst([f], L2, 2, margin=0.0)
    assert t2.cutoff == pytest.approx(t.cutoff, rel=1e-5)


def test_tune_q_worst_over_set_holds_on_every_frf(rng):
    sp, f, L, Q = _setup(rng)
    L2 = mi.PreviewFilter(mi.StateSpaceModel.gain(1.9 * np.eye(2), TS), 0)
    frfs = [f, FRF(f.w, 1.05 * f.data, TS, f.data_std)]
    t, m = tune_q_worst(frfs, L2, 2, K=1.0)
    assert m.holds
    for fr in frfs:   # independent check of the robust bound with the tuned Q
        r = robust_criterion(fr, L2, t.filter, K=1.0)
        assert r.robust.max < 1
    singles = [tune_q_worst([fr], L2, 2, K=1.0)[0].cutoff for fr in frfs]
    assert t.cutoff == pytest.approx(min(singles), rel=1e-5)
    with pytest.raises(DesignError, match="FRF"):
        tune_q_worst(frfs, mi.PreviewFilter(mi.StateSpaceModel.gain(50 * np.eye(2), TS), 0),
                     1, K=1.0, cutoff_range=(0.5, 3.0))
