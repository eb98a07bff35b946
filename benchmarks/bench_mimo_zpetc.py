"""Design time of the MIMO ZPETC filter (E10) against system size: the state-space route, the
Smith-form route and multi-loop SISO ZPETC, in the same run; then 4x4, 30-state plants with one
and two unstable zeros (the state-space zero-phase route ``L = phi_r G^-1`` against the Smith
route), and the printer.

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

Plants with unstable zeros (``nonminphase``): ``A, B`` of a ``control.drss`` model with 26
states, ``D = I + 0.3 R`` and ``C = D K`` with ``K`` placing ``eig(A - B K)`` (the zeros of
``G``, SciPy ``place_poles``) at the given unstable zeros and random stable ones in ``|z| < 0.9``,
then a one-sample delay per input: 30 states, strictly proper, zeros known exactly (no search).
The Smith route runs on both (8-12 s and 46-73 s of CPU time in two runs on the shared machine; ``--no-smith-two`` skips the
second, and the table then says it was not run). Times are CPU
seconds of this process (``time.process_time``, best of the repeats) and wall seconds: on a
shared machine compare CPU. The printer's design (two zeros near -1.44) now takes the
state-space route too; its Smith-route time is printed beside it.
"""

import json
import sys
import time
import warnings

import control
import numpy as np
from scipy.signal import place_poles
from threadpoolctl import threadpool_limits

from mimoilc.core.linalg import sigma_max
from mimoilc.core.systems import StateSpaceModel, as_model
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


def nonminphase(n, p, seed, unstable):
    """``p x p``, ``n`` states, strictly proper, zeros at ``unstable`` and ``n - p - m`` stable ones
    (module docstring)."""
    rng = np.random.default_rng(seed)
    np.random.seed(seed)
    nb = n - p
    s = control.drss(nb, p, p)
    A, B = np.asarray(s.A), np.asarray(s.B)
    nst = nb - len(unstable)
    r = 0.9 * np.sqrt(rng.uniform(0.05, 1.0, nst // 2))
    th = rng.uniform(0.1, 3.0, nst // 2)
    target = np.r_[r * np.exp(1j * th), r * np.exp(-1j * th)]
    if nst % 2:
        target = np.r_[target, rng.uniform(-0.8, 0.8)]
    target = np.r_[target, np.asarray(unstable, dtype=complex)]
    with warnings.catch_warnings():  # place_poles' robustness iteration: the poles are placed
        warnings.simplefilter("ignore", UserWarning)
        K = place_poles(A, B, target).gain_matrix
    D = np.eye(p) + 0.3 * rng.standard_normal((p, p))
    return StateSpaceModel(A, B, D @ K, D, 1.0) @ StateSpaceModel.delay(1, p, 1.0)


def timed(f, repeat=1):
    """Best wall time, the CPU time of that run, and the result."""
    best, cpu, out = np.inf, np.inf, None
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        out = f()
        t, c = time.perf_counter() - t0, time.process_time() - c0
        if c < cpu:
            best, cpu = t, c
    return best, out, cpu


def result(name, t, alt, alt_name, cpu=None, alt_cpu=None):
    row = {"name": name, "mimoilc": t, "alternative": alt, "alternative_name": alt_name,
           "ratio": None if alt is None else alt / t}
    if cpu is not None:
        row.update(mimoilc_cpu=cpu, alternative_cpu=alt_cpu)
    print("RESULT " + json.dumps(row), flush=True)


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
        t_ss, d, _ = timed(lambda g=g: design_mimo_zpetc(g), repeat=3)
        assert d.route == "state-space", d.notes
        t_sm, ds, _ = timed(lambda g=g: design_mimo_zpetc(g, route="smith"))
        t_ml, _, _ = timed(lambda g=g: design_multiloop_zpetc(g), repeat=3)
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

    nonminphase_plants(w)
    printer(w)


def printer(w):
    """The printer case study's design model SP^ (2x2, 16 states, two zeros near -1.44)."""
    from mimoilc.studies.printer.study import printer_setup

    sp = printer_setup().sp_model
    t_pr, d, c_pr = timed(lambda: design_mimo_zpetc(sp), repeat=3)
    t_prs, ds, c_prs = timed(lambda: design_mimo_zpetc(sp, route="smith"), repeat=3)
    t_ml, _, _ = timed(lambda: design_multiloop_zpetc(sp), repeat=3)
    f = w / (2 * np.pi * sp.Ts)
    e, b = d.lg_error(w), d.zero_phase_bound(w)
    La, Lb = d.filter.freqresp(w), ds.filter.freqresp(w)
    print(f"printer SP^: design {c_pr:.3f} s CPU / {t_pr:.3f} s wall ({d.route} route), Smith "
          f"route {c_prs:.3f} s CPU / {t_prs:.3f} s wall, |dL| {np.max(np.abs(La - Lb)) / np.max(np.abs(Lb)):.1e}; preview "
          f"{d.preview}, Lbar {d.filter.lbar.n_states} states; multi-loop ZPETC {t_ml:.3f} s; "
          "max sig(I - L SP^) [bound |1 - phi|]:")
    for lo, hi in [(0, 1), (0, 5), (0, 10), (10, 50), (50, 500)]:
        m = (f >= lo) & (f <= hi)
        print(f"  {lo:>3}-{hi:<3} Hz  {e[m].max():.3e}  [{b[m].max():.3e}]")
    result(f"MIMO ZPETC design, printer SP^ 2x2, 16 states ({d.route} route)", t_pr, t_ml,
           "multi-loop ZPETC (no interaction inverted)")
    result(f"MIMO ZPETC design, printer SP^ 2x2, 16 states ({d.route} route) vs Smith route",
           t_pr, t_prs, "Smith-form route (exact)", c_pr, c_prs)


def nonminphase_plants(w):
    """4x4, 30 states, one and two unstable zeros: state-space route vs Smith route."""
    smith_two = "--no-smith-two" not in sys.argv
    print(f"\n{'p':>2} {'n':>3} {'unstable zeros':>22} {'cpu_ss':>7} {'wall_ss':>7} "
          f"{'cpu_smith':>9} {'wall_smith':>10} {'smith/ss cpu':>12} {'err-bound ss':>12} "
          f"{'|dL|':>8} {'preview':>7} {'n_Lbar':>6}", flush=True)
    for zeros, seed, run_smith in [([-1.8], 5, True), ([1.6, -2.2], 5, smith_two)]:
        g = nonminphase(30, 4, seed, zeros)
        t_ss, d, c_ss = timed(lambda g=g: design_mimo_zpetc(g), repeat=3)
        assert d.route == "state-space", d.notes
        gap = float(np.max(np.abs(d.lg_error(w) - d.zero_phase_bound(w))))
        zs = " ".join(f"{z.real:+.2f}" for z in np.sort_complex(d.unstable_zeros))
        if run_smith:
            t_sm, ds, c_sm = timed(lambda g=g: design_mimo_zpetc(g, route="smith"))
            La, Lb = d.filter.freqresp(w), ds.filter.freqresp(w)
            dL = f"{np.max(np.abs(La - Lb)) / np.max(np.abs(Lb)):8.1e}"
            sm = f"{c_sm:9.2f} {t_sm:10.2f} {c_sm / c_ss:12.0f}"
        else:
            t_sm = c_sm = None
            dL, sm = f"{'-':>8}", f"{'not run (--no-smith-two)':>33}"
        print(f"{4:>2} {30:>3} {zs:>22} {c_ss:7.3f} {t_ss:7.3f} {sm} {gap:12.1e} {dL} "
              f"{d.preview:>7d} {d.filter.lbar.n_states:>6d}", flush=True)
        result(f"MIMO ZPETC design, 4x4, 30 states, {len(zeros)} unstable zero(s) (state-space "
               "route)", t_ss, t_sm, "Smith-form route (exact)" if run_smith else
               "Smith-form route: not run (--no-smith-two)", c_ss, c_sm)


if __name__ == "__main__":
    main()
