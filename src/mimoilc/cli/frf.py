"""``mimoilc frf``: measured FRFs end to end (excite, estimate, fit, check).

    mimoilc frf excite --Ts TS --channels Q --period P --periods M [--band F1 F2]
                       [--amplitude A ...] [--kind random|schroeder] [--experiments E]
                       [--detection-every M] [--seed S] --out DIR [--json]
    mimoilc frf estimate --Ts TS --period P [--transient-periods K]
                       --experiment U.csv Y.csv [--experiment ...] [--negate]
                       --out FRF.npz|.mat|.csv [--json]
    mimoilc frf fit FRF --order N | --auto [--max-order N] --out PLANT.npz [--plot FIG.png]
                       [--Ts TS] [--json]
    mimoilc frf check FRF [FRF ...] --filter LAW [--uncertainty K] [--criterion E3|E6|E7|E8]
                       [--q-order N --q-cutoff WC | --q-tune N [--margin M]] [--Ts TS] [--json]

Signals are CSV files (one row per sample, one column per channel, an optional header line).
Errors print ``mimoilc: error: ...`` and exit 2; no output file is written then. ``check`` takes
``--criterion E6`` only for a diagonal (multi-loop) law; beside another criterion it prints E6
per FRF, for a non-diagonal law as informative only (``mimoilc.analysis.e6_scope``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from mimoilc._files import atomic_write_text
from mimoilc._validate import require_stable
from mimoilc.analysis.qtuning import DEFAULT_MARGIN, tune_q
from mimoilc.analysis.robust import MultiResult, robust_criterion, tune_q_worst
from mimoilc.cli._checks import (
    E6_NOT_DIAGONAL,
    FRF_ASSUMPTION,
    e6_report,
    frf_sampling_time,
    require_criterion_applies,
)
from mimoilc.cli.common import emit
from mimoilc.cli.qoptions import build_q, q_json, q_line
from mimoilc.core.filters import ZeroPhaseFilter
from mimoilc.core.frf import FRF
from mimoilc.errors import MimoIlcError
from mimoilc.ident.estimate import estimate_frf
from mimoilc.ident.excitation import multisine
from mimoilc.ident.fit import fit_frf
from mimoilc.ident.frffile import read_signals_csv, write_frf, write_signals_csv
from mimoilc.io import is_frf_file, load_fields, load_frf, load_plant, read_frf, save_fields
from mimoilc.learning.frf_inverse import FrfInverseLaw, design_frf_inverse
from mimoilc.learning.lawfile import load_law, save_law

__all__ = ["add_parsers"]


def _out_dir(path) -> Path:
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise MimoIlcError(f"{p}: exists and is not a folder")
    return p


def cmd_excite(args) -> int:

    ex = multisine(args.Ts, args.channels, args.period, args.periods,
                   band=None if args.band is None else tuple(args.band),
                   amplitude=1.0 if not args.amplitude else args.amplitude, kind=args.kind,
                   n_experiments=args.experiments, detection_every=args.detection_every,
                   seed=args.seed)
    out = _out_dir(args.out)
    out.mkdir(parents=True, exist_ok=True)
    names = [f"u_{c + 1}" for c in range(ex.u.shape[2])]
    files = []
    for e in range(ex.u.shape[0]):
        f = out / f"u_{e + 1}.csv"
        write_signals_csv(f, ex.u[e], names)
        files.append(str(f))
    desc = ex.describe()
    desc["files"] = files
    import json

    atomic_write_text(out / "excitation.json", json.dumps(desc, indent=1))
    emit(desc, args.json,
         [f"{ex.u.shape[0]} experiment(s) of {args.periods} periods x {args.period} samples, "
          f"{ex.u.shape[2]} channel(s), {ex.kind} multisine, {ex.T_kind} signs across "
          f"experiments", f"{ex.lines.size} excited lines from {ex.freq_hz[0]:.6g} to "
          f"{ex.freq_hz[-1]:.6g} Hz (spacing {1 / (ex.period * ex.Ts):.6g} Hz)"
          + (f", {ex.detection_lines.size} left unexcited for detection"
             if ex.detection_lines.size else ""),
          f"written: {', '.join(files)}, {out / 'excitation.json'}"])
    return 0


def cmd_estimate(args) -> int:

    if not args.experiment:
        raise MimoIlcError("give at least one --experiment U.csv Y.csv")
    suf = Path(args.out).suffix.lower()
    if suf not in (".npz", ".mat", ".csv"):
        raise MimoIlcError(f"{args.out}: the FRF file must end in .npz, .mat or .csv")
    exps = [(read_signals_csv(u, "inputs"), read_signals_csv(y, "outputs"))
            for u, y in args.experiment]
    est = estimate_frf(exps, args.period, args.Ts, transient_periods=args.transient_periods,
                       negate=args.negate)
    write_frf(args.out, est.frf, dropped_w=est.dropped_w, dropped_reason=est.dropped_reason)
    s = est.summary()
    s.update({"saved": str(args.out), "Ts": est.frf.Ts,
              "band_hz": [float(est.frf.freq_hz[0]), float(est.frf.freq_hz[-1])],
              "shape": list(est.frf.shape),
              "dropped": [{"w": float(w), "hz": float(w / (2 * np.pi * est.frf.Ts)),
                           "reason": r} for w, r in zip(est.dropped_w, est.dropped_reason)]})
    lines = [f"FRF {est.frf.shape[0]}x{est.frf.shape[1]} on {est.frf.w.size} lines, "
             f"{est.frf.freq_hz[0]:.6g} to {est.frf.freq_hz[-1]:.6g} Hz, from {len(exps)} "
             f"experiment(s) x {est.n_periods_used} periods"
             + (" (negated: -outputs/inputs)" if est.negated else ""),
             "noise RMS per output: " + ", ".join(f"{x:.4g}" for x in est.noise_rms),
             f"largest relative std of an entry: {s['max_relative_std']:.4g}"]
    if est.unexcited_ratio is not None:
        lines.append(f"unexcited lines: output {est.unexcited_ratio:.3g} x the noise level")
    if est.dropped_w.size:
        lines.append(f"dropped {est.dropped_w.size} line(s): "
                     + ", ".join(sorted(set(est.dropped_reason))))
    lines += [f"note: {n}" for n in est.notes]
    lines.append(f"saved to {args.out} (data_std: std of each entry's complex error; assumes "
                 "the input is known exactly)")
    emit(s, args.json, lines)
    return 0


def cmd_fit(args) -> int:

    if (args.order is None) == (not args.auto):
        raise MimoIlcError("give exactly one of --order N or --auto")
    if Path(args.out).suffix.lower() not in (".npz", ".mat"):
        raise MimoIlcError(f"{args.out}: the PLANT file must end in .npz or .mat")
    frf = read_frf(args.frf, args.Ts)
    fit = fit_frf(frf, args.order, max_order=args.max_order)
    m = fit.model
    if args.plot:
        fit.plot(args.plot)
    save_fields(args.out, {"A": m.A, "B": m.B, "C": m.C, "D": m.D, "Ts": np.asarray(m.Ts)})
    s = fit.summary()
    s.update({"saved": str(args.out), "plot": args.plot})
    lines = [f"fit of order {fit.order} ({m.n_states} states, common poles, all stable: "
             f"largest modulus {s['max_pole_modulus']:.6g})",
             f"relative fit error: max {s['max_rel_error']:.4g}, median "
             f"{s['median_rel_error']:.4g}"]
    if fit.rel_std is not None:
        lines.append(f"relative data_std: median {s['median_rel_std']:.4g}; fit within 3 std "
                     f"on {100 * s['fraction_within_3_std']:.1f} % of the lines")
    lines.append(f"saved to {args.out}" + (f", plot {args.plot}" if args.plot else ""))
    emit(s, args.json, lines)
    return 0


def _law_parts(path, frf_grid):
    """``(L_for_criteria, Q)`` of a law file; an frf-inverse law is evaluated on the grid."""
    law = load_law(path)
    if isinstance(law, FrfInverseLaw):
        return (lambda f: FRF(f.w, law.response(f.w), f.Ts)), law.Q
    if not hasattr(law, "L"):
        raise MimoIlcError(f"{path}: a {law.law_type!r} law has no frequency response to check")
    return (lambda f: law.L), getattr(law, "Q", None)


def _vs_one(x: float) -> str:
    """``x`` with 6 significant digits, or more until it is not printed as 1 (unless it is)."""
    for d in range(6, 18):
        txt = f"{x:.{d}g}"
        if float(txt) != 1.0 or x == 1.0:
            return txt
    return txt


def _multi_check(frfs, names, Lof, Q, K, crit, q_tune, as_json, margin=None,
                 model: bool = False) -> int:
    """Robust / worst-case verdicts on a set of FRFs (``frf check`` and ``check F1 F2 ...``).

    E6 is a verdict only for a diagonal ``L`` (as in ``check``): ``--criterion E6`` for another
    is refused before any work, and beside another criterion E6 is printed per FRF, for a
    non-diagonal ``L`` as informative only (JSON ``E6_applies``/``E6_note``). ``model``: the
    one "FRF" is a stable model (checked) on an frf-inverse law's lines.
    """
    Ls = [Lof(f) for f in frfs]
    for n, f, L in zip(names, frfs, Ls):
        if not np.isclose(L.Ts, f.Ts, rtol=1e-9, atol=0.0):
            raise MimoIlcError(f"the law is sampled at Ts = {L.Ts:g} s, {n} at {f.Ts:g} s: a "
                               "law applies only at its own sampling time")
    for L in {id(L): L for L in Ls}.values():  # one filter, or the law on each FRF's grid
        require_criterion_applies(crit, L)
    if q_tune is not None:
        if any(L is not Ls[0] for L in Ls):
            raise MimoIlcError("Q tuning with an frf-inverse law needs FRFs on one grid")
        margin = DEFAULT_MARGIN if margin is None else margin
        if not (np.isfinite(margin) and 0 <= margin < 1):
            raise MimoIlcError(f"--margin must be in [0, 1), got {margin:g}")
        t, multi = tune_q_worst(frfs, Ls[0], q_tune, K=K, criterion=crit, names=names,
                                margin=margin)
        Q = t.filter
    else:
        res = [robust_criterion(f, L, Q, K=K, criterion=crit) for f, L in zip(frfs, Ls)]
        multi = MultiResult(res, names, int(np.argmax([r.verdict.max for r in res])))
    out = multi.as_dict()
    if Q is not None and getattr(Q, "cutoff", None) is not None:
        out.update({"q_cutoff_rad_per_sample": Q.cutoff, "q_cutoff_hz": Q.cutoff_hz,
                    "q_order": Q.order})
    out["scope"] = ("long-trial criterion on the measured lines only; finite trials not "
                    "checked")
    out.update({"stability_checked": True, "evaluated_on": "model on the law's lines"} if model
               else {"stability_checked": False, "assumes": FRF_ASSUMPTION})
    lines = []
    applies = []
    for n, r, f, L, row in zip(names, multi.results, frfs, Ls, out["frfs"]):
        lines.append(f"{n}:")
        lines += ["  " + x for x in r.describe().splitlines()]
        if r.robust is None and K is not None:
            lines.append("  (no data_std in this FRF: nominal verdict only)")
        e6, e6_lines = e6_report(f, L, Q, crit)  # nominal, on the measured lines
        row.update({k: v for k, v in e6.items() if k != "E6_note"})
        lines += ["  " + x for x in e6_lines]
        if e6:
            applies.append(e6["E6_applies"])
    if applies:
        out["E6_applies"] = all(applies)
        if not out["E6_applies"]:
            out["E6_note"] = E6_NOT_DIAGONAL
    v = multi.worst.verdict
    if q_tune is not None:
        lines.append(f"Q tuned to the worst case: Butterworth order {q_tune}, cut-off "
                     f"{Q.cutoff:.6g} rad/sample ({Q.cutoff_hz:.6g} Hz)")
    lines.append(f"worst case: {names[multi.worst_index]} at {v.worst_hz:.4g} Hz, "
                 f"{v.name} {'bound ' if multi.worst.robust is not None else ''}{_vs_one(v.max)}"
                 f" -> {'holds on all' if multi.holds else 'not shown for all'} "
                 "(measured lines only; finite trials not checked)")
    lines.append(f"note: the model is stable (checked); the law's L exists on its {frfs[0].w.size} "
                 "measured lines only, so the model is evaluated there" if model else
                 f"note: {FRF_ASSUMPTION}")
    emit(out, as_json, lines)
    return 0


def cmd_check(args) -> int:

    frfs = [read_frf(p, args.Ts) for p in args.frf]
    Lof, Q = _law_parts(args.filter, frfs[0].w)
    if args.q_tune is not None and args.q_order is not None:
        raise MimoIlcError("give --q-order N --q-cutoff WC or --q-tune N, not both")
    if (args.q_order is None) != (args.q_cutoff is None):
        raise MimoIlcError("give both --q-order N and --q-cutoff WC")
    if args.q_order is not None:
        Q = ZeroPhaseFilter.butterworth(args.q_order, args.q_cutoff, frfs[0].shape[1],
                                        frfs[0].Ts)
    if args.margin is not None and args.q_tune is None:
        raise MimoIlcError("--margin applies to --q-tune N")
    return _multi_check(frfs, [str(p) for p in args.frf], Lof, Q, args.uncertainty,
                        args.criterion.upper(), args.q_tune, args.json, args.margin)


def check_many(args) -> int:
    """``mimoilc check FRF1 FRF2 ... --filter LAW [--uncertainty K]`` (called by cli.design),
    and ``check PLANT_OR_FRF --filter LAW`` of an frf-inverse law: its ``L`` exists on measured
    lines only, so a model is evaluated on the law's lines (the criterion there, as the design's)."""
    law = load_law(args.filter)
    inverse = isinstance(law, FrfInverseLaw)
    frfs, model = [], False
    for p in args.plant:
        fields = load_fields(p)
        if is_frf_file(fields):
            frfs.append(load_frf(p, frf_sampling_time(fields, getattr(args, "ts", None), p)))
        elif inverse and len(args.plant) == 1 and args.uncertainty is None:
            if getattr(args, "ts", None) is not None:
                raise MimoIlcError(f"--ts is for FRF files without a sampling time; {p} holds a "
                                   "model (its Ts field is used)")
            m = load_plant(p)
            require_stable(m, f"{p}: the plant (process sensitivity SP)")
            frfs.append(FRF(law.w, m.freqresp(law.w), m.Ts))
            model = True
        else:
            raise MimoIlcError(f"{p} holds a model: checking several files (or --uncertainty) "
                               "takes measured FRFs; check a model on its own")
    if getattr(args, "trial_length", None) is not None:
        raise MimoIlcError("--trial-length needs a model and an LTI law: finite trials are not "
                           "checked for an frf-inverse law (applied by FFT)" if inverse else
                           "--trial-length needs a model, not measured FRFs")
    Lof, Qlaw = _law_parts(args.filter, frfs[0].w)
    Q = build_q(args, frfs[0].shape[1], frfs[0].Ts, Qlaw)
    crit = (args.criterion or "E3").upper()
    return _multi_check(frfs, [str(p) for p in args.plant], Lof, Q, args.uncertainty, crit,
                        None, args.json, model=model)


def tune_on_frfs(args, L, crit: str, margin: float):
    """``design --q-tune --tune-on FRF ...``: Q tuned to the worst case over measured FRFs.

    Returns ``(QTuning, extra_json_fields)``.
    """
    frfs = [read_frf(p) for p in args.tune_on]
    names = [str(p) for p in args.tune_on]
    t, multi = tune_q_worst(frfs, L, args.q_order[0], K=args.uncertainty, criterion=crit,
                            margin=margin, squared=bool(args.q_squared), names=names)
    v = multi.worst.verdict
    return t, {"tuned_on": names, "tune_uncertainty_K": args.uncertainty,
               "tune_worst_frf": names[multi.worst_index], "tune_worst_max": v.max,
               "tune_worst_hz": v.worst_hz}


def design_frf_inverse_cli(args, g, save, n_trial) -> int:
    """``design FRF --method frf-inverse [Q options | --q-tune N] [--save LAW]``."""
    if not isinstance(g, FRF):
        raise MimoIlcError("--method frf-inverse designs from a measured FRF file, not a model")
    if n_trial is not None or args.preview is not None:
        raise MimoIlcError("--method frf-inverse takes no --preview or --trial-length (it is "
                           "applied by FFT; finite trials are not checked for FRF-only laws)")
    crit = args.criterion.upper()
    K = getattr(args, "uncertainty", None)
    d0 = design_frf_inverse(g, None)
    require_criterion_applies(crit, d0.law.filter_frf())  # E6: a diagonal L only
    if args.q_tune:
        if args.q_order is None or len(args.q_order) != 1 or args.q_cutoff is not None:
            raise MimoIlcError("--q-tune needs one --q-order N and no --q-cutoff")
        Lf = d0.law.filter_frf()
        if getattr(args, "tune_on", None):
            raise MimoIlcError("--tune-on is for model-based laws; an frf-inverse law is tuned "
                               "on its own FRF (with --uncertainty K for the robust bound)")
        if K is not None:
            t, multi = tune_q_worst([g], Lf, args.q_order[0], K=K, criterion=crit,
                                    margin=args.margin, squared=bool(args.q_squared))
        else:
            t = tune_q(g, Lf, args.q_order[0], criterion=crit, margin=args.margin,
                       squared=bool(args.q_squared))
        Q = t.filter
    else:
        Q = build_q(args, g.shape[1], g.Ts)
    d = design_frf_inverse(g, Q)
    r = robust_criterion(g, d.law.filter_frf(), Q, K=K, criterion=crit)
    v = r.verdict
    out = {"method": "frf-inverse", "Ts": g.Ts, "designed_from": "frf", "n_freq": int(g.w.size),
           "band_hz": [float(g.freq_hz[0]), float(g.freq_hz[-1])],
           "noise_gain_max": d.l_gain_max, "noise_gain_worst_hz": d.l_gain_worst_hz,
           "finite_trial_checked": False}
    out.update(q_json(Q))
    out.update(r.as_dict())
    out.update({"criterion_max": v.max, "criterion_holds": v.holds})
    lines = [f"frf-inverse from measured FRF ({g.w.size} lines, {g.freq_hz[0]:.4g} to "
             f"{g.freq_hz[-1]:.4g} Hz; zero outside), applied by FFT; finite trials not checked",
             q_line(Q)] + r.describe().splitlines()
    lines.append(f"feedforward per unit of error/noise: sup sigma_max(Q L) = "
                 f"{d.l_gain_max:.4g} at {d.l_gain_worst_hz:.4g} Hz")
    if not v.holds and not args.allow_nonconvergent:
        raise MimoIlcError(f"{v.name} is not shown to hold (max {v.max:.6g}): nothing written "
                           "(--allow-nonconvergent to keep it anyway)")
    if save is not None:
        save_law(save, d.law)
        out["saved"] = str(save)
        lines.append(f"law saved to {save}")
    emit(out, args.json, lines)
    return 0


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """Add ``frf excite|estimate|fit|check``.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The top-level sub-parsers of ``mimoilc``.

    Examples
    --------
    The full parser (:func:`mimoilc.cli.build_parser`) routes ``frf check`` to this module:

    >>> from mimoilc.cli import build_parser
    >>> args = build_parser().parse_args(["frf", "check", "frf.npz", "--filter", "law.npz"])
    >>> args.command, args.func.__name__, args.func.__module__
    ('frf', 'cmd_check', 'mimoilc.cli.frf')
    """
    p = sub.add_parser("frf", help="measured FRFs: excitation, estimation, fit, robust check")
    fs = p.add_subparsers(dest="frf_command", required=True)

    e = fs.add_parser("excite", help="orthogonal multisine experiments")
    e.add_argument("--Ts", type=float, required=True, help="sampling time [s]")
    e.add_argument("--channels", type=int, required=True, help="inputs q")
    e.add_argument("--period", type=int, required=True, help="period [samples]")
    e.add_argument("--periods", type=int, required=True, help="periods per experiment")
    e.add_argument("--band", type=float, nargs=2, metavar=("F1", "F2"), help="band [Hz]")
    e.add_argument("--amplitude", type=float, nargs="+", help="RMS per channel (1 or q values)")
    e.add_argument("--kind", choices=["random", "schroeder"], default="random")
    e.add_argument("--experiments", type=int, default=None, help="default: q")
    e.add_argument("--detection-every", type=int, default=None, metavar="M",
                   help="leave every M-th line of the band unexcited (nonlinearity check)")
    e.add_argument("--seed", type=int, default=0)
    e.add_argument("--out", required=True, help="output folder")
    e.add_argument("--json", action="store_true")
    e.set_defaults(func=cmd_excite)

    e = fs.add_parser("estimate", help="FRF with data_std from periodic experiments")
    e.add_argument("--Ts", type=float, required=True)
    e.add_argument("--period", type=int, required=True)
    e.add_argument("--transient-periods", type=int, default=1)
    e.add_argument("--experiment", nargs=2, action="append", metavar=("U.csv", "Y.csv"))
    e.add_argument("--negate", action="store_true",
                   help="the outputs are the error e = r - y: estimate SP = -(map to e)")
    e.add_argument("--out", required=True, help="FRF file (.npz, .mat or .csv)")
    e.add_argument("--json", action="store_true")
    e.set_defaults(func=cmd_estimate)

    e = fs.add_parser("fit", help="stable parametric model (common poles) from an FRF")
    e.add_argument("frf")
    e.add_argument("--order", type=int, default=None)
    e.add_argument("--auto", action="store_true", help="choose the order by the fit error")
    e.add_argument("--max-order", type=int, default=40)
    e.add_argument("--Ts", type=float, default=None, help="if the FRF file has none")
    e.add_argument("--out", required=True, help="PLANT file (.npz or .mat)")
    e.add_argument("--plot", default=None, help="figure of the fit error against data_std")
    e.add_argument("--json", action="store_true")
    e.set_defaults(func=cmd_fit)

    e = fs.add_parser("check", help="robust / worst-case convergence on measured FRFs")
    e.add_argument("frf", nargs="+")
    e.add_argument("--filter", required=True, help="law or filter file")
    e.add_argument("--uncertainty", type=float, default=None, metavar="K",
                   help="K standard deviations per entry (FRFs with data_std)")
    e.add_argument("--criterion", default="E3", choices=["E3", "E6", "E7", "E8"])
    e.add_argument("--q-order", type=int, default=None)
    e.add_argument("--q-cutoff", type=float, default=None, help="[rad/sample]")
    e.add_argument("--q-tune", type=int, default=None, metavar="N",
                   help="tune a Butterworth Q of order N to the worst case")
    e.add_argument("--margin", type=float, default=None, metavar="M",
                   help="with --q-tune: keep the worst case below 1 - M (default 1e-3, as "
                        "design --q-tune)")
    e.add_argument("--Ts", type=float, default=None, help="for CSV files without '# Ts'")
    e.add_argument("--json", action="store_true")
    e.set_defaults(func=cmd_check)
