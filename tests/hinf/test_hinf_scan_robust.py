"""The two-block level scan on the printer: its choice is robust and its fast checks are exact.

- The kept level and ``gamma`` do not move when the plant is perturbed at 1e-12 relative or its
  units change (a common scale, one output channel in other units): the scan decides by screening
  norms well above their evaluation error and by the stated rule of
  :func:`mimoilc.hinf.two_block.choose`.
- The weight realisation has no cancelled states (``2 deg(q)`` per channel) and the same response
  as ``b / a`` evaluated directly.
- The screening response (Schur route on the minimal realisation) against one dense solve per
  frequency on the same realisation and on SB10DD's unreduced controller.
- The returned filter's ``gamma`` (the solved two-block closed loop) and ``achieved_norm`` (E11's
  cost) against a dense grid of direct solves and, independently, python-control's responses.
- :func:`choose` on hand-made candidates (the rule as stated).
"""

import numpy as np
import pytest
from conftest import direct_freqresp

from mimoilc.core.filters import ZeroPhaseFilter
from mimoilc.core.systems import StateSpaceModel
from mimoilc.hinf import two_block as TB
from mimoilc.hinf import verify as V
from mimoilc.hinf.design import design_hinf
from mimoilc.hinf.plant import mirror, poly_fr, regularised_weight, weight_model

TS = 1e-3
#: the printer study's scan (mimoilc.studies.printer.study.HINF_OPTIONS)
STUDY = {"n_scan": 4, "n_refine": 1}


@pytest.fixture(scope="module")
def printer():
    from mimoilc.studies.printer.study import printer_setup

    sp = printer_setup().sp_model
    q = ZeroPhaseFilter.butterworth(3, 2 * np.pi * 17.7 * TS, 2, TS)
    return sp, q, design_hinf(sp, 3, q, **STUDY)


def test_choose_rule():
    lb = None
    c = [(3e-8, 1e-2, "plain", lb), (1.02e-8, 3e-3, "plain", lb), (1e-8, 1e-3, "plain", lb),
         (5e-9, 1e-4, "plain", lb)]
    # no floor: the smallest norm wins (5e-9), nothing within 5 % of it
    assert TB.choose(c)[1] == 1e-4
    # floor 1e-8: 5e-9 and 1e-8 count as 1e-8, 1.02e-8 ties within 5 %: the largest level wins
    assert TB.choose(c, 1e-8)[1] == 3e-3
    # a norm 6 % above the winner is no tie
    assert TB.choose([(1.06e-6, 1.0, "plain", lb), (1e-6, 0.1, "plain", lb)])[1] == 0.1


def test_weight_realisation_minimal_and_exact():
    for order in (2, 3, 4):
        q = ZeroPhaseFilter.butterworth(order, 2 * np.pi * 17.7 * TS, 2, TS)
        b, _, a, _ = regularised_weight(q, 1e-2)
        for bb, aa in ((b, a), (mirror(b), mirror(a))):
            W = weight_model(bb, aa, 2, TS)
            assert W.n_states == 2 * 2 * order  # q_c^2 per channel, no cancelled state
            assert W.minimal().n_states == W.n_states
            w = np.linspace(0.0, np.pi, 301)
            ref = (poly_fr(bb, w) / poly_fr(aa, w)) ** 2
            got = direct_freqresp(W.A, W.B, W.C, W.D, w)
            # the sections come from the roots of b (a 3- or 4-fold zero at -1: ~1e-5 of
            # its position), which costs ~1e-11 of |W| near w = 0
            assert np.max(np.abs(got[:, 0, 0] - ref)) <= 1e-9 * np.max(np.abs(ref))
            assert np.max(np.abs(got[:, 0, 1])) == 0.0


@pytest.mark.slow
def test_screen_response_against_dense_solves(printer, monkeypatch):
    sp, q, _ = printer
    seen = []
    real = TB.solve_sb10dd

    def spy(*args):
        out = real(*args)
        if isinstance(out, tuple):
            seen.append(out)
        return out

    monkeypatch.setattr(TB, "solve_sb10dd", spy)
    design_hinf(sp, 3, q, **STUDY)
    assert seen
    w = np.linspace(0.0, np.pi, 257)
    for Ak, Bk, Ck, Dk in seen:
        K = StateSpaceModel(Ak, Bk, Ck, Dk, TS)
        m = K.minimal()
        w_all, got, _ = TB._screen_response(m, w, reduced=True)
        assert np.array_equal(w_all[:w.size], w) and w_all.size > w.size  # points near poles
        ref = direct_freqresp(m.A, m.B, m.C, m.D, w_all)
        scale = np.max(np.abs(ref))
        assert np.max(np.abs(got - ref)) <= 1e-11 * scale
        # against SB10DD's unreduced controller: what TB01PD's reduction changes, ~1e-8
        ref_k = direct_freqresp(Ak, Bk, Ck, Dk, w_all)
        assert np.max(np.abs(got - ref_k)) <= 1e-6 * scale


def test_schur_few_points_against_dense_solves():
    from mimoilc.core.modal_sum import evaluate_schur

    rng = np.random.default_rng(5)
    n = 30
    A = rng.standard_normal((n, n))
    A *= 0.97 / np.max(np.abs(np.linalg.eigvals(A)))
    B, C, D = rng.standard_normal((n, 2)), rng.standard_normal((3, n)), rng.standard_normal((3, 2))
    m = StateSpaceModel(A, B, C, D, TS)
    w = np.r_[0.0, np.sort(rng.uniform(0.0, np.pi, 40)), np.pi]
    z = np.exp(1j * w)
    got = V.schur_few_points(*m._schur, m.D, z)
    ref = direct_freqresp(A, B, C, D, w)
    assert got.shape == ref.shape == (w.size, 3, 2)
    assert np.max(np.abs(got - ref)) <= 1e-11 * np.max(np.abs(ref))
    assert np.max(np.abs(got - evaluate_schur(*m._schur, m.D, z))) <= 1e-12 * np.max(np.abs(ref))
    # the route used for few and for many points
    for k in (41, 600):
        ww = np.linspace(0.0, np.pi, k)
        assert np.allclose(V.accurate_response(m, ww), direct_freqresp(A, B, C, D, ww),
                           rtol=0, atol=1e-11 * np.max(np.abs(ref)))


def _stacked_dense(d, sp, q, w, response):
    """``[W (z^-p I - Lbar SP); c g V Lbar SP]`` and ``Q (I - L SP)`` on ``w`` from responses."""
    lb = d.filter.lbar
    G = response(sp, w)
    LS = response(lb, w) @ G
    b, _, a, _ = regularised_weight(q, 1e-2)
    Wf = (poly_fr(b, w) / poly_fr(a, w)) ** 2
    Vf = (poly_fr(mirror(b), w) / poly_fr(mirror(a), w)) ** 2
    c_g = d.regularisation.gain_weight * d.info["sb10dd_level"]
    E = np.exp(-1j * w * d.preview)[:, None, None] * np.eye(2) - LS
    M = np.concatenate([Wf[:, None, None] * E, c_g * Vf[:, None, None] * LS], axis=1)
    solved = np.max(np.linalg.svd(M, compute_uv=False)[:, 0])
    true = np.max(np.linalg.svd(q.scalar_response(w)[:, None, None] * E, compute_uv=False))
    return solved, true


def _direct(m, w):
    return direct_freqresp(m.A, m.B, m.C, m.D, w)


def _control(m, w):
    import control

    s = control.ss(m.A, m.B, m.C, m.D, m.Ts)
    return np.moveaxis(np.asarray(s(np.exp(1j * w))), -1, 0)


@pytest.mark.slow
@pytest.mark.parametrize("response", [_direct, _control], ids=["dense-solves", "control"])
def test_gamma_against_independent_responses(printer, response):
    sp, q, d = printer
    assert d.info["route"] == "two-block" and d.info["certified"]
    w = np.unique(np.r_[np.linspace(0.0, np.pi, 8001), np.geomspace(1e-5, 0.05, 2000),
                        d.info["worst_w_solved"], d.achieved_worst_w])
    solved, true = _stacked_dense(d, sp, q, w, response)
    # the dense grid is a lower bound of the supremum; the cost (~8e-9) is what is left of
    # I - Lbar SP with |Lbar SP| ~ 1, so responses good to ~1e-12 make it good to ~1e-3 relative
    assert solved <= d.gamma * (1 + 1e-3)
    assert solved >= d.gamma * (1 - 1e-2)
    assert true <= d.achieved_norm * (1 + 1e-3)
    assert true >= d.achieved_norm * (1 - 1e-2)
    assert d.achieved_norm <= d.gamma * (1 + 1e-6)


def _perturbed(sp, rel, seed):
    rng = np.random.default_rng(seed)

    def p(x):
        return x * (1.0 + rel * rng.standard_normal(x.shape))

    return StateSpaceModel(p(sp.A), p(sp.B), p(sp.C), sp.D, sp.Ts)


@pytest.mark.slow
def test_default_scan_robust(printer):
    """The default scan (9 decades, 3 refinement rounds) keeps a level near the floor's edge:
    still the same one for a plant perturbed at 1e-12 relative."""
    sp, q, _ = printer
    d0 = design_hinf(sp, 3, q)
    d = design_hinf(_perturbed(sp, 1e-12, 11), 3, q)
    assert d.info["sb10dd_level"] == d0.info["sb10dd_level"]
    assert abs(d.gamma - d0.gamma) <= 1e-2 * d0.gamma
    assert d0.info["certified"] and d0.achieved_norm <= d0.gamma * (1 + 1e-6)


@pytest.mark.slow
@pytest.mark.parametrize("change", ["perturbed 1e-12", "units x1000", "output 1 in mm"])
def test_level_and_gamma_robust(printer, change):
    sp, q, d0 = printer
    if change == "perturbed 1e-12":
        sp2 = _perturbed(sp, 1e-12, 7)
        tol = 1e-2
    elif change == "units x1000":
        sp2 = StateSpaceModel(sp.A, sp.B, 1e3 * sp.C, 1e3 * sp.D, sp.Ts)
        tol = 1e-3
    else:
        s = np.array([[1e3], [1.0]])
        sp2 = StateSpaceModel(sp.A, sp.B, s * sp.C, s * sp.D, sp.Ts)
        tol = 1e-3
    d = design_hinf(sp2, 3, q, **STUDY)
    assert d.info["sb10dd_level"] == d0.info["sb10dd_level"]
    assert d.info["realisation"] == d0.info["realisation"]
    assert abs(d.gamma - d0.gamma) <= tol * d0.gamma
    assert abs(d.achieved_norm - d0.achieved_norm) <= tol * d0.achieved_norm
