"""E11 on the printer-like process sensitivity (2x2, 16 states, two NMP zeros near z = -1.44).

Regression test of the two-block route of :func:`mimoilc.hinf.design_hinf` for Butterworth
weights (unit-circle zeros of ``q_c``): the reported ``gamma`` is the verified norm of the
solved closed loop ``[W (z^-p I - Lbar SP); c gamma V L SP]``, so the true E11 cost
(``achieved_norm``, first block alone) can never exceed it; the gap between the two is the
price of the gain block and of SB10DD's limited accuracy at ``gamma ~ 1e-5 ||W||``.
"""

import numpy as np
import pytest

from mimoilc.filters import ZeroPhaseFilter
from mimoilc.hinf import design_hinf

TS = 1e-3


@pytest.fixture(scope="module")
def sp_hat():
    from mimoilc.printer_study import printer_setup

    return printer_setup().sp_model


@pytest.mark.parametrize("order, fc", [(4, 23.5), (3, 28.0)])
def test_printer_two_block_design(sp_hat, order, fc):
    q = ZeroPhaseFilter.butterworth(order, 2 * np.pi * fc * TS, 2, TS)
    d = design_hinf(sp_hat, 3, q)
    assert d.info["route"] == "two-block"
    assert d.regularisation.gain_weight > 0 and not d.regularisation.exact
    # the reported level bounds the true E11 cost, and the two agree within a factor 1.5
    assert d.achieved_norm <= d.gamma * (1 + 1e-6)
    assert d.gamma <= 1.5 * d.achieved_norm
    assert d.weighted_norm == d.gamma
    # a meaningful design: far below ||Q|| = 1, E3 on the design model holds
    assert d.achieved_norm < 1e-3 and d.converges
    assert d.stable and d.filter.is_stable()
    # the filter works on a trial in the time domain
    rng = np.random.default_rng(0)
    e = rng.standard_normal((500, 2)) * 1e-6
    y = q.apply(d.filter.apply(e))
    assert np.all(np.isfinite(y))
