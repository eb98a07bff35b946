"""Benchmark of ``mimoilc printer`` end to end: the whole command, as a user runs it.

The command runs as a subprocess (what the ``mimoilc`` console script runs, with ``printer
--out TMP --json``: a fresh interpreter each time, so start-up is included), three times in a
row, never in parallel; the wall clock of each run is measured here and the study's own clocks
are read from its JSON summary. Printed: the run with the median time and its split

* start-up: the wall time outside the study (interpreter, imports, argument parsing, exit:
  numpy, scipy with scipy.stats, which scipy.signal imports, and the library),
* the source's five designs (setup, designs, trials, finite-trial verdicts; python-control and
  with it matplotlib are imported here, by the lead filter's discretisation),
* their figures and CSV,
* the norm-optimal comparison (a design added later: it reports its own time and is not part
  of the goal),

and the goal of issue 12: the command without the norm-optimal comparison in at most 5 s.
The CPU time of the runs (user + system, all threads) and the load average are printed too:
on a shared machine the wall clock includes waiting for a core.

Run: ``python benchmarks/bench_printer.py`` (about a minute at low load). The last line is a
``RESULT {json}`` row that ``benchmarks/run_all.py`` collects into ``results.json``.
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import tempfile
import time

GOAL_S = 5.0
RUNS = 3
#: what the ``mimoilc`` console script runs
ENTRY = "import sys; from mimoilc.cli import main; sys.exit(main())"


def _one_run(out_dir: str) -> dict:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", ENTRY, "printer", "--out", out_dir, "--json"],
                          capture_output=True, text=True,
                          env={**os.environ, "PYTHONWARNINGS": "ignore"})
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        sys.stderr.write(proc.stderr)
        raise SystemExit(f"mimoilc printer failed with exit status {proc.returncode}")
    s = json.loads(proc.stdout)
    study = s["runtime_s"]
    no = s.get("norm_optimal_runtime_s", 0.0)
    figs = s.get("figures_runtime_s", 0.0)
    return {
        "wall": wall,
        "startup": wall - study,
        "designs": study - no - figs,
        "figures": figs,
        "norm_optimal": no,
        "five_designs_end_to_end": wall - no,
        "cpu": (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime),
    }


def main() -> None:
    load = os.getloadavg()[0]
    runs = []
    with tempfile.TemporaryDirectory() as d:
        for k in range(RUNS):
            runs.append(_one_run(os.path.join(d, f"run{k}")))
    # the run with the median goal time, so that its split adds up
    med = sorted(runs, key=lambda r: r["five_designs_end_to_end"])[len(runs) // 2]
    ok = med["five_designs_end_to_end"] <= GOAL_S
    print(f"mimoilc printer end to end (subprocess, wall clock, the median of {RUNS} runs; "
          f"load average {load:.2f} at the start, {os.cpu_count()} cores)")
    print(f"  whole command:                         {med['wall']:7.2f} s "
          f"(CPU {med['cpu']:.2f} s)")
    print(f"  start-up (interpreter, imports, exit): {med['startup']:7.2f} s")
    print(f"  the five designs (setup, trials, ...): {med['designs']:7.2f} s")
    print(f"  their figures and CSV:                 {med['figures']:7.2f} s")
    print(f"  norm-optimal comparison (own time):    {med['norm_optimal']:7.2f} s")
    print(f"  without the norm-optimal comparison:   {med['five_designs_end_to_end']:7.2f} s "
          f"(goal <= {GOAL_S:g} s: {'met' if ok else 'not met'})")
    print("  runs (wall s): " + ", ".join(f"{r['wall']:.2f}" for r in runs))
    print("RESULT " + json.dumps({
        "name": "mimoilc printer end to end, five designs with figures (without the "
                "norm-optimal comparison)",
        "mimoilc": med["five_designs_end_to_end"],
        "alternative": None,
        "alternative_name": None,
        "unit": "s",
        "ratio": None,
        "goal_s": GOAL_S,
        "goal_met": ok,
        "wall_whole_command": med["wall"],
        "startup": med["startup"],
        "designs": med["designs"],
        "figures": med["figures"],
        "norm_optimal": med["norm_optimal"],
        "cpu": med["cpu"],
        "runs": RUNS,
        "load_average": load,
    }))


if __name__ == "__main__":
    main()
