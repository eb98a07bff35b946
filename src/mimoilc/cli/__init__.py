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
line ``mimoilc: error: ...`` on stderr and exit with status 2; no output file is written.
"""

from __future__ import annotations

import argparse
import sys

from mimoilc.cli import campaign as _campaign
from mimoilc.cli import design as _design
from mimoilc.cli import frf as _frf
from mimoilc.cli import studies as _studies
from mimoilc.cli import sweep as _sweep
from mimoilc.errors import MimoIlcError

__all__ = ["main", "build_parser", "COMMAND_MODULES"]

#: The command modules, in the order their commands appear in ``mimoilc --help``.
COMMAND_MODULES = [_design, _studies, _sweep, _campaign, _frf]


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (exposed for documentation and tests)."""
    ap = argparse.ArgumentParser(prog="mimoilc",
                                 description="Multivariable iterative learning control design")
    sub = ap.add_subparsers(dest="command", required=True)
    for module in COMMAND_MODULES:
        module.add_parsers(sub)
    return ap


def main(argv=None) -> int:
    """Entry point of the ``mimoilc`` console script."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except MimoIlcError as exc:
        print(f"mimoilc: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"mimoilc: error: {exc}", file=sys.stderr)
        return 2
