"""Criteria behaviours that the mutation campaign (docs/mutation.md) showed untested.

An integrating loop ``SP = 0.8 (z - 1) / ((z - 0.55)(z - 0.2))`` (the "true" plant) with the ZPETC
of the design model ``G = (z - 1) / ((z - 0.5)(z - 0.2))``: ``L = L~ / (1 - z^-1)``. E3 at
``w = 0`` is the limit ``|1 - L~(1) P~(1)|`` with ``P~ = P / (1 - z^-1)``; by hand
``L~(1) = 1 / G~(1) = 0.5 * 0.8 = 0.4`` and ``P~(1) = 0.8 / (0.45 * 0.8)``, so
``E3(0) = |1 - 0.4 * 0.8 / 0.36| = 1 / 9``. Away from ``w = 0`` the reference is
``|1 - L(e^{jw}) P(e^{jw})|`` from the two responses written out (``direct_freqresp``).
"""

import numpy as np
import pytest
from conftest import direct_freqresp

from mimoilc import StateSpaceModel, design_zpetc
from mimoilc.analysis.criteria import e3, e6
from mimoilc.analysis.finite_trial import lifted_convergence
from mimoilc.core.filters import PreviewFilter
from mimoilc.core.frf import FRF
from mimoilc.errors import DesignError

TS = 1e-3
W = np.r_[0.0, np.linspace(0.01, np.pi, 40)]
E3_AT_0 = 1.0 / 9.0


@pytest.fixture(scope="module")
def loop():
    g = StateSpaceModel.from_zpk([1.0], [0.5, 0.2], 1.0, TS)
    p = StateSpaceModel.from_zpk([1.0], [0.55, 0.2], 0.8, TS)
    return g, p, design_zpetc(g)


def reference_e3(L, p, w):
    """``|1 - L P|`` per frequency (``w > 0``), both responses by dense solves."""
    lb = L.lbar
    z = np.exp(1j * w)
    lr = z ** L.preview * direct_freqresp(lb.A, lb.B, lb.C, lb.D, w)[:, 0, 0]
    pr = direct_freqresp(p.A, p.B, p.C, p.D, w)[:, 0, 0]
    return np.abs(1 - lr * pr)


def test_e3_of_an_integrating_filter_on_a_model_includes_w0(loop):
    g, p, d = loop
    assert d.integrators == 1
    r = e3(p, d.filter, None, W)
    assert np.all(np.isfinite(r.values))
    assert r.values[0] == pytest.approx(E3_AT_0, rel=1e-9)
    np.testing.assert_allclose(r.values[1:], reference_e3(d.filter, p, W[1:]), rtol=1e-7)
    # on the design model itself L G = 1: E3 = 0 everywhere, w = 0 included
    np.testing.assert_allclose(e3(g, d.filter, None, W).values, 0.0, atol=1e-9)


def test_e6_of_an_integrating_filter_at_w0(loop):
    """E6 of a SISO loop is E3 (``diag(SP) = SP``)."""
    _, p, d = loop
    assert e6(p, d.filter, None, W).values[0] == pytest.approx(E3_AT_0, rel=1e-9)


def test_undeclared_integrating_filter_evaluated_by_its_limit_at_w0(loop):
    """The same ``L`` without its factor (as a loaded file has it: a pole of ``Lbar`` at 1):
    ``w = 0`` is the limit ``w -> 0``, equal to the factored value to ``O(1e-7)``."""
    _, p, d = loop
    plain = PreviewFilter(d.filter.lbar, d.filter.preview)
    assert plain.integrators is None
    r = e3(p, plain, None, W)
    assert r.values[0] == pytest.approx(E3_AT_0, abs=1e-5)
    np.testing.assert_allclose(r.values[1:], reference_e3(d.filter, p, W[1:]), rtol=1e-6)


def test_integrating_filter_on_frf_refuses_w0_and_matches_model_elsewhere(loop):
    _, p, d = loop
    frf0 = FRF(W, p.freqresp(W), TS)
    with pytest.raises(DesignError, match="w = 0"):
        e3(frf0, d.filter)
    plain = PreviewFilter(d.filter.lbar, d.filter.preview)
    with pytest.raises(DesignError, match="w = 0"):
        e3(frf0, plain)
    frf = FRF(W[1:], p.freqresp(W[1:]), TS)
    np.testing.assert_allclose(e3(frf, d.filter).values, reference_e3(d.filter, p, W[1:]),
                               rtol=1e-7)


def test_dense_finite_trial_verdict_is_exact():
    """Dense: the norm is exact, so its bound is itself and no failure probability."""
    sp = StateSpaceModel.from_zpk([], [0.5], 0.5, TS)
    L = PreviewFilter(StateSpaceModel.gain(1.0, TS), 1)
    lc = lifted_convergence(sp, L, None, 30, method="dense")
    assert lc.method == "dense" and lc.bound == "exact"
    assert lc.failure_probability == 0.0
    assert lc.norm_bound == lc.norm
    # the lifted map by hand: SP's Markov parameters h_k = 0.5 ** k (k >= 1); L = z: shift up
    n = 30
    T = np.array([[0.5 ** (i - j) if i > j else 0.0 for j in range(n)] for i in range(n)])
    S = np.eye(n, k=1)  # (L e)[k] = e[k + 1], last sample padded with zero
    M = np.eye(n) - S @ T
    assert lc.norm == pytest.approx(np.linalg.norm(M, 2), rel=1e-10)
    assert lc.spectral_radius == pytest.approx(np.max(np.abs(np.linalg.eigvals(M))), rel=1e-8)


# ----------------------------------------------------------------- verdict and refinement
def test_holds_is_strict_at_exactly_one():
    """E3 (and every criterion) is ``sup < 1``: a maximum of exactly 1 fails."""
    from mimoilc.analysis.criteria import CriterionResult

    r = CriterionResult("E3", np.array([0.0, 1.0]), np.array([0.5, 1.0]), TS, "model")
    assert r.max == 1.0 and r.holds is False and r.margin == 0.0
    assert "fails" in r.describe()
    assert CriterionResult("E3", np.array([0.0, 1.0]), np.array([0.5, np.nextafter(1, 0)]),
                           TS, "model").holds is True


def test_criterion_result_refuses_an_empty_grid():
    from mimoilc.analysis.criteria import CriterionResult
    from mimoilc.errors import OptionError

    with pytest.raises(OptionError, match="empty frequency grid"):
        CriterionResult("E3", np.array([]), np.array([]), TS, "model")


@pytest.mark.parametrize("peak", [0.45, 0.55])
def test_refined_curve_finds_a_peak_on_either_side_of_the_grid_maximum(peak):
    """A narrow peak between grid points, left or right of the largest grid value (at 0.5):
    both neighbouring intervals are refined, so the closed-form maximum 1 at ``peak`` is found."""
    from mimoilc.analysis.criteria import refined_curve

    def fn(w):
        return np.exp(-((np.asarray(w) - peak) / 0.1) ** 2)

    w0 = np.linspace(0.0, 1.0, 5)
    assert w0[np.argmax(fn(w0))] == 0.5 and fn(w0).max() < 0.8
    w, v = refined_curve(fn, w0)
    assert np.all(np.diff(w) > 0)
    np.testing.assert_allclose(v, fn(w), rtol=1e-15)  # values belong to their frequencies
    assert v.max() == pytest.approx(1.0, abs=1e-4)
    assert w[np.argmax(v)] == pytest.approx(peak, abs=2e-3)


def test_refined_curve_refines_a_three_point_grid():
    """Three points are enough to refine (the peak at 0.3 lies between 0 and 0.5)."""
    from mimoilc.analysis.criteria import refined_curve

    def fn(w):
        return 1.0 - (np.asarray(w) - 0.3) ** 2

    w, v = refined_curve(fn, np.array([0.0, 0.5, 1.0]))
    assert w.size > 3
    assert v.max() == pytest.approx(1.0, abs=1e-5)


# ----------------------------------------------------- grids, shapes, memory estimates
def test_grid_lengths_and_their_messages(loop):
    from mimoilc.analysis.criteria import fixed_points
    from mimoilc.errors import OptionError

    _, p, d = loop
    w2 = np.array([0.3, 1.0])  # two points are enough for a criterion
    np.testing.assert_allclose(e3(p, d.filter, None, w2).values, reference_e3(d.filter, p, w2),
                               rtol=1e-7)
    with pytest.raises(OptionError, match="at least 2 frequencies"):
        e3(p, d.filter, None, np.array([0.3]))
    with pytest.raises(OptionError, match="at least one frequency"):
        fixed_points(p, d.filter, None, w=np.array([]))


def _wide_loop():
    """``SP`` 1 x 2 (two inputs, one output; both entries vanish at ``z = 1``) and an
    integrating ``L`` 2 x 1 (``L = L~ / (1 - z^-1)``, ``L~`` two first-order sections)."""
    from mimoilc.core.integrators import IntegratorFactor

    g1 = StateSpaceModel.from_zpk([1.0], [0.5, 0.2], 1.0, TS)
    g2 = StateSpaceModel.from_zpk([1.0], [0.6, 0.3], 0.5, TS)
    sp = StateSpaceModel(  # [g1 g2]: block-diagonal states, outputs summed
        np.block([[g1.A, np.zeros((2, 2))], [np.zeros((2, 2)), g2.A]]),
        np.block([[g1.B, np.zeros((2, 1))], [np.zeros((2, 1)), g2.B]]),
        np.hstack([g1.C, g2.C]), np.hstack([g1.D, g2.D]), TS)
    lt = StateSpaceModel(np.diag([0.3, -0.2]), np.array([[1.0], [1.0]]), np.diag([0.2, 0.1]),
                         np.array([[0.1], [0.05]]), TS)
    L = PreviewFilter.with_integrators(PreviewFilter(lt, 1), IntegratorFactor((1,), TS))
    return sp, L


def test_integrating_filter_on_a_wide_plant():
    """The factor has one channel per output of ``SP`` (``p = 1``), not per input (``q = 2``);
    E3 = ``sigma_max(I_2 - L SP)`` written out per frequency."""
    sp, L = _wide_loop()
    assert sp.shape == (1, 2) and L.shape == (2, 1)
    w = np.linspace(0.05, np.pi, 30)
    z = np.exp(1j * w)
    lr = (z / (1 - 1 / z))[:, None, None] * direct_freqresp(
        L.lbar_tilde.A, L.lbar_tilde.B, L.lbar_tilde.C, L.lbar_tilde.D, w)
    spr = direct_freqresp(sp.A, sp.B, sp.C, sp.D, w)
    ref = np.linalg.svd(np.eye(2) - lr @ spr, compute_uv=False)[:, 0]
    np.testing.assert_allclose(e3(sp, L, None, w).values, ref, rtol=1e-8)


def test_finite_trial_memory_estimate_counts_n_q(monkeypatch):
    """The dense check of ``N = 100`` samples with ``L`` 2 x 1 is a ``200 x 200`` problem
    (``N q``, ``q`` = outputs of ``L``), six ``n x n`` float64 arrays ``6 x 8 n^2 = 1.92e6``
    bytes: refused under a 1.85e6-byte limit, accepted under 2.0e6."""
    from mimoilc.errors import ResourceError

    sp, L = _wide_loop()
    monkeypatch.setenv("MIMOILC_MEMORY_LIMIT_GIB", str(1.85e6 / 2 ** 30))
    with pytest.raises(ResourceError, match="N = 100, a 200 x 200"):
        lifted_convergence(sp, L, None, 100, method="dense")
    monkeypatch.setenv("MIMOILC_MEMORY_LIMIT_GIB", str(2.0e6 / 2 ** 30))
    assert lifted_convergence(sp, L, None, 100, method="dense").method == "dense"


def test_operator_verdict_at_a_norm_of_exactly_one_is_not_monotonic():
    """Operator method: ``norm`` is a certified lower bound, so ``norm = 1`` shows ``>= 1``."""
    from mimoilc.analysis.finite_trial import LiftedConvergence

    lc = LiftedConvergence(100, 1.0, None, method="operator", norm_bound=None, bound="none")
    assert lc.monotonic is False
    assert LiftedConvergence(100, 0.99, None, method="operator", norm_bound=None,
                             bound="none").monotonic is None


def test_auto_falls_back_to_dense_only_when_allowed(monkeypatch):
    """``N`` above the automatic dense order (lowered to 50 here to keep the test fast),
    ``Q = I`` and a preview: the operator cannot show monotonic convergence (the last sample
    never learns: eigenvalue exactly 1). The structure gives the eigenvalues exactly (no dense
    matrix, whatever the memory); without it (forced), ``auto`` falls back to the dense
    eigenvalues when memory allows them, else keeps the operator's verdict (not certified)."""
    from mimoilc.analysis import finite_trial

    monkeypatch.setattr(finite_trial, "AUTO_DENSE_ORDER", 50)
    sp = StateSpaceModel.from_zpk([], [0.5], 0.5, TS)
    L = PreviewFilter(StateSpaceModel.gain(1.0, TS), 1)
    lc = lifted_convergence(sp, L, None, 101)
    assert lc.method == "operator" and lc.radius_check == "structure"
    assert lc.spectral_radius == 1.0 and lc.converges is False
    monkeypatch.setattr(finite_trial, "structure_radius", lambda tm: None)
    lc = lifted_convergence(sp, L, None, 101)
    # dense eigenvalues alone cannot decide an eigenvalue 1: the dense map's structure does
    # (triangular, or the identity row exactly zero outside its diagonal entry)
    assert lc.radius_check in ("structure", "dense") and lc.converges is False
    assert lc.radius_at_least == 1.0
    assert lc.spectral_radius == pytest.approx(1.0, abs=1e-12)
    # dense needs 4.9e5 bytes, the operator about 1.1e5 (refused below that, tests/cli/test_guards)
    monkeypatch.setenv("MIMOILC_MEMORY_LIMIT_GIB", str(2e5 / 2 ** 30))
    lc = lifted_convergence(sp, L, None, 101)
    assert lc.method == "operator" and lc.monotonic is not True
    assert lc.radius_check == "estimate" and lc.converges is None
