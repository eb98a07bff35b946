"""The single-block search retries a level whose solved controller misses it (E11, Q = I).

Near the optimal level SB10DD's controller formula is ill-conditioned, and whether the
controller it returns meets the level on the screen depends on the rounding of the plant's
coordinates: Example 7 (preview 3) stopped at 0.8369 unscaled, with a HinfAccuracyWarning,
and reached 0.8227 at every other scale on one machine's BLAS. The search now tries such a
level once more in real Schur coordinates (the same transfer matrix). The test makes the
plain coordinates' controllers miss every level below 0.83 (it hands back the controller of
a high level instead): the search must still reach the optimum, through the retries.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import mimoilc as mi
import mimoilc.hinf.single_block as hd
from mimoilc.hinf.plant import schur_realisation
from mimoilc.hinf.result import HinfAccuracyWarning
from mimoilc.studies.example7 import example7_plant


def _quasi_triangular(A) -> bool:
    return not np.any(np.tril(A, -2))


def test_schur_realisation_keeps_the_transfer_matrix():
    rng = np.random.default_rng(5)
    A = rng.standard_normal((9, 9)) * 0.3
    B, C = rng.standard_normal((9, 2)), rng.standard_normal((3, 9))
    T, Bu, Cu = schur_realisation(A, B, C)
    assert _quasi_triangular(T) and not _quasi_triangular(A)
    for z in np.exp(1j * np.array([0.0, 0.7, 2.9])):
        ref = C @ np.linalg.solve(z * np.eye(9) - A, B)
        got = Cu @ np.linalg.solve(z * np.eye(9) - T, Bu)
        assert np.max(np.abs(got - ref)) <= 1e-12 * np.max(np.abs(ref))


def test_a_missed_level_is_retried_in_schur_coordinates(monkeypatch):
    g = example7_plant()
    with warnings.catch_warnings():
        warnings.simplefilter("error", HinfAccuracyWarning)
        ref = mi.design(g, "hinf", preview=3)
    assert ref.gamma < 0.83 and ref.achieved_norm <= ref.gamma * (1 + 1e-6)

    orig = hd.solve_sb10dd
    calls = {"plain_spoilt": 0, "schur": 0}

    def spoilt(A, B, C, D, m1, ncon, nmeas, gamma):
        if not _quasi_triangular(A) and gamma < 0.83:
            res = orig(A, B, C, D, m1, ncon, nmeas, gamma)
            if isinstance(res, tuple):  # solved: hand back a controller that misses the level
                calls["plain_spoilt"] += 1
                return orig(A, B, C, D, m1, ncon, nmeas, 1.02)
            return res
        if _quasi_triangular(A):
            calls["schur"] += 1
        return orig(A, B, C, D, m1, ncon, nmeas, gamma)

    monkeypatch.setattr(hd, "solve_sb10dd", spoilt)
    with warnings.catch_warnings():
        warnings.simplefilter("error", HinfAccuracyWarning)
        d = mi.design(g, "hinf", preview=3)
    assert calls["plain_spoilt"] >= 3 and calls["schur"] >= calls["plain_spoilt"]
    assert d.gamma == pytest.approx(ref.gamma, rel=1e-5)
    assert d.achieved_norm == pytest.approx(ref.achieved_norm, rel=1e-4)


def test_two_block_scan_tries_the_schur_realisation_last(monkeypatch):
    """The two-block scan tries the plain, balanced and minimal realisations, then (new) the
    real Schur one: with OpenBLAS's Sandybridge kernel SB10DD refused every level of Example 7's
    preview-3 problem with Q = q^2 at 0.0108 pi on the first three, and the convex fallback
    failed too. Here the first three are made to refuse (SB10DD's 'no solution' code); the
    design must come from the Schur realisation, stable, its gamma bounding its verified norm,
    and near the unhindered design (the levels differ by the scan's rounding)."""
    import mimoilc.hinf.two_block as tb
    from mimoilc.core.filters import ZeroPhaseFilter

    g = example7_plant()
    Q = ZeroPhaseFilter.butterworth(2, 0.0108 * np.pi, 2, 1.0).squared()
    ref = mi.design_hinf(g, 3, Q, n_scan=6, n_refine=2)
    orig = tb.solve_sb10dd

    def refuse_unless_schur(A, *args):
        return orig(A, *args) if _quasi_triangular(A) else 5

    monkeypatch.setattr(tb, "solve_sb10dd", refuse_unless_schur)
    d = mi.design_hinf(g, 3, Q, n_scan=6, n_refine=2)
    assert d.info["route"] == "two-block" and d.info["realisation"] == "schur"
    assert d.stable and d.filter.is_stable()
    assert d.achieved_norm <= d.gamma * (1 + 1e-6)
    assert 0.75 * ref.gamma < d.gamma < 1.25 * ref.gamma


def test_two_block_scan_retries_levels_rounding_decided(monkeypatch):
    """Belt drive (integrating PID), Butterworth 3 / 0.3, preview 3: SB10DD's answers there
    depend on the rounding (with OpenBLAS's Sandybridge kernel it solved 1e-3 but refused 1e-2
    to 1, and the design ended 6x worse). Here the plain coordinates are made to do that: 1e-3
    'solved' with a controller that misses the level (Lbar = 0), 1e-2 and 1e-1 refused. Both are retried
    in Schur coordinates (a missed level; a refused level above a solved one, feasibility being
    monotone in the level), and the design is better than the same scan without the retries
    (SB10DD in Schur coordinates is not the unhindered plain one: rounding decides there too)."""
    import sys
    from pathlib import Path

    import mimoilc.hinf.two_block as tb
    from mimoilc.core.filters import ZeroPhaseFilter

    sys.path.insert(0, str(Path(__file__).parent))
    from belt_plant import belt_sp

    sp = belt_sp()
    Q = ZeroPhaseFilter.butterworth(3, 0.3, 1, sp.Ts)
    ref = mi.design_hinf(sp, 3, Q)
    orig = tb.solve_sb10dd
    seen = []

    def rounding_decides(A, B, C, D, m1, nc, nm, g, *a):
        if not _quasi_triangular(A):
            if 5e-4 < g < 2e-3:  # 'solved' with Lbar = 0 (stable; misses the level by 10^3)
                return np.zeros((1, 1)), np.zeros((1, nm)), np.zeros((nc, 1)), np.zeros((nc, nm))
            if 5e-3 < g < 0.5:
                return 7
        else:
            seen.append(g)
        return orig(A, B, C, D, m1, nc, nm, g, *a)

    monkeypatch.setattr(tb, "solve_sb10dd", rounding_decides)
    d = mi.design_hinf(sp, 3, Q)
    assert any(5e-4 < g < 2e-3 for g in seen) and any(5e-3 < g < 0.5 for g in seen)
    assert d.info["realisation"] == "schur" and d.stable
    assert d.achieved_norm <= d.gamma * (1 + 1e-6)
    # the retries only add candidates: better than the same scan with them refused too
    monkeypatch.setattr(tb, "solve_sb10dd", lambda A, *args: 7 if _quasi_triangular(A)
                        else rounding_decides(A, *args))
    without = mi.design_hinf(sp, 3, Q)
    assert d.achieved_norm < 0.9 * without.achieved_norm  # 0.0019 against 0.0026
    assert ref.achieved_norm <= d.achieved_norm * (1 + 1e-6)  # unhindered is best here
