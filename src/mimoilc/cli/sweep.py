"""``mimoilc sweep``: design and certify many plants (a fleet, positions), serially or on Dask.

    mimoilc sweep INPUT... --method M [--preview P] [--q-order N (--q-cutoff WC | --q-tune)]
                  [--criterion E3|E6|E7|E8] [--margin M] [--trial-length N]
                  [--reference R] [--trials K]
                  [--scheduler synchronous|threads|processes|tcp://HOST:PORT] [--workers N]
                  [--robust-law LAW.npz [--nominal PLANT]] --out TABLE.csv|.parquet [--json]
    mimoilc sweep --printer-monte-carlo K [--seed S] [--spread FILE] [--trial-length N]
                  [--scheduler ...] [--workers N] --out DIR [--json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

from mimoilc._files import atomic_write_text
from mimoilc.analysis.e6_scope import require_criterion_applies
from mimoilc.cli.common import emit
from mimoilc.core.result import jsonable
from mimoilc.errors import MimoIlcError, OptionError
from mimoilc.fleet.engine import SCHEDULERS
from mimoilc.fleet.robust import robust_q
from mimoilc.fleet.table import (
    SweepSpec,
    design_input,
    expand_inputs,
    read_reference,
    summarise,
    sweep,
    write_table,
)
from mimoilc.io import is_frf_file, load_fields, load_frf, load_loop
from mimoilc.learning.lawfile import save_law
from mimoilc.learning.lti import LtiLaw
from mimoilc.methods import available_methods, design, method_spec

__all__ = ["add_parsers"]


def _progress(total: int, what: str):
    """A tqdm bar on stderr (or nothing without tqdm); returns ``(update, close)``."""
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover - tqdm is a dependency
        return (lambda k: None), (lambda: None)
    bar = tqdm(total=total, desc=what, unit="input", file=sys.stderr, leave=False,
               disable=total < 2)
    return bar.update, bar.close


def _notice(msg: str) -> None:
    """One line on stderr, on a line of its own even while a progress bar is drawn."""
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover - tqdm is a dependency
        print(f"mimoilc: {msg}", file=sys.stderr)
        return
    tqdm.write(f"mimoilc: {msg}", file=sys.stderr)


def _spec(args) -> SweepSpec:
    if args.method is None:
        raise OptionError("--method is required (one of " + ", ".join(available_methods())
                          + ")")
    return SweepSpec(args.method, preview=args.preview, q_order=args.q_order,
                     q_cutoff=args.q_cutoff, q_tune=args.q_tune, criterion=args.criterion,
                     margin=args.margin, trial_length=args.trial_length,
                     reference=args.reference, n_trials=args.trials)


def _target(path: str):
    fields = load_fields(path)
    return load_frf(path, fields) if is_frf_file(fields) else load_loop(path)[0]


def _require_e6_applies(files: list[str], spec: SweepSpec) -> None:
    """Refuse ``--criterion E6`` before the sweep when the first input that can be designed
    gets a non-diagonal ``L`` (E6 is then a condition of nothing); later inputs are checked
    per row (a non-diagonal one is refused in its row)."""
    if spec.criterion != "E6":
        return
    probe = dataclasses.replace(spec, criterion="E3")
    for f in files:
        try:
            L = design_input(f, probe)[3]
        except (MimoIlcError, OSError):
            continue  # its row will say why
        try:
            require_criterion_applies("E6", L)
        except OptionError as exc:
            raise OptionError(f"{exc} (the L of --method {spec.method} on {f})") from None
        return


def _robust_law(args, files: list[str], rows: list[dict]) -> dict:
    """Tune one Q over every designed input and save the law (L from the nominal input)."""
    if args.q_order is None:
        raise OptionError("--robust-law needs --q-order N (the order of the robust Q)")
    good = [r["input"] for r in rows if not r["error"]]
    if not good:
        raise MimoIlcError("--robust-law: no input could be designed")
    nominal = args.nominal or good[0]
    target = _target(nominal)
    spec = method_spec(args.method)
    L = design(target, args.method, preview=args.preview if spec.uses_preview else None).filter
    members = [(f, _target(f)) for f in good]
    law = robust_q(members, L, args.q_order, criterion=args.criterion, margin=args.margin)
    save_law(args.robust_law, LtiLaw(L, law.Q, method=args.method,
                                     provenance={"robust_over": good, "nominal": nominal,
                                                 "criterion": args.criterion}))
    return {"robust_law": str(args.robust_law), "nominal": nominal,
            "q_order": law.order, "q_cutoff_rad_per_sample": law.cutoff,
            "q_cutoff_hz": float(law.Q.cutoff_hz),
            "limiting_input": None if law.at_search_top else law.limiting,
            "q_cutoff_at_search_top": law.at_search_top,
            "criterion": law.criterion,
            "worst_member_max": max(law.member_max.values())}


def cmd_sweep(args) -> int:
    """Run a sweep (or the printer Monte Carlo) and write the table."""
    if args.printer_monte_carlo is not None:
        return _monte_carlo(args)
    if not args.inputs:
        raise OptionError("give INPUT files, a directory or a glob (or --printer-monte-carlo K)")
    spec = _spec(args)
    out = Path(args.out)
    if out.suffix.lower() not in (".csv", ".parquet"):
        raise OptionError(f"--out must end in .csv or .parquet, got {out.name!r}")
    # refuse before the sweep runs (minutes), not when its table is written
    for what, path in (("--out", out), ("--robust-law", args.robust_law)):
        if path is None:
            continue
        path = Path(path)
        if path.is_dir():
            raise OptionError(f"{what} {path}: is a folder; give a file name")
        if not path.parent.is_dir():
            raise OptionError(f"{what} {path}: folder {path.parent} does not exist")
    if args.robust_law and Path(args.robust_law).suffix.lower() not in (".npz", ".mat"):
        raise OptionError(f"--robust-law must end in .npz or .mat, got "
                          f"{Path(args.robust_law).name!r}")
    files = expand_inputs(args.inputs)
    if not files:
        raise OptionError("no input files found in " + " ".join(args.inputs))
    if spec.reference is not None:
        read_reference(spec.reference)  # unreadable: refused once, not in every row
    _require_e6_applies(files, spec)
    update, close = _progress(len(files), "sweep")
    try:
        rows = sweep(files, spec, scheduler=args.scheduler, workers=args.workers,
                     progress=update, notice=_notice)
    finally:
        close()
    summary = summarise(rows, spec)
    summary["table"] = str(out)
    summary["scheduler"] = args.scheduler
    if not summary["n_designed"]:  # nothing to report on: no table (exit 2)
        first = next(iter(summary["refused"].items()), None)
        raise MimoIlcError(f"no input could be designed ({summary['n_refused']} refused, "
                           f"{summary['n_missing']} missing" + (f"; {first[0]}: {first[1]}"
                                                                if first else "")
                           + "); nothing written")
    if args.robust_law:  # before the table: a refused robust law writes nothing
        summary.update(_robust_law(args, files, rows))
    write_table(rows, out)
    w = summary["worst"]
    lines = [f"{summary['n_inputs']} inputs: {summary['n_designed']} designed, "
             f"{summary['n_refused']} refused, {summary['n_missing']} missing; "
             f"{spec.criterion} holds on {summary['n_criterion_holds']}"]
    if summary["n_finite_trial_checked"]:
        nc = summary["n_finite_trial_not_certified"]
        lines.append(f"finite trial of {spec.trial_length} samples shown to converge on "
                     f"{summary['n_finite_trial_converges']} of "
                     f"{summary['n_finite_trial_checked']} checked"
                     + (f", not certified on {nc} (see finite_trial_radius_check)" if nc
                        else ""))
    if w is not None:
        lines.append(f"worst {spec.criterion}: {w['criterion_max']:.7g} ({w['input']})")
    for k, v in list(summary["refused"].items())[:10]:
        lines.append(f"refused {k}: {v}")
    if "robust_law" in summary:
        lim = summary["limiting_input"]
        lines.append(f"robust law: Q order {summary['q_order']}, cut-off "
                     f"{summary['q_cutoff_hz']:.6g} Hz, "
                     + (f"limited by {lim}" if lim is not None else
                        "limited by no input (the top of the searched range, 0.999 pi)")
                     + f"; {summary['criterion']} at most {summary['worst_member_max']:.7g} on "
                     f"the inputs; saved to {summary['robust_law']}")
    lines.append(f"table written to {out}")
    emit(jsonable(summary), args.json, lines)
    return 0


def _monte_carlo(args) -> int:
    from mimoilc.plots import plot_distribution
    from mimoilc.studies.printer.monte_carlo import load_spread, printer_monte_carlo

    if args.inputs:
        raise OptionError("--printer-monte-carlo draws its own plants: give no INPUT files")
    out = Path(args.out)
    if out.suffix:
        raise OptionError(f"with --printer-monte-carlo, --out is a folder, got {out.name!r}")
    spread = load_spread(args.spread) if args.spread else None
    n = args.printer_monte_carlo
    update, close = _progress(n, "machines")
    try:
        res = printer_monte_carlo(n, args.seed, spread=spread,
                                  trial_length=args.trial_length or 200,
                                  scheduler=args.scheduler, workers=args.workers,
                                  progress=update, notice=_notice)
    finally:
        close()
    out.mkdir(parents=True, exist_ok=True)
    fig = plot_distribution(out / "monte_carlo_spectral_radius.png",
                            {k: v["spectral_radius"] for k, v in res.laws.items()},
                            xlabel=f"spectral radius of the lifted trial map, "
                                   f"N = {res.trial_length}",
                            title=f"{res.n_machines} printers drawn (seed {res.seed})")
    d = jsonable(res.as_dict())
    d["figure"] = str(fig)
    atomic_write_text(out / "monte_carlo.json", json.dumps(d, indent=1))
    lines = [f"{res.n_machines} printers drawn (seed {res.seed}), finite trial of "
             f"{res.trial_length} samples:"]
    for name, v in res.laws.items():
        fr = v["fraction_finite_trial_converges"]
        fe = v["fraction_e3_holds"]
        nc = v.get("n_finite_trial_not_certified", 0)
        lines.append(f"  {name}: Q {v['q_cutoff_hz']:.4g} Hz; finite trial shown to converge "
                     f"on {'-' if fr is None else f'{100 * fr:.1f} %'}"
                     + (f" (not certified on {nc})" if nc else "") + ", E3 holds on "
                     f"{'-' if fe is None else f'{100 * fe:.1f} %'} of "
                     f"{v['n_evaluated']}")
    if res.failures:
        lines.append(f"  not evaluated: {len(res.failures)} machines (see monte_carlo.json)")
    lines.append(f"written to {out}")
    emit(d, args.json, lines)
    return 0


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """Add ``sweep`` to the parser.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The sub-parsers of ``mimoilc``.

    Examples
    --------
    >>> import argparse
    >>> parser = argparse.ArgumentParser(prog="mimoilc")
    >>> add_parsers(parser.add_subparsers(dest="command"))
    >>> args = parser.parse_args(["sweep", "machines/", "--method", "mimo-zpetc", "--q-order",
    ...                           "2", "--q-tune", "--out", "fleet.csv"])
    >>> args.inputs, args.method, args.q_order, args.q_tune, args.scheduler
    (['machines/'], 'mimo-zpetc', 2, True, 'synchronous')
    """
    p = sub.add_parser("sweep", help="design and certify many plants (serially or on Dask)")
    p.add_argument("inputs", nargs="*", metavar="INPUT",
                   help="plant, loop or FRF files, directories or glob patterns")
    p.add_argument("--method", choices=list(available_methods()), default=None)
    p.add_argument("--preview", type=int, default=None, help="preview [samples] (hinf)")
    p.add_argument("--q-order", type=int, default=None, help="Butterworth order of Q")
    p.add_argument("--q-cutoff", type=float, default=None, help="Q cut-off [rad/sample]")
    p.add_argument("--q-tune", action="store_true", help="tune the cut-off on each input")
    p.add_argument("--criterion", default="E3", choices=["E3", "E6", "E7", "E8"])
    p.add_argument("--margin", type=float, default=None,
                   help="tuning margin: criterion < 1 - margin (default: that of tune_q)")
    p.add_argument("--trial-length", type=int, default=None, metavar="N",
                   help="finite-trial check for trials of N samples (models): norm, spectral "
                        "radius, what it rests on, and the verdict where certified")
    p.add_argument("--reference", default=None,
                   help="reference (.npy/.csv, N x p): r for loop files, e_0 for SP files")
    p.add_argument("--trials", type=int, default=10, help="trials simulated with --reference")
    p.add_argument("--scheduler", default="synchronous",
                   help="synchronous (default), threads, processes or tcp://HOST:PORT "
                        f"(choices: {', '.join(SCHEDULERS)}, or an address)")
    p.add_argument("--workers", type=int, default=None,
                   help="workers of the local cluster (default: the number of cores)")
    p.add_argument("--robust-law", default=None, metavar="LAW.npz",
                   help="also tune one Q over all inputs and save that law")
    p.add_argument("--nominal", default=None, metavar="PLANT",
                   help="design L of the robust law on this input (default: the first)")
    p.add_argument("--printer-monte-carlo", type=int, default=None, metavar="K",
                   help="draw K printer surrogates and check the laws on each")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--spread", default=None, metavar="FILE",
                   help="JSON: printer parameter -> relative standard deviation")
    p.add_argument("--out", required=True, help="TABLE.csv|.parquet (or a folder for "
                                                "--printer-monte-carlo)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_sweep)
