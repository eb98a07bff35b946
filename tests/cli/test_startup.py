"""Start-up of the ``mimoilc`` command: light entry point, Ctrl-C during the imports is one line.

``import mimoilc`` and ``from mimoilc.cli import main`` (what the console script runs) import
neither numpy nor the library; :func:`mimoilc.cli.main` imports the command modules inside its
Ctrl-C handling. The SIGINT test waits (``-X importtime`` reports each finished import on stderr)
until numpy has been imported by ``main`` and interrupts the rest of the start-up.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

import mimoilc

ENV = {**os.environ, "PYTHONWARNINGS": "ignore"}


def _fresh(code: str) -> str:
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=300, env=ENV)
    assert p.returncode == 0, p.stderr
    return p.stdout.strip()


def test_import_mimoilc_and_the_entry_point_are_light():
    out = _fresh("import sys, mimoilc; from mimoilc.cli import main; "
                 "print(sorted(m for m in ('numpy', 'scipy', 'mimoilc.core', 'mimoilc.methods') "
                 "if m in sys.modules))")
    assert out == "[]"


def test_every_public_name_is_still_there():
    names = set(mimoilc.__all__)
    assert len(names) == len(mimoilc.__all__) > 80
    assert names <= set(dir(mimoilc))
    lazy, eager = set(mimoilc._WHERE), {n for n in names if n.endswith("Error")}
    assert lazy | eager == names and not lazy & eager  # the map covers __all__
    for name in sorted(names):
        obj = getattr(mimoilc, name)
        assert obj is not None and getattr(obj, "__name__", name) == name
    from mimoilc import FRF, design, load_plant  # noqa: F401  (the from-import form)
    assert mimoilc.design is design
    with pytest.raises(AttributeError, match="no attribute 'no_such_name'"):
        mimoilc.no_such_name  # noqa: B018
    assert mimoilc.core.systems.StateSpaceModel is mimoilc.StateSpaceModel  # subpackages


def test_command_modules_are_listed_lazily():
    from mimoilc.cli import COMMAND_MODULE_NAMES, COMMAND_MODULES

    assert [m.__name__.rsplit(".", 1)[1] for m in COMMAND_MODULES] == list(COMMAND_MODULE_NAMES)
    assert all(hasattr(m, "add_parsers") for m in COMMAND_MODULES)


def test_ctrl_c_during_start_up_is_one_line_exit_130():
    proc = subprocess.Popen(
        [sys.executable, "-X", "importtime", "-c",
         "import sys; from mimoilc.cli import main; sys.exit(main(['zeros', 'nothing.npz']))"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))  # as in a terminal
    lines = []
    deadline = time.monotonic() + 300
    try:
        for line in proc.stderr:  # "import time: ... | numpy" once numpy is imported
            lines.append(line)
            if line.startswith("import time:") and line.split("|")[-1].strip() == "numpy":
                proc.send_signal(signal.SIGINT)
                break
            assert time.monotonic() < deadline, "no numpy import seen"
        rest = proc.stderr.read()
        proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert any(x.split("|")[-1].strip() == "numpy" for x in lines), "numpy was never imported"
    err = [x for x in (lines + rest.splitlines(keepends=True))
           if not x.startswith("import time:")]
    assert proc.returncode == 130, (proc.returncode, err)
    assert len(err) == 1 and err[0].startswith("mimoilc: interrupted"), err
    assert "Traceback" not in rest


def test_a_command_builds_only_its_own_module():
    out = _fresh("import sys; from mimoilc.cli import build_parser; "
                 "a = build_parser('printer').parse_args(['printer', '--trials', '3']); "
                 "print(a.command, a.trials, sorted(m for m in sys.modules "
                 "if m.startswith('mimoilc.cli.')))")
    assert out == "printer 3 ['mimoilc.cli.studies']"


def test_the_command_map_names_the_module_that_adds_each_command():
    import argparse

    from mimoilc.cli import COMMAND_MODULE_OF, COMMAND_MODULES

    defined = {}
    for module in COMMAND_MODULES:
        sub = argparse.ArgumentParser().add_subparsers()
        module.add_parsers(sub)
        for name in sub.choices:
            defined[name] = module.__name__.rsplit(".", 1)[1]
    assert defined == COMMAND_MODULE_OF


def test_the_library_and_the_printer_study_import_neither_control_nor_matplotlib():
    # python-control (about a second: all of scipy.signal, matplotlib.pyplot) is imported by
    # the few functions that need it; matplotlib by the plotting functions
    out = _fresh("import sys, mimoilc.core, mimoilc.analysis, mimoilc.inversion, mimoilc.hinf, "
                 "mimoilc.studies.printer.study, mimoilc.plots; "
                 "print(sorted(m for m in ('control', 'matplotlib') if m in sys.modules))")
    assert out == "[]"
