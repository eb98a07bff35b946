"""The finite-trial Q search with backward-forward Q: candidates accepted on proofs (norm bound,
Stein certificate on or off the unit circle), the step down from an unproved cut-off.

References: dense lifted matrices (:func:`mimoilc.analysis.lifted.lifted_operator`) and their
``numpy.linalg`` eigenvalues for the returned filters; a threshold function with a known
boundary for the step-down search.
"""

from __future__ import annotations

import numpy as np
import pytest

import mimoilc as mi
from mimoilc import limit_for_finite_trials
from mimoilc.analysis import qsearch, qtuning
from mimoilc.analysis.lifted import lifted_operator
from mimoilc.errors import DesignError
from mimoilc.studies.example7.model import example7_plant


class _Tuning:
    cutoff = 1.0


@pytest.mark.parametrize("boundary", [0.9995, 0.998, 0.9, 0.3])
@pytest.mark.parametrize("n_bisect", [3, 8])
def test_step_down_lands_within_the_resolution_below_the_boundary(boundary, n_bisect):
    """``rho`` passes exactly below ``boundary``: the result is below it and the failing
    cut-off above is within ``2^(2^-n_bisect)`` (or it is the unproved start itself)."""
    calls = []

    def rho(wc):
        calls.append(wc)
        return None, (0.5 if wc < boundary else np.inf)

    _, r, wc, hi, kept = qsearch._step_down(rho, 1.0, _Tuning, 100, n_bisect, 0.9)
    assert r < 0.9 and wc < boundary <= hi and not kept
    assert hi / wc <= 2.0 ** (2.0 ** -n_bisect) * (1 + 1e-12)
    assert len(calls) <= 2 * (n_bisect + 12)  # logarithmic, not a scan


def test_step_down_gives_up_at_a_thousandth():
    with pytest.raises(DesignError, match="not shown to converge"):
        qsearch._step_down(lambda wc: (None, np.inf), 1.0, _Tuning, 100, 4, 0.9)


@pytest.fixture(scope="module")
def example7():
    g = example7_plant()
    L = mi.design_multiloop_zpetc(g).filter
    return g, L, mi.tune_q(g, L, 2, criterion="E8")


def test_backward_forward_search_without_dense_is_certified(example7, monkeypatch):
    """Beyond the dense size (forced) a backward-forward Q is accepted on a proof: the dense
    map of the returned Q has spectral radius below the level, and the cut-off is above the
    highest one whose symbol peak on the unit circle is below it (the weighted certificate
    was needed)."""
    g, L, t = example7
    N, margin = 150, 0.05
    monkeypatch.setattr(qtuning, "GUIDED_FROM", 0)
    monkeypatch.setattr(qtuning, "MAX_DENSE_LIFTED_ORDER", 0)
    res = limit_for_finite_trials(g, L, t, N, margin=margin, passes=("backward-forward",))
    assert res.filter.passes == "backward-forward" and res.finite_check == "bound"
    assert res.finite_radius_below <= 1 - margin
    rho = np.max(np.abs(np.linalg.eigvals(lifted_operator(g, L, res.filter, N))))
    assert rho < 1 - margin
    tm = qsearch.TrialMap(g, L, res.filter, N)
    assert tm.symbol_norm()[0] > 1 - margin  # the unit circle's peak could not show it


def test_guided_search_proves_its_result_with_dense_allowed(example7, monkeypatch):
    """The default route at a guided size: whatever proof accepted the cut-off, the dense map
    converges with the margin there."""
    g, L, t = example7
    N, margin = 120, 0.05
    monkeypatch.setattr(qtuning, "GUIDED_FROM", 0)
    res = limit_for_finite_trials(g, L, t, N, margin=margin)
    rho = np.max(np.abs(np.linalg.eigvals(lifted_operator(g, L, res.filter, N))))
    assert res.finite_check in ("bound", "dense", "structure")
    assert rho < 1 - margin
    if res.finite_check in ("bound", "dense"):
        assert res.finite_radius_below <= 1 - margin
