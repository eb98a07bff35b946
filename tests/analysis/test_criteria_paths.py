"""Criteria on the paths the main tests do not take: the finite-trial verdict's truth table,
the dense/operator switch, grid validation, ``format_criterion`` and ``refined_curve``.

Added for mutants of ``analysis/criteria.py`` that survived the earlier suite
(benchmarks/mutation); references are the definitions written out here.
"""

from __future__ import annotations

import numpy as np
import pytest

from mimoilc import PreviewFilter, StateSpaceModel, e3
from mimoilc.analysis import criteria
from mimoilc.analysis.criteria import (
    LiftedConvergence,
    format_criterion,
    lifted_convergence,
    refined_curve,
)
from mimoilc.errors import MimoIlcError, ResourceError

TS = 1e-3


def test_dense_verdicts_follow_the_numbers():
    lc = LiftedConvergence(10, 0.5, 0.4)
    assert lc.method == "dense" and lc.monotonic is True and lc.converges is True
    assert "converges, monotonically" in lc.describe()
    lc = LiftedConvergence(10, 1.5, 0.9)
    assert lc.monotonic is False and lc.converges is True
    assert lc.describe().endswith("converges, not monotonically")
    lc = LiftedConvergence(10, 1.0, 1.0)  # exactly 1: neither (strict inequalities)
    assert lc.monotonic is False and lc.converges is False
    assert lc.describe().endswith("does not converge")  # bounded, but it never converges
    lc = LiftedConvergence(10, 1.5, 1.2)
    assert lc.converges is False and lc.describe().endswith("diverges")
    lc = LiftedConvergence(10, 0.9, 1.0)  # norm < 1 but radius 1 (rounding): not "monotonically"
    assert lc.converges is False and lc.describe().endswith("does not converge")


def test_operator_verdicts_rest_on_the_bound():
    ok = LiftedConvergence(10, 0.5, None, "operator", 0.9, "deterministic")
    assert ok.monotonic is True and ok.converges is True
    at_one = LiftedConvergence(10, 0.5, 0.3, "operator", 1.0, "deterministic")
    assert at_one.monotonic is None and at_one.converges is None  # bound 1 proves nothing
    assert at_one.describe().endswith("convergence not certified")
    none = LiftedConvergence(10, 0.5, 0.3, "operator", None, "none")
    assert none.monotonic is None and none.converges is None
    assert "no upper bound" in none.describe()
    big = LiftedConvergence(10, 1.2, 0.3, "operator", 2.0, "probabilistic", 1e-6)
    assert big.monotonic is False and big.converges is None
    assert "failure probability 1e-06" in big.describe()
    assert "about 0.3 (Arnoldi estimate)" in big.describe()


def _siso():
    sp = StateSpaceModel.from_zpk([], [0.5], 0.5, TS)
    return sp, PreviewFilter(StateSpaceModel.gain(1.0, TS), 1)


def test_auto_is_dense_up_to_the_documented_order():
    sp, L = _siso()
    n = criteria.AUTO_DENSE_ORDER
    assert n == 1000
    assert lifted_convergence(sp, L, None, 50).method == "dense"
    assert lifted_convergence(sp, L, None, n, method="operator").method == "operator"


def test_dense_refused_above_the_documented_order():
    sp, L = _siso()
    assert criteria.MAX_DENSE_LIFTED_ORDER == 4000
    with pytest.raises(ResourceError):
        lifted_convergence(sp, L, None, criteria.MAX_DENSE_LIFTED_ORDER + 1, method="dense")
    with pytest.raises(MimoIlcError, match="method"):
        lifted_convergence(sp, L, None, 10, method="magic")


@pytest.mark.parametrize("w", [np.array([0.0, np.pi * 1.01]), np.array([-0.1, 1.0]),
                               np.array([0.5])])
def test_grid_outside_zero_pi_or_too_short_is_refused(w):
    sp, L = _siso()
    with pytest.raises(MimoIlcError):
        e3(sp, L, None, w)


def test_format_criterion_keeps_the_digits_near_one():
    assert format_criterion(0.99999974) == "0.99999974"
    assert format_criterion(1.00000026) == "1.00000026"  # above 1 as well as below
    assert format_criterion(0.5) == "0.5"
    assert format_criterion(2.0) == "2"
    assert format_criterion(1.0) == "1"
    assert format_criterion(float("inf")) == "inf"


def test_refined_curve_finds_a_peak_between_grid_points():
    # a narrow bump at 1.234 (width 1e-3) between points of a grid with spacing 0.1
    def fn(w):
        return 1.0 / (1.0 + ((w - 1.234) / 1e-3) ** 2)

    w = np.linspace(0.0, np.pi, 32)
    assert fn(w).max() < 0.05
    wr, vr = refined_curve(fn, w)
    assert np.all(np.diff(wr) > 0) and set(w) <= set(wr)
    np.testing.assert_allclose(vr, fn(wr))
    assert vr.max() > 0.2  # found (three rounds shrink the spacing ~ (33 / 2)^3)
    # an end-point maximum is refined too (the curve rises towards pi)
    wr2, vr2 = refined_curve(lambda x: x, np.linspace(0.0, np.pi, 5))
    assert wr2[-1] == np.pi and wr2.size > 5 and np.all(np.diff(wr2) > 0)
    # fewer than 3 points: nothing to refine
    wr3, _ = refined_curve(fn, np.array([0.0, 1.0]))
    np.testing.assert_array_equal(wr3, [0.0, 1.0])


def test_criterion_refines_between_grid_points_on_models_only():
    # a lightly damped resonance at 1.0 rad/sample, off a 65-point grid: the refined maximum
    # equals the peak of |1 + G| found by brute force on a fine grid around the resonance
    from mimoilc import FRF

    r, theta = 0.999, 1.0
    sp = StateSpaceModel.from_zpk([], [r * np.exp(1j * theta), r * np.exp(-1j * theta)],
                                  1e-3, TS)  # peak |G| ~ 1e-3 / ((1 - r) 2 sin theta) = 0.6
    L = PreviewFilter(StateSpaceModel.gain(-1.0, TS), 0)  # E3 = |1 + G|
    w = np.linspace(0.0, np.pi, 65)
    plain = e3(sp, L, None, w)
    ref = criteria.criterion("E3", sp, L, None, w)
    dense = np.linspace(theta - 0.01, theta + 0.01, 200001)
    true_max = np.max(np.abs(1 + sp.freqresp(dense)[:, 0, 0]))
    assert plain.max < true_max - 0.02  # the grid misses the peak
    assert ref.max == pytest.approx(true_max, rel=1e-3)
    assert ref.w.size > w.size and ref.name == "E3" and ref.evaluated_on == "model"
    frf = criteria.criterion("E3", FRF.from_model(sp, w), L, None)  # FRF: no refinement
    assert frf.w.size == w.size and frf.max == pytest.approx(plain.max, rel=1e-12)


def test_criteria_re_exports_the_split_modules():
    """Every name that lived in criteria is still importable from it, the same object."""
    from mimoilc.analysis import finite_trial, fixedpoint, loopdata

    for mod, names in ((finite_trial, ("LiftedConvergence", "lifted_convergence",
                                       "MAX_DENSE_LIFTED_ORDER", "AUTO_DENSE_ORDER")),
                       (fixedpoint, ("FixedPoint", "fixed_points", "lifted_fixed_point")),
                       (loopdata, ("frequency_data",))):
        for n in names:
            assert getattr(criteria, n) is getattr(mod, n), n


def test_shared_parameter_docs_are_filled_in():
    for fn in (criteria.e3, criteria.e6, criteria.e7, criteria.e8):
        assert "%(" not in fn.__doc__
        assert "    sp : model or FRF, p x q\n" in fn.__doc__
        assert "    w : ndarray, optional\n" in fn.__doc__


@pytest.mark.parametrize("fn", [criteria.e6, criteria.e7])
def test_interaction_criteria_refuse_a_non_square_sp(fn):
    sp = StateSpaceModel.gain([[1.0, 0.5]], TS)  # 1 x 2
    L = PreviewFilter(StateSpaceModel.gain([[1.0], [0.0]], TS))
    with pytest.raises(MimoIlcError, match=fn.__name__.upper() + " needs a square SP"):
        fn(sp, L)
