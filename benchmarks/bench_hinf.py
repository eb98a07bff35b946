"""Benchmark: E11 synthesis time, state space (SB10DD gamma iteration) against the convex route.

Problem: a random stable 2x2 process sensitivity with 14 states (``control.drss``, seed fixed,
poles scaled into |z| <= 0.98, strictly proper), Ts = 1 ms, Q a 4th-order zero-phase Butterworth
with cut-off 23.5 Hz, preview 3 (the printer's H-infinity comparison setting, THEORY section 6).
Run: ``python benchmarks/bench_hinf.py``. Prints times and ratios; nothing is asserted.

Last run (shared machine, OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1):

    state space (SB10DD), Q Butterworth     759 ms  gamma 3.64544e-07  achieved 2.87353e-07   9 calls  Lbar 50 states
    convex (40 FIR taps, 200 freq), Q     2847 ms  gamma 9.03068e-09  achieved 8.99686e-09  (148 freq kept)
    state space (SB10DD), Q = I            154 ms  gamma 0.461812     achieved 0.461812     27 calls  Lbar 17 states
    convex (60 FIR taps, 200 freq), Q = I 6867 ms  gamma 0.461812     achieved 0.461812

Before the robustness/speed changes, on the same machine and load: 1515 ms, gamma 4.88e-07,
15 SB10DD calls (the 9 s quoted earlier was measured under heavier machine load). The changes:
W realised as q_mp cascaded with itself (no double/4-fold roots from np.roots), early stop of the
downward level scan, a 256-point screening grid for the scan and one dense verification of the
kept filter with Lbar SP shared between the solved and the true E11 norms.
The convex route now solves the Butterworth problem (exact output scaling, normalised objective,
|W| < 1e-12 max |W| dropped); its FIR filter reaches a lower E11 cost than the two-block
state-space design, which also bounds the gain of L SP where Q ~ 0 (a different problem).
"""

from __future__ import annotations

import time
import warnings

import numpy as np


def make_problem(seed: int = 3):
    import control

    from mimoilc.core.filters import ZeroPhaseFilter
    from mimoilc.core.systems import StateSpaceModel

    Ts = 1e-3
    np.random.seed(seed)
    s = control.drss(14, 2, 2, strictly_proper=True)
    A = s.A * (0.98 / max(1e-12, np.max(np.abs(np.linalg.eigvals(s.A)))))
    sp = StateSpaceModel(A, s.B, s.C, s.D, Ts)
    q = ZeroPhaseFilter.butterworth(4, 2 * np.pi * 23.5 * Ts, 2, Ts)
    return sp, q


def best_of(fn, n):
    times, out = [], None
    for _ in range(n):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def main() -> None:
    from mimoilc.hinf.convex import design_hinf_convex
    from mimoilc.hinf.design import HinfAccuracyWarning, design_hinf

    sp, q = make_problem()
    p = 3
    print(f"SP: {sp}, unstable zeros {np.round(sp.unstable_zeros(), 3)}")
    print(f"Q: 4th-order Butterworth, cut-off {q.cutoff_hz:.1f} Hz; preview {p}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", HinfAccuracyWarning)
        t_ss, d_ss = best_of(lambda: design_hinf(sp, p, q, tol=1e-6), 2)
        t_ss_i, d_ss_i = best_of(lambda: design_hinf(sp, p, None, tol=1e-6), 5)
    from mimoilc.errors import DesignError

    try:
        t_cv, d_cv = best_of(lambda: design_hinf_convex(sp, p, q, n_taps=40, n_freq=200), 1)
    except DesignError as exc:  # gamma ~ 1e-7 ||W||: interior-point solver loses accuracy
        t_cv, d_cv = float("nan"), None
        print(f"convex route with the Butterworth Q failed: {exc}")
    try:
        t_cv_i, d_cv_i = best_of(
            lambda: design_hinf_convex(sp, p, None, n_taps=60, n_freq=200), 1)
    except DesignError as exc:
        t_cv_i, d_cv_i = float("nan"), None
        print(f"convex route with Q = I failed: {exc}")

    def row(name, t, d):
        if d is None:
            print(f"{name:<34s}   (failed)")
            return
        print(f"{name:<34s} {t * 1e3:9.1f} ms  gamma {d.gamma:.6g}  achieved {d.achieved_norm:.6g}"
              f"  n_iter {d.n_iterations}  Lbar states {d.lbar.n_states}")

    print()
    row("state space (SB10DD), Q Butterworth", t_ss, d_ss)
    row("convex (40 FIR taps, 200 freq), Q", t_cv, d_cv)
    row("state space (SB10DD), Q = I", t_ss_i, d_ss_i)
    row("convex (60 FIR taps, 200 freq), Q = I", t_cv_i, d_cv_i)
    print()
    print(f"time ratio convex / state space, Q Butterworth: {t_cv / t_ss:8.1f}")
    print(f"time ratio convex / state space, Q = I:         {t_cv_i / t_ss_i:8.1f}")
    if d_cv_i is not None:
        print(f"achieved-norm ratio convex / state space, Q = I: "
              f"{d_cv_i.achieved_norm / d_ss_i.achieved_norm:.6f}")
    print(f"SB10DD solver-limited (gamma << ||W||): {d_ss.info['solver_limited']} "
          f"(gamma {d_ss.gamma:.3g}, verified weighted norm {d_ss.weighted_norm:.3g})")


if __name__ == "__main__":
    main()
