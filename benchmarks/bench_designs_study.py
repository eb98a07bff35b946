"""Design and case-study times (issue 12): MIMO ZPETC on the printer and on a 4x4, 30-state plant,
and the printer study's own clocks in this process.

The study's clocks start after the interpreter, the imports and the setup, so they are not
``mimoilc printer`` end to end: that row (the goal of issue 12, start-up included, in a
subprocess) is ``benchmarks/bench_printer.py``'s alone. Here the five designs' clock is only
printed; the one row of the study is the norm-optimal comparison (a design added later that
reports its own time), named as what it is.

Run: ``python benchmarks/bench_designs_study.py``. Each time is the minimum of a few runs in
this process (the machine is shared); the alternative is the obvious cheaper design in the same
run (multi-loop SISO ZPETC, which does not invert the interaction). Prints ``RESULT {json}``
lines for ``benchmarks/run_all.py``.
"""

from __future__ import annotations

import json
import tempfile
import time

import numpy as np

from mimoilc.core.systems import StateSpaceModel
from mimoilc.inversion.mimo_zpetc import design_mimo_zpetc
from mimoilc.inversion.zpetc import design_multiloop_zpetc


def best_of(fn, n=3):
    """Minimum wall time of ``n`` calls of ``fn`` [s]."""
    out = np.inf
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        out = min(out, time.perf_counter() - t0)
    return out


def plant_4x4_30(seed: int = 4) -> StateSpaceModel:
    """A stable, minimum-phase 4x4 plant with 30 states: a biproper 26-state part
    ``I + C (zI - A)^-1 B`` (zeros ``eig(A - B C)`` kept inside ``|z| < 0.95``) in series with one
    sample of delay per channel (4 states)."""
    rng = np.random.default_rng(seed)
    while True:
        A = np.diag(rng.uniform(-0.9, 0.95, 26))
        B = 0.15 * rng.standard_normal((26, 4))
        C = 0.15 * rng.standard_normal((4, 26))
        if np.max(np.abs(np.linalg.eigvals(A - B @ C))) < 0.95:
            break
    g = StateSpaceModel(A, B, C, np.eye(4), 1.0)
    delay = StateSpaceModel(np.zeros((4, 4)), np.eye(4), np.eye(4), np.zeros((4, 4)), 1.0)
    return g @ delay


def result(name, t, alt=None, alt_name=None):
    row = {"name": name, "mimoilc": t, "alternative": alt, "alternative_name": alt_name,
           "ratio": None if alt is None else alt / t}
    print("RESULT " + json.dumps(row))


def main():
    from mimoilc.studies.printer.study import printer_setup, run_printer_study

    sp = printer_setup().sp_model
    g4 = plant_4x4_30()
    for name, g in (("MIMO ZPETC design, printer SP^ (2x2, 16 states)", sp),
                    ("MIMO ZPETC design, 4x4, 30 states", g4)):
        d = design_mimo_zpetc(g)
        t = best_of(lambda g=g: design_mimo_zpetc(g))
        t_ml = best_of(lambda g=g: design_multiloop_zpetc(g))
        print(f"{name}: {t:.3f} s (Lbar {d.filter.lbar.n_states} states, preview {d.preview}, "
              f"max sig(I - L G) {d.lg_error_max:.3g}); multi-loop ZPETC {t_ml:.3f} s")
        result(name, t, t_ml, "multi-loop SISO ZPETC (no interaction)")

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        summary = run_printer_study(out_dir=f"{tmp}/all", progress=None, norm_optimal=True)
        t_all = time.perf_counter() - t0
    t_five, t_no = summary["five_designs_runtime_s"], summary["norm_optimal_runtime_s"]
    print(f"printer study in this process: {t_all:.1f} s in all; the source's five designs with "
          f"figures {t_five:.1f} s, the norm-optimal comparison {t_no:.1f} s (the study's own "
          "clocks, without start-up: the end-to-end row is bench_printer.py's)")
    result("printer study, norm-optimal comparison (added design; the study's own clock, "
           "in-process)", t_no)


if __name__ == "__main__":
    main()
