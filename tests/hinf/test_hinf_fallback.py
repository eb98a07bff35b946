"""The convex fallback route of ``design_hinf`` (two-block and substitution routes fail),
with the true E11 cost recomputed on a dense grid by one solve per frequency."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal
from conftest import direct_freqresp


def test_convex_fallback_route(monkeypatch):
    """Two-block and substitution routes both fail: the convex route is used, said so, and its
    gamma bounds the true E11 cost recomputed on a dense grid."""
    import mimoilc.hinf.design as H
    from mimoilc import ZeroPhaseFilter
    from mimoilc.core.systems import StateSpaceModel
    from mimoilc.errors import DesignError

    def fail(*a, **k):
        raise DesignError("SB10DD found no admissible controller (forced failure)")

    monkeypatch.setattr(H, "design_two_block", fail)
    monkeypatch.setattr(H, "design_single_block", fail)
    TS = 1e-3
    sp = StateSpaceModel([[0.0]], [[1.0]], [[-1.5]], [[1.0]], TS)  # 1 - 1.5 z^-1: NMP zero 1.5
    q = ZeroPhaseFilter.butterworth(2, 0.3, 1, TS)
    d = H.design_hinf(sp, 2, q)
    assert d.info["route"] == "convex (fallback)"
    assert "two-block route failed" in d.regularisation.note
    assert d.stable and d.filter.is_stable()
    w = np.linspace(0.0, np.pi, 20001)
    G = direct_freqresp(sp.A, sp.B, sp.C, sp.D, w)
    lb = d.filter.lbar
    LG = np.exp(1j * w * d.filter.preview)[:, None, None] * (
        direct_freqresp(lb.A, lb.B, lb.C, lb.D, w) @ G)
    qw = np.abs(scipy.signal.sosfreqz(np.array(q.sos), worN=w)[1]) ** 2
    dense = np.max(np.abs(qw * (1.0 - LG[:, 0, 0])))
    assert dense <= d.gamma * (1 + 1e-6)
    assert dense == pytest.approx(d.achieved_norm, rel=1e-3)
    # with preview 2 a zero at 1.5 can be inverted up to |1.5|^-2 = 0.44 (SISO optimum, Q = I)
    assert d.achieved_norm < 1
