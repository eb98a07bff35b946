"""Benchmark of ``mimoilc printer`` end to end: the whole command, as a user runs it.

The goal of issue 12 is the command with the source's five designs and their figures in at most
5 s; designs added later (the norm-optimal comparison) report their own time. So the goal is
measured on ``mimoilc printer --no-norm-optimal --out TMP --json`` (exactly those five designs,
their trials, verdicts, figures and CSV), run as a subprocess (what the ``mimoilc`` console
script runs: a fresh interpreter each time, so start-up and exit are included), five times in a
row (after an untimed run that writes the bytecode cache, below), never in parallel, wall clock
measured here. The whole command (with the norm-optimal
comparison) runs once more beside it and is reported with the comparison's own clock. Printed:
the median run with its split

* start-up and exit: the wall time outside the study (interpreter, imports, argument parsing,
  starting and ending the figure worker),
* the study (setup, designs, trials, finite-trial verdicts, figures; the figures are drawn by a
  worker process while the next design runs, so only what they add to the wall is counted as
  theirs: ``figures_runtime_s``),

and the CPU time of the runs (user + system, both processes), the load average (on a shared
machine the wall clock includes waiting for a core) and a reference loop's time before and after
(a fixed pure-Python workload: the virtual machine's speed at the time). The goal counts as met
only when every run is within it, not the median alone.

Bytecode: an installed mimoilc (and every library) has its compiled bytecode (``.pyc``) beside
its sources, written at installation or at the first import. A machine with
``PYTHONDONTWRITEBYTECODE`` set (this project's shared machine: the editable source tree has no
``__pycache__``) compiles every mimoilc module at every start, about half a second of CPU for the
printer's 90 modules. The timed runs therefore use a private bytecode cache
(``PYTHONPYCACHEPREFIX`` in the temporary folder, written by one untimed run first), as a user's
second run has; one more run with the environment as it is (no cache where
``PYTHONDONTWRITEBYTECODE`` is set) is printed beside them (``no_bytecode_cache``).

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
RUNS = 5
#: what the ``mimoilc`` console script runs
ENTRY = "import sys; from mimoilc.cli import main; sys.exit(main())"


def _env(pycache: str | None) -> dict:
    """The runs' environment: warnings off; with ``pycache`` a private bytecode cache."""
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    if pycache is not None:
        env.pop("PYTHONDONTWRITEBYTECODE", None)
        env["PYTHONPYCACHEPREFIX"] = pycache
    return env


def _one_run(out_dir: str, five_only: bool = True, pycache: str | None = None) -> dict:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    extra = ["--no-norm-optimal"] if five_only else []
    proc = subprocess.run([sys.executable, "-c", ENTRY, "printer", "--out", out_dir, "--json",
                           *extra],
                          capture_output=True, text=True, env=_env(pycache))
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
        "five_designs_end_to_end": wall if five_only else None,
        "cpu": (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime),
    }


def _reference_loop_ms() -> float:
    """A fixed pure-Python workload [ms], best of three: the machine's speed at the time (a
    virtual machine's speed moves by 1.5x within an hour; compare runs with it)."""
    best = float("inf")
    for _ in range(3):
        t0 = time.process_time()
        x = 0
        for i in range(2_000_000):
            x += i
        best = min(best, time.process_time() - t0)
    return 1e3 * best


def main() -> None:
    load = os.getloadavg()[0]
    ref_before = _reference_loop_ms()
    runs = []
    with tempfile.TemporaryDirectory() as d:
        cache = os.path.join(d, "pycache")
        _one_run(os.path.join(d, "warm"), pycache=cache)  # writes the bytecode cache, untimed
        for k in range(RUNS):
            runs.append(_one_run(os.path.join(d, f"run{k}"), pycache=cache))
        whole = _one_run(os.path.join(d, "whole"), five_only=False, pycache=cache)
        bare = _one_run(os.path.join(d, "bare"))  # the environment as it is
    ref_after = _reference_loop_ms()
    # the run with the median goal time, so that its split adds up
    med = sorted(runs, key=lambda r: r["five_designs_end_to_end"])[len(runs) // 2]
    slowest = max(r["five_designs_end_to_end"] for r in runs)
    ok = slowest <= GOAL_S  # every run, not the median
    print(f"mimoilc printer end to end (subprocess, wall clock, the median of {RUNS} runs; "
          f"load average {load:.2f} at the start, {os.cpu_count()} cores; reference loop "
          f"{ref_before:.0f} ms before, {ref_after:.0f} ms after)")
    print(f"  printer --no-norm-optimal:             {med['wall']:7.2f} s "
          f"(CPU {med['cpu']:.2f} s; slowest run {slowest:.2f} s; goal <= {GOAL_S:g} s in every "
          f"run: {'met' if ok else 'not met'})")
    print(f"    start-up and exit:                   {med['startup']:7.2f} s")
    print(f"    the five designs (setup, trials, ...): {med['designs']:5.2f} s")
    print(f"    what the figures added to the wall:  {med['figures']:7.2f} s")
    print("    runs (wall s): " + ", ".join(f"{r['wall']:.2f}" for r in runs))
    print(f"  printer --no-norm-optimal without the bytecode cache (one run, the environment as "
          f"it is{', PYTHONDONTWRITEBYTECODE set' if os.environ.get('PYTHONDONTWRITEBYTECODE') else ''}): "
          f"{bare['wall']:.2f} s (CPU {bare['cpu']:.2f} s)")
    print(f"  whole command (one run):               {whole['wall']:7.2f} s "
          f"(CPU {whole['cpu']:.2f} s; the norm-optimal comparison's own clock "
          f"{whole['norm_optimal']:.2f} s)")
    print("RESULT " + json.dumps({
        "name": "mimoilc printer --no-norm-optimal end to end (the five designs with figures)",
        "mimoilc": med["five_designs_end_to_end"],
        "alternative": None,
        "alternative_name": None,
        "unit": "s",
        "ratio": None,
        "goal_s": GOAL_S,
        "goal_met": ok,
        "slowest_run": slowest,
        "runs_wall": [r["wall"] for r in runs],
        "reference_loop_ms": [ref_before, ref_after],
        "wall_five_designs": med["wall"],
        "startup": med["startup"],
        "designs": med["designs"],
        "figures": med["figures"],
        "wall_whole_command_with_norm_optimal": whole["wall"],
        "no_bytecode_cache": bare["wall"],
        "no_bytecode_cache_cpu": bare["cpu"],
        "bytecode_cache": True,
        "norm_optimal": whole["norm_optimal"],
        "cpu": med["cpu"],
        "runs": RUNS,
        "load_average": load,
    }))


if __name__ == "__main__":
    main()
