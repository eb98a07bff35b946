"""Spectral-radius verdicts of the finite-trial map that rest on proofs (issue 12): the Stein
certificate and the structure of ``Q = I`` maps, and what the operator route says when the norm
bound does not decide.

References: the dense lifted matrix :func:`mimoilc.analysis.lifted.lifted_operator`, its
``numpy.linalg.norm(M, 2)`` and ``numpy.linalg.eigvals`` (small ``N``, well-conditioned
eigenvalues), and its sparsity pattern for the structural claims.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import random_stable_model
from threadpoolctl import threadpool_limits

import mimoilc as mi
from mimoilc import PreviewFilter, StateSpaceModel, limit_for_finite_trials
from mimoilc.analysis import finite_trial, qtuning
from mimoilc.analysis.finite_trial import lifted_convergence
from mimoilc.analysis.lifted import lifted_operator
from mimoilc.analysis.radius import dense_radius, stein_certificate, structure_radius
from mimoilc.analysis.trialmap import TrialMap

N = 300


@pytest.fixture(autouse=True, scope="module")
def _one_blas_thread():
    """Every BLAS on one thread in this module (the dense references' eigenvalues of maps of
    600 rows, the library's thin products): on the shared two cores a second BLAS thread only
    waits for a core (several times the CPU time, measured); the computations are the same."""
    with threadpool_limits(limits=1, user_api="blas"):
        yield


def _tuned_loop(seed):
    """A random stable loop, its MIMO ZPETC filter and the E3-tuned Q (2nd order)."""
    rng = np.random.default_rng(seed)
    nx, q = int(rng.integers(2, 5)), int(rng.integers(1, 3))
    sp = random_stable_model(rng, nx, q, q, radius=0.7)
    L = mi.design(sp, "mimo-zpetc").filter
    return sp, L, mi.tune_q(sp, L, 2).filter


def _dense(sp, L, Q, n):
    M = lifted_operator(sp, L, Q, n)
    return float(np.linalg.norm(M, 2)), float(np.max(np.abs(np.linalg.eigvals(M))))


@pytest.fixture(scope="module", params=[8, 1], ids=["siso", "2x2"])
def nonmonotone(request):
    """Loops whose finite-trial map has norm > 1 > spectral radius (the edges of the trial)."""
    sp, L, Q = _tuned_loop(request.param)
    norm, rho = _dense(sp, L, Q, N)
    assert norm > 1.0 > rho  # the premise, from the dense matrix
    return sp, L, Q, norm, rho


def test_stein_certificate_proves_what_the_norm_cannot(nonmonotone):
    sp, L, Q, norm, rho = nonmonotone
    tm = TrialMap(sp, L, Q, N)
    assert tm.norm_bound() >= norm > 1.0  # the norm bound cannot decide
    c = stein_certificate(tm, 1.0)
    assert c is not None and c.level == 1.0 and c.margin > c.guard and c.p_margin > c.guard
    assert c.symbol_peak < 1.0
    # a level just above the dense radius is proved as well
    assert stein_certificate(tm, rho * 1.002) is not None


def test_stein_certificate_never_proves_a_level_below_the_radius(nonmonotone):
    sp, L, Q, _, rho = nonmonotone
    tm = TrialMap(sp, L, Q, N)
    for level in (rho * (1 - 1e-4), 0.5 * rho):
        assert stein_certificate(tm, level, windows=(32, 64)) is None


def test_stein_certificate_for_backward_forward_never_below_the_radius(nonmonotone):
    """The same loops with the passes swapped (the dense radius of that map as reference):
    no level below it is proved (tests/analysis/test_trialmap_edges.py proves levels above)."""
    sp, L, Q, _, _ = nonmonotone
    Qb = Q.with_passes("backward-forward")
    _, rho = _dense(sp, L, Qb, N)
    tm = TrialMap(sp, L, Qb, N)
    assert stein_certificate(tm, rho * (1 - 1e-4), windows=(32, 64)) is None


def test_operator_route_says_converges_only_with_the_certificate(nonmonotone):
    sp, L, Q, norm, rho = nonmonotone
    lc = lifted_convergence(sp, L, Q, N, method="operator")
    assert lc.method == "operator" and lc.norm_bound >= norm
    assert lc.monotonic is False  # the Lanczos witness: norm >= 1 (certified lower bound)
    assert lc.converges is True and lc.radius_check == "bound" and lc.radius_below == 1.0
    assert lc.spectral_radius == pytest.approx(rho, rel=1e-6)  # the estimate
    text = lc.describe()
    assert "Stein certificate" in text and "Arnoldi estimate" in text
    assert "converges, not monotonically" in text


def test_without_a_proof_the_operator_gives_no_verdict(nonmonotone, monkeypatch):
    """No certificate (forced): the estimate is below 1 but nothing is claimed."""
    sp, L, Q, _, rho = nonmonotone
    monkeypatch.setattr(finite_trial, "stein_certificate", lambda tm, level: None)
    lc = lifted_convergence(sp, L, Q, N, method="operator")
    assert lc.spectral_radius < 1.0 and lc.radius_check == "estimate"
    assert lc.converges is None
    text = lc.describe()
    assert "not a certificate" in text and "convergence not certified" in text


def test_auto_falls_back_to_dense_eigenvalues_and_says_so(nonmonotone, monkeypatch):
    sp, L, Q, norm, rho = nonmonotone
    monkeypatch.setattr(finite_trial, "AUTO_DENSE_ORDER", 0)  # the operator route at this N
    monkeypatch.setattr(finite_trial, "stein_certificate", lambda tm, level: None)
    lc = lifted_convergence(sp, L, Q, N)
    assert lc.method == "operator" and lc.radius_check == "dense"
    assert lc.spectral_radius == pytest.approx(rho, rel=1e-9) and lc.converges is True
    assert 0 <= lc.radius_error < 1 - rho and lc.radius_below <= 1  # decided with its accuracy
    assert "dense eigenvalues, accurate to" in lc.describe() and "exact" not in lc.describe()
    assert dense_radius(TrialMap(sp, L, Q, N)) == pytest.approx(rho, rel=1e-9)


def test_no_certificate_for_a_diverging_map():
    """Q = I with a preview diverges (eigenvalue 1): no level below 1 is ever proved."""
    sp, L, _ = _tuned_loop(8)
    Q = mi.ZeroPhaseFilter.butterworth(2, 3.1, 1, sp.Ts)
    norm, rho = _dense(sp, L, Q, 120)
    tm = TrialMap(sp, L, Q, 120)
    assert stein_certificate(tm, min(rho, 1.0) * 0.999) is None


# ---------------------------------------------------------------- structure (Q = I)
def _plain(q, n_states, seed):
    rng = np.random.default_rng(seed)
    return random_stable_model(rng, n_states, q, q, radius=0.6), rng


@pytest.mark.parametrize("q", [1, 2])
def test_no_preview_is_triangular_and_its_radius_is_the_first_markov_parameter(q):
    sp, rng = _plain(q, 3, 4)
    L = PreviewFilter(StateSpaceModel.gain(0.3 * rng.standard_normal((q, q)) + 0.5 * np.eye(q),
                                           sp.Ts), 0)
    n = 12
    M = lifted_operator(sp, L, None, n)
    assert np.all(np.triu(M, q) == 0)  # block lower triangular (dense reference)
    block = M[:q, :q]
    for k in range(n):  # the same diagonal block everywhere (Toeplitz)
        assert np.allclose(M[k * q:(k + 1) * q, k * q:(k + 1) * q], block, atol=1e-14)
    rho = float(np.max(np.abs(np.linalg.eigvals(block))))
    st = structure_radius(TrialMap(sp, L, None, n))
    assert st["spectral_radius"] == pytest.approx(rho, rel=1e-12)
    lc = lifted_convergence(sp, L, None, n, method="operator")
    assert lc.radius_check == "structure" and lc.spectral_radius == pytest.approx(rho, rel=1e-12)
    assert lc.converges == (rho < 1) and "exact by structure" in lc.describe()


def test_preview_with_identity_q_has_the_eigenvalue_one():
    sp, _ = _plain(2, 3, 5)
    L = mi.design(sp, "mimo-zpetc").filter
    assert L.preview >= 1
    n = 40
    M = lifted_operator(sp, L, None, n)
    p, q = L.preview, 2
    tail = M[(n - p) * q:]
    assert np.array_equal(tail, np.eye(n * q)[(n - p) * q:])  # identity rows: never learn
    assert np.min(np.abs(np.linalg.eigvals(M) - 1.0)) < 1e-6
    lc = lifted_convergence(sp, L, None, n, method="operator")
    assert lc.converges is False and lc.radius_check == "structure"
    assert lc.radius_at_least == 1.0 and "never learn" in lc.describe()


def test_preview_of_the_relative_degree_is_triangular_after_the_shift():
    """SP strictly proper, Lbar static, preview 1: G(0) = 0, so the first N - 1 samples form a
    triangular Toeplitz block with diagonal I - G(1)."""
    sp = StateSpaceModel.from_zpk([], [0.5], 0.5, 1.0)
    for gain, expect in ((1.0, 1.0), (6.0, 2.0)):
        L = PreviewFilter(StateSpaceModel.gain(gain, 1.0), 1)
        n = 15
        M = lifted_operator(sp, L, None, n)
        head = M[: n - 1, : n - 1]
        assert np.all(np.triu(head, 1) == 0) and np.allclose(np.diag(head), 1 - 0.5 * gain)
        assert np.all(M[n - 1, : n - 1] == 0) and M[n - 1, n - 1] == 1.0
        st = structure_radius(TrialMap(sp, L, None, n))
        assert st["spectral_radius"] == pytest.approx(expect, rel=1e-12)


def test_structure_needs_the_identity_q(nonmonotone):
    sp, L, Q, _, _ = nonmonotone
    assert structure_radius(TrialMap(sp, L, Q, 50)) is None


# ---------------------------------------------------------------- the Q search
def test_q_search_returns_a_proved_cut_off(monkeypatch):
    """The estimate-guided search (forced at this size): the returned Q converges on the dense
    map, and the result says how that was shown."""
    sp, L, _ = _tuned_loop(8)
    t = mi.tune_q(sp, L, 2)
    monkeypatch.setattr(qtuning, "GUIDED_FROM", 0)
    res = limit_for_finite_trials(sp, L, t, N, margin=1e-3)
    norm, rho = _dense(sp, L, res.filter, N)
    assert rho < 1 - 1e-3
    assert res.finite_check in ("bound", "dense")
    if res.finite_check == "bound":
        assert res.finite_radius_below <= 1 - 1e-3
        assert res.finite_spectral_radius == pytest.approx(rho, rel=1e-6)
    else:
        assert res.finite_spectral_radius == pytest.approx(rho, rel=1e-9)


def test_q_search_beyond_the_dense_size_uses_the_certificate(monkeypatch):
    """Without dense eigenvalues a non-monotone map is accepted only on the Stein certificate:
    norm above the level, radius below it, on the dense reference."""
    sp, L, _ = _tuned_loop(8)
    t = mi.tune_q(sp, L, 2)
    monkeypatch.setattr(qtuning, "MAX_DENSE_LIFTED_ORDER", 0)
    res = limit_for_finite_trials(sp, L, t, N, margin=1e-3, passes=("forward-backward",))
    norm, rho = _dense(sp, L, res.filter, N)
    assert res.finite_check == "bound" and rho < res.finite_radius_below <= 1 - 1e-3
    assert norm > 1  # the norm bound could not have shown it


def test_dense_route_tries_the_certificate_when_its_accuracy_decides_nothing(nonmonotone,
                                                                             monkeypatch):
    """The dense check whose eigenvalue accuracy decides nothing (forced here: the accuracy
    made unknown) is decided by a Stein certificate when one exists (rho < 1 on the dense
    reference), and says what it rests on; without one it stays undecided and says that no
    certificate was found."""
    from mimoilc.cli._checks import finite_trial_line

    sp, L, Q, _, rho = nonmonotone
    real = finite_trial.dense_radius_facts

    def blind(M, block=1, level=1.0):
        f = real(M, block, level)
        f.update(error=float("inf"), below=float("inf"), at_least=None, note="forced")
        return f

    monkeypatch.setattr(finite_trial, "dense_radius_facts", blind)
    lc = lifted_convergence(sp, L, Q, N, method="dense")
    assert lc.method == "dense" and lc.radius_check == "bound" and lc.radius_below == 1.0
    assert lc.converges is True and lc.spectral_radius == pytest.approx(rho, rel=1e-9)
    assert "Stein certificate" in lc.radius_note and "Arnoldi" not in lc.describe()
    line = finite_trial_line(lc, N)
    assert "proved < 1: Stein certificate" in line and "-> converges" in line
    monkeypatch.setattr(finite_trial, "stein_certificate", lambda tm, level: None)
    lc = lifted_convergence(sp, L, Q, N, method="dense")
    assert lc.converges is None and lc.radius_check == "dense"
    assert "no Stein certificate of rho < 1 was found" in lc.radius_note
    assert "convergence not certified" in finite_trial_line(lc, N)
