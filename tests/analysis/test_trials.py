"""run_trials (E1, E2): convergence when E3 holds, divergence of Example 7's Q = I design,
the E5 fixed point against a long trial, and the stored norms.

Independent references: lifted matrices assembled here from lifted_model/lifted_preview (whose
equality with simulation is tested in test_lifted), numpy's SVD / RMS / max for the norms, and
the frequency-domain fixed point E5 against the steady state of a long sinusoidal trial.
"""

from __future__ import annotations

import numpy as np
import pytest

from mimoilc import (
    IlcProblem,
    PreviewFilter,
    SamplingTimeError,
    ShapeError,
    StateSpaceModel,
    UnstableSystemError,
    ZeroPhaseFilter,
    closed_loop,
    design_multiloop_zpetc,
    design_zpetc,
    e3,
    error_norm,
    fixed_points,
    lifted_convergence,
    lifted_model,
    lifted_operator,
    lifted_preview,
    lifted_zero_phase,
    run_trials,
    tune_q,
)
from mimoilc.studies.example7.model import example7_plant, example7_reference

Ts = 1e-3


@pytest.fixture
def mismatched_siso():
    """True SP and a ZPETC designed on a perturbed model (gain +25 %, pole 0.8 -> 0.82)."""
    sp = StateSpaceModel.from_zpk([0.0], [0.8, 0.5], 0.2, Ts)
    model = StateSpaceModel.from_zpk([0.0], [0.82, 0.5], 0.25, Ts)
    return sp, design_zpetc(model).filter


def test_causal_siso_lifted_bound_and_monotone_error():
    # biproper SP and a causal L: SP_N L_N is the truncation of the causal Toeplitz operator of
    # SP L, so ||I - SP_N L_N||_2 <= sup_w |1 - L SP| (E3) for every N: a theorem we can test
    sp = StateSpaceModel([[0.8]], [[1.0]], [[0.5]], [[1.0]], Ts)
    L = PreviewFilter(StateSpaceModel.gain(0.3, Ts), 0)
    crit = e3(sp, L, w=np.linspace(0, np.pi, 4001))
    assert crit.max < 0.9
    N = 250
    EN = np.eye(N) - lifted_model(sp, N) @ lifted_preview(L, N)
    contraction = np.linalg.norm(EN, 2)
    assert contraction <= crit.max + 1e-6
    r = np.random.default_rng(1).standard_normal((N, 1))
    h = run_trials(IlcProblem(sp, r), L, None, n_trials=12)
    assert not h.diverged
    assert np.all(np.diff(h.error_norm) < 0)
    assert np.all(h.error_norm[1:] <= contraction * h.error_norm[:-1] * (1 + 1e-9))


def test_zpetc_siso_error_decreases_when_e3_holds(mismatched_siso):
    sp, L = mismatched_siso
    crit = e3(sp, L)
    assert crit.max < 0.9  # E3 with margin (0.28: a 25 % gain error)
    N = 300
    k = np.arange(N)
    r = np.sin(np.pi * k / N) ** 2
    h = run_trials(IlcProblem(sp, r[:, None]), L, None, n_trials=15)
    assert not h.diverged
    assert np.all(np.diff(h.error_norm) < 0)
    # per-trial reduction close to the long-trial rate E3 for this smooth reference
    assert np.all(h.error_norm[1:] <= (crit.max + 0.02) * h.error_norm[:-1])
    # finite N with Q = I and preview 1: the zero-padded last sample of f never learns, so the
    # lifted map has an eigenvalue 1 although E3 holds -- E3 is only the long-trial limit
    lc = lifted_convergence(sp, L, None, N)  # shown by the structure, without a value
    assert lc.converges is False and lc.radius_at_least == 1.0
    dense = lifted_convergence(sp, L, None, N, method="dense")
    assert dense.spectral_radius == pytest.approx(1.0, abs=1e-9)


def test_mimo_monotone_feedforward_convergence_with_tuned_q():
    g = example7_plant()
    L = design_multiloop_zpetc(g).filter
    Q = tune_q(g, L, 2, criterion="E3", margin=0.2).filter
    N = 150
    r = example7_reference(N)
    M = lifted_operator(g, L, Q, N)
    rho = np.linalg.norm(M, 2)
    assert rho < 1  # lifted (exact, finite-N) monotonic convergence
    Qn, Ln = lifted_zero_phase(Q, N), lifted_preview(L, N)
    f_inf = np.linalg.solve(np.eye(2 * N) - M, Qn @ Ln @ r.reshape(-1))
    h = run_trials(IlcProblem(g, r), L, Q, n_trials=12)
    assert not h.diverged
    dist = np.array([np.linalg.norm(f.reshape(-1) - f_inf) for f in h.feedforwards])
    assert np.all(dist[1:] <= rho * dist[:-1] * (1 + 1e-9))
    assert h.error_norm[-1] < 0.1 * h.error_norm[0]


def test_example7_multiloop_q_identity_diverges_cleanly():
    g = example7_plant()
    L = design_multiloop_zpetc(g).filter
    h = run_trials(IlcProblem(g, example7_reference(200)), L, None, n_trials=60)
    assert h.diverged and h.diverged_at_trial is not None
    assert h.diverged_at_trial < 60
    assert "diverged" in h.message
    # the diverging trial is not stored; everything stored is finite
    assert h.n_trials == h.diverged_at_trial == h.error_norm.size
    for arr in (h.errors, h.feedforwards, h.error_norm, h.rms, h.peak):
        assert np.all(np.isfinite(arr))
    assert h.error_norm[-1] > 10 * np.min(h.error_norm)


def test_example7_robust_multiloop_converges():
    g = example7_plant()
    L = design_multiloop_zpetc(g).filter
    Q = tune_q(g, L, 2, criterion="E8", margin=0.05).filter
    h = run_trials(IlcProblem(g, example7_reference(200)), L, Q, n_trials=30)
    assert not h.diverged
    assert h.error_norm[-1] < 0.05 * h.error_norm[0]
    # no late growth (the multi-loop Q = I design above blows up by now)
    assert np.max(h.error_norm[10:]) < 0.05 * h.error_norm[0]
    assert lifted_convergence(g, L, Q, 200).norm < 1


def test_fixed_point_e5_matches_long_trial_steady_state(mismatched_siso):
    sp, L = mismatched_siso
    Q = ZeroPhaseFilter.butterworth(2, 0.5, 1, Ts)
    assert e3(sp, L, Q).max < 0.5
    N, w0 = 4000, 0.3
    k = np.arange(N)
    h = run_trials(IlcProblem(sp, np.cos(w0 * k)[:, None]), L, Q, n_trials=50,
                   store_signals=False)
    E5 = fixed_points(sp, L, Q, w=np.array([w0])).e_map[0, 0, 0]
    assert abs(E5) > 0.05  # Q < 1 at w0 leaves a visible asymptotic error
    mid = slice(1500, 2500)
    np.testing.assert_allclose(h.errors[-1][mid, 0], np.real(E5 * np.exp(1j * w0 * k[mid])),
                               atol=1e-9)


def test_fixed_point_matches_lifted_fixed_point_mimo(rng):
    # S != I via a real loop; compare E4/E5 sinusoid response with the lifted fixed point
    P = StateSpaceModel.from_zpk([], [0.9], 0.1, Ts).append(
        StateSpaceModel.from_zpk([], [0.8], 0.2, Ts))
    C = StateSpaceModel.gain([[2.0, 0.3], [0.2, 1.0]], Ts)
    loop = closed_loop(P, C)
    L = design_multiloop_zpetc(loop.SP).filter
    Q = ZeroPhaseFilter.butterworth(1, 0.6, 2, Ts)
    assert e3(loop.SP, L, Q).max < 1
    N, w0 = 800, 0.4
    k = np.arange(N)
    r = np.column_stack([np.cos(w0 * k), 0.5 * np.sin(w0 * k)])
    M = lifted_operator(loop.SP, L, Q, N)
    Sn, SPn = lifted_model(loop.S, N), lifted_model(loop.SP, N)
    Qn, Ln = lifted_zero_phase(Q, N), lifted_preview(L, N)
    f_inf = np.linalg.solve(np.eye(2 * N) - M, Qn @ Ln @ Sn @ r.reshape(-1))
    e_inf = (Sn @ r.reshape(-1) - SPn @ f_inf).reshape(N, 2)
    fp = fixed_points(loop.SP, L, Q, s=loop.S, w=np.array([w0]))
    rc = np.array([1.0, -0.5j])  # r = Re(rc e^{j w0 k})
    mid = slice(300, 500)
    ref = np.real((fp.e_map[0] @ rc)[None, :] * np.exp(1j * w0 * k[mid])[:, None])
    np.testing.assert_allclose(e_inf[mid], ref, atol=1e-9)
    ref_f = np.real((fp.f_map[0] @ rc)[None, :] * np.exp(1j * w0 * k[mid])[:, None])
    np.testing.assert_allclose(f_inf.reshape(N, 2)[mid], ref_f, atol=1e-9)
    # and run_trials gets there
    h = run_trials(IlcProblem.from_loop(loop, r), L, Q, n_trials=40, store_signals=False)
    np.testing.assert_allclose(h.errors[-1], e_inf, atol=1e-8)


def test_norms_are_sigma_max_rms_and_peak(rng):
    sp = StateSpaceModel.from_zpk([], [0.5], 0.5, Ts).append(
        StateSpaceModel.from_zpk([], [0.6], 0.4, Ts))
    L = PreviewFilter(StateSpaceModel.gain(np.eye(2), Ts), 1)
    r = rng.standard_normal((100, 2))
    h = run_trials(IlcProblem(sp, r), L, None, n_trials=3)
    for j in range(h.n_trials):
        E = h.errors[j]
        assert h.error_norm[j] == pytest.approx(np.linalg.svd(E, compute_uv=False)[0], rel=1e-12)
        np.testing.assert_allclose(h.rms[j], np.sqrt((E ** 2).sum(axis=0) / 100), rtol=1e-12)
        np.testing.assert_allclose(h.peak[j], np.abs(E).max(axis=0), rtol=1e-12)
    assert error_norm(np.array([[3.0, 0.0], [0.0, 4.0]])) == pytest.approx(4.0)
    assert h.rms.shape == (4, 2) and h.peak.shape == (4, 2)
    h2 = run_trials(IlcProblem(sp, r), L, None, n_trials=3, store_signals=False)
    assert h2.errors.shape == (1, 100, 2)
    np.testing.assert_allclose(h2.errors[0], h.errors[-1])
    np.testing.assert_allclose(h2.error_norm, h.error_norm)


def test_run_trials_bad_input(rng):
    sp = StateSpaceModel.from_zpk([], [0.5], 0.5, Ts).append(
        StateSpaceModel.from_zpk([], [0.6], 0.4, Ts))
    r = rng.standard_normal((20, 2))
    prob = IlcProblem(sp, r)
    L = PreviewFilter(StateSpaceModel.gain(np.eye(2), Ts), 1)
    with pytest.raises(ShapeError):
        run_trials(prob, PreviewFilter(StateSpaceModel.gain(np.ones((3, 2)), Ts)), None, 2)
    with pytest.raises(ShapeError):
        run_trials(prob, L, ZeroPhaseFilter.identity(3, Ts), 2)
    with pytest.raises(SamplingTimeError):
        run_trials(prob, PreviewFilter(StateSpaceModel.gain(np.eye(2), 2 * Ts)), None, 2)
    with pytest.raises(SamplingTimeError):
        run_trials(prob, L, ZeroPhaseFilter.identity(2, 2 * Ts), 2)
    for n in (-1, 2.5):
        with pytest.raises(ShapeError):
            run_trials(prob, L, None, n)
    with pytest.raises(ShapeError):
        IlcProblem(sp, rng.standard_normal((20, 3)))
    with pytest.raises(UnstableSystemError):
        IlcProblem(StateSpaceModel([[1.01]], [[1.0]], [[1.0]], [[0.0]], Ts), np.ones(5))
    with pytest.raises(ShapeError):
        IlcProblem(sp, r, StateSpaceModel.gain(np.eye(3), Ts))
    with pytest.raises(SamplingTimeError):
        IlcProblem(sp, r, StateSpaceModel.gain(np.eye(2), 2 * Ts))
