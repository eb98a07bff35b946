"""FRF-based hinf-convex: gain block above the cut-off, noise gain flagged, band coverage."""

from __future__ import annotations

import numpy as np
import pytest

import mimoilc as mi
from mimoilc.core.linalg import sigma_max
from mimoilc.errors import DesignError
from mimoilc.hinf.convex import design_hinf_convex

TS = 1e-3


def _nmp_frf(w_max=np.pi):
    # low-pass plant with a zero at 1.5 (non-minimum phase)
    sp = mi.StateSpaceModel([[1.6, -0.68], [1, 0]], [[1], [0]], [[0.02, -0.03]], [[0]], TS)
    w = np.linspace(0.005, w_max, 200)
    return sp, mi.FRF.from_model(sp, w)


def test_unsafe_filter_flagged_and_gain_block_bounds_it():
    sp, frf = _nmp_frf()
    Q = mi.ZeroPhaseFilter.butterworth(4, 0.3, 1, TS)
    old = design_hinf_convex(frf, 3, Q, n_taps=30, gain_weight=None)
    new = design_hinf_convex(frf, 3, Q, n_taps=30)
    for d in (old, new):
        i = d.info
        # the reported gains are the filter's, checked independently on a dense grid
        wd = np.linspace(0, np.pi, 2049)
        sl = sigma_max(d.filter.freqresp(wd))
        assert i["l_gain_max"] == pytest.approx(sl.max(), rel=1e-3)
        assert i["noise_gain_max"] == pytest.approx(
            (Q.scalar_response(wd) * sl).max(), rel=1e-3)
        assert i["finite_trial_checked"] is False
        assert "converges" not in i
        assert i["n_dropped"] > 0
    assert old.info["gain_block"] is False and new.info["gain_block"] is True
    # without the gain block L explodes where Q does not learn: flagged
    assert any("sigma_max(L)" in m for m in old.info["warnings"])
    # the gain block bounds |L SP| near Nyquist (|V| = Q(pi - w) > 1/2 there)
    wn = np.linspace(np.pi - 0.05, np.pi, 20)
    lsp_old = np.abs(old.filter.freqresp(wn)[:, 0, 0] * sp.freqresp(wn)[:, 0, 0]).max()
    lsp_new = np.abs(new.filter.freqresp(wn)[:, 0, 0] * sp.freqresp(wn)[:, 0, 0]).max()
    assert lsp_new <= 2 * new.gamma + 1e-9
    assert lsp_new < lsp_old
    assert new.achieved_norm <= new.gamma * (1 + 1e-6)


def test_band_not_covered_refused():
    sp, frf = _nmp_frf(w_max=0.2)          # measured up to 0.2 rad/sample, Q passes to ~0.3
    Q = mi.ZeroPhaseFilter.butterworth(4, 0.3, 1, TS)
    with pytest.raises(DesignError, match="not covered"):
        design_hinf_convex(frf, 3, Q, n_taps=10)


@pytest.mark.slow
def test_issue_printer_frf_design_is_flagged():
    """The issue's command: hinf-convex on the printer's measured SP, preview 5, Q order 4 at
    0.3229 rad/sample. The huge high-frequency gain of L is reported and flagged; no
    finite-trial verdict is claimed.

    On every 4th line of the measured FRF (100 of its 400 log-spaced lines, 0.003 to pi
    rad/sample; the conic program's size is linear in the lines, its solve superlinear: 3.7 s
    instead of 17 s CPU): the same route (an FRF, points below the weight floor dropped, the
    gain block, the verification on the FRF's own grid), and a coarser grid only makes the
    dense-grid check of the reported gain below stricter."""
    from mimoilc.studies.printer.study import printer_setup

    su = printer_setup()
    frf = mi.FRF(su.frf_SP.w[::4], su.frf_SP.data[::4], su.Ts)
    Q = mi.ZeroPhaseFilter.butterworth(4, 0.3229, 2, su.Ts)
    d = design_hinf_convex(frf, 5, Q)
    i = d.info
    assert i["finite_trial_checked"] is False and i["gain_block"] is True and i["n_dropped"] > 0
    wd = np.linspace(0, np.pi, 2049)
    assert i["l_gain_max"] >= sigma_max(d.filter.freqresp(wd)).max() * (1 - 1e-9)
    assert i["l_gain_max"] > 1e3 * i["inverse_gain"]
    assert any("sigma_max(L)" in m for m in i["warnings"])
