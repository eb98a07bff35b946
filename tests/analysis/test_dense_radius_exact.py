"""Dense spectral radii say what they rest on, checked against exact arithmetic.

The reference is the exact spectral radius of the *float* matrix (its entries as rationals):
the roots of its characteristic polynomial in ball arithmetic (python-flint, 256 bits). For a
strongly non-normal map dense eigenvalues are far from exact (a triangular Toeplitz map with
true radius 0.5 gives about 0.575 at N = 20); :func:`dense_radius_facts` must then give the
radius exactly from the structure, or a bound that holds and a verdict only where the
accuracy decides it (never across the unit circle).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from conftest import exact_radius, similar_map

from mimoilc import PreviewFilter, StateSpaceModel
from mimoilc.analysis import finite_trial
from mimoilc.analysis.finite_trial import LiftedConvergence, lifted_convergence
from mimoilc.analysis.radius import dense_map, dense_radius_facts
from mimoilc.analysis.trialmap import TrialMap
from mimoilc.cli._checks import finite_trial_line


def _triangular_toeplitz_loop(n_samples=20):
    """``Q = I``, no preview: ``M = I - G_N`` lower-triangular Toeplitz, ``G(0) = 0.5``."""
    sp = StateSpaceModel([[0.5]], [[1.0]], [[1.0]], [[1.0]], 1.0)
    return sp, PreviewFilter(StateSpaceModel.gain(0.5, 1.0)), n_samples


def test_triangular_toeplitz_radius_is_exact():
    sp, L, N = _triangular_toeplitz_loop()
    tm = TrialMap(sp, L, None, N)
    M = dense_map(tm)  # by FFT convolutions: rounding errors above the diagonal
    lo, hi = exact_radius(M)
    dense = float(np.max(np.abs(np.linalg.eigvals(M))))
    assert abs(dense - 0.5) > 0.05  # the true map's radius is 0.5: the dense value is off
    assert hi > 0.55  # (the rounded matrix is another map: its exact radius moved too)
    lc = lifted_convergence(sp, L, None, N, method="dense")
    assert lc.radius_check == "structure" and lc.spectral_radius == 0.5
    assert lc.radius_error == 0.0 and lc.converges is True
    # the facts of the rounded (not exactly triangular) matrix claim only what holds
    f = dense_radius_facts(M)
    assert f["check"] == "dense" and f["below"] >= hi
    if np.isfinite(f["error"]):
        assert abs(f["spectral_radius"] - lo) <= f["error"] + 1e-15


CASES = [  # eigenvalues, Jordan chain length, condition of S
    ([0.9, 0.5, -0.3, 0.2, 0.1, 0.0], 1, 1e1),
    ([1.1, 0.5, -0.3, 0.2, 0.1, 0.0], 1, 1e2),
    ([0.999, 0.5, -0.3, 0.2, 0.1, 0.0], 1, 1e3),
    ([1 - 1e-10, 0.5, -0.3, 0.2, 0.1, 0.0], 1, 1e3),
    ([1 + 1e-10, 0.5, -0.3, 0.2, 0.1, 0.0], 1, 1e3),
    ([0.95, 0.95, 0.95, 0.2, 0.1, 0.0], 3, 1e2),
    ([1 - 1e-6, 1 - 1e-6, 0.5, 0.2, 0.1, 0.0], 2, 1e4),
    ([1.0, 0.3, 0.3, 0.3, 0.3, 0.3], 1, 1e5),
    ([0.6] * 8, 8, 1e1),
]


@pytest.mark.parametrize("eigs, jordan, cond", CASES)
def test_bounds_and_verdicts_hold_in_exact_arithmetic(eigs, jordan, cond):
    rng = np.random.default_rng(len(eigs) * 100 + jordan)
    M = similar_map(eigs, cond, rng, jordan)
    lo, hi = exact_radius(M)
    f = dense_radius_facts(M)
    assert f["check"] == "dense"
    assert hi < f["below"]  # rho < below
    if f["at_least"] is not None:
        assert lo >= f["at_least"]
    if np.isfinite(f["error"]):
        assert abs(f["spectral_radius"] - lo) <= f["error"] + 1e-15
    lc = replace(LiftedConvergence(len(eigs), 10.0, None, "dense", 10.0, "exact", 0.0),
                 **finite_trial._dense_facts(M, 1))
    if lc.converges is True:
        assert hi < 1.0
    elif lc.converges is False:
        assert lo >= 1.0
    else:  # undecided: the accuracy disc of a computed eigenvalue meets the unit circle
        assert f["spectral_radius"] - f["error"] <= 1.0 <= f["below"]
        assert "not certified" in finite_trial_line(lc, len(eigs))
        assert "1 lies within that accuracy, undecided" in lc.describe()


def test_decided_where_the_accuracy_allows():
    """Not vacuous: clearly inside or outside, the dense facts decide (and rightly)."""
    rng = np.random.default_rng(7)
    inside = dense_radius_facts(similar_map([0.9, 0.5, -0.3, 0.2], 10.0, rng))
    outside = dense_radius_facts(similar_map([1.1, 0.5, -0.3, 0.2], 10.0, rng))
    assert inside["below"] < 1 and inside["error"] < 1e-12
    assert outside["at_least"] == 1.0
    near = dense_radius_facts(similar_map([1 + 1e-10, 0.5, 0.2, 0.1, 0.0, 0.3], 1e6, rng))
    assert near["error"] > 1e-10  # the eigenvector basis's condition: 1e-10 is too close
    assert near["below"] > 1 and near["at_least"] is None


def test_an_isolated_row_gives_an_exact_eigenvalue():
    """The last row ``e_n^T`` (a sample that never learns) makes 1 an exact eigenvalue, which
    the dense eigenvalues alone could not decide."""
    rng = np.random.default_rng(3)
    M = 0.1 * rng.standard_normal((6, 6))
    M[-1] = 0.0
    M[-1, -1] = 1.0
    lo, hi = exact_radius(M)
    assert lo <= 1.0 <= hi
    f = dense_radius_facts(M)
    assert f["at_least"] == 1.0
    lc = replace(LiftedConvergence(6, 10.0, None, "dense", 10.0, "exact", 0.0),
                 **finite_trial._dense_facts(M, 1))
    assert lc.converges is False
    assert "DOES NOT CONVERGE" in finite_trial_line(lc, 6)


def test_block_triangular_uses_its_diagonal_blocks():
    """q = 2: block lower-triangular with full 2 x 2 diagonal blocks."""
    rng = np.random.default_rng(5)
    n, q = 8, 2
    M = np.tril(rng.standard_normal((n, n)), -2)
    for k in range(0, n, q):
        M[k:k + q, k:k + q] = [[0.3, 0.4], [-0.2, 0.1]]
    f = dense_radius_facts(M, q)
    lo, hi = exact_radius(M)
    assert f["check"] == "structure" and lo - 1e-15 <= f["spectral_radius"] <= hi + 1e-15
