"""Design time of the MIMO ZPETC filter (E10) against system size, beside the SISO-loop baseline.

Run: ``python benchmarks/bench_mimo_zpetc.py``. Random stable minimum-phase ``control.drss``
models; prints the time of each stage (MFD, exact Smith form, whole design), the accuracy
``max_w sigma_max(I - L G)``, the U/V coefficient growth, and the ratio to multi-loop SISO ZPETC
(the obvious cheaper alternative, which does not invert the interaction).
"""

import time

import control
import numpy as np

from mimoilc.core.systems import as_model
from mimoilc.inversion.mfd import right_mfd
from mimoilc.inversion.mimo_zpetc import design_mimo_zpetc
from mimoilc.inversion.smith import smith_form
from mimoilc.inversion.zpetc import design_multiloop_zpetc


def minphase(n, p, seed):
    np.random.seed(seed)
    while True:
        s = control.drss(n, p, p)
        s.dt = 1.0
        g = as_model(s)
        if g.minimal().n_states == n and np.all(np.abs(g.zeros()) < 0.95):
            return g


def main():
    w = np.linspace(0, np.pi, 2001)
    print(f"{'p':>2} {'n':>3} {'t_mfd[s]':>9} {'t_smith[s]':>10} {'t_design[s]':>11} "
          f"{'t_multiloop[s]':>14} {'ratio':>6} {'max sig(I-LG)':>13} {'UV bits':>7} "
          f"{'n_Lbar':>6} {'preview':>7}")
    for p, n in [(2, 6), (2, 12), (2, 20), (2, 30), (3, 12), (3, 21), (3, 30), (4, 12), (4, 20),
                 (4, 30)]:
        g = minphase(n, p, 100 + n + p)
        t0 = time.perf_counter()
        mfd = right_mfd(g)
        t1 = time.perf_counter()
        smith_form(mfd.N)
        t2 = time.perf_counter()
        d = design_mimo_zpetc(g)
        t3 = time.perf_counter()
        design_multiloop_zpetc(g)
        t4 = time.perf_counter()
        err = np.max(d.lg_error(w))
        print(f"{p:>2} {n:>3} {t1 - t0:9.3f} {t2 - t1:10.3f} {t3 - t2:11.3f} {t4 - t3:14.3f} "
              f"{(t3 - t2) / (t4 - t3):6.1f} {err:13.2e} {d.uv_coefficient_bits:7d} "
              f"{d.filter.lbar.n_states:6d} {d.preview:7d}")

    # the printer case study's design model SP^ (2x2, 16 states, two zeros near -1.44)
    from mimoilc.studies.printer.study import printer_setup

    sp = printer_setup().sp_model
    t0 = time.perf_counter()
    d = design_mimo_zpetc(sp)
    t1 = time.perf_counter()
    f = w / (2 * np.pi * sp.Ts)
    e, b = d.lg_error(w), d.zero_phase_bound(w)
    print(f"printer SP^: design {t1 - t0:.3f} s ({d.mfd.method} MFD), preview {d.preview}, "
          f"Lbar {d.filter.lbar.n_states} states; max sig(I - L SP^) [bound |1 - phi|]:")
    for lo, hi in [(0, 1), (0, 5), (0, 10), (10, 50), (50, 500)]:
        m = (f >= lo) & (f <= hi)
        print(f"  {lo:>3}-{hi:<3} Hz  {e[m].max():.3e}  [{b[m].max():.3e}]")


if __name__ == "__main__":
    main()
