"""The frequency-weighted ``U, V`` choice of MIMO ZPETC (``uv="conditioned"``) and its real
least-squares helper.

``_condition_uv`` changes ``U`` and ``V`` by operations that keep ``U N V = S``: checked exactly
(rational arithmetic) and by the design's ``L G`` on the unit circle, which must be unchanged
below the unstable zero's frequency (``L G ~ I``). ``_real_lstsq`` is checked against the
stacked real system solved by scipy.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from conftest import direct_freqresp

from mimoilc import design_mimo_zpetc
from mimoilc.inversion import mimo_zpetc
from mimoilc.studies.example7.model import example7_plant


def test_real_lstsq_recovers_a_real_solution(rng):
    Mc = rng.standard_normal((30, 5)) + 1j * rng.standard_normal((30, 5))
    Mc[:, 2] *= 1e6  # badly scaled column: the helper scales columns
    x = rng.standard_normal(5)
    np.testing.assert_allclose(mimo_zpetc._real_lstsq(Mc, Mc @ x), x, rtol=1e-9)
    # inconsistent right-hand side: the real least-squares solution of the stacked system
    rhs = rng.standard_normal(30) + 1j * rng.standard_normal(30)
    A = np.vstack([Mc.real, Mc.imag])
    ref = scipy.linalg.lstsq(A, np.r_[rhs.real, rhs.imag])[0]
    np.testing.assert_allclose(mimo_zpetc._real_lstsq(Mc, rhs), ref, rtol=1e-7)
    # a zero column gets a zero coefficient (no division by zero)
    Mz = Mc.copy()
    Mz[:, 1] = 0
    assert mimo_zpetc._real_lstsq(Mz, Mz @ x)[1] == 0.0


@pytest.fixture(scope="module")
def designs():
    g = example7_plant()
    plain = design_mimo_zpetc(g, zero_phase="per-factor")
    cond = design_mimo_zpetc(g, zero_phase="per-factor", uv="conditioned")
    return g, plain, cond


def test_conditioned_uv_is_used_and_exact(designs):
    g, plain, cond = designs
    assert plain.uv_choice == "least-degree" and cond.uv_choice == "conditioned"
    sf = cond.smith
    assert sf.is_exact() and sf.is_unimodular()
    assert sf.invariant_factors == plain.smith.invariant_factors
    # U, V really changed
    assert [str(e) for r in sf.V.entries for e in r] != [
        str(e) for r in plain.smith.V.entries for e in r]


def test_conditioned_design_still_inverts_below_the_zero(designs):
    g, _, cond = designs
    w = np.linspace(1e-4, 0.02, 40)  # below the zero's frequency 0.0975 rad/sample
    G = direct_freqresp(g.A, g.B, g.C, g.D, w)
    lb = cond.filter.lbar
    L = np.exp(1j * w * cond.filter.preview)[:, None, None] * direct_freqresp(
        lb.A, lb.B, lb.C, lb.D, w)
    err = np.linalg.svd(np.eye(2) - L @ G, compute_uv=False)[:, 0]
    assert err.max() < 0.05
