"""Benchmark of the printer case study (`mimoilc printer`): total time and where it goes.

The obvious alternative for the dominant repeated work, the trial simulation, is
``control.forced_response``; one ILC trial of the MIMO ZPETC design is timed both ways in the same
run (same SP, L, Q, N = 2001) and the ratio printed, together with the study's total time with and
without figures. Run: ``python benchmarks/bench_printer.py``.
"""

from __future__ import annotations

import time
import warnings

import numpy as np

warnings.simplefilter("ignore")


def _best(fn, repeat=3):
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def main() -> None:
    import control

    from mimoilc.analysis.qtuning import tune_q
    from mimoilc.inversion.mimo_zpetc import design_mimo_zpetc
    from mimoilc.studies.printer.study import printer_setup, run_printer_study

    t0 = time.perf_counter()
    su = printer_setup()
    t_setup = time.perf_counter() - t0
    t0 = time.perf_counter()
    md = design_mimo_zpetc(su.sp_model)
    t_design = time.perf_counter() - t0
    L = md.filter
    Q = tune_q(su.frf_SP, L, 3).filter
    sp = su.problem.sp
    e0 = su.problem.initial_error()
    f = 1e-3 * np.random.default_rng(0).standard_normal(e0.shape)

    def trial_mimoilc():
        e = e0 - sp.simulate(f)
        return Q.apply(f + L.apply(e))

    sp_c = sp.to_control()
    lb_c = L.lbar.to_control()
    p = L.preview

    def trial_control():
        y = control.forced_response(sp_c, U=f.T).outputs
        e = e0 - np.atleast_2d(y).T
        le = np.atleast_2d(control.forced_response(lb_c, U=e.T).outputs).T
        le = np.vstack([le[p:], np.zeros((p, le.shape[1]))])
        return Q.apply(f + le)

    a, b = trial_mimoilc(), trial_control()
    # L's realisation (58 states, |A| entries up to 1e7) is sensitive: both the Schur recursion
    # and forced_response's plain recursion differ from an 80-bit recursion by about 1e-8
    # relative on L alone; after the whole update the two differ by about 1e-5 of the peak
    rel = float(np.max(np.abs(a - b)) / np.max(np.abs(b)))
    assert rel < 1e-3, rel
    t_ours = _best(trial_mimoilc)
    t_ctrl = _best(trial_control)

    t0 = time.perf_counter()
    run_printer_study(None, 30, progress=None)
    t_study = time.perf_counter() - t0
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        run_printer_study(d, 30, progress=None)
        t_fig = time.perf_counter() - t0

    print("printer case study (2x2, P 14 states, SP 16 states, N = 2001, 5 designs x 31 trials)")
    print(f"  setup (surrogate, feedback, FRF, reference): {t_setup:8.3f} s")
    print(f"  MIMO ZPETC design (E10, exact Smith form):  {t_design:8.3f} s "
          f"(L: {L.lbar.n_states} states, preview {L.preview})")
    print(f"  one ILC trial, mimoilc:                     {t_ours * 1e3:8.2f} ms")
    print(f"  one ILC trial, control.forced_response:     {t_ctrl * 1e3:8.2f} ms "
          f"(ratio {t_ctrl / t_ours:5.1f}x; max relative difference {rel:.1e})")
    print(f"  whole study without figures:                {t_study:8.2f} s")
    print(f"  whole study with figures, CSV, JSON:        {t_fig:8.2f} s")


if __name__ == "__main__":
    main()
