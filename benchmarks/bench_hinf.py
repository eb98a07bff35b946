"""Benchmark: H-infinity synthesis (E11) on the printer, idle and with both cores kept busy.

Issue 12's goal: the printer design (preview 3, the study's 3rd-order ``Q``, two-block route)
in <= 0.5 s while another process keeps both cores busy. The problem is the one the printer
study solves (``mimoilc printer``, design ``mimo_hinf``): the design model's ``SP``, the ``Q``
of the source's rule (``select_q`` on the FRF with the exact inverse), preview 3; measured with
the study's level scan (``HINF_OPTIONS``) and with ``design_hinf``'s default scan.

Each case is timed as the machine is ("idle": nothing started by the benchmark) and again in the
same run while the benchmark itself keeps both cores busy: two ``multiprocessing`` workers
(spawned, one BLAS thread each) multiply 300x300 matrices in a loop until an event tells them to
stop; they are joined (terminated after 5 s if need be) in a ``finally`` block, so they never
outlive the benchmark. Reported per case: median wall time and median CPU time of this process
over the repeats (CPU time is what the synthesis costs; wall time what a user waits), the CPU
time inside SLICOT SB10DD (median per run: the part no change in mimoilc can shorten while the
level rule and the filter stay the same), the load average when the case ran, a reference loop's
CPU time just before it (``bench_printer``'s: the machine's speed at the time), the SB10DD calls
and ``gamma``. The alternative in the same run is the
same synthesis with the default BLAS thread pool (what the code did before it limited BLAS to
one thread), which oversubscribes a loaded machine.

Optional (``MIMOILC_BENCH_HINF_CONVEX=1``): the older comparison of the state-space route with
the convex route on a random 2x2, 14-state plant (several seconds).

Run: ``python benchmarks/bench_hinf.py``. Prints a table and one ``RESULT {json}`` line per
measurement (collected by ``run_all.py``); nothing is asserted.
"""

from __future__ import annotations

import contextlib
import json
import multiprocessing as mp
import os
import time
import warnings

import numpy as np
from bench_printer import _reference_loop_ms

N_BUSY = 2  # both cores of the machine the goal is stated for


def _busy(stop) -> None:
    """Worker: numpy work on one BLAS thread until ``stop`` is set."""
    os.environ["OPENBLAS_NUM_THREADS"] = "1"  # before numpy is imported in the spawned child
    os.environ["OMP_NUM_THREADS"] = "1"
    os.environ["MKL_NUM_THREADS"] = "1"
    import numpy

    a = numpy.random.default_rng(0).standard_normal((300, 300)) / 300.0
    b = a.copy()
    while not stop.is_set():
        for _ in range(20):
            b = a @ b
            b /= numpy.max(numpy.abs(b)) or 1.0


@contextlib.contextmanager
def busy_cores(n: int):
    """Keep ``n`` cores busy (spawned workers) for the duration of the block; always stopped."""
    if n == 0:
        yield
        return
    ctx = mp.get_context("spawn")
    stop = ctx.Event()
    procs = [ctx.Process(target=_busy, args=(stop,), daemon=True) for _ in range(n)]
    try:
        for p in procs:
            p.start()
        time.sleep(1.0)  # spawned interpreters import numpy first
        yield
    finally:
        stop.set()
        for p in procs:
            if p.pid is None:  # never started (start() of an earlier worker failed)
                continue
            p.join(timeout=5.0)
            if p.is_alive():
                p.terminate()
                p.join(timeout=5.0)


def printer_problem():
    """The printer study's H-infinity problem: ``(SP model, Q)`` (``Q`` by the source's rule)."""
    from mimoilc.core.filters import ZeroPhaseFilter
    from mimoilc.core.frf import FRF
    from mimoilc.studies.printer.study import printer_setup, select_q

    su = printer_setup()
    sp = su.sp_model
    inv = FRF(su.w, np.linalg.inv(sp.freqresp(su.w)), su.Ts)
    t0, _ = select_q(su.frf_SP, inv, criterion="E3")
    q = ZeroPhaseFilter.butterworth(t0.order, t0.cutoff, 2, su.Ts)
    return sp, q


@contextlib.contextmanager
def sb10dd_clock():
    """CPU time spent inside SLICOT SB10DD while the block runs: ``[seconds]`` (a list, filled
    on exit of each call), by wrapping the function ``mimoilc.hinf.plant`` calls."""
    import mimoilc.hinf.plant as plant

    real = plant.sb10dd
    spent = [0.0]

    def clocked(*args, **kw):
        c = time.process_time()
        try:
            return real(*args, **kw)
        finally:
            spent[0] += time.process_time() - c

    plant.sb10dd = clocked
    try:
        yield spent
    finally:
        plant.sb10dd = real


def timed(fn, repeat: int, sb10dd=None):
    """Median wall and CPU time of ``fn()`` over ``repeat`` runs, its last result, and (with
    ``sb10dd``, a :func:`sb10dd_clock` list) the median CPU time inside SB10DD per run."""
    walls, cpus, in_sb, out = [], [], [], None
    for _ in range(repeat):
        s0 = sb10dd[0] if sb10dd is not None else 0.0
        t, c = time.perf_counter(), time.process_time()
        out = fn()
        walls.append(time.perf_counter() - t)
        cpus.append(time.process_time() - c)
        if sb10dd is not None:
            in_sb.append(sb10dd[0] - s0)
    extra = float(np.median(in_sb)) if in_sb else None
    return float(np.median(walls)), float(np.median(cpus)), out, extra


def result(name, ours, alternative=None, alt_name=None, unit="s", **extra):
    row = dict(name=name, mimoilc=ours, alternative=alternative, alternative_name=alt_name,
               unit=unit, ratio=None if alternative is None else alternative / ours, **extra)
    print("RESULT " + json.dumps(row))
    return row


def printer_rows(repeat: int = 5) -> list:
    import mimoilc.hinf.design as hd
    from mimoilc.studies.printer.study import HINF_OPTIONS

    sp, q = printer_problem()
    print(f"printer: SP {sp.n_states} states {sp.shape}, Q order {q.order}, "
          f"{q.cutoff_hz:.2f} Hz, preview 3")
    hd.design_hinf(sp, 3, q, **HINF_OPTIONS)  # warm: imports, the BLAS limiter
    rows = []
    for n_busy in (0, N_BUSY):
        with busy_cores(n_busy):
            for label, kw in (("the study's scan", HINF_OPTIONS), ("default scan", {})):
                load = os.getloadavg()[0]
                ref_ms = _reference_loop_ms()  # the machine's speed when the case ran
                with sb10dd_clock() as spent:
                    wall, cpu, d, cpu_sb = timed(lambda kw=kw: hd.design_hinf(sp, 3, q, **kw),
                                                 repeat, spent)
                limiter = hd.blas_one_thread  # the alternative: the default BLAS thread pool
                hd.blas_one_thread = contextlib.nullcontext
                try:
                    alt_wall, alt_cpu, _, _ = timed(
                        lambda kw=kw: hd.design_hinf(sp, 3, q, **kw), 3)
                finally:
                    hd.blas_one_thread = limiter
                state = "idle" if n_busy == 0 else f"{n_busy} cores kept busy"
                rows.append(result(
                    f"H-infinity synthesis, printer, preview 3, {label}, {state}", wall,
                    alt_wall, "same code, default BLAS threads", cpu_time=cpu,
                    alternative_cpu_time=alt_cpu, sb10dd_cpu_time=cpu_sb, busy_processes=n_busy,
                    load_average_1min=load, reference_loop_ms=ref_ms, options=kw, sb10dd_calls=d.n_iterations,
                    gamma=d.gamma, achieved_norm=d.achieved_norm,
                    sb10dd_level=d.info.get("sb10dd_level")))
    print()
    print(f"{'case':80s} {'wall':>8s} {'CPU':>8s} {'SB10DD':>8s} {'threads':>9s} {'load':>5s} "
          f"{'ref ms':>6s} {'calls':>5s}  gamma")
    for r in rows:
        print(f"{r['name']:80s} {r['mimoilc']:6.3f} s {r['cpu_time']:6.3f} s "
              f"{r['sb10dd_cpu_time']:6.3f} s {r['alternative']:7.3f} s "
              f"{r['load_average_1min']:5.2f} {r['reference_loop_ms']:6.0f} "
              f"{r['sb10dd_calls']:5d}  {r['gamma']:.4g}")
    print("(ref ms: a fixed pure-Python loop's CPU time just before the case, bench_printer's; "
          "the machine's speed moves by 1.5x within an hour)")
    return rows


def convex_rows() -> None:
    """The state-space route against the convex route on a random plant (optional)."""
    import control

    from mimoilc.core.filters import ZeroPhaseFilter
    from mimoilc.core.systems import StateSpaceModel
    from mimoilc.errors import DesignError
    from mimoilc.hinf.convex import design_hinf_convex
    from mimoilc.hinf.design import HinfAccuracyWarning, design_hinf

    Ts = 1e-3
    np.random.seed(3)
    s = control.drss(14, 2, 2, strictly_proper=True)
    A = s.A * (0.98 / max(1e-12, np.max(np.abs(np.linalg.eigvals(s.A)))))
    sp = StateSpaceModel(A, s.B, s.C, s.D, Ts)
    q = ZeroPhaseFilter.butterworth(4, 2 * np.pi * 23.5 * Ts, 2, Ts)
    for label, Q, taps in (("Q Butterworth", q, 40), ("Q = I", None, 60)):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", HinfAccuracyWarning)
            t_ss, _, d_ss, _ = timed(lambda Q=Q: design_hinf(sp, 3, Q), 3)
        try:
            t_cv, _, d_cv, _ = timed(lambda Q=Q, taps=taps: design_hinf_convex(
                sp, 3, Q, n_taps=taps, n_freq=200), 1)
        except DesignError as exc:
            print(f"convex route, {label}, failed: {exc}")
            continue
        print(f"random 2x2, 14 states, {label}: state space {t_ss * 1e3:.0f} ms "
              f"(achieved {d_ss.achieved_norm:.4g}), convex {t_cv * 1e3:.0f} ms "
              f"(achieved {d_cv.achieved_norm:.4g})")


def main() -> None:
    printer_rows()
    if os.environ.get("MIMOILC_BENCH_HINF_CONVEX"):
        convex_rows()


if __name__ == "__main__":
    main()
