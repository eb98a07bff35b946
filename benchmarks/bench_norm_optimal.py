"""Norm-optimal ILC benchmark (not a test): the O(N) Riccati update at N = 10^3 .. 10^6 on a
2x2 model, against the dense lifted solve where it fits (N <= 1000), with agreement printed.

Times: the gains (once per law: the backward Riccati recursion until the gains are stationary)
and one update (costate sweep + forward pass). The update is O(N n^2): the stationary part runs
as two exact state-space simulations, the non-stationary tail (``n_tail`` samples) as a loop.

Run: ``python benchmarks/bench_norm_optimal.py [--max-n 1000000]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from mimoilc import StateSpaceModel
from mimoilc.learning.norm_optimal import RiccatiSolver, lifted_update
from mimoilc.learning.norm_optimal_design import design_norm_optimal


def model(n_states: int = 14, seed: int = 1) -> StateSpaceModel:
    """A random stable 2x2 model (spectral radius 0.97), D = 0."""
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n_states, n_states))
    A *= 0.97 / np.max(np.abs(np.linalg.eigvals(A)))
    return StateSpaceModel(A, rng.standard_normal((n_states, 2)),
                           rng.standard_normal((2, n_states)), np.zeros((2, 2)), 1e-3)


def main(max_n: int = 10**6) -> None:
    m = model()
    rng = np.random.default_rng(0)
    print(f"model: 2x2, {m.n_states} states")
    print(f"{'N':>9} {'gains [s]':>10} {'n_tail':>7} {'update [s]':>11} {'lifted [s]':>11} "
          f"{'rel. diff':>10}")
    for N in (1000, 10**4, 10**5, 10**6):
        if N > max_n:
            break
        d = design_norm_optimal(m, N)
        we, wd, wf = d.weight_error, d.weight_change, d.weight_input
        f, e = rng.standard_normal((N, 2)), rng.standard_normal((N, 2))
        t = time.perf_counter()
        s = RiccatiSolver(m, N, we, wd, wf)
        tg = time.perf_counter() - t
        s.update(f, e)  # warm the cached state-space models
        t = time.perf_counter()
        df = s.update(f, e)
        tu = time.perf_counter() - t
        lifted, rel = "", ""
        if N <= 1000:
            t = time.perf_counter()
            ref = lifted_update(m, f, e, we, wd, wf)
            lifted = f"{time.perf_counter() - t:11.3f}"
            rel = f"{np.linalg.norm(df - ref) / np.linalg.norm(ref):10.2e}"
        print(f"{N:>9} {tg:10.3f} {s.n_tail:7d} {tu:11.3f} {lifted:>11} {rel:>10}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-n", type=int, default=10**6)
    main(ap.parse_args().max_n)
