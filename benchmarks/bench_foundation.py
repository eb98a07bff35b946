"""Foundation benchmarks (not tests): one ILC trial and E3 on a dense grid, against the obvious
alternatives, printed as times and ratios.

1. One ILC trial of a 2x2, 14-state loop: ``e = S r - SP f`` (the SP simulation) and the update
   ``f+ = Q (f + L e)`` (L apply + Q apply), at N = 2001 up to N = 10^6, against
   * ``control.forced_response`` for the SP simulation (up to N = 2e5; it is a Python loop),
   * a lifted-matrix update ``f+ = Q_N (f + L_N (e0 - SP_N f))`` (N <= 2001: memory ~ (2N)^2).
2. E3 on a 10^5-point grid against python-control's vectorised ``frequency_response`` and numpy's
   batched SVD of the same SP and Lbar (the fastest code a user would write; this replaced a
   per-frequency Python loop, which nobody would write).

Run: ``python benchmarks/bench_foundation.py`` (or ``python benchmarks/run_all.py``).
"""

from __future__ import annotations

import json
import time

import control
import numpy as np
import scipy.signal

from mimoilc import (
    IlcProblem,
    StateSpaceModel,
    closed_loop,
    design_multiloop_zpetc,
    e3,
    lifted_model,
    lifted_preview,
    lifted_zero_phase,
    run_trials,
    tune_q,
)
from mimoilc.studies.example7.model import example7_reference

TS = 1e-3


def build_loop():
    """A 2x2 plant (10 states: two lightly damped double-integrator-like axes with coupling)
    and a diagonal lead controller (2 x 2 states): a 14-state closed loop."""
    def axis(f_res, zeta, gain):
        # resonance + slow pole pair, discretised by hand as zpk
        wr = 2 * np.pi * f_res * TS
        r = np.exp(-zeta * wr)
        poles = [0.995, 0.99, r * np.exp(1j * wr), r * np.exp(-1j * wr)]
        return StateSpaceModel.from_zpk([-0.9, 0.5], poles, gain, TS)

    p11, p22 = axis(60.0, 0.05, 2e-3), axis(45.0, 0.04, 1.5e-3)
    c12 = StateSpaceModel.from_zpk([], [0.9], 2e-4, TS)
    c21 = StateSpaceModel.from_zpk([], [0.8], -3e-4, TS)
    P = StateSpaceModel.from_blocks([[p11, c12], [c21, p22]])
    C = StateSpaceModel.from_zpk([0.97, 0.9], [0.6, 0.3], 0.8, TS).append(
        StateSpaceModel.from_zpk([0.97, 0.9], [0.6, 0.3], 1.0, TS))
    loop = closed_loop(P, C)
    return loop


def smooth_reference(N):
    """Raised-cosine moves in both channels, at rest at both ends (see example7_reference).

    A reference that does not start at rest (e.g. a cosine) gives a finite-trial fixed point with
    a large error at the start of the trial for this loop, although E3 holds: the strictly proper
    SP cannot follow it from zero initial state.
    """
    return example7_reference(N)


def design(sp):
    """Multi-loop ZPETC on SP and a 2nd-order Q tuned to E3 with margin 0.1."""
    L = design_multiloop_zpetc(sp).filter
    return L, tune_q(sp, L, 2, margin=0.1).filter


def timeit(fn, repeat):
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def bench_trial():
    loop = build_loop()
    sp = loop.SP
    rng = np.random.default_rng(0)
    L, Q = design(sp)
    print(f"one ILC trial: SP is {sp.shape[0]}x{sp.shape[1]} with {sp.n_states} states "
          f"(closed loop of P with {loop.P.n_states} and C with {loop.C.n_states} states); "
          f"L = multi-loop ZPETC with {L.lbar.n_states} states, preview {L.preview}; "
          f"Q order {Q.order}, cut-off {Q.cutoff:.3g} rad/sample (E3-tuned, margin 0.1)")
    sys_c = sp.to_control()
    header = (f"{'N':>9} | {'mimoilc trial':>13} | {'SP sim':>9} | {'forced_resp':>11} | "
              f"{'ratio':>7} | {'lifted upd':>10} | {'lifted build':>12} | {'ratio':>7}")
    print(header)
    print("-" * len(header))
    for N in (2001, 20_000, 200_000, 1_000_000):
        e0 = smooth_reference(N)
        f = 1e-3 * rng.standard_normal((N, 2))
        rep = 5 if N <= 20_000 else (3 if N <= 200_000 else 2)

        def trial(e0=e0, f=f):  # bound now: the loop variables change in the next pass
            e = e0 - sp.simulate(f)
            return Q.apply(f + L.apply(e))

        t_trial = timeit(trial, rep)
        t_sim = timeit(lambda f=f: sp.simulate(f), rep)
        row = f"{N:>9} | {t_trial:>12.4f}s | {t_sim:>8.4f}s |"
        if N <= 200_000:
            t = np.arange(N) * TS
            t_fr = timeit(lambda t=t, f=f: control.forced_response(sys_c, t, f.T), 1)
            y_ref = control.forced_response(sys_c, t, f.T).outputs.T
            err = np.max(np.abs(sp.simulate(f) - y_ref))
            assert err < 1e-8 * max(1.0, np.max(np.abs(y_ref))), err
            row += f" {t_fr:>10.4f}s | {t_fr / t_sim:>6.1f}x |"
        else:
            row += f" {'(skipped)':>11} | {'':>7} |"
        if N <= 2001:
            t0 = time.perf_counter()
            SPn, Ln, Qn = lifted_model(sp, N), lifted_preview(L, N), lifted_zero_phase(Q, N)
            t_build = time.perf_counter() - t0
            fv, e0v = f.reshape(-1), e0.reshape(-1)

            def lifted_update(e0v=e0v, fv=fv, SPn=SPn, Ln=Ln, Qn=Qn):
                e = e0v - SPn @ fv
                return Qn @ (fv + Ln @ e)

            t_lift = timeit(lifted_update, 3)
            diff = np.max(np.abs(lifted_update().reshape(N, 2) - trial()))
            assert diff < 1e-8, diff
            row += f" {t_lift:>9.4f}s | {t_build:>11.3f}s | {t_lift / t_trial:>6.1f}x"
            del SPn, Ln, Qn, lifted_update  # the defaults hold the matrices too
        else:
            row += f" {'(memory)':>10} | {'':>12} |"
        print(row)
    print("ratios: forced_response / mimoilc SP simulation; lifted update (matrix-vector only, "
          "matrices prebuilt) / mimoilc trial")
    # a whole run_trials call, for scale
    N = 2001
    r = smooth_reference(N)
    prob = IlcProblem.from_loop(loop, r)
    t_run = timeit(lambda: run_trials(prob, L, Q, 30), 2)
    h = run_trials(prob, L, Q, 30)
    print(f"run_trials, 30 trials at N = {N}: {t_run:.3f} s ({t_run / 31 * 1e3:.2f} ms/trial; "
          f"{h.message}; ||e||_2 {h.error_norm[0]:.3g} -> {h.error_norm[-1]:.3g})")


def bench_e3():
    loop = build_loop()
    sp = loop.SP
    L, Q = design(sp)
    n = 100_000
    w = np.linspace(0, np.pi, n)
    t_vec = timeit(lambda: e3(sp, L, Q, w), 3)
    vals = e3(sp, L, Q, w).values
    sp_c, lb_c = sp.to_control(), L.lbar.to_control()
    _, hq = scipy.signal.freqz(Q.b, Q.a, worN=w)
    q2 = np.abs(hq) ** 2

    def control_e3():
        # the fastest code a user would write: python-control's vectorised frequency_response
        # of the same SP and Lbar, the preview as exp(j w p), one batched SVD
        G = np.moveaxis(sp_c.frequency_response(w / sp.Ts).complex, -1, 0)
        Lw = np.exp(1j * w * L.preview)[:, None, None] * np.moveaxis(
            lb_c.frequency_response(w / sp.Ts).complex, -1, 0)
        return np.linalg.svd(q2[:, None, None] * (np.eye(2) - Lw @ G), compute_uv=False)[:, 0]

    ref = control_e3()
    t_ctrl = timeit(control_e3, 3)
    err = np.max(np.abs(ref - vals))
    assert err < 1e-6 * max(1.0, ref.max()), err
    print(f"E3 on a {n}-point grid (2x2 SP with {sp.n_states} states, L with "
          f"{L.lbar.n_states}): mimoilc {t_vec:.3f} s; python-control vectorised "
          f"frequency_response + batched SVD {t_ctrl:.3f} s; ratio {t_ctrl / t_vec:.1f}x; "
          f"max |difference| {err:.1e}")
    print("RESULT " + json.dumps(dict(
        name=f"E3, 2x2 {sp.n_states}-state SP, 10^5 frequencies", mimoilc=t_vec,
        alternative=t_ctrl, alternative_name="python-control frequency_response + batched SVD",
        unit="s", ratio=t_ctrl / t_vec, max_difference=float(err))))

if __name__ == "__main__":
    import os

    print(f"numpy {np.__version__}, python-control {control.__version__}, "
          f"OPENBLAS_CORETYPE={os.environ.get('OPENBLAS_CORETYPE', '(unset)')}")
    bench_trial()
    print()
    bench_e3()
