"""Finite-trial verdicts (issue 12): norm and spectral radius of ``Q_N (I - L_N SP_N)``.

1. The printer (16-state SP, 58-state MIMO ZPETC ``L``, preview 3, 3rd-order Butterworth Q):
   ``lifted_convergence(method="operator")`` at N = 2001, and at ``N_DENSE`` against the dense
   lifted matrices (``numpy.linalg.norm(M, 2)`` and ``eigvals``, one BLAS thread for both: the
   direct alternative) in the same run, with the numbers compared.
2. A 4-state SISO loop (ZPETC inverse, preview 2, Butterworth Q) at N = 10^5 (operator only; the dense matrix would be 80 GB): seconds
   per sample and peak memory.
3. ``limit_for_finite_trials`` on Example 7 (multi-loop ZPETC, E8-tuned 2nd-order Q, margin
   0.05) at N = 600: the estimate-guided search with a proof of its outcome (forced at this
   size) against the search on dense eigenvalues alone, their computed radius taken at face
   value (no accuracy: it proves nothing, and may accept a higher cut-off); ``same_cutoff``
   says whether the two agree (the guided search is the default above ``qtuning.GUIDED_FROM``).
4. ``limit_for_finite_trials`` at N = 1000 on the printer's design model with MIMO ZPETC (the
   ``design --q-tune --trial-length 1000`` search): estimates guide, a proof (norm bound or Stein
   certificate) accepts, against the previous route (the same search verified by 2-4 dense
   eigenvalue problems of size 2000) in the same run.

The machine is shared: only the ratios of one run mean much. Prints ``RESULT {json}`` lines for
``run_all.py``. Run: ``python benchmarks/bench_verdict.py`` (``MIMOILC_BENCH_QUICK=1`` skips
part 2).
"""

from __future__ import annotations

import json
import os
import resource
import sys
import time
import warnings

import numpy as np
from threadpoolctl import threadpool_limits

warnings.simplefilter("ignore")

N_DENSE = int(os.environ.get("MIMOILC_BENCH_N_DENSE", "500"))


def timed(fn):
    t = time.perf_counter()
    out = fn()
    return time.perf_counter() - t, out


def result(name, ours, alternative=None, alt_name=None, **extra):
    row = dict(name=name, mimoilc=ours, alternative=alternative, alternative_name=alt_name,
               unit="s", ratio=None if alternative is None else alternative / ours, **extra)
    print("RESULT " + json.dumps(row), flush=True)
    return row


def printer():
    from mimoilc.analysis.criteria import lifted_convergence
    from mimoilc.analysis.lifted import lifted_operator
    from mimoilc.analysis.qtuning import tune_q
    from mimoilc.inversion.mimo_zpetc import design_mimo_zpetc
    from mimoilc.studies.printer.study import printer_setup

    su = printer_setup()
    sp = su.sp_model
    L = design_mimo_zpetc(sp).filter
    Q = tune_q(su.frf_SP, L, 3).filter
    t_op, lc = timed(lambda: lifted_convergence(sp, L, Q, 2001, method="operator"))
    result("finite-trial verdict, printer, N = 2001 (operator)", t_op, norm=lc.norm,
           norm_bound=lc.norm_bound, bound=lc.bound, spectral_radius=lc.spectral_radius,
           verdict=lc.describe())
    print(lc.describe())
    t_small, small = timed(lambda: lifted_convergence(sp, L, Q, N_DENSE, method="operator"))

    def dense():
        with threadpool_limits(limits=1, user_api="blas"):
            M = lifted_operator(sp, L, Q, N_DENSE)
            return np.linalg.norm(M, 2), np.max(np.abs(np.linalg.eigvals(M)))

    t_dense, (norm, rho) = timed(dense)
    result(f"finite-trial verdict, printer, N = {N_DENSE}", t_small, t_dense,
           "dense lifted matrix, numpy norm + eigvals (1 BLAS thread)",
           norm_relative_difference=abs(small.norm - norm) / norm,
           bound_holds=bool(small.norm_bound is None or small.norm_bound >= norm),
           spectral_radius_relative_difference=(None if small.spectral_radius is None else
                                                abs(small.spectral_radius - rho) / rho))
    print(f"N = {N_DENSE}: operator {small.describe()}\n  dense: norm {norm:.7g}, "
          f"spectral radius {rho:.7g}")


def long_trial():
    sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests"))
    from conftest import random_stable_model

    import mimoilc as mi
    from mimoilc.analysis.criteria import lifted_convergence

    rng = np.random.default_rng(3)
    sp = random_stable_model(rng, 4, 1, 1, radius=0.5)
    L = mi.design(sp, "mimo-zpetc").filter  # ZPETC inverse, preview 2
    Q = mi.ZeroPhaseFilter.butterworth(2, 0.3, 1, sp.Ts)
    N = 100_000
    t, lc = timed(lambda: lifted_convergence(sp, L, Q, N, method="operator"))
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e3
    result("finite-trial verdict, 4-state SISO loop, N = 10^5 (operator)", t,
           us_per_sample=t / N * 1e6, peak_rss_mb=rss, verdict=lc.describe())
    print(f"N = 10^5: {t:.3g} s ({t / N * 1e6:.3g} us per sample), peak RSS {rss:.0f} MB; "
          f"{lc.describe()}")


def q_search():
    from mimoilc import design_multiloop_zpetc, tune_q
    from mimoilc.analysis import qtuning
    from mimoilc.studies.example7.model import example7_plant

    g = example7_plant()
    L = design_multiloop_zpetc(g).filter
    t = tune_q(g, L, 2, criterion="E8")
    N = 600
    qtuning.GUIDED_FROM = 0  # the estimate-guided path (the default above qtuning.GUIDED_FROM)
    t_fast, fast = timed(lambda: qtuning.limit_for_finite_trials(g, L, t, N, margin=0.05))
    passes = ("forward-backward", "backward-forward")

    def dense():
        with threadpool_limits(limits=1, user_api="blas"):
            s = qtuning._FiniteTrialSearch(g, L, t, N, passes, 0.95, lambda: None)
            return qtuning._bisect(s.exact, t, N, 8, 0.95)

    t_exact, ex = timed(dense)
    result(f"limit_for_finite_trials, Example 7, N = {N}", t_fast, t_exact,
           "search on dense eigenvalues at face value, 1 BLAS thread",
           same_cutoff=bool(fast.cutoff == ex[2]),
           spectral_radius_difference=abs(fast.finite_spectral_radius - ex[1]))


def q_tune_printer():
    """``limit_for_finite_trials`` at N = 1000 on the printer's design model with MIMO ZPETC
    (what ``design --q-tune --trial-length 1000`` runs), against the previous route in the same
    run: the same estimate-guided search, its outcome verified by dense eigenvalues (both pass
    orders at the returned cut-off and at the failing one above it)."""
    from mimoilc.analysis import qsearch
    from mimoilc.analysis.qtuning import limit_for_finite_trials, tune_q
    from mimoilc.inversion.mimo_zpetc import design_mimo_zpetc
    from mimoilc.studies.printer.study import printer_setup

    sp = printer_setup().sp_model
    L = design_mimo_zpetc(sp).filter
    t = tune_q(sp, L, 3)
    N, margin = 1000, 1e-3
    t_new, new = timed(lambda: limit_for_finite_trials(sp, L, t, N, margin=margin))

    def previous():
        with threadpool_limits(limits=1, user_api="blas"):
            s = qsearch._FiniteTrialSearch(sp, L, t, N, ("forward-backward", "backward-forward"),
                                           1 - margin, lambda: None)
            q, _, wc, hi, _ = qsearch._bisect(s.fast, t, N, 8, 1 - margin)
            exact = s.exact(wc)
            if hi is not None:
                s.exact(hi)
            return wc, exact

    t_old, (wc_old, (q_old, r_old)) = timed(previous)
    result(f"design --q-tune --trial-length {N} (limit_for_finite_trials), printer, MIMO ZPETC",
           t_new, t_old, "estimate-guided search verified by dense eigenvalues (previous route, "
           "1 BLAS thread)", same_cutoff=bool(new.cutoff == wc_old), finite_check=new.finite_check,
           radius_below=new.finite_radius_below, radius_estimate=new.finite_spectral_radius,
           exact_radius_previous=r_old, same_passes=bool(new.filter.passes == q_old.passes))
    print(f"q-tune N = {N}: {t_new:.3g} s ({new.finite_check}, cut-off {new.cutoff:.6g}), previous "
          f"route {t_old:.3g} s (cut-off {wc_old:.6g}, dense radius {r_old:.7g})")


def main() -> None:
    printer()
    if os.environ.get("MIMOILC_BENCH_QUICK") != "1":
        long_trial()
    q_search()
    q_tune_printer()


if __name__ == "__main__":
    main()
