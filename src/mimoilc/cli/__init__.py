"""Command line: a thin layer over the library; every printed number is a Python call away.

    mimoilc zeros PLANT [--json]
    mimoilc design PLANT --method {multiloop-zpetc,mimo-zpetc,mimo-zmetc,hinf} [--preview P]
                   [--q-order N (--q-cutoff WC | --q-tune) [--criterion E3|E6|E8] [--margin M]]
                   [--trial-length N] [--save L.npz] [--json]
    mimoilc design FRF --method hinf-convex --preview P [Q options] [--save L.npz] [--json]
    mimoilc check PLANT_OR_FRF --filter L.npz [--q-order N --q-cutoff WC] [--trial-length N]
    mimoilc example7 [--out DIR] [--trials N] [--json]
    mimoilc printer [--out DIR] [--trials N] [--json]
    mimoilc campaign {init,next,record,status,report,export,discard,simulate} DIR ...

Each command group lives in its own module of this package and adds its sub-parsers through
``add_parsers(sub)``; :data:`COMMAND_MODULES` lists them.

Errors (bad files, continuous time, unstable systems, designs that cannot converge) print one
line ``mimoilc: error: ...`` on stderr and exit with status 2; no output file is written. An
internal error (a bug) prints one line ``mimoilc: internal error: ...`` and exits with 3
(``--debug`` shows the traceback); Ctrl-C exits with 130 after one line.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import warnings

from mimoilc.errors import MimoIlcError

__all__ = ["main", "build_parser", "COMMAND_MODULES"]

#: The command modules (``mimoilc.cli.<name>``), in the order their commands appear in
#: ``mimoilc --help``. They import numpy, scipy and the library (seconds on a loaded machine), so
#: this package imports them only when :func:`build_parser` runs: :func:`main` is then already
#: catching Ctrl-C, and start-up ends on one line instead of a traceback.
COMMAND_MODULE_NAMES = ("design", "studies", "sweep", "campaign", "frf")

#: The module of each command, so that ``mimoilc printer`` imports only ``cli.studies`` (and
#: what the study needs), not every command's dependencies. tests/cli/test_startup.py checks
#: it against the parsers the modules add.
COMMAND_MODULE_OF = {
    "zeros": "design", "design": "design", "check": "design",
    "example7": "studies", "printer": "studies",
    "sweep": "sweep", "campaign": "campaign", "frf": "frf",
}


def _command_modules(names=COMMAND_MODULE_NAMES) -> list:
    return [importlib.import_module(f"{__name__}.{n}") for n in names]


def __getattr__(name: str):
    """``COMMAND_MODULES``, the command modules themselves, imported on first access."""
    if name == "COMMAND_MODULES":
        return _command_modules()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (``prog: error: ...``) and exit 2.

    argparse's default prints the whole usage block before the message; sub-command parsers
    made by ``add_subparsers`` inherit this class.
    """

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The argument parser (exposed for documentation and tests); imports the command modules.

    Parameters
    ----------
    command : str, optional
        Build only the parser of this command's module (:data:`COMMAND_MODULE_OF`); default,
        or for an unknown name, all of them.

    Examples
    --------
    >>> ap = build_parser()
    >>> args = ap.parse_args(["design", "sp.npz", "--method", "norm-optimal"])
    >>> args.command, args.method
    ('design', 'norm-optimal')
    """
    ap = _Parser(prog="mimoilc",
                                 description="Multivariable iterative learning control design")
    ap.add_argument("--debug", action="store_true",
                    help="show the full Python traceback of an internal error")
    sub = ap.add_subparsers(dest="command", required=True)
    names = ((COMMAND_MODULE_OF[command],) if command in COMMAND_MODULE_OF
             else COMMAND_MODULE_NAMES)
    for module in _command_modules(names):
        module.add_parsers(sub)
    return ap


def _one_line_warning(message, category, filename, lineno, file=None, line=None):
    """Warnings as one line ``mimoilc: warning: ...`` on stderr (no file/line of the source)."""
    text = str(message).strip().splitlines()[0] if str(message).strip() else category.__name__
    print(f"mimoilc: warning: {text}", file=sys.stderr if file is None else file)


def main(argv=None) -> int:
    """Entry point of the ``mimoilc`` console script.

    Exit status: 0 success; 2 bad input, a refused or non-converging design, an OS error
    (one line ``mimoilc: error: ...``); 3 an internal error (one line, ``--debug`` shows the
    traceback); 130 interrupted (Ctrl-C); 141, silently, when standard output was closed by its
    reader (``mimoilc ... | head``).

    Parameters
    ----------
    argv : list of str, optional
        The arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        The exit status.

    Examples
    --------
    A refused input is one line on stderr and exit status 2 (no traceback):

    >>> main(["design", "no-such-plant.npz", "--method", "mimo-zpetc"])
    2
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv  # accepted anywhere on the line
    argv = [a for a in argv if a != "--debug"]
    try:  # build_parser imports the library: Ctrl-C during start-up is caught here too
        args = build_parser(argv[0] if argv else None).parse_args(argv)
    except KeyboardInterrupt:
        print("mimoilc: interrupted", file=sys.stderr)
        return 130
    old_show = warnings.showwarning
    if not debug:
        warnings.showwarning = _one_line_warning
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("mimoilc: interrupted (Ctrl-C); files being written were not replaced",
              file=sys.stderr)
        return 130
    except MimoIlcError as exc:
        print(f"mimoilc: error: {_first_line(exc)}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # the reader went away (| head): no message, as git does
        try:  # the interpreter's final flush would fail again: stdout to /dev/null
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        except (OSError, ValueError):
            pass
        return 141
    except OSError as exc:
        print(f"mimoilc: error: {_first_line(exc)}", file=sys.stderr)
        return 2
    except MemoryError:
        print("mimoilc: error: out of memory (the problem is too large for this machine)",
              file=sys.stderr)
        return 2
    except Exception as exc:  # a bug: say so in one line, --debug shows where
        if debug:
            raise
        print(f"mimoilc: internal error: {type(exc).__name__}: {_first_line(exc)} (a bug in "
              "mimoilc; run again with --debug for the traceback and report it)",
              file=sys.stderr)
        return 3
    finally:
        warnings.showwarning = old_show


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__
