"""Sweep of printer designs: serial vs a Dask LocalCluster of 2 workers, and the overhead.

200 printer surrogates are drawn around the nominal parameters (the Monte Carlo spread), each
closed with the study's lead feedback and written as an ``SP`` file; the same sweep
(multi-loop ZPETC, Q of order 2 tuned to E8 on each machine) runs serially in this process and
on ``--scheduler processes --workers 2``. Reported: wall times, speed-up, and the overhead
``1 - sum(row seconds) / (wall * workers)`` (worker time not spent on designs: scheduling,
worker start-up, data transfer). The rows of the two runs are compared (timing apart).

Usage: ``python benchmarks/bench_sweep.py [N_PLANTS]``; writes ``benchmarks/sweep_results.json``.
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from mimoilc.core.closedloop import closed_loop
from mimoilc.fleet import SweepSpec, sweep
from mimoilc.fleet.engine import overhead_fraction
from mimoilc.studies.printer.feedback import printer_feedback
from mimoilc.studies.printer.model import printer_parameters, printer_plant
from mimoilc.studies.printer.monte_carlo import draw_parameters


def main(n: int = 200) -> dict:
    folder = Path(tempfile.mkdtemp(prefix="mimoilc_sweep_"))
    C = printer_feedback(printer_plant(printer_parameters()))
    for k, p in enumerate(draw_parameters(n, 2024)):
        sp = closed_loop(printer_plant(p), C).SP
        np.savez(folder / f"m{k:04d}.npz", A=sp.A, B=sp.B, C=sp.C, D=sp.D, Ts=sp.Ts)
    spec = SweepSpec("multiloop-zpetc", q_order=2, q_tune=True, criterion="E8")
    out = {"n_plants": n}
    rows = {}
    for name, kw in [("serial", {}), ("processes_2", {"scheduler": "processes",
                                                      "workers": 2})]:
        t0 = time.perf_counter()
        rows[name] = sweep([str(folder)], spec, **kw)
        wall = time.perf_counter() - t0
        busy = sum(r["seconds"] for r in rows[name])
        workers = kw.get("workers", 1)
        out[name] = {"wall_s": wall, "busy_s": busy,
                     "overhead": overhead_fraction(busy, wall, workers)}
        print(f"{name:12s} wall {wall:7.2f} s  work {busy:7.2f} s  "
              f"overhead {100 * out[name]['overhead']:.1f} %", flush=True)
    strip = [[{k: v for k, v in r.items() if k != "seconds"} for r in rows[n_]]
             for n_ in rows]
    out["identical_rows"] = strip[0] == strip[1]
    out["speedup"] = out["serial"]["wall_s"] / out["processes_2"]["wall_s"]
    print(f"speed-up with 2 workers: {out['speedup']:.2f}x; rows identical: "
          f"{out['identical_rows']}")
    Path(__file__).with_name("sweep_results.json").write_text(json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 200)
