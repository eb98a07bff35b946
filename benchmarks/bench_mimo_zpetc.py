"""Design time of the MIMO ZPETC filter (E10) against system size: the state-space route, the
Smith-form route and multi-loop SISO ZPETC, in the same run.

Run: ``python benchmarks/bench_mimo_zpetc.py``. Random stable minimum-phase ``control.drss``
models (fixed seeds; accepted when minimal with all zeros in ``|z| < 0.95``: the 4x4, 30-state one
takes about 30,000 draws, so finding the plants is most of the run). For a minimum-phase plant
``design_mimo_zpetc`` (``route="auto"``) takes the state-space route (exact inverse
``G^-1 = z^p Lbar``); ``route="smith"`` is the exact Smith-form route it replaced, the multi-loop
SISO ZPETC the obvious cheaper alternative (it does not invert the interaction). Printed per size:
the times, their ratios, ``max_w sigma_max(I - L G)`` of both routes, the largest difference of
their ``L`` (relative), the previews and ``Lbar`` state counts. Prints ``RESULT {json}`` rows for
``run_all.py``: the 4x4, 30-state design against the Smith route and against multi-loop ZPETC,
and the printer's design (2x2, 16 states, two zeros near -1.44: the Smith route) against
multi-loop ZPETC.
"""

import json
import time

import control
import numpy as np
from threadpoolctl import threadpool_limits

from mimoilc.core.linalg import sigma_max
from mimoilc.core.systems import as_model
from mimoilc.inversion.mimo_zpetc import design_mimo_zpetc
from mimoilc.inversion.zpetc import design_multiloop_zpetc


def minphase(n, p, seed):
    np.random.seed(seed)
    with threadpool_limits(limits=1, user_api="blas"):
        while True:
            s = control.drss(n, p, p)
            s.dt = 1.0
            g = as_model(s)
            if g.minimal().n_states == n and np.all(np.abs(g.zeros()) < 0.95):
                return g


def timed(f, repeat=1):
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = f()
        best = min(best, time.perf_counter() - t0)
    return best, out


def result(name, t, alt, alt_name):
    print("RESULT " + json.dumps({"name": name, "mimoilc": t, "alternative": alt,
                                  "alternative_name": alt_name, "ratio": alt / t}), flush=True)


def lg_err(d, g, w):
    X = d.filter.freqresp(w) @ g.freqresp(w)
    return float(np.max(sigma_max(np.eye(X.shape[1]) - X)))


def main():
    w = np.linspace(0, np.pi, 2001)
    print(f"{'p':>2} {'n':>3} {'t_ss[s]':>8} {'t_smith[s]':>10} {'t_multiloop[s]':>14} "
          f"{'smith/ss':>8} {'ml/ss':>6} {'err ss':>8} {'err smith':>9} {'|dL|':>8} "
          f"{'preview ss/smith':>16} {'n_Lbar ss/smith':>15}", flush=True)
    for p, n in [(2, 6), (2, 12), (2, 20), (2, 30), (3, 12), (3, 21), (3, 30), (4, 12), (4, 20),
                 (4, 30)]:
        g = minphase(n, p, 100 + n + p)
        t_ss, d = timed(lambda g=g: design_mimo_zpetc(g), repeat=3)
        assert d.route == "state-space", d.notes
        t_sm, ds = timed(lambda g=g: design_mimo_zpetc(g, route="smith"))
        t_ml, _ = timed(lambda g=g: design_multiloop_zpetc(g), repeat=3)
        La, Lb = d.filter.freqresp(w), ds.filter.freqresp(w)
        dL = np.max(np.abs(La - Lb)) / np.max(np.abs(Lb))
        print(f"{p:>2} {n:>3} {t_ss:8.3f} {t_sm:10.3f} {t_ml:14.3f} {t_sm / t_ss:8.1f} "
              f"{t_ml / t_ss:6.2f} {lg_err(d, g, w):8.1e} {lg_err(ds, g, w):9.1e} {dL:8.1e} "
              f"{d.preview:>8d}/{ds.preview:<7d} {d.filter.lbar.n_states:>7d}/"
              f"{ds.filter.lbar.n_states:<7d}", flush=True)
        if (p, n) == (4, 30):
            result("MIMO ZPETC design, 4x4 drss, 30 states (state-space route)", t_ss, t_sm,
                   "Smith-form route (exact)")
            result("MIMO ZPETC design, 4x4 drss, 30 states, vs multi-loop SISO ZPETC", t_ss, t_ml,
                   "multi-loop ZPETC (no interaction inverted)")

    # the printer case study's design model SP^ (2x2, 16 states, two zeros near -1.44)
    from mimoilc.studies.printer.study import printer_setup

    sp = printer_setup().sp_model
    t_pr, d = timed(lambda: design_mimo_zpetc(sp), repeat=3)
    t_ml, _ = timed(lambda: design_multiloop_zpetc(sp), repeat=3)
    f = w / (2 * np.pi * sp.Ts)
    e, b = d.lg_error(w), d.zero_phase_bound(w)
    print(f"printer SP^: design {t_pr:.3f} s ({d.route} route, {d.mfd.method} MFD), preview "
          f"{d.preview}, Lbar {d.filter.lbar.n_states} states; multi-loop ZPETC {t_ml:.3f} s; "
          "max sig(I - L SP^) [bound |1 - phi|]:")
    for lo, hi in [(0, 1), (0, 5), (0, 10), (10, 50), (50, 500)]:
        m = (f >= lo) & (f <= hi)
        print(f"  {lo:>3}-{hi:<3} Hz  {e[m].max():.3e}  [{b[m].max():.3e}]")
    result("MIMO ZPETC design, printer SP^ 2x2, 16 states (Smith route)", t_pr, t_ml,
           "multi-loop ZPETC (no interaction inverted)")


if __name__ == "__main__":
    main()
