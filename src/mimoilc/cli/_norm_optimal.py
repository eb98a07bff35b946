"""The non-LTI path of ``mimoilc design --method norm-optimal`` (helper of :mod:`mimoilc.cli.design`).

The law is the norm-optimal update for the design model and the trial length; the JSON reports
the weights per channel and the predicted per-trial contraction on the design model (see
:mod:`mimoilc.learning.norm_optimal_design`).
"""

from __future__ import annotations

import os
import sys

from mimoilc.analysis.criteria import format_criterion
from mimoilc.cli.common import emit
from mimoilc.core.result import jsonable
from mimoilc.errors import OptionError
from mimoilc.learning.lawfile import file_sha256, save_law
from mimoilc.learning.norm_optimal import NormOptimalLaw
from mimoilc.learning.norm_optimal_design import design_norm_optimal

__all__ = ["add_weight_options", "design_norm_optimal_cli"]


def add_weight_options(p) -> None:
    """``--weight-error``, ``--weight-change`` and ``--weight-input`` (one value or one per channel).

    Parameters
    ----------
    p : argparse.ArgumentParser
        The ``design`` sub-parser.

    Examples
    --------
    >>> import argparse
    >>> p = argparse.ArgumentParser()
    >>> add_weight_options(p)
    >>> p.parse_args(["--weight-error", "1", "2", "--weight-change", "0.5"]).weight_error
    [1.0, 2.0]
    """
    p.add_argument("--weight-error", type=float, nargs="+", default=None, metavar="W",
                   help="norm-optimal: We per error channel (default 1)")
    p.add_argument("--weight-change", type=float, nargs="+", default=None, metavar="W",
                   help="norm-optimal: Wd per input channel (default 0.1 x ||We^1/2 SP_j||^2_inf)")
    p.add_argument("--weight-input", type=float, nargs="+", default=None, metavar="W",
                   help="norm-optimal: Wf per input channel (default 0)")


def _one_or_list(x):
    return None if x is None else (x[0] if len(x) == 1 else list(x))


def _below_one(c: float, gap: float | None) -> str:
    """A contraction factor with the digits that matter; within 1e-6 of 1 as ``1 - gap``
    (``gap`` computed without cancellation), so that ``1 - 1.8e-35`` does not print as 1."""
    if gap is not None and 0 < gap < 1e-6:
        return f"1 - {gap:.2g}"
    return format_criterion(c)


def design_norm_optimal_cli(args, g, save, n_trial) -> int:
    """Design, report and (with ``--save``) write the norm-optimal law.

    Parameters
    ----------
    args : argparse.Namespace
        The ``design`` options.
    g : StateSpaceModel
        The plant file's ``SP``.
    save : Path or None
        Checked ``--save`` path.
    n_trial : int or None
        ``--trial-length``.

    Returns
    -------
    int
        Exit code 0 (errors raise a typed error that the CLI turns into exit 2).

    Examples
    --------
    On a static unit gain the default ``Wd = 0.1`` gives the contraction ``0.1 / 1.1 = 1 / 11``:

    >>> import contextlib, io, json
    >>> from mimoilc.cli import build_parser
    >>> from mimoilc.core.systems import StateSpaceModel
    >>> args = build_parser().parse_args(["design", "sp.npz", "--method", "norm-optimal",
    ...                                   "--trial-length", "4", "--json"])
    >>> g = StateSpaceModel([[0.0]], [[0.0]], [[0.0]], [[1.0]], 0.001)
    >>> out = io.StringIO()
    >>> with contextlib.redirect_stdout(out):
    ...     code = design_norm_optimal_cli(args, g, None, 4)
    >>> code, round(json.loads(out.getvalue())["contraction_slowest"] * 11, 12)
    (0, 1.0)
    """
    from mimoilc import __version__

    if n_trial is None:
        raise OptionError("--method norm-optimal needs --trial-length N (the law is made for "
                          "trials of N samples)")
    given = [o for o, v in (("--preview", args.preview), ("--q-order", args.q_order),
                            ("--q-cutoff", args.q_cutoff), ("--q-passes", args.q_passes),
                            ("--q-squared", args.q_squared)) if v is not None]
    if args.q_tune:
        given.append("--q-tune")
    if given:
        raise OptionError(f"--method norm-optimal takes no {', '.join(given)} (its weights set "
                          "speed and robustness)")
    d = design_norm_optimal(g, n_trial, _one_or_list(args.weight_error),
                            _one_or_list(args.weight_change), _one_or_list(args.weight_input))
    out = {"method": "norm-optimal", "Ts": g.Ts, "trial_length": n_trial,
           "weight_error": d.weight_error, "weight_change": d.weight_change,
           "weight_input": d.weight_input, "change_weight_basis": d.change_weight_basis,
           "contraction_slowest": d.contraction_slowest,
           "contraction_slowest_gap": d.contraction_slowest_gap,
           "contraction_slowest_hz": d.contraction_slowest_hz,
           "contraction_fastest": d.contraction_fastest,
           "contraction_fastest_hz": d.contraction_fastest_hz,
           "contraction_lifted": d.contraction_lifted}
    lines = [f"norm-optimal: trials of {n_trial} samples, Ts = {g.Ts:g} s",
             f"weights: We {d.weight_error.tolist()}, Wd {d.weight_change.tolist()}, "
             f"Wf {d.weight_input.tolist()}",
             f"predicted per-trial contraction on the design model (long trials): "
             f"{format_criterion(d.contraction_fastest)} at {d.contraction_fastest_hz:.4g} Hz "
             f"to {_below_one(d.contraction_slowest, d.contraction_slowest_gap)} at "
             f"{d.contraction_slowest_hz:.4g} Hz"]
    if d.contraction_lifted is not None:
        nq = n_trial * g.n_inputs
        lines.append(f"per-trial contraction of ||f_j - f_inf||_Wd for N = {n_trial} on the "
                     f"design model: {format_criterion(d.contraction_lifted)} (largest eigenvalue below 1 of "
                     f"the symmetric {nq} x {nq} matrix Wd^1/2 M^-1 Wd^1/2 of the lifted model, "
                     "in floating point)")
    for n in d.notes:
        print(f"mimoilc: note: {n}", file=sys.stderr)
    if save is not None:
        prov = {"design_options": {"method": "norm-optimal", "trial_length": n_trial,
                                   "weight_error": args.weight_error,
                                   "weight_change": args.weight_change,
                                   "weight_input": args.weight_input},
                "plant_file": os.path.basename(args.plant),
                "plant_sha256": file_sha256(args.plant), "mimoilc_version": __version__}
        law = NormOptimalLaw(g, n_trial, d.weight_error, d.weight_change, d.weight_input,
                             provenance=jsonable(prov))
        save_law(save, law)
        out["saved"] = str(save)
        lines.append(f"law saved to {save}")
    emit(jsonable(out), args.json, lines)
    return 0
