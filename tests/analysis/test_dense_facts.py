"""The dense finite-trial facts: Henrici first, eigenvectors only when they can decide.

:func:`mimoilc.analysis.radius.dense_radius_facts` bounds the distance of the true eigenvalues
from the computed ones by the departure from normality of the Schur form plus the backward
error (no eigenvectors), and computes the eigenvector condition (Bauer-Fike) only when that
bound leaves the verdict open. Checked here against the previous route (``scipy.linalg.eig``
with eigenvectors and the SVD of the eigenvector matrix, re-implemented below as the
reference), against exact arithmetic (python-flint ball arithmetic on the float matrix), and
on maps built to be decided, undecided and near the unit circle.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from conftest import exact_radius, similar_map

from mimoilc import PreviewFilter, StateSpaceModel, ZeroPhaseFilter
from mimoilc.analysis import radius
from mimoilc.analysis.radius import dense_map, dense_radius_facts
from mimoilc.analysis.trialmap import TrialMap


def reference_facts(M) -> dict:
    """The previous route: all eigenvectors, ``kappa(V)`` by the SVD, Bauer-Fike."""
    n = M.shape[0]
    lam, V = scipy.linalg.eig(M)
    r = float(np.max(np.abs(lam)))
    delta = n * np.finfo(float).eps * float(np.linalg.norm(M))
    sv = np.linalg.svd(V, compute_uv=False)
    kappa = sv[0] / sv[-1] if sv[-1] > 0 else np.inf
    err = kappa * delta
    across = bool(np.any(np.abs(np.abs(lam) - 1.0) <= err))
    return dict(spectral_radius=r, error=err, below=r + err, kappa=kappa,
                at_least=1.0 if (r > 1.0 and not across) else None)


def verdict(f) -> bool | None:
    if f["at_least"] is not None and f["at_least"] >= 1.0:
        return False
    if f["below"] is not None and f["below"] <= 1.0:
        return True
    return None


def no_eigenvectors(monkeypatch):
    def fail(T):
        raise AssertionError("the eigenvector stage ran although Henrici decided")
    monkeypatch.setattr(radius, "_eigenvector_condition", fail)


# ------------------------------------------------------------------ the pieces
@pytest.mark.parametrize("seed", range(4))
def test_departure_from_normality_matches_the_complex_schur_form(seed):
    rng = np.random.default_rng(seed)
    M = rng.standard_normal((30, 30)) * 10.0 ** rng.uniform(-3, 3)
    T, lam = radius._real_schur(M)
    Tc, _ = scipy.linalg.schur(M, output="complex")
    ref = np.linalg.norm(np.triu(Tc, 1))  # ||N||_F of an independent complex Schur form
    assert abs(radius._departure(T) - ref) <= 1e-12 * np.linalg.norm(M)
    dist = np.abs(lam[:, None] - np.diagonal(Tc)[None, :])
    assert max(dist.min(0).max(), dist.min(1).max()) <= 1e-12 * np.linalg.norm(M)


def test_departure_of_a_normal_map_is_rounding():
    rng = np.random.default_rng(1)
    M = similar_map([0.9, -0.5, 0.3, 0.2, 0.0, -0.7], 1.0, rng)  # orthogonal similarity
    T, _ = radius._real_schur(M)
    assert radius._departure(T) < 1e-14
    # a rotation block [[a, -b], [b, a]] is normal: no departure from its 2 x 2 block
    R = np.array([[0.3, -0.8], [0.8, 0.3]])
    assert radius._departure(radius._real_schur(R)[0]) < 1e-15


@pytest.mark.parametrize("seed", range(4))
def test_eigenvector_condition_matches_scipy(seed):
    rng = np.random.default_rng(10 + seed)
    M = similar_map(list(rng.uniform(-0.9, 0.9, 12)), 10.0 ** (seed + 1), rng)
    M += 0.3 * rng.standard_normal(M.shape)  # complex pairs too
    T, _ = radius._real_schur(M)
    assert np.isclose(radius._eigenvector_condition(T), reference_facts(M)["kappa"],
                      rtol=1e-6)


def test_eigenvector_condition_of_a_jordan_block_is_infinite_or_huge():
    J = np.diag(np.full(8, 0.6)) + np.diag(np.ones(7), 1)
    assert radius._eigenvector_condition(radius._real_schur(J)[0]) > 1e12


def test_isolated_blocks_against_a_loop():
    rng = np.random.default_rng(4)
    n, q = 12, 2
    M = rng.standard_normal((n, n))
    M[4:6, :] = 0.0
    M[4:6, 4:6] = [[1.2, 0.1], [0.0, 0.2]]  # block row 2 isolated
    M[:, 8:10] = 0.0
    M[8:10, 8:10] = [[0.1, 0.0], [0.3, -0.4]]  # block column 4 isolated
    low, count = radius._isolated_blocks(M, q)
    ref = [float(np.max(np.abs(np.linalg.eigvals(M[k:k + q, k:k + q]))))
           for k in range(0, n, q)
           if np.count_nonzero(M[k:k + q]) == np.count_nonzero(M[k:k + q, k:k + q])
           or np.count_nonzero(M[:, k:k + q]) == np.count_nonzero(M[k:k + q, k:k + q])]
    assert count == len(ref) == 2 and low == max(ref)
    assert radius._isolated_blocks(rng.standard_normal((6, 6)), 2) == (None, 0)
    assert radius._isolated_blocks(M, 5) == (None, 0)  # n not a multiple of q


# ------------------------------------------------------------------ against the old route
DECIDED = [  # eigenvalues, condition of S: the Henrici bound decides
    ([0.9, 0.5, -0.3, 0.2, 0.1, 0.0], 1.0),
    ([1.2, 0.5, -0.3, 0.2, 0.1, 0.0], 1.0),
    ([0.5, 0.1, -0.3, 0.2, 0.1, 0.0], 1.5),
]
UNDECIDED_BY_HENRICI = [  # strongly non-normal: the eigenvectors decide (or nothing does)
    ([0.9, 0.5, -0.3, 0.2, 0.1, 0.0], 1e2),
    ([1.1, 0.5, -0.3, 0.2, 0.1, 0.0], 1e2),
    ([1 - 1e-6, 0.5, 0.2, 0.1, 0.0, 0.3], 1e3),
    ([1 + 1e-12, 0.5, 0.2, 0.1, 0.0, 0.3], 1e3),
]


@pytest.mark.parametrize("eigs, cond", DECIDED)
def test_henrici_decides_without_eigenvectors(eigs, cond, monkeypatch):
    rng = np.random.default_rng(int(100 * sum(eigs)))
    M = similar_map(eigs, cond, rng)
    ref = reference_facts(M)
    no_eigenvectors(monkeypatch)
    f = dense_radius_facts(M)
    lo, hi = exact_radius(M)
    assert verdict(f) is not None and verdict(f) == verdict(ref)
    assert f["spectral_radius"] == pytest.approx(ref["spectral_radius"], abs=1e-12)
    assert hi < f["below"] and abs(f["spectral_radius"] - lo) <= f["error"] + 1e-15
    assert "Henrici" in f["note"]


@pytest.mark.parametrize("eigs, cond", UNDECIDED_BY_HENRICI)
def test_eigenvectors_where_henrici_does_not_decide(eigs, cond):
    rng = np.random.default_rng(int(100 * sum(eigs)))
    M = similar_map(eigs, cond, rng)
    ref = reference_facts(M)
    T, lam = radius._real_schur(M)
    assert not radius._decided(np.abs(lam), ref["spectral_radius"], radius._departure(T),
                               1.0, None)  # the case is what it claims to be
    f = dense_radius_facts(M)
    lo, hi = exact_radius(M)
    assert verdict(f) == verdict(ref)  # the same verdict as the previous route, or none
    assert f["error"] <= ref["error"] * (1 + 1e-6)  # never less accurate
    assert hi < f["below"]
    if f["at_least"] is not None:
        assert lo >= f["at_least"]
    if verdict(f) is None:
        assert f["spectral_radius"] - f["error"] <= 1.0 <= f["below"]


def test_near_the_circle_normal_map_decided_by_henrici(monkeypatch):
    """An eigenvalue 1e-9 inside the circle of a normal map: the departure from normality is
    rounding, so the Henrici bound alone decides (the old route needed eigenvectors)."""
    rng = np.random.default_rng(8)
    M = similar_map([1 - 1e-9, 0.5, -0.3, 0.2, 0.1, 0.0, 0.7, -0.9], 1.0, rng)
    no_eigenvectors(monkeypatch)
    f = dense_radius_facts(M)
    lo, hi = exact_radius(M)
    assert hi < 1.0 and verdict(f) is True and f["error"] < 1e-12 and hi < f["below"] <= 1.0


def test_near_the_circle_non_normal_map_needs_the_eigenvectors():
    """1e-7 inside the circle, ``S`` of condition 30: Henrici's bound (the departure, O(1))
    crosses the circle, the eigenvector condition decides, as the old route did."""
    rng = np.random.default_rng(9)
    M = similar_map([1 - 1e-7, 0.5, -0.3, 0.2, 0.1, 0.0], 30.0, rng)
    T, _ = radius._real_schur(M)
    assert radius._departure(T) > 1e-3
    f, ref = dense_radius_facts(M), reference_facts(M)
    lo, hi = exact_radius(M)
    assert verdict(ref) is True and verdict(f) is True and hi < 1.0 < hi + 2e-7
    assert "Bauer-Fike" in f["note"] and f["error"] == pytest.approx(ref["error"], rel=1e-3)


def test_level_asks_for_the_eigenvectors():
    """Henrici shows ``rho < 1`` but not ``< 0.95``; with ``level = 0.95`` the eigenvectors
    are computed and show it."""
    rng = np.random.default_rng(12)
    M = similar_map([0.9, 0.5, -0.3, 0.2, 0.1, 0.0], 1.3, rng)
    plain, tight = dense_radius_facts(M), dense_radius_facts(M, level=0.95)
    assert 0.95 < plain["below"] <= 1.0 and "Henrici" in plain["note"]
    assert tight["below"] <= 0.95 and "Bauer-Fike" in tight["note"]
    assert exact_radius(M)[1] < tight["below"]


def test_exact_eigenvalue_one_skips_the_eigenvectors(monkeypatch):
    """A sample that never learns gives the exact eigenvalue 1: the verdict (does not
    converge) needs no accuracy, so no eigenvectors are computed."""
    rng = np.random.default_rng(3)
    M = 0.5 * rng.standard_normal((8, 8))
    M[-1] = 0.0
    M[-1, -1] = 1.0
    no_eigenvectors(monkeypatch)
    f = dense_radius_facts(M)
    assert f["at_least"] == 1.0 and verdict(f) is False


@pytest.mark.parametrize("Q_passes", [None, "forward-backward", "backward-forward"])
def test_trial_maps_same_verdict_as_the_old_route(Q_passes):
    """Small finite-trial maps (q = 2, N = 40): the verdict of the previous route kept, the
    bound valid against exact arithmetic."""
    sp = StateSpaceModel.from_zpk([], [0.6, 0.3], 0.28, 1.0).append(
        StateSpaceModel.from_zpk([], [0.5], 0.5, 1.0))
    L = PreviewFilter(StateSpaceModel.gain(np.array([[0.9, 0.1], [0.0, 0.8]]), 1.0), 1)
    Q = None if Q_passes is None else ZeroPhaseFilter.butterworth(2, 1.2, 2, 1.0, Q_passes)
    M = dense_map(TrialMap(sp, L, Q, 40))
    f, ref = dense_radius_facts(M, 2), reference_facts(M)
    lo, hi = exact_radius(M)
    if f["check"] == "structure":
        assert lo - 1e-12 <= f["spectral_radius"] <= hi + 1e-12
        return
    assert hi < f["below"]
    assert verdict(ref) is None or verdict(f) == verdict(ref)
    if f["at_least"] is not None:
        assert lo >= f["at_least"]
