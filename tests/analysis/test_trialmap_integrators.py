"""The finite-trial operator of an integrating loop (``L = L~ D^-1``, ``SP = D G~``).

Its product ``Lbar SP`` is formed in factored form (``PreviewFilter.causal_product``), so the
certified norm bound is finite (it was ``inf``: the product's realisation kept the running sums'
poles at ``z = 1``, cancelled only in exact arithmetic) and the search does not fall back on dense
eigenvalues. References: the dense lifted matrices of :mod:`mimoilc.analysis.lifted`.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import direct_freqresp

from mimoilc import ZeroPhaseFilter, design
from mimoilc.analysis.lifted import lifted_operator
from mimoilc.analysis.trialmap import TrialMap
from mimoilc.core.integrators import deflate


@pytest.fixture(scope="module")
def pid_law(pid_stage):
    sp = pid_stage.SP
    law = design(sp, "multiloop-zpetc").filter
    assert law.integrators is not None and not law.lbar.is_stable()  # running sums in Lbar
    return sp, law


def _fr(m, w):
    return direct_freqresp(m.A, m.B, m.C, m.D, w)


def test_causal_product_is_stable_and_the_same_operator(pid_law):
    sp, L = pid_law
    G = L.causal_product(sp)
    assert G.is_stable()
    assert G.n_states == L.lbar_tilde.n_states + sp.n_states   # D^-1 SP: same A, no new states
    w = np.array([1e-3, 0.05, 0.4, 2.0])
    factored = _fr(L.lbar_tilde, w) @ _fr(deflate(sp, L.integrators), w)
    assert np.allclose(_fr(G, w), factored, rtol=0, atol=1e-6)  # L~ has poles near z = 1
    # the unfactored product agrees up to SP(1) ~ 1e-14 (rounding of the closed loop) times |L|
    direct = _fr(L.lbar, w) @ _fr(sp, w)
    assert np.allclose(_fr(G, w), direct, rtol=0, atol=1e-6)
    unstable = L.lbar @ sp
    assert not unstable.is_stable()          # what the bound used to be computed on


@pytest.mark.parametrize("N", [40, 120])
def test_operator_and_bound_against_dense_lifted(pid_law, N):
    sp, L = pid_law
    Q = ZeroPhaseFilter.butterworth(2, 0.1, 2, sp.Ts)
    tm = TrialMap(sp, L, Q, N)
    M = lifted_operator(sp, L, Q, N)        # dense, with the running sums as lower-triangular ones
    X = np.random.default_rng(0).standard_normal((N * 2, 3))
    assert np.allclose(tm.apply(X.reshape(N, 2, 3)).reshape(N * 2, 3), M @ X,
                       atol=1e-10 * np.abs(M).max() * N)
    nb = tm.norm_bound()
    exact = np.linalg.norm(M, 2)
    assert np.isfinite(nb)
    assert exact <= nb * (1 + 1e-9)
    assert nb < 2.0                    # was inf: the unfactored product has poles at z = 1


def test_failed_estimates_are_decided_by_the_certified_bound(pid_law, monkeypatch):
    """Arnoldi that never converges (clustered spectra, as on this loop at N = 1000): a
    forward-backward Q whose certified norm bound is below 1 - margin is accepted on that bound,
    without dense eigenvalues, and the dense map agrees."""
    from mimoilc.analysis import qsearch, qtuning

    sp, L = pid_law
    t = qtuning.tune_q(sp, L, 2)
    N, margin = 80, 0.05
    monkeypatch.setattr(qtuning, "GUIDED_FROM", 0)
    monkeypatch.setattr(qtuning, "MAX_DENSE_LIFTED_ORDER", 0)
    monkeypatch.setattr(TrialMap, "spectral_radius_estimate", lambda self, tol=0, **kw: None)

    def no_dense(tm):
        raise AssertionError("dense eigenvalues were used")

    monkeypatch.setattr(qsearch, "dense_radius_facts", lambda M, block=1: no_dense(None))
    monkeypatch.setattr(qsearch._FiniteTrialSearch, "certified",  # the fast search decides
                        lambda self, wc: no_dense(None))
    res = qtuning.limit_for_finite_trials(sp, L, t, N, margin=margin, n_bisect=3,
                                          passes=("forward-backward",))
    M = lifted_operator(sp, L, res.filter, N)
    assert res.finite_check == "bound"
    assert np.linalg.norm(M, 2) <= res.finite_radius_below * (1 + 1e-9)
    assert res.finite_radius_below < 1 - margin
    assert np.max(np.abs(np.linalg.eigvals(M))) < 1 - margin


def test_q_by_fft_product_equals_q_by_sections(pid_law, monkeypatch):
    """Up to ``TrialMap.SECTIONS_FROM`` samples ``q_c`` is an FFT product with its Markov
    parameters, above it the second-order sections: the same map to rounding (both orders)."""
    sp, L = pid_law
    N = 700
    x = np.random.default_rng(2).standard_normal((N, 2, 2))
    for passes in ("forward-backward", "backward-forward"):
        Q = ZeroPhaseFilter.butterworth(3, 0.2, 2, sp.Ts, passes=passes)
        fft = TrialMap(sp, L, Q, N)
        a, at = fft.apply(x), fft.apply_adjoint(x)
        monkeypatch.setattr(TrialMap, "SECTIONS_FROM", 10)
        sections = TrialMap(sp, L, Q, N)
        b, bt = sections.apply(x), sections.apply_adjoint(x)
        monkeypatch.undo()
        assert fft._qT is not None and sections._qT is None      # the two routes were taken
        assert np.allclose(a, b, rtol=0, atol=1e-12 * np.abs(b).max())
        assert np.allclose(at, bt, rtol=0, atol=1e-12 * np.abs(bt).max())
