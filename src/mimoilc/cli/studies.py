"""``mimoilc example7`` and ``mimoilc printer``: the case studies."""

from __future__ import annotations

import argparse
import atexit
import gc
import json
import sys

__all__ = ["add_parsers"]

_FREEZE_AT_EXIT: list = []  # registered once per process


def cmd_example7(args) -> int:
    from mimoilc.core.result import jsonable
    from mimoilc.studies.example7.study import run_example7

    summary = run_example7(out_dir=args.out, n_trials=args.trials,
                           progress=None if args.json else print)
    if args.json:
        print(json.dumps(jsonable(summary), allow_nan=False))
    return 0


def cmd_printer(args) -> int:
    # at exit the interpreter's last cyclic garbage collection walks every object numpy, scipy
    # and the library made (0.12-0.19 s of the command's 0.17-0.24 s exit, measured): frozen at
    # exit, they are skipped. The other exit handlers (temporary folders, multiprocessing) still
    # run, every output file is closed before; Python does not promise to finalize objects that
    # are alive at exit anyway
    if not _FREEZE_AT_EXIT:
        _FREEZE_AT_EXIT.append(atexit.register(gc.freeze))
    # no cyclic garbage collection while the library is imported (0.12-0.14 s of collections
    # measured, scanning objects that live as long as the process), then those objects frozen
    # so that later collections skip them
    gc.disable()
    try:
        # the figure worker starts before the library is imported (only numpy is, here), so
        # that it imports matplotlib while this process imports the library
        from mimoilc.studies._render import FigureRenderer

        renderer = FigureRenderer()
    except BaseException:
        gc.enable()
        raise
    with renderer:
        try:
            from mimoilc.core.result import jsonable
            from mimoilc.studies.printer.study import run_printer_study
        finally:
            gc.freeze()
            gc.enable()

        summary = run_printer_study(out_dir=args.out, n_trials=args.trials,
                                    progress=(lambda s: print(s, file=sys.stderr)) if args.json
                                    else print, renderer=renderer,
                                    norm_optimal=not args.no_norm_optimal)
    if args.json:
        print(json.dumps(jsonable(summary), allow_nan=False))
    return 0


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """Add ``example7`` and ``printer`` to the parser.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The sub-parsers of ``mimoilc``.

    Examples
    --------
    >>> import argparse
    >>> parser = argparse.ArgumentParser(prog="mimoilc")
    >>> add_parsers(parser.add_subparsers(dest="command"))
    >>> args = parser.parse_args(["printer", "--trials", "5"])
    >>> args.command, args.out, args.trials
    ('printer', 'printer_out', 5)
    """
    p = sub.add_parser("example7", help="the source's 2x2 numerical example")
    p.add_argument("--out", default=None, help="folder for figures, data and summary.json")
    p.add_argument("--trials", type=int, default=30)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_example7)

    p = sub.add_parser("printer", help="the industrial printer case study")
    p.add_argument("--out", default="printer_out", help="output folder")
    p.add_argument("--trials", type=int, default=30)
    p.add_argument("--no-norm-optimal", action="store_true",
                   help="only the source's five designs (skip the norm-optimal comparison)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_printer)
