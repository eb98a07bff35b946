"""Run every ``benchmarks/bench_*.py`` in turn (each in its own Python process) and print its output.

Usage: ``python benchmarks/run_all.py [NAME_FILTER ...]`` (scripts whose name contains any filter);
exits non-zero if any benchmark failed.
Lines ``RESULT {json}`` printed by a benchmark are collected into ``benchmarks/results.json``
(written atomically, beside the printed output); ``python benchmarks/run_all.py --readme``
prints the README's speed table from that file.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path


def readme_table(path: Path) -> str:
    """Markdown table of ``results.json`` (the README's speed section)."""
    data = json.loads(path.read_text())
    out = ["| what | mimoilc | alternative (same run) | ratio |", "|---|---|---|---|"]
    seen = set()
    for r in data["results"]:
        if r["name"] in seen:  # two scripts measure the same thing: the first row stands
            continue
        seen.add(r["name"])
        alt = "" if r.get("alternative") is None else (
            f"{r['alternative_name']}: {_fmt(r['alternative'])}")
        ratio = "" if r.get("ratio") is None else f"{r['ratio']:.1f}x"
        out.append(f"| {r['name']} | {_fmt(r['mimoilc'])} | {alt} | {ratio} |")
    return "\n".join(out)


def _fmt(t: float) -> str:
    return f"{t * 1e3:.3g} ms" if t < 1 else f"{t:.3g} s"


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    here = Path(__file__).resolve().parent
    if argv and argv[0] == "--readme":
        print(readme_table(here / "results.json"))
        return 0
    scripts = sorted(p for p in here.glob("bench_*.py") if not argv or any(a in p.name for a in argv))
    if not scripts:
        print("no benchmarks found", file=sys.stderr)
        return 1
    failed = []
    results = []
    started = time.gmtime()
    for script in scripts:
        print(f"===== {script.name} =====", flush=True)
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True)
        sys.stdout.write(proc.stdout)
        for line in proc.stdout.splitlines():
            if line.startswith("RESULT "):
                results.append(dict(json.loads(line[7:]), script=script.name))
        if proc.returncode != 0:
            sys.stdout.write(proc.stderr)
            failed.append(script.name)
        print(f"----- {script.name}: exit {proc.returncode}, "
              f"{time.perf_counter() - t0:.1f} s -----\n", flush=True)
    if results:
        from mimoilc._files import atomic_path

        run = (f"{time.strftime('%Y-%m-%d %H:%M', started)}-"
               f"{time.strftime('%H:%M', time.gmtime())} UTC")
        results = [dict(r, run=run) for r in results]  # rows of one run say so

        path = here / "results.json"
        with atomic_path(path) as tmp:
            Path(tmp).write_text(json.dumps(
                {"date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
                 "results": results}, indent=1) + "\n")
        path.chmod(0o644)
        print(f"wrote {path}")
    if failed:
        print(f"failed: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
