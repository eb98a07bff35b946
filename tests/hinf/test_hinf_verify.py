"""The shared verification of the two-block route (``mimoilc.hinf.verify``), each against the
direct computation.

- :func:`linf_norms` (grid and refinement of several functions from one evaluation per round)
  gives, for every function, exactly what :func:`mimoilc.analysis.norms.linf_norm` gives for it
  alone (norm, frequency, evaluations), including functions that stop refining at different
  rounds, a NaN, an ``inf`` and tiny grids.
- :func:`accurate_response` in blocks of ``FEW_POINTS`` points against one dense solve per
  frequency and against ``evaluate_schur`` in one pass (block boundaries included).
- The design's ``gamma``, ``achieved_norm`` and ``lbar_peak_gain`` against ``linf_norm`` applied
  to each function separately, with responses from dense solves.
"""

import numpy as np
import pytest
import scipy.optimize
from conftest import direct_freqresp

from mimoilc.analysis.norms import linf_norm
from mimoilc.core.filters import ZeroPhaseFilter
from mimoilc.core.linalg import enriched_grid, sigma_max
from mimoilc.core.modal_sum import evaluate_schur
from mimoilc.core.systems import StateSpaceModel
from mimoilc.errors import NonFiniteError
from mimoilc.hinf import verify as V
from mimoilc.hinf.design import design_hinf
from mimoilc.hinf.plant import mirror, poly_fr, regularised_weight

TS = 1e-3


def _functions():
    """Three response functions (n, p, q) with peaks of different sharpness."""
    rng = np.random.default_rng(3)
    mods = []
    for n, r in ((6, 0.995), (4, 0.9), (3, 0.5)):
        A = rng.standard_normal((n, n))
        A *= r / np.max(np.abs(np.linalg.eigvals(A)))
        mods.append(StateSpaceModel(A, rng.standard_normal((n, 2)), rng.standard_normal((2, n)),
                                    rng.standard_normal((2, 2)), TS))
    return mods


@pytest.mark.parametrize("specs", [[(6, 1e-10), (6, 1e-10), (2, 1e-6)],
                                   [(1, 1e-3), (8, 1e-12), (3, 1e-8)]])
def test_linf_norms_equals_linf_norm_per_function(specs):
    mods = _functions()
    w = enriched_grid(300, np.concatenate([m.poles() for m in mods]))
    calls = []

    def evaluate(ww):
        calls.append(ww.size)
        assert np.unique(ww).size == ww.size
        return np.stack([sigma_max(m.freqresp(ww)) for m in mods])

    got = V.linf_norms(evaluate, w, specs)
    rounds = []
    for m, (n_peaks, xtol), g in zip(mods, specs, got):
        own = []

        def f(ww, m=m, own=own):
            own.append(ww.size)
            return m.freqresp(ww)

        ref = linf_norm(f, w, n_peaks=n_peaks, xtol=xtol)
        assert (g.norm, g.worst_w, g.n_evaluations) == (ref.norm, ref.worst_w,
                                                        ref.n_evaluations)
        rounds.append(len(own) - 1)
    # one evaluation per round for all functions (the grid, then as many rounds as the function
    # that refines longest), each distinct point once
    assert len(calls) == 1 + max(rounds)
    assert sum(calls) <= w.size + sum(g.n_evaluations - w.size for g in got)
    assert len(set(rounds)) > 1  # the functions stop at different rounds


def test_linf_norms_edge_cases():
    w = np.linspace(0.0, np.pi, 101)

    def ev(ww):
        return np.stack([np.abs(np.sin(ww)), np.where(ww > 3.0, np.inf, 1.0)])

    a, b = V.linf_norms(ev, w, [(2, 1e-12), (2, 1e-12)])
    assert abs(a.norm - 1.0) <= 1e-15 and abs(a.worst_w - np.pi / 2) <= 1e-6
    assert b.norm == np.inf and b.worst_w > 3.0
    # two grid points: no refinement, the larger value
    r = V.linf_norms(lambda ww: np.stack([ww]), np.array([0.5, 0.25]), [(3, 1e-9)])[0]
    assert (r.norm, r.worst_w, r.n_evaluations) == (0.5, 0.5, 2)
    with pytest.raises(NonFiniteError):
        V.linf_norms(lambda ww: np.stack([np.where(ww > 1.0, np.nan, 1.0)]), w, [(2, 1e-9)])
    with pytest.raises(NonFiniteError):  # NaN only near the peak, met during refinement
        V.linf_norms(lambda ww: np.stack([np.where(np.abs(ww - 1.0) < 1e-3, np.nan,
                                                   -np.abs(ww - 1.0))]), w, [(1, 1e-9)])


@pytest.mark.parametrize("k", [1, V.FEW_POINTS, V.FEW_POINTS + 1, 3 * V.FEW_POINTS + 17])
def test_accurate_response_blocks(k):
    rng = np.random.default_rng(k)
    n = 20
    A = rng.standard_normal((n, n))
    A *= 0.99 / np.max(np.abs(np.linalg.eigvals(A)))
    m = StateSpaceModel(A, rng.standard_normal((n, 2)), rng.standard_normal((3, n)),
                        rng.standard_normal((3, 2)), TS)
    w = np.sort(rng.uniform(0.0, np.pi, k))
    got = V.accurate_response(m, w)
    ref = direct_freqresp(m.A, m.B, m.C, m.D, w)
    scale = np.max(np.abs(ref))
    assert got.shape == ref.shape == (k, 3, 2)
    assert np.max(np.abs(got - ref)) <= 1e-11 * scale
    one_pass = evaluate_schur(*m._schur, m.D, np.exp(1j * w))
    assert np.max(np.abs(got - one_pass)) <= 1e-13 * scale


@pytest.mark.slow
def test_design_norms_against_separate_linf_norms():
    """The printer study's design: ``gamma``, ``achieved_norm`` and ``lbar_peak_gain`` are the
    norms ``linf_norm`` computes for each function alone on responses from dense solves, to the
    responses' agreement (the costs, ~8e-9, are what is left of ``I - Lbar SP``)."""
    from mimoilc.studies.printer.study import printer_setup

    sp = printer_setup().sp_model
    q = ZeroPhaseFilter.butterworth(3, 2 * np.pi * 17.7 * TS, 2, TS)
    d = design_hinf(sp, 3, q, n_scan=4, n_refine=1)
    lb = d.filter.lbar
    b, _, a, _ = regularised_weight(q, 1e-2)
    c_g = d.regularisation.gain_weight * d.info["sb10dd_level"]
    # design_hinf runs on SP / 2^e and returns L 2^-e: Lbar SP is unchanged
    def LSfun(ww):
        return (direct_freqresp(lb.A, lb.B, lb.C, lb.D, ww)
                @ direct_freqresp(sp.A, sp.B, sp.C, sp.D, ww))

    def solved(ww):
        LS = LSfun(ww)
        E = np.exp(-1j * ww * 3)[:, None, None] * np.eye(2) - LS
        Wf = (poly_fr(b, ww) / poly_fr(a, ww)) ** 2
        Vf = (poly_fr(mirror(b), ww) / poly_fr(mirror(a), ww)) ** 2
        return np.concatenate([Wf[:, None, None] * E, c_g * Vf[:, None, None] * LS], axis=1)

    def true(ww):
        E = np.exp(-1j * ww * 3)[:, None, None] * np.eye(2) - LSfun(ww)
        return q.scalar_response(ww)[:, None, None] * E

    poles = np.concatenate([lb.poles(), sp.poles(), np.roots(a)])
    rs = linf_norm(solved, poles=poles, n_grid=1024, n_peaks=6, xtol=1e-6)
    rt = linf_norm(true, poles=poles, n_grid=1024, n_peaks=6, xtol=1e-6)
    assert abs(rs.norm - d.gamma) <= 1e-3 * d.gamma
    assert abs(rt.norm - d.achieved_norm) <= 1e-3 * d.achieved_norm
    # the peak gain of the internal Lbar (designed on SP / scale): the returned one is
    # 1 / scale times it
    scale = d.info.get("scale", 1.0)
    rp = linf_norm(lambda ww: direct_freqresp(lb.A, lb.B, lb.C, lb.D, ww), poles=lb.poles(),
                   n_grid=1024, n_peaks=2, xtol=1e-6)
    assert abs(rp.norm - d.info["lbar_peak_gain"] / scale) <= 1e-9 * rp.norm


@pytest.mark.parametrize("n", [1, 2, 7, 44])
def test_schur_data_against_zgees_and_dense_solves(n):
    """The complex Schur form from the real one: unitary, upper triangular, the eigenvalues of
    ``A`` on its diagonal, and the same responses as the zgees form and dense solves."""
    from mimoilc.core.simulate import schur_form

    rng = np.random.default_rng(n)
    A = rng.standard_normal((n, n))
    A *= 0.995 / np.max(np.abs(np.linalg.eigvals(A)))
    m = StateSpaceModel(A, rng.standard_normal((n, 2)), rng.standard_normal((3, n)),
                        rng.standard_normal((3, 2)), TS)
    T, Zb, CZ = V.schur_data(m)
    assert np.array_equal(T, np.triu(T))
    ev = np.linalg.eigvals(A)
    # matched one to one (sorting is ambiguous: a conjugate pair's real parts may differ in
    # the last bit between the two computations, which flips the pair's order)
    d = np.diag(T)
    dist = np.abs(d[:, None] - ev[None, :])
    rows, cols = scipy.optimize.linear_sum_assignment(dist)
    assert np.max(dist[rows, cols]) <= 1e-12
    w = np.r_[0.0, np.sort(rng.uniform(0.0, np.pi, 300)), np.pi]
    got = V.accurate_response(m, w, (T, Zb, CZ))
    ref = direct_freqresp(m.A, m.B, m.C, m.D, w)
    scale = np.max(np.abs(ref))
    assert np.max(np.abs(got - ref)) <= 1e-11 * scale
    z = np.exp(1j * w)
    assert np.max(np.abs(got - evaluate_schur(*schur_form(m.A, m.B, m.C), m.D, z))) <= \
        1e-11 * scale
