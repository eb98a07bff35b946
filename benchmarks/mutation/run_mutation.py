"""Mutation testing of mimoilc: does the test suite notice small wrong changes to the source?

Each *mutant* is the source with one small change (one operator below, at one place). The
change is written into a **copy** of ``src/`` in a temporary folder (the working tree is never
touched: other people edit it while this runs), the copy is put first on ``sys.path``, and a
fast subset of the tests mapped to the mutated module is run (pytest, ``-x``, ``not slow``) in a
forked child with a per-mutant timeout (3 x the unmutated subset's time + 20 s). The parent
imports numpy, scipy, python-control, cvxpy, ... once and forks per mutant (those imports take
~25 s on a loaded machine; mimoilc itself, imported fresh by each child from the copy, ~1 s). A mutant is *killed* when a test fails (or the run times out, or the module no longer
imports), and *survives* when every test still passes: a survivor is a missing test or dead
(or equivalent) code.

Why our own mutator and not mutmut or cosmic-ray: mutmut (2.x/3.x) copies or rewrites the
project in place under its own ``mutants/`` layout, assumes it can run the tests against that
tree and keeps its state in its own cache; our tests run against the *installed* package
(an editable install of ``src/``, with ``from conftest import ...`` helpers), and the tree is
shared by several people editing it at the same time, so in-place mutation is not acceptable.
cosmic-ray needs a session database, a config file per run and an execution-engine setup.
An ``ast`` mutator of ~300 lines does exactly what is needed here with no new dependency:
one mutant at a time, in a private copy, with a test subset per module and a timeout.

Operators (each applied to one AST node at a time):

``cmp``     comparison flip: ``<`` <-> ``<=``, ``>`` <-> ``>=``, ``==`` <-> ``!=``,
            ``is`` <-> ``is not``, ``in`` <-> ``not in``
``arith``   ``+`` <-> ``-``, ``*`` <-> ``/`` (binary operators and augmented assignments)
``const``   integer constant off by one (``k -> k + 1``; ``0`` and ``1`` also ``-> k - 1``),
            float constant ``x -> x + 1`` (skipped for docstrings, booleans and ``None``)
``slice``   a slice endpoint dropped (``a[i:j] -> a[:j]`` and ``a[i:]``)
``sign``    unary minus removed (``-x -> x``)
``return``  ``return expr -> return None``
``bool``    ``and`` <-> ``or``; ``not x -> x``

Usage (from the repository root)::

    python benchmarks/mutation/run_mutation.py --modules core/filters.py analysis/trials.py \
        analysis/criteria.py inversion/zpetc.py --workers 2
    python benchmarks/mutation/run_mutation.py --all --sample 40 --seed 1   # every mapped module
    python benchmarks/mutation/run_mutation.py --survivors   # re-run last survivors only

Results go to ``benchmarks/mutation/results.json`` (merged per module with earlier runs) and
a Markdown table of the kill rate per module to ``docs/mutation.md``.
"""

from __future__ import annotations

import argparse
import ast
import copy
import json
import os
import random
import shutil
import signal
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SRC = ROOT / "src"
PKG = SRC / "mimoilc"
RESULTS = ROOT / "benchmarks" / "mutation" / "results.json"
REPORT = ROOT / "docs" / "mutation.md"

_CRITERIA_TESTS = ["tests/analysis/test_analysis.py", "tests/analysis/test_endpoints.py",
                   "tests/analysis/test_criteria_paths.py",
                   "tests/analysis/test_mutation_kills_criteria.py"]

#: module (relative to src/mimoilc) -> the fast tests that should notice a change in it
TEST_MAP: dict[str, list[str]] = {
    "core/filters.py": ["tests/core/test_filters.py", "tests/core/test_filters_paths.py",
                        "tests/analysis/test_lifted_reference.py",
                        "tests/analysis/test_endpoints.py", "tests/analysis/test_lifted.py",
                        "tests/core/test_mutation_kills_filters.py"],
    "core/systems.py": ["tests/core/test_systems.py", "tests/core/test_simulate_reference.py"],
    "core/frf.py": ["tests/core/test_frf.py", "tests/test_io_routes.py"],
    "core/closedloop.py": ["tests/core/test_closedloop.py"],
    "core/linalg.py": ["tests/analysis/test_endpoints.py", "tests/analysis/test_analysis.py"],
    "core/reference.py": ["tests/core/test_reference.py"],
    "core/feedback.py": ["tests/core/test_feedback.py"],
    "analysis/trials.py": ["tests/analysis/test_trials.py",
                           "tests/analysis/test_trials_store_signals.py",
                           "tests/analysis/test_trials_paths.py",
                           "tests/analysis/test_lifted_reference.py",
                           "tests/analysis/test_noise.py"],
    "analysis/criteria.py": _CRITERIA_TESTS,
    # criteria.py was split (frequency data, fixed points, finite trials): same tests
    "analysis/loopdata.py": _CRITERIA_TESTS,
    "analysis/fixedpoint.py": _CRITERIA_TESTS,
    "analysis/finite_trial.py": _CRITERIA_TESTS,
    "analysis/lifted.py": ["tests/analysis/test_lifted.py",
                           "tests/analysis/test_lifted_reference.py"],
    "analysis/norms.py": ["tests/analysis/test_norms.py"],
    "analysis/qtuning.py": ["tests/analysis/test_qtuning.py"],
    "inversion/zpetc.py": ["tests/inversion/test_zpetc.py",
                           "tests/inversion/test_mutation_kills_zpetc.py"],
    "inversion/smith.py": ["tests/inversion/test_smith.py", "tests/inversion/test_smith_reduce.py"],
    "inversion/polymatrix.py": ["tests/inversion/test_polymatrix.py"],
    "inversion/mfd.py": ["tests/inversion/test_mfd.py"],
    "inversion/mimo_zpetc.py": ["tests/inversion/test_mimo_zpetc.py"],
    "inversion/zmetc.py": ["tests/inversion/test_zmetc.py"],
}

#: per module, the tests that failed before any mutation (deselected in that module's runs)
BASELINE_FAILURES: dict[str, list[str]] = {}

OPERATORS = ("cmp", "arith", "const", "slice", "sign", "return", "bool")

_CMP = {ast.Lt: ast.LtE, ast.LtE: ast.Lt, ast.Gt: ast.GtE, ast.GtE: ast.Gt, ast.Eq: ast.NotEq,
        ast.NotEq: ast.Eq, ast.Is: ast.IsNot, ast.IsNot: ast.Is, ast.In: ast.NotIn,
        ast.NotIn: ast.In}
_ARITH = {ast.Add: ast.Sub, ast.Sub: ast.Add, ast.Mult: ast.Div, ast.Div: ast.Mult}


@dataclass
class Mutant:
    module: str
    index: int  # position of the node in ast.walk order
    variant: int  # which of the node's mutations
    operator: str
    line: int
    original: str
    mutated: str
    status: str = "pending"  # killed | survived | timeout | error
    seconds: float = 0.0


def _docstring_ids(tree: ast.AST) -> set[int]:
    ids = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant) \
                    and isinstance(body[0].value.value, str):
                ids.add(id(body[0].value))
    return ids


def _annotation_ids(tree: ast.AST) -> set[int]:
    ids = set()
    for node in ast.walk(tree):
        anns = []
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            anns.append(node.returns)
            a = node.args
            anns += [x.annotation for x in a.args + a.kwonlyargs + a.posonlyargs]
            anns += [x.annotation for x in (a.vararg, a.kwarg) if x is not None]
        elif isinstance(node, ast.AnnAssign):
            anns.append(node.annotation)
        for ann in anns:
            if ann is not None:
                ids.update(id(n) for n in ast.walk(ann))
    return ids


def _skipped(tree: ast.AST) -> set[int]:
    """Nodes never mutated: docstrings, annotations, ``__all__`` and the logging of messages."""
    ids = _docstring_ids(tree) | _annotation_ids(tree)
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "__all__"
                                                for t in node.targets):
            ids.update(id(n) for n in ast.walk(node))
        if isinstance(node, ast.JoinedStr):  # f-strings: messages, not numerics
            ids.update(id(n) for n in ast.walk(node))
    return ids


def _variants(node: ast.AST) -> list[tuple[str, ast.AST]]:
    """The mutations of one node: ``(operator, replacement node)``."""
    out = []
    if isinstance(node, ast.Compare):
        for k, op in enumerate(node.ops):
            if type(op) in _CMP:
                new = copy.deepcopy(node)
                new.ops[k] = _CMP[type(op)]()
                out.append(("cmp", new))
    elif isinstance(node, (ast.BinOp, ast.AugAssign)) and type(node.op) in _ARITH:
        new = copy.deepcopy(node)
        new.op = _ARITH[type(node.op)]()
        out.append(("arith", new))
    elif isinstance(node, ast.Constant) and type(node.value) in (int, float):
        v = node.value
        out.append(("const", ast.Constant(v + 1)))
        if type(v) is int and v in (0, 1):
            out.append(("const", ast.Constant(v - 1)))
    elif isinstance(node, ast.Slice):
        if node.lower is not None:
            new = copy.deepcopy(node)
            new.lower = None
            out.append(("slice", new))
        if node.upper is not None:
            new = copy.deepcopy(node)
            new.upper = None
            out.append(("slice", new))
    elif isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
        out.append(("sign", copy.deepcopy(node.operand)))
    elif isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.Not):
        out.append(("bool", copy.deepcopy(node.operand)))
    elif isinstance(node, ast.BoolOp):
        new = copy.deepcopy(node)
        new.op = ast.Or() if isinstance(node.op, ast.And) else ast.And()
        out.append(("bool", new))
    elif isinstance(node, ast.Return) and node.value is not None and not (
            isinstance(node.value, ast.Constant) and node.value.value is None):
        out.append(("return", ast.Return(value=ast.Constant(None))))
    return out


def enumerate_mutants(module: str, operators=OPERATORS) -> list[Mutant]:
    """Every mutant of ``src/mimoilc/<module>`` for the given operators."""
    text = (PKG / module).read_text()
    tree = ast.parse(text)
    skip = _skipped(tree)
    out = []
    for idx, node in enumerate(ast.walk(tree)):
        if id(node) in skip:
            continue
        for var, (op, new) in enumerate(_variants(node)):
            if op not in operators:
                continue
            line = getattr(node, "lineno", 0)
            seg = ast.get_source_segment(text, node) or ast.unparse(node)
            out.append(Mutant(module, idx, var, op, line, " ".join(seg.split())[:120],
                              " ".join(ast.unparse(new).split())[:120]))
    return out


class _Apply(ast.NodeTransformer):
    """Replace the node at ``index`` (``ast.walk`` order of a fresh parse) by its ``variant``."""

    def __init__(self, target: ast.AST, replacement: ast.AST):
        self.target, self.replacement = target, replacement

    def visit(self, node):
        if node is self.target:
            return ast.copy_location(self.replacement, node)
        return super().visit(node)


def mutated_source(m: Mutant, text: str | None = None) -> str:
    """The module's text (``text``: the copy's, else the working tree's) with ``m`` applied.

    Raises ``ValueError`` when the text no longer has the mutant's node (the module was
    edited since the mutants were listed)."""
    text = (PKG / m.module).read_text() if text is None else text
    tree = ast.parse(text)
    nodes = list(ast.walk(tree))
    if m.index >= len(nodes):
        raise ValueError("module changed")
    target = nodes[m.index]
    seg = ast.get_source_segment(text, target) or ast.unparse(target)
    variants = _variants(target)
    if " ".join(seg.split())[:120] != m.original or m.variant >= len(variants):
        raise ValueError("module changed")
    replacement = variants[m.variant][1]
    tree = _Apply(target, replacement).visit(tree)
    ast.fix_missing_locations(tree)
    return ast.unparse(tree)


#: third-party modules imported once by this process before it forks a child per test run;
#: importing them takes ~25 s on a loaded machine, ~1 s is left for mimoilc itself
PRELOAD = ("numpy", "scipy.linalg", "scipy.signal", "scipy.optimize", "scipy.io", "control",
           "slycot", "flint", "sympy", "cvxpy", "clarabel", "matplotlib", "matplotlib.pyplot",
           "pytest", "hypothesis")


def preload() -> None:
    """Import the heavy dependencies (never ``mimoilc``: each child imports its own copy)."""
    import importlib

    for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(k, "1")  # before numpy is imported
    sys.dont_write_bytecode = True  # same-size edits within one second: no stale .pyc
    os.environ["PYTHONDONTWRITEBYTECODE"] = "1"
    os.environ.setdefault("MPLBACKEND", "Agg")
    for name in PRELOAD:
        try:
            importlib.import_module(name)
        except ImportError:
            pass
    assert "mimoilc" not in sys.modules, "the parent must not import mimoilc"


class _FailedRecorder:
    """pytest plugin: the node ids of failing tests, written to a file at the end."""

    def __init__(self, path: str):
        self.path, self.failed = path, []

    def pytest_runtest_logreport(self, report):
        if report.failed:
            self.failed.append(report.nodeid)

    def pytest_sessionfinish(self, session):
        Path(self.path).write_text(json.dumps(sorted(set(self.failed))))


def start_tests(tests: list[str], copy_src: Path, deselect=(), record: str | None = None) -> int:
    """Fork a child that runs ``tests`` (pytest, in-process) against the package in
    ``copy_src``; returns its pid. Exit code 0 means every test passed. With ``record`` the
    run does not stop at the first failure and writes the failing node ids to that file."""
    pid = os.fork()
    if pid:
        return pid
    try:  # child
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)
        os.chdir(ROOT)
        sys.path.insert(0, str(copy_src))
        import pytest

        args = ["-q", "-p", "no:cacheprovider", "-m", "not slow", "--no-header",
                "-o", "addopts="]
        args += [] if record else ["-x"]
        for d in deselect:
            args += ["--deselect", d]
        plugins = [_FailedRecorder(record)] if record else []
        rc = pytest.main(args + list(tests), plugins=plugins)
        os._exit(int(rc))
    except BaseException:
        os._exit(99)


def wait_tests(pid: int, timeout: float) -> tuple[str, float]:
    """Wait for a child of :func:`start_tests`: ``("pass" | "fail" | "timeout", seconds)``."""
    t0 = time.perf_counter()
    while True:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            rc = os.waitstatus_to_exitcode(status)
            return ("pass" if rc == 0 else "fail"), time.perf_counter() - t0
        if time.perf_counter() - t0 > timeout:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            return "timeout", time.perf_counter() - t0
        time.sleep(0.05)


def _make_copy(base: Path) -> Path:
    dst = base / "src"
    shutil.copytree(SRC, dst, ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
    return dst


def _tests_for(module: str) -> list[str]:
    return [t for t in TEST_MAP[module] if (ROOT / t).exists()]


def _log(msg: str) -> None:
    print(msg, flush=True)


def campaign(mutants: list[Mutant], workers: int, timeout_factor: float,
             log=_log, checkpoint=None) -> list[Mutant]:
    """Run every mutant; up to ``workers`` forked test runs at a time, each with its own copy
    of ``src/`` in which exactly one module is mutated while it runs."""
    preload()
    modules = sorted({m.module for m in mutants})
    with tempfile.TemporaryDirectory(prefix="mimoilc-mut-") as tmp:
        copies = [_make_copy(Path(tmp) / f"w{i}") for i in range(workers)]
        # baseline: the unmutated subset must pass, and its time sets the timeout
        # (tests that already fail on the unmutated tree, e.g. from someone's unfinished edit,
        # are deselected for that module and listed in the results)
        budget, deselect = {}, {}
        for mod in modules:
            rec = str(Path(tmp) / "baseline.json")
            st, sec = wait_tests(start_tests(_tests_for(mod), copies[0], record=rec),
                                 timeout=1800)
            deselect[mod] = json.loads(Path(rec).read_text()) if Path(rec).exists() else []
            if st == "timeout" or (st != "pass" and not deselect[mod]):
                raise SystemExit(f"baseline tests for {mod} do not run ({st}); fix them first")
            BASELINE_FAILURES[mod] = deselect[mod]
            budget[mod] = timeout_factor * sec + 20.0
            log(f"baseline {mod}: {sec:.1f} s -> timeout {budget[mod]:.0f} s per mutant"
                + (f"; deselected (failing before mutation): {deselect[mod]}"
                   if deselect[mod] else ""))
        queue = list(mutants)
        running: dict[int, tuple[Mutant, int, str, float]] = {}  # worker -> job
        n_done = 0
        while queue or running:
            for w in range(workers):
                if w in running or not queue:
                    continue
                m = queue.pop(0)
                path = copies[w] / "mimoilc" / m.module
                original = path.read_text()
                try:
                    text = mutated_source(m, original)
                    compile(text, str(path), "exec")
                except (SyntaxError, ValueError):  # not compilable, or module edited since
                    m.status = "error"
                    n_done += 1
                    continue
                path.write_text(text)
                running[w] = (m, start_tests(_tests_for(m.module), copies[w],
                                             deselect[m.module]), original, time.perf_counter())
            for w, (m, pid, original, t0) in list(running.items()):
                done, status = os.waitpid(pid, os.WNOHANG)
                over = time.perf_counter() - t0 > budget[m.module]
                if not done and not over:
                    continue
                if not done:
                    os.kill(pid, signal.SIGKILL)
                    os.waitpid(pid, 0)
                    m.status = "timeout"
                else:
                    m.status = "survived" if os.waitstatus_to_exitcode(status) == 0 else "killed"
                m.seconds = round(time.perf_counter() - t0, 1)
                (copies[w] / "mimoilc" / m.module).write_text(original)
                del running[w]
                n_done += 1
                if checkpoint is not None:  # a killed or timed-out campaign keeps its results
                    checkpoint([x for x in mutants if x.status != "pending"])
                if m.status == "survived":
                    log(f"[{n_done}/{len(mutants)}] SURVIVED {m.module}:{m.line} {m.operator}: "
                        f"{m.original!r} -> {m.mutated!r}")
                elif n_done % 20 == 0:
                    log(f"[{n_done}/{len(mutants)}] ...")
            time.sleep(0.05)
    return mutants


def summarise(results: list[dict]) -> dict[str, dict]:
    """Per module: counts of killed/timeout/survived/error and the kill rate."""
    table = {}
    for r in results:
        t = table.setdefault(r["module"], {"killed": 0, "timeout": 0, "survived": 0, "error": 0})
        t[r["status"]] = t.get(r["status"], 0) + 1
    for t in table.values():
        tested = t["killed"] + t["timeout"] + t["survived"]
        t["kill_rate"] = (t["killed"] + t["timeout"]) / tested if tested else None
    return table


def write_report(data: dict) -> None:
    """``docs/mutation.md``: the kill rate per module and every survivor."""
    table = summarise(data["mutants"])
    lines = ["# Mutation testing", "",
             "Generated by `benchmarks/mutation/run_mutation.py` (see its docstring for the "
             "operators and why it is our own `ast` mutator). A mutant is one small change to "
             "one module, run in a private copy of `src/` against that module's fast tests "
             "(`-m \"not slow\"`); killed = a test failed or timed out.", "",
             "| module | mutants run | killed | timed out | survived | kill rate | sample |",
             "|---|---|---|---|---|---|---|"]
    for mod in sorted(table):
        t = table[mod]
        run = t["killed"] + t["timeout"] + t["survived"]
        rate = "-" if t["kill_rate"] is None else f"{100 * t['kill_rate']:.1f} %"
        info = data.get("runs", {}).get(mod, {})
        sample = info.get("sample_note", "all")
        if info.get("deselected_failing_before"):
            sample += "; deselected (failing before mutation): " + ", ".join(
                f"`{t}`" for t in info["deselected_failing_before"])
        lines.append(f"| `{mod}` | {run} | {t['killed']} | {t['timeout']} | {t['survived']} | "
                     f"{rate} | {sample} |")
    lines += ["", "## Surviving mutants", ""]
    surv = [m for m in data["mutants"] if m["status"] == "survived"]
    if not surv:
        lines.append("None.")
    for m in sorted(surv, key=lambda m: (m["module"], m["line"])):
        note = data.get("notes", {}).get(f"{m['module']}:{m['index']}:{m['variant']}", "")
        lines.append(f"- `{m['module']}:{m['line']}` ({m['operator']}): `{m['original']}` -> "
                     f"`{m['mutated']}`" + (f": {note}" if note else ""))
    lines += ["", "## Reproduce", "", "```", data.get("command", ""), "```", ""]
    notes = RESULTS.parent / "notes.md"  # hand-written findings, kept across runs
    if notes.exists():
        lines += [notes.read_text().rstrip(), ""]
    REPORT.parent.mkdir(parents=True, exist_ok=True)
    tmp = REPORT.with_suffix(".md.tmp")
    tmp.write_text("\n".join(lines))
    tmp.replace(REPORT)


def _load() -> dict:
    if RESULTS.exists():
        return json.loads(RESULTS.read_text())
    return {"mutants": [], "runs": {}, "notes": {}}


def _save(data: dict) -> None:
    tmp = RESULTS.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(data, indent=1))
    tmp.replace(RESULTS)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--modules", nargs="*", default=[],
                    help="modules relative to src/mimoilc, e.g. core/filters.py")
    ap.add_argument("--all", action="store_true", help="every module of TEST_MAP")
    ap.add_argument("--sample", type=int, default=0,
                    help="run at most this many mutants per module (random sample)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--operators", nargs="*", default=list(OPERATORS), choices=OPERATORS)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--timeout-factor", type=float, default=3.0,
                    help="per-mutant timeout = factor x baseline time + 20 s")
    ap.add_argument("--survivors", action="store_true",
                    help="re-run only the survivors recorded in results.json")
    ap.add_argument("--list", action="store_true", help="print the mutants and exit")
    ap.add_argument("--report", action="store_true",
                    help="only rewrite docs/mutation.md from results.json")
    args = ap.parse_args(argv)

    data = _load()
    if args.report:
        write_report(data)
        return 0
    if args.survivors:
        old = [Mutant(**m) for m in data["mutants"] if m["status"] == "survived"]
        # re-derive from the current source: a survivor whose code changed is dropped
        current = {(m.module, m.index, m.variant): m for mod in {o.module for o in old}
                   for m in enumerate_mutants(mod)}
        todo = [current[(o.module, o.index, o.variant)] for o in old
                if (o.module, o.index, o.variant) in current
                and current[(o.module, o.index, o.variant)].original == o.original]
    else:
        mods = list(TEST_MAP) if args.all else args.modules
        unknown = [m for m in mods if m not in TEST_MAP]
        if unknown or not mods:
            ap.error(f"unknown or no modules {unknown}; known: {', '.join(TEST_MAP)}")
        todo = []
        rng = random.Random(args.seed)
        for mod in mods:
            ms = enumerate_mutants(mod, args.operators)
            note = "all"
            if args.sample and len(ms) > args.sample:
                note = f"{args.sample} of {len(ms)} (seed {args.seed})"
                ms = sorted(rng.sample(ms, args.sample), key=lambda m: m.index)
            data["runs"][mod] = {"n_mutants": len(enumerate_mutants(mod, args.operators)),
                                 "sample_note": note, "date": time.strftime("%Y-%m-%d %H:%M")}
            todo += ms
    if args.list:
        for m in todo:
            print(f"{m.module}:{m.line} {m.operator}: {m.original!r} -> {m.mutated!r}")
        return 0
    print(f"{len(todo)} mutants, {args.workers} workers", flush=True)
    t0 = time.perf_counter()
    base = dict(data)
    command = "python benchmarks/mutation/run_mutation.py " + " ".join(
        argv if argv is not None else sys.argv[1:])

    def merge(done: list[Mutant]) -> dict:
        key = {(m.module, m.index, m.variant) for m in done}  # not yet run: old entry kept
        if args.survivors:
            keep = [m for m in base["mutants"]
                    if (m["module"], m["index"], m["variant"]) not in key]
        else:  # a fresh run of a module replaces that module's earlier results
            mods = {m.module for m in todo}
            keep = [m for m in base["mutants"] if m["module"] not in mods]
        out = dict(base)
        out["mutants"] = keep + [asdict(m) for m in done]
        out["command"] = command
        out["last_run_seconds"] = round(time.perf_counter() - t0, 1)
        out["last_run_complete"] = len(done) == len(todo)
        for mod, failing in BASELINE_FAILURES.items():
            out["runs"].setdefault(mod, {})["deselected_failing_before"] = failing
        return out

    def checkpoint(done: list[Mutant]) -> None:
        _save(merge(done))

    done = campaign(todo, args.workers, args.timeout_factor, checkpoint=checkpoint)
    data = merge([m for m in done if m.status != "pending"])
    _save(data)
    write_report(data)
    for mod, t in sorted(summarise(data["mutants"]).items()):
        rate = "-" if t["kill_rate"] is None else f"{100 * t['kill_rate']:.1f} %"
        print(f"{mod}: killed {t['killed']} + timeout {t['timeout']}, survived "
              f"{t['survived']}, error {t['error']}: {rate}")
    print(f"{time.perf_counter() - t0:.0f} s; wrote {RESULTS} and {REPORT}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
