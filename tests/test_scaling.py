"""Unit-free numerics (issue 9 items 2, 3, 9): every design is invariant to a common scale.

Property (hypothesis, random stable 2x2 systems): for ``SP`` and ``k SP`` with ``k`` anywhere in
``1e-12 .. 1e12``, each design (multiloop-zpetc, mimo-zpetc, mimo-zmetc, hinf with a Q) gives the
same criterion values (E3 with a fixed Butterworth Q, recomputed by ``e3`` on each plant) and a
filter ``L_k = L_1 / k`` (compared as frequency responses), or fails the same way for both.
Extreme scales (1e40, B and C near 1e300, a plant near 1e600) give a correct filter or a typed
error. The references are the unscaled designs themselves (the property is an equality).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from conftest import random_stable_model
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import mimoilc as mi
from mimoilc.studies.example7 import example7_plant

W = np.r_[np.linspace(0.0, np.pi, 97)]
METHODS = ["multiloop-zpetc", "mimo-zpetc", "mimo-zmetc", "hinf"]


def _scaled(g, kb=1.0, kc=1.0, kd=1.0):
    return mi.StateSpaceModel(g.A, g.B * kb, g.C * kc, g.D * kd, g.Ts)


def _design(g, method, Q):
    kw = {"preview": 2, "Q": Q} if method == "hinf" else {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # accuracy warnings are part of the outcome compared
        return mi.design(g, method, **kw)


def _outcome(g, method, Q):
    try:
        d = _design(g, method, Q)
    except mi.MimoIlcError as exc:
        return type(exc), None
    return None, d


@settings(max_examples=12, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1), log10k=st.floats(-12.0, 12.0),
       method=st.sampled_from(METHODS))
def test_common_scale_invariance(seed, log10k, method):
    rng = np.random.default_rng(seed)
    g = random_stable_model(rng, int(rng.integers(2, 5)), 2, 2, radius=0.9)
    Q = mi.ZeroPhaseFilter.butterworth(2, 0.5, 2, g.Ts)
    k = 10.0 ** log10k
    gk = _scaled(g, kc=k, kd=k)
    err1, d1 = _outcome(g, method, Q)
    errk, dk = _outcome(gk, method, Q)
    assert err1 == errk  # the same refusal (or none) at both scales
    if d1 is None:
        return
    e1, ek = mi.e3(g, d1.filter, Q, W), mi.e3(gk, dk.filter, Q, W)
    rtol = 1e-4 if method == "hinf" else 1e-7  # SB10DD's own tolerance vs rounding
    np.testing.assert_allclose(ek.values, e1.values, rtol=rtol, atol=rtol)
    assert dk.filter.preview == d1.filter.preview
    L1, Lk = d1.filter.freqresp(W), dk.filter.freqresp(W)
    np.testing.assert_allclose(k * Lk, L1, rtol=10 * rtol, atol=10 * rtol * np.abs(L1).max())


def test_hinf_achieved_norm_does_not_depend_on_units():
    # issue 9 item 2: 1.785 at 1e9 instead of 0.907, "no admissible controller" at 1e12
    g = example7_plant()
    ref = mi.design(g, "hinf", preview=3).achieved_norm
    for k in (1e-12, 1e-9, 1e3, 1e9, 1e12):
        d = mi.design(_scaled(g, kc=k, kd=k), "hinf", preview=3)
        assert d.achieved_norm == pytest.approx(ref, rel=1e-6)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("case", ["C x 1e40", "B x 1e300, C x 1e-300", "B x 1e300",
                                  "C x 1e-300"])
def test_extreme_scales_give_the_same_filter(method, case):
    g = example7_plant()
    kb, kc = {"C x 1e40": (1.0, 1e40), "B x 1e300, C x 1e-300": (1e300, 1e-300),
              "B x 1e300": (1e300, 1.0), "C x 1e-300": (1.0, 1e-300)}[case]
    gk = _scaled(g, kb, kc, kb * kc)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # no overflow on the way
        d1, dk = _design(g, method, None), _design(gk, method, None)
    np.testing.assert_allclose(mi.e3(gk, dk.filter, None, W).values,
                               mi.e3(g, d1.filter, None, W).values, rtol=1e-6, atol=1e-7)


@pytest.mark.parametrize("method", METHODS)
def test_unrepresentable_scale_is_a_typed_error(method):
    g = _scaled(example7_plant(), 1e300, 1e300, 1.0)  # |SP| about 1e600: no double holds L
    with pytest.raises(mi.DesignError, match="not representable"):
        _design(g, method, None)


def test_per_channel_units_what_is_invariant():
    """The README's table on Example 7 with other units per channel, SP' = Do SP Di."""
    g = example7_plant()
    Do, Di = np.diag([3.0, 0.01]), np.diag([50.0, 0.2])
    g2 = mi.StateSpaceModel(g.A, g.B @ Di, Do @ g.C, Do @ g.D @ Di, g.Ts)
    Q = mi.ZeroPhaseFilter.butterworth(2, 0.05, 2, g.Ts)

    def crit(method, plant, fn, **kw):
        return fn(plant, _design_kw(plant, method, **kw).filter, Q, W).values

    # invariant: L SP = phi I (common zero phase), psi I (ZMETC); E6 of the multi-loop design
    # (exact in theory; channel units 300:1 and 250:1 cost the Smith-form route digits: the
    # realised L SP = phi I is good to about 5e-5 on the scaled plant instead of 2e-8)
    for m in ("mimo-zpetc", "mimo-zmetc"):
        np.testing.assert_allclose(crit(m, g2, mi.e3), crit(m, g, mi.e3), rtol=0, atol=1e-4)
    np.testing.assert_allclose(crit("multiloop-zpetc", g2, mi.e6),
                               crit("multiloop-zpetc", g, mi.e6), atol=1e-9)
    # not invariant: E3 of the multi-loop design (the interaction term is rescaled by Di)
    assert np.max(crit("multiloop-zpetc", g2, mi.e3)) > 10 * np.max(crit("multiloop-zpetc", g,
                                                                          mi.e3))
    # H-infinity: output units are absorbed by Lbar (same optimum)
    g3 = mi.StateSpaceModel(g.A, g.B, Do @ g.C, Do @ g.D, g.Ts)
    a = mi.design(g, "hinf", preview=3, Q=Q)
    b = mi.design(g3, "hinf", preview=3, Q=Q)
    assert b.achieved_norm == pytest.approx(a.achieved_norm, rel=1e-4)


def _design_kw(g, method, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return mi.design(g, method, **kw)


def test_no_lapack_line_on_stdout(capfd):
    # a 2-state 2x2 system on which SLICOT TB03AD makes LAPACK print "DORMQR parameter number 5
    # had an illegal value" (issue 9 item 9): the line is captured, the MFD falls back to the
    # Toeplitz route, and the filter is right (L G = I for this minimum-phase, biproper G)
    rng = np.random.default_rng(47952)
    g = random_stable_model(rng, int(rng.integers(2, 5)), 2, 2, radius=0.9)
    d = mi.design(g, "mimo-zpetc")
    assert "illegal value" not in capfd.readouterr().out
    if d.unstable_zeros.size == 0:
        np.testing.assert_allclose(d.lg(W), np.broadcast_to(np.eye(2), (W.size, 2, 2)),
                                   atol=1e-8)
