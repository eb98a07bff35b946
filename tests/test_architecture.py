"""The package's architecture, checked on the source: layers, no import circles, module size.

Every module under ``src/mimoilc`` is parsed with :mod:`ast` (imports inside functions
included, ``if TYPE_CHECKING:`` blocks excluded: they never run). The layer of a module is that
of its subpackage (or of the top-level module); a module may import only modules of its own
layer or of lower ones (docs/ARCHITECTURE.md draws the same table).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "mimoilc"
MAX_LINES = 500

#: Layer of each subpackage / top-level module (lower number = lower layer). A new subpackage
#: must be added here (the test fails for an unknown one).
LAYERS = {
    "errors": 0, "_validate": 0, "_files": 0, "_compat": 0,
    "core": 1,
    "analysis": 2,
    "inversion": 3, "hinf": 3,
    "methods": 4, "io": 4, "learning": 4, "ident": 4, "plots": 4,
    "studies": 5, "fleet": 5,
    "cli": 6,
    "__init__": 7,  # the API map re-exports everything; nothing inside the package imports it
    "__main__": 7,
}

#: Known violations being removed by their owners (each entry must still be a violation: the
#: test fails when one is fixed, so that the list only shrinks).
KNOWN_CYCLES: list[list[str]] = []
KNOWN_OVERSIZE: set[str] = set()

#: Imports a layer rule alone would allow but that the architecture forbids.
FORBIDDEN = [
    # the library never imports the case studies; only the command line runs them
    (lambda src, dst: dst.startswith("mimoilc.studies") and not src.startswith(
        ("mimoilc.studies", "mimoilc.cli")), "the library never imports studies/"),
]


def _module_name(path: Path) -> str:
    rel = path.relative_to(SRC.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


MODULES = {_module_name(p): p for p in sorted(SRC.rglob("*.py"))}


def _is_type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (
        isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING")


def _imports(name: str, path: Path) -> list[tuple[str, int]]:
    """``(imported module, line)`` for every mimoilc import of the module, anywhere in it."""
    tree = ast.parse(path.read_text(), str(path))
    is_pkg = path.name == "__init__.py"
    package = name if is_pkg else name.rpartition(".")[0]
    skip: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and _is_type_checking(node):
            skip.update(id(n) for b in node.body for n in ast.walk(b))
    out = []
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            out += [(a.name, node.lineno) for a in node.names if a.name.split(".")[0] == "mimoilc"]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if mod.split(".")[0] != "mimoilc":
                continue
            for a in node.names:  # "from mimoilc.x import y" imports the module y if it is one
                sub = f"{mod}.{a.name}"
                out.append((sub if sub in MODULES else mod, node.lineno))
    return out


def _resolve(mod: str) -> str | None:
    """The module of the package a dotted import refers to (longest known prefix)."""
    parts = mod.split(".")
    while parts:
        cand = ".".join(parts)
        if cand in MODULES:
            return cand
        parts.pop()
    return None


def _layer_key(mod: str) -> str:
    parts = mod.split(".")
    return "__init__" if len(parts) == 1 else parts[1]


GRAPH = {m: sorted({r for i, _ in _imports(m, p) if (r := _resolve(i)) and r != m})
         for m, p in MODULES.items()}


def test_every_subpackage_has_a_layer():
    unknown = sorted({_layer_key(m) for m in MODULES} - set(LAYERS))
    assert not unknown, f"add {unknown} to LAYERS (and docs/ARCHITECTURE.md)"


@pytest.mark.parametrize("name", sorted(MODULES))
def test_layer_rule(name):
    bad = []
    src_layer = LAYERS[_layer_key(name)]
    for imp, line in _imports(name, MODULES[name]):
        dst = _resolve(imp)
        if dst is None or dst == name:
            continue
        dst_key = _layer_key(dst)
        if dst_key == "__init__" and _layer_key(name) != "__init__":
            # "from mimoilc import _validate" names a module; the package root itself is the API
            # map and must not be imported from inside (the command line may read __version__)
            if imp == "mimoilc" and _layer_key(name) != "cli":
                bad.append(f"line {line}: imports the package root (the API map)")
            continue
        if LAYERS[dst_key] > src_layer:
            bad.append(f"line {line}: {dst} (layer {LAYERS[dst_key]} > {src_layer})")
        for rule, why in FORBIDDEN:
            if rule(name, dst):
                bad.append(f"line {line}: {dst}: {why}")
    assert not bad, f"{name}: " + "; ".join(bad)


def test_no_import_cycles():
    """Tarjan's strongly connected components of the module graph: all of size one."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    cycles = []
    counter = [0]

    def visit(v):  # iterative-enough for a graph of ~100 modules
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in GRAPH[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    for v in GRAPH:
        if v not in index:
            visit(v)
    new = [c for c in cycles if c not in KNOWN_CYCLES]
    assert not new, f"import cycles: {new}"
    fixed = [c for c in KNOWN_CYCLES if c not in cycles]
    assert not fixed, f"no longer a cycle, remove from KNOWN_CYCLES: {fixed}"


def test_the_checker_sees_imports_inside_functions(tmp_path):
    """The parser finds a function-level import (so the rules above cover them)."""
    f = tmp_path / "m.py"
    f.write_text("def g():\n    from mimoilc.core import systems\n    return systems\n")
    assert ("mimoilc.core.systems", 2) in [(i, n) for i, n in _imports("mimoilc.x", f)]


@pytest.mark.parametrize("name", sorted(MODULES))
def test_module_size(name):
    n = len(MODULES[name].read_text().splitlines())
    if name in KNOWN_OVERSIZE:
        assert n > MAX_LINES, f"{name} is back to {n} lines: remove it from KNOWN_OVERSIZE"
        pytest.xfail(f"{name} has {n} lines (> {MAX_LINES}); known, being split")
    assert n <= MAX_LINES, f"{name} has {n} lines (> {MAX_LINES}): split it by concept"
