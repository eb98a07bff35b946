"""The dense finite-trial check of ``method="auto"`` takes a norm below 1 as the radius bound
(``rho <= ||M||``) and an Arnoldi value instead of the Schur form; checked against a trial map
built here (impulse responses by a naive recursion, the Butterworth passes with scipy) and
numpy's eigenvalues and SVD of it."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal
from conftest import naive_lifted

from mimoilc import ZeroPhaseFilter, design_multiloop_zpetc, lifted_convergence
from mimoilc.analysis.finite_trial import NORM_FIRST_ORDER
from mimoilc.analysis.radius import arnoldi_radius
from mimoilc.cli._checks import finite_trial_line
from mimoilc.studies.example7.model import example7_plant
from mimoilc.studies.report import _basis_of_check

N = 120  # N q = 240 >= NORM_FIRST_ORDER


def _reference_map(g, L, wc: float) -> np.ndarray:
    """``Q_N (I - L_N G_N)`` from naive impulse responses and scipy's Butterworth."""
    G = naive_lifted(g, N)
    Lb = naive_lifted(L.lbar, N)
    p = L.preview * 2  # two channels: the preview shifts block rows
    Ln = np.zeros_like(Lb)
    Ln[:Lb.shape[0] - p] = Lb[p:]
    b, a = scipy.signal.butter(2, wc / np.pi)
    imp = np.zeros(N)
    imp[0] = 1.0
    t = scipy.signal.lfilter(b, a, imp)
    T = np.array([[t[k - m] if k >= m else 0.0 for m in range(N)] for k in range(N)])
    return np.kron(T.T @ T, np.eye(2)) @ (np.eye(2 * N) - Ln @ G)


@pytest.fixture(scope="module")
def ex7():
    g = example7_plant()
    return g, design_multiloop_zpetc(g).filter


@pytest.mark.parametrize("wc", [0.05, 0.14])
def test_norm_below_one_is_the_radius_bound(ex7, wc):
    g, L = ex7
    Q = ZeroPhaseFilter.butterworth(2, wc, 2, g.Ts)
    assert Q.passes == "forward-backward" and 2 * N >= NORM_FIRST_ORDER
    M = _reference_map(g, L, wc)
    norm = np.linalg.norm(M, 2)
    rho = np.max(np.abs(np.linalg.eigvals(M)))
    assert norm < 1.0
    lc = lifted_convergence(g, L, Q, N)
    assert lc.norm == pytest.approx(norm, rel=1e-9)
    assert (lc.radius_check, lc.converges, lc.monotonic) == ("bound", True, True)
    # a proved bound: at least the norm (so at least the radius), and below 1
    assert norm <= lc.radius_below < 1.0 and rho < lc.radius_below
    assert lc.radius_below <= norm * (1.0 + 1e-9)
    assert lc.radius_error is None  # the value is not a dense eigenvalue ...
    assert lc.spectral_radius == pytest.approx(rho, rel=1e-8)  # ... but the Arnoldi estimate
    line = finite_trial_line(lc, N)
    assert "Arnoldi estimate; proved <" in line and line.endswith("converges, monotonically")
    assert "(Arnoldi estimate)" in lc.describe()
    assert "the value is an Arnoldi estimate" in _basis_of_check(lc)["basis"]
    # method="dense" keeps the Schur form's eigenvalues with their accuracy
    dense = lifted_convergence(g, L, Q, N, method="dense")
    assert dense.radius_check == "dense" and dense.radius_error is not None
    assert dense.spectral_radius == pytest.approx(rho, rel=1e-8) and dense.converges


def test_norm_above_one_takes_the_eigenvalues(ex7):
    g, L = ex7
    wc = 0.3
    M = _reference_map(g, L, wc)
    assert np.linalg.norm(M, 2) > 1.0
    lc = lifted_convergence(g, L, ZeroPhaseFilter.butterworth(2, wc, 2, g.Ts), N)
    assert lc.radius_check == "dense" and lc.radius_error is not None
    rho = np.max(np.abs(np.linalg.eigvals(M)))
    assert rho > 1.0 and lc.converges is False
    assert lc.spectral_radius == pytest.approx(rho, rel=1e-8)


def test_short_maps_keep_their_dense_eigenvalues(ex7):
    """Below NORM_FIRST_ORDER the eigenvalues cost little: reported with their accuracy."""
    g, L = ex7
    lc = lifted_convergence(g, L, ZeroPhaseFilter.butterworth(2, 0.05, 2, g.Ts), 40)
    assert 2 * 40 < NORM_FIRST_ORDER and lc.radius_check == "dense" and lc.converges


def test_arnoldi_radius_against_numpy():
    rng = np.random.default_rng(3)
    for n in (5, 60, 300):
        M = rng.standard_normal((n, n)) / np.sqrt(n)
        M[0, 0] = 3.0  # a dominant eigenvalue, well separated
        assert arnoldi_radius(M) == pytest.approx(np.max(np.abs(np.linalg.eigvals(M))),
                                                  rel=1e-10)
    assert arnoldi_radius(np.full((30, 30), np.nan)) is None


def test_q_identity_with_a_preview_is_decided_by_its_structure():
    """Q = I, preview p (the printer's multi-loop design, whose map is not block triangular):
    the last p block rows of the map are those of I (checked on the map built here), so 1 is an
    eigenvalue; auto reports rho >= 1 without a value, dense keeps the Schur form's."""
    from mimoilc.studies.printer.study import printer_setup

    g = printer_setup().sp_model
    L = design_multiloop_zpetc(g).filter
    n = 100
    G = naive_lifted(g, n)
    Lb = naive_lifted(L.lbar, n)
    p = 2 * L.preview
    Ln = np.zeros_like(Lb)
    Ln[:Lb.shape[0] - p] = Lb[p:]
    M = np.eye(2 * n) - Ln @ G
    assert p >= 2 and np.array_equal(M[-p:], np.eye(2 * n)[-p:])
    lc = lifted_convergence(g, L, None, n)
    assert lc.norm == pytest.approx(np.linalg.norm(M, 2), rel=1e-9)
    assert (lc.radius_check, lc.spectral_radius, lc.radius_at_least) == ("structure", None, 1.0)
    assert lc.converges is False
    assert "spectral radius >= 1 (by structure" in finite_trial_line(lc, n)
    basis = _basis_of_check(lc)["basis"]
    assert basis.startswith("shown >= 1 by the structure") and "exact" not in basis
    dense = lifted_convergence(g, L, None, n, method="dense")
    assert dense.spectral_radius is not None and dense.converges is False
