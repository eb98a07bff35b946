"""Q tuning: the tuned cut-off meets the criterion and a slightly higher one violates it.

The criterion at the tuned and perturbed cut-offs is recomputed here from scratch: the plant and
filter responses by a dense solve per frequency and |q_c|^2 from scipy.signal.freqz, with the
per-frequency numpy SVD.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal
from conftest import direct_freqresp

from mimoilc import (
    FRF,
    DesignError,
    OptionError,
    default_grid,
    design_multiloop_zpetc,
    tune_q,
)
from mimoilc.studies.example7.model import example7_plant

W = default_grid(3000)


@pytest.fixture(scope="module")
def ex7():
    g = example7_plant()
    L = design_multiloop_zpetc(g).filter
    G = direct_freqresp(g.A, g.B, g.C, g.D, W)
    lb = L.lbar
    Lw = np.exp(1j * W * L.preview)[:, None, None] * direct_freqresp(lb.A, lb.B, lb.C, lb.D, W)
    return g, L, G, Lw


def _crit_max(G, Lw, order, wc, diag_only=False, squared=False):
    b, a = scipy.signal.butter(order, wc / np.pi)
    _, h = scipy.signal.freqz(b, a, worN=W)
    q = np.abs(h) ** (4 if squared else 2)
    Gd = G.copy()
    if diag_only:
        Gd[:, 0, 1] = Gd[:, 1, 0] = 0
    s = np.array([np.linalg.svd(q[k] * (np.eye(2) - Lw[k] @ Gd[k]), compute_uv=False)[0]
                  for k in range(W.size)])
    return s.max()


@pytest.mark.parametrize("criterion, margin", [("E3", 0.0), ("E3", 0.1), ("E8", 0.05)])
def test_tuned_cutoff_meets_criterion_and_higher_violates(ex7, criterion, margin):
    g, L, G, Lw = ex7
    t = tune_q(g, L, 2, criterion=criterion, margin=margin, w=W, refine=False)
    assert not t.limited_by_nyquist
    assert t.order == 2 and t.filter.order == 2 and t.filter.cutoff == t.cutoff
    assert t.criterion.max < 1 - margin
    assert _crit_max(G, Lw, 2, t.cutoff) < 1 - margin
    assert _crit_max(G, Lw, 2, t.cutoff * 1.001) > 1 - margin  # a slightly higher one fails
    np.testing.assert_allclose(t.criterion.max, _crit_max(G, Lw, 2, t.cutoff), rtol=1e-8)
    assert t.cutoff_hz == pytest.approx(t.cutoff / (2 * np.pi * g.Ts))


def test_higher_margin_gives_lower_cutoff(ex7):
    g, L, _, _ = ex7
    c = [tune_q(g, L, 2, margin=m, w=W).cutoff for m in (0.0, 0.1, 0.3)]
    assert c[0] > c[1] > c[2]


def test_squared_q(ex7):
    g, L, G, Lw = ex7
    t = tune_q(g, L, 1, squared=True, w=W, margin=0.0, refine=False)
    assert t.filter.is_squared and t.filter.order == 1 and t.squared
    assert _crit_max(G, Lw, 1, t.cutoff, squared=True) < 1
    assert _crit_max(G, Lw, 1, t.cutoff * 1.001, squared=True) > 1


def test_e6_tuning_ignores_interaction_and_allows_nyquist(ex7):
    g, L, G, Lw = ex7
    # on the design model, multi-loop ZPETC makes 1 - L_i G_ii = 0: E6 holds for every cut-off
    t6 = tune_q(g, L, 2, criterion="E6", w=W)
    assert t6.limited_by_nyquist
    assert _crit_max(G, Lw, 2, t6.cutoff, diag_only=True) < 1
    t3 = tune_q(g, L, 2, criterion="E3", w=W)
    assert t3.cutoff < 0.1 * t6.cutoff
    # ... and the E6-tuned Q violates the true MIMO condition E3
    assert _crit_max(G, Lw, 2, t6.cutoff) > 1


def test_tuning_on_frf_equals_tuning_on_model(ex7):
    g, L, _, _ = ex7
    a = tune_q(FRF.from_model(g, W), L, 2)
    b = tune_q(g, L, 2, w=W, refine=False)  # the FRF has only its grid
    assert a.cutoff == pytest.approx(b.cutoff, rel=1e-6)
    assert a.criterion.evaluated_on == "frf"


def test_impossible_tuning_raises_design_error(ex7):
    g, L, _, _ = ex7
    # -L: sigma_max(I + L G) = 2 at w = 0 where every Q has |Q| = 1
    from mimoilc import PreviewFilter

    bad = PreviewFilter(L.lbar.scaled(-1.0), L.preview)
    with pytest.raises(DesignError, match="cannot be met") as exc:
        tune_q(g, bad, 2, w=W)
    assert "rad/sample" in str(exc.value)


def test_tuning_argument_errors(ex7):
    g, L, _, _ = ex7
    with pytest.raises(OptionError):
        tune_q(g, L, 2, criterion="E5")
    for m in (-0.1, 1.0):
        with pytest.raises(OptionError):
            tune_q(g, L, 2, margin=m)
