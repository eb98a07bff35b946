"""E11 on the printer-like process sensitivity (2x2, 16 states, two NMP zeros near z = -1.44).

Regression test of the two-block route of :func:`mimoilc.hinf.design_hinf` for Butterworth
weights (unit-circle zeros of ``q_c``): the reported ``gamma`` is the verified norm of the
solved closed loop ``[W (z^-p I - Lbar SP); c gamma V L SP]``, so the true E11 cost
(``achieved_norm``, first block alone) can never exceed it; the gap between the two is the
price of the gain block.
"""

import numpy as np
import pytest
import scipy.signal
from conftest import direct_freqresp

from mimoilc.core.filters import ZeroPhaseFilter
from mimoilc.hinf.design import design_hinf

#: the printer case-study regressions are slow (deselect with -m "not slow")
pytestmark = pytest.mark.slow

TS = 1e-3


@pytest.fixture(scope="module")
def sp_hat():
    from mimoilc.studies.printer.study import printer_setup

    return printer_setup().sp_model


@pytest.mark.parametrize("order, fc", [(4, 23.5), (3, 28.0)])
def test_printer_two_block_design(sp_hat, order, fc):
    q = ZeroPhaseFilter.butterworth(order, 2 * np.pi * fc * TS, 2, TS)
    d = design_hinf(sp_hat, 3, q)
    assert d.info["route"] == "two-block"
    assert d.regularisation.gain_weight > 0 and not d.regularisation.exact
    # the true E11 cost, recomputed independently: one dense solve per frequency for SP and
    # Lbar (conftest.direct_freqresp), |q_c|^2 from scipy's sosfreqz, on 40001 points plus the
    # reported worst frequency; the dense grid is a lower bound of the supremum
    w = np.unique(np.r_[np.linspace(0.0, np.pi, 40001), d.achieved_worst_w])
    G = direct_freqresp(sp_hat.A, sp_hat.B, sp_hat.C, sp_hat.D, w)
    lb = d.filter.lbar
    LG = np.exp(1j * w * d.filter.preview)[:, None, None] * (
        direct_freqresp(lb.A, lb.B, lb.C, lb.D, w) @ G)
    qw = np.abs(scipy.signal.sosfreqz(q.sos, worN=w)[1]) ** 2
    dense = np.max(np.linalg.svd(qw[:, None, None] * (np.eye(2) - LG), compute_uv=False))
    # the cost (about 2e-8 to 4e-7) is what is left of I - L SP with |L SP| about 1: responses
    # good to ~1e-11 relative make it good to ~1e-11 absolute, so the tolerance has an absolute
    # part (1e-10, at most 5e-3 of the cost) beside the relative one
    slack = 1e-10
    assert dense <= d.achieved_norm * (1 + 1e-6) + slack
    assert dense >= d.achieved_norm * (1 - 1e-3)
    # the reported level bounds that cost
    assert dense <= d.gamma * (1 + 1e-6) + slack
    # a meaningful design: far below ||Q|| = 1, E3 on the design model holds
    assert d.achieved_norm < 1e-3 and d.converges
    assert d.stable and d.filter.is_stable()
    # the filter works on a trial in the time domain
    rng = np.random.default_rng(0)
    e = rng.standard_normal((500, 2)) * 1e-6
    y = q.apply(d.filter.apply(e))
    assert np.all(np.isfinite(y))


@pytest.mark.parametrize("wc", [0.0108, 0.0545])
def test_example7_low_cutoff_all_previews(wc):
    """The source's Example 7 G with Q = q^2, q a 2nd-order Butterworth at a low cut-off: used
    to fail (SB10DD certified no level for previews 1, 2 at 0.0108 pi). A design must always be
    returned, stable, with the reported gamma bounding the true E11 cost."""
    from mimoilc.studies.example7.model import example7_plant

    g = example7_plant()
    Q = ZeroPhaseFilter.butterworth(2, wc * np.pi, 2, 1.0).squared()
    for p in range(1, 6):
        d = design_hinf(g, p, Q, n_scan=6, n_refine=2)
        assert d.stable and d.filter.is_stable()
        assert d.achieved_norm <= d.gamma * (1 + 1e-6)
        assert d.converges
        assert d.info["route"] in ("two-block", "substitution (fallback)", "convex (fallback)")
        if d.info["route"] != "two-block":
            assert "fallback" in d.regularisation.note


def test_fallback_route_is_reported(monkeypatch):
    """When the two-block scan certifies nothing, the substitution route is used and said so."""
    import mimoilc.hinf.design as H
    from mimoilc.core.systems import StateSpaceModel
    from mimoilc.errors import DesignError

    def fail(*a, **k):
        raise DesignError("SB10DD found no admissible controller (forced)")

    monkeypatch.setattr(H, "design_two_block", fail)
    sp = StateSpaceModel([[0.0]], [[1.0]], [[-1.5]], [[1.0]], TS)
    q = ZeroPhaseFilter.butterworth(2, 0.3, 1, TS)
    d = H.design_hinf(sp, 2, q)
    assert d.info["route"] == "substitution (fallback)"
    assert "two-block route failed" in d.regularisation.note
    assert d.regularisation.weight_zeros_moved == 2
    assert d.stable and d.achieved_norm <= d.gamma * (1 + 1e-6)
