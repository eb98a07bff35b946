"""``mimoilc zeros``, ``mimoilc design`` and ``mimoilc check``: learning laws for a plant file.

Verdicts (JSON fields):

``criterion``, ``criterion_max``, ``criterion_holds``
    The named criterion (E3 by default), evaluated on the model with the maximum verified
    between grid points, or on an FRF's measured frequencies: the long-trial condition.
``finite_trial_checked``
    On a model: ``false`` without ``--trial-length`` (and a ``note:`` line says that the
    criterion is a long-trial condition, which short trials can break), ``true`` with it.
``finite_trial_*`` and ``converges``
    Only with ``--trial-length N``: the trial map for trials of N samples (dense or an
    operator; ``finite_trial_radius_check`` says what the radius rests on, with
    ``finite_trial_radius_error`` for dense eigenvalues); ``converges`` is
    ``finite_trial_converges`` (spectral radius shown < 1; ``null`` when not certified) and is
    absent otherwise.
``stability_checked`` and ``assumes``
    ``true`` on a model (an unstable ``SP`` is refused); ``false`` on an FRF, which cannot show
    stability: ``assumes`` (and a ``note:`` line of the text) says that the verdict holds only
    if the measured loop is stable.

``design`` exits 2 and writes nothing when the criterion fails or the checked finite trial
diverges, unless ``--allow-nonconvergent``. ``design`` and ``check`` of the same law on the same
plant compute the same verdict with the same code.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

from mimoilc import __version__, _validate
from mimoilc.analysis import criteria
from mimoilc.analysis.qtuning import limit_for_finite_trials, tune_q
from mimoilc.cli._checks import (
    NOISE_GAIN_SAMPLES,
    _zero_fields,
    e6_report,
    frf_sampling_time,
    one_value_per_zero,
    require_criterion_applies,
    require_trial_memory,
    verdict,
)
from mimoilc.cli._norm_optimal import add_weight_options, design_norm_optimal_cli
from mimoilc.cli.common import emit, pairs
from mimoilc.cli.frf import check_many, design_frf_inverse_cli, tune_on_frfs
from mimoilc.cli.qoptions import build_q, q_json, q_line, q_order
from mimoilc.core.result import jsonable
from mimoilc.errors import DivergenceError, OptionError
from mimoilc.hinf.qrule import start_note, start_q
from mimoilc.io import is_frf_file, load_fields, load_frf, load_plant
from mimoilc.learning import LtiLaw, load_law, save_law
from mimoilc.learning.lawfile import file_sha256
from mimoilc.methods import design, method_spec

__all__ = ["add_parsers", "design_filter"]

PASSES = ("forward-backward", "backward-forward")


# ----------------------------------------------------------------------------- zeros
def cmd_zeros(args) -> int:
    g = load_plant(args.plant)
    z = g.zeros()
    zu = z[np.abs(z) >= 1.0 - 1e-9]
    out = {"zeros": pairs(z), "unstable_zeros": pairs(zu), "Ts": g.Ts,
           "n_states": g.n_states, "shape": list(g.shape)}
    lines = [f"{g.shape[0]}x{g.shape[1]} system, {g.n_states} states, Ts = {g.Ts:g} s",
             f"transmission zeros ({z.size}):"]
    lines += [f"  {x.real:+.6g} {x.imag:+.6g}j   |z| = {abs(x):.6g}" for x in z]
    lines.append(f"unstable (|z| >= 1): {zu.size}")
    emit(out, args.json, lines)
    return 0


# ----------------------------------------------------------------------------- helpers
def design_filter(g, method: str, preview: int | None, q=None, trial_length: int | None = None):
    """Run a design method through :func:`mimoilc.methods.design`.

    Returns ``(filter, extra_json_fields, notes)``; ``notes`` are one-line remarks for the user
    (for instance that ZPETC-type methods choose their own preview).

    Parameters
    ----------
    g : StateSpaceModel or FRF
        The plant ``SP`` (p x q).
    method : str
        A registered design method.
    preview : int or None
        ``--preview`` [samples].
    q : ZeroPhaseFilter or None
        The robustness filter (H-infinity).
    trial_length : int or None
        ``--trial-length`` [samples]: the running sums' noise gain is quoted for it (else for
        :data:`NOISE_GAIN_SAMPLES` samples).

    Examples
    --------
    A pure delay ``z^-1`` is inverted exactly by a preview of one sample:

    >>> from mimoilc.core.systems import StateSpaceModel
    >>> g = StateSpaceModel([[0.0]], [[1.0]], [[1.0]], [[0.0]], 0.001)
    >>> L, extra, notes = design_filter(g, "mimo-zpetc", None)
    >>> L.preview, L.lbar.D.tolist(), extra["route"]
    (1, [[1.0]], 'state-space')
    """
    spec = method_spec(method)
    notes = []
    if spec.needs_preview and preview is None:
        raise OptionError(f"--method {method} needs --preview P (samples)")
    if preview is not None:
        _validate.preview(preview, "--preview")
    if preview is not None and not spec.uses_preview:
        notes.append(f"--preview {preview} ignored: {method} chooses its preview from the "
                     "plant's delay")
        preview = None
    if q is not None and not hasattr(q, "scalar_response") and method.startswith("hinf"):
        raise OptionError(f"--method {method} takes a scalar Q = q I, not a diagonal Q")
    d = design(g, method, preview=preview, Q=q)
    if method == "multiloop-zpetc":
        extra = {"loop_previews": list(d.loop_previews)}
    elif method == "mimo-zpetc":
        extra = {"route": d.route, "smith_residual": float(d.smith_residual),
                 "uv_coefficient_bits": int(d.uv_coefficient_bits), "notes": list(d.notes)}
        if d.notes and d.notes[-1].endswith("the state-space L was kept"):  # a looser inverse
            notes += [d.notes[-1], d.notes[0]]
    elif method in ("hinf-convex", "hinf"):
        extra = {"gamma": float(d.gamma), "achieved_norm": float(d.achieved_norm)}
        if method == "hinf":
            reg = d.regularisation
            extra["regularisation"] = reg.as_dict() if hasattr(reg, "as_dict") else str(reg)
        else:  # convex: dropped grid points, noise gain and its warnings (FRF designs)
            info = d.info
            extra.update({k: info[k] for k in ("n_dropped", "gain_block", "noise_gain_max",
                                               "noise_gain_worst_w", "l_gain_max",
                                               "l_gain_worst_w", "finite_trial_checked")
                          if k in info})
            notes += list(info.get("warnings", []))
    else:
        extra = {}
    extra.update(_zero_fields(d, trial_length))
    return d.filter, extra, notes


def _trial_length(args):
    if args.trial_length is None:
        return None
    return _validate.integer(args.trial_length, "--trial-length", minimum=2)


def _check_save_path(args, inputs) -> Path | None:
    """Refuse a bad ``--save`` before any work: suffix, folder, the input file itself."""
    if not args.save:
        return None
    save = Path(args.save)
    if save.suffix.lower() not in (".npz", ".mat"):
        raise OptionError(f"--save {save}: law files end in .npz or .mat")
    if save.is_dir():
        raise OptionError(f"--save {save}: is a folder")
    if not save.parent.is_dir():
        raise OptionError(f"--save {save}: folder {save.parent} does not exist")
    for inp in inputs:
        if inp is None:
            continue
        same = (os.path.samefile(save, inp) if save.exists()
                else save.resolve() == Path(inp).resolve())
        if same:
            raise OptionError(f"--save {save} is the input file {inp}: refusing to replace it")
    return save


def _failure(out: dict) -> str | None:
    if not out.get("criterion_holds", True):
        return (f"{out['criterion']} fails (max {_fmt(out['criterion_max'])} at w = "
                f"{out['criterion_worst_w']:.4g} rad/sample)")
    if "finite_trial_converges" in out and out["finite_trial_converges"] is None:
        return (f"convergence of trials of {out['trial_length']} samples is not certified "
                f"(norm >= {_fmt(out['finite_trial_norm'])}, bound "
                f"{out.get('finite_trial_norm_bound')})")
    if "finite_trial_converges" in out and not out["finite_trial_converges"]:
        r = out["finite_trial_spectral_radius"]
        if r is None:  # shown >= 1 by structure (an eigenvalue 1), not computed
            return (f"trials of {out['trial_length']} samples do not converge (spectral radius "
                    f">= 1: {out.get('finite_trial_radius_note') or 'by structure'})")
        return (f"trials of {out['trial_length']} samples "
                f"{'diverge' if r > 1 else 'do not converge'} (spectral radius {_fmt(r)})")
    return None


def _names_option(text, n: int, option: str) -> tuple:
    if not text:
        return ()
    names = tuple(x.strip() for x in text.split(","))
    if len(names) != n or not all(names):
        raise OptionError(f"--{option} needs {n} comma-separated non-empty names, got {text!r}")
    return names


def _fmt(x):
    return criteria.format_criterion(x)


# ----------------------------------------------------------------------------- design
def cmd_design(args) -> int:
    save = _check_save_path(args, [args.plant])
    fields = load_fields(args.plant)
    frf = is_frf_file(fields)
    if frf and args.method not in ("hinf-convex", "frf-inverse"):
        raise OptionError(f"{args.plant} holds an FRF: only --method hinf-convex and "
                          "frf-inverse design from measured data; the other methods need a "
                          "model (mimoilc frf fit makes one)")
    g = load_frf(args.plant, fields) if frf else load_plant(args.plant)
    n_trial = _trial_length(args)
    if args.method == "norm-optimal":  # not LTI: a law for trials of N samples
        return design_norm_optimal_cli(args, g, save, n_trial)
    if args.method == "frf-inverse":  # not LTI: from the FRF alone, applied by FFT
        return design_frf_inverse_cli(args, g, save, n_trial)
    crit = args.criterion.upper()
    margin = _validate.nonnegative(args.margin, "--margin")
    if margin >= 1:
        raise OptionError(f"--margin must be in [0, 1), got {margin:g}")
    if frf and n_trial is not None:
        raise OptionError("with an FRF there is no --trial-length (the lifted trial map needs a "
                          "model)")
    if args.tune_on and not args.q_tune:
        raise OptionError("--tune-on FRF ... needs --q-tune")
    if args.q_tune:
        if args.q_order is None or args.q_cutoff is not None:
            raise OptionError("--q-tune needs --q-order N and no --q-cutoff")
        if len(args.q_order) != 1:
            raise OptionError("--q-tune tunes a scalar Q = q I: give one --q-order")
        q_order(args.q_order[0])
        q_fixed = start_q(g, args.q_order[0], criterion=crit, margin=margin, squared=bool(
            args.q_squared)).filter if args.method == "hinf" else None  # hinf.qrule
    else:
        if (args.q_order is None) != (args.q_cutoff is None):
            raise OptionError("with --q-order give exactly one of --q-cutoff WC or --q-tune")
        if args.q_order is None and (args.q_passes or args.q_squared is not None):
            raise OptionError("--q-passes / --q-squared need --q-order N and --q-cutoff WC "
                              "(or --q-tune)")
        q_fixed = build_q(args, g.shape[1], g.Ts)
    L, extra, notes = design_filter(g, args.method, args.preview, q_fixed, n_trial)
    require_criterion_applies(crit, L)  # before --q-tune works for a criterion that is none
    out = {"method": args.method, "preview": L.preview, "Ts": g.Ts, "stable": L.is_stable(),
           "n_states": L.lbar.n_states}
    if frf:
        out.update({"designed_from": "frf", "n_freq": int(g.w.size)})
        out.update(extra)
    else:
        out["unstable_zeros"] = pairs(g.unstable_zeros())
        out.update(one_value_per_zero(jsonable(extra), g.zeros()))
    stable_text = "stable" if out["stable"] else "UNSTABLE"
    if L.integrators is not None:  # poles at z = 1 (running sums): say what is stable
        out["stable_apart_from_integrators"] = L.tilde.is_stable()
        stable_text = ("stable apart from its running sums"
                       if out["stable_apart_from_integrators"] else "UNSTABLE")
    lines = [f"{args.method}: preview {L.preview} samples, {L.lbar.n_states} states, "
             f"{stable_text}, Ts = {g.Ts:g} s"]
    if L.integrators is not None:
        n_noise = NOISE_GAIN_SAMPLES if n_trial is None else n_trial
        lines.append(
            f"integral action: zeros of SP at z = 1 inverted exactly in channels "
            f"{list(L.integrators.channels)} (L = L~ / (1 - z^-1)); the running sum raises "
            f"white measurement noise by {L.integrators.noise_gain(n_noise):.4g} at the end of a "
            f"{n_noise}-sample trial (sqrt(N) for one running sum"
            + ("" if n_trial is not None else "; --trial-length N quotes it for your trials")
            + ")")
    Q = q_fixed
    if n_trial is not None and not frf:  # before --q-tune runs finite-trial checks too
        require_trial_memory(g, L, Q, n_trial)
    if args.q_tune:
        if args.tune_on:  # worst case over measured FRFs (robust with --uncertainty K)
            t, tuned = tune_on_frfs(args, L, crit, margin)
            out.update(tuned)
        else:
            t = tune_q(g, L, args.q_order[0], criterion=crit, margin=margin,
                       squared=bool(args.q_squared))
        if n_trial is not None:
            out["q_cutoff_criterion_rad_per_sample"] = t.cutoff
            passes = PASSES if args.q_passes is None else (args.q_passes,)
            t = limit_for_finite_trials(g, L, t, n_trial, margin=margin, passes=passes)
            out["q_finite_check"] = t.finite_check  # "dense", "structure" or "bound"
        lines += start_note(q_fixed, crit, out)  # hinf: Q started on the ZPETC inverse
        Q = t.filter if (args.q_passes is None or n_trial is not None) \
            else t.filter.with_passes(args.q_passes)
    out.update(q_json(Q))
    lines.append(q_line(Q))
    v, vlines = verdict(g, L, Q, crit, n_trial)
    out.update(v)
    lines += vlines
    for n in notes:
        print(f"mimoilc: note: {n}", file=sys.stderr)
    fail = _failure(out)
    if fail and not args.allow_nonconvergent:
        raise DivergenceError(f"{fail}: the design does not converge; nothing written "
                              "(--allow-nonconvergent to keep it anyway)")
    if save is not None:
        options = {"method": args.method, "preview": args.preview,
                   "q_order": args.q_order, "q_cutoff": args.q_cutoff, "q_tune": args.q_tune,
                   "q_squared": args.q_squared, "q_passes": args.q_passes, "criterion": crit,
                   "margin": margin, "trial_length": n_trial,
                   "allow_nonconvergent": bool(args.allow_nonconvergent)}
        prov = {"design_options": options, "plant_file": os.path.basename(args.plant),
                "plant_sha256": file_sha256(args.plant), "mimoilc_version": __version__,
                "verdict": {k: out[k] for k in ("criterion", "criterion_max",
                                                "criterion_holds", "converges") if k in out}}
        names = {k: _names_option(getattr(args, k, None), n, k.replace("_", "-"))
                 for k, n in (("f_names", L.shape[0]), ("f_units", L.shape[0]),
                              ("e_names", L.shape[1]), ("e_units", L.shape[1]))}
        save_law(save, LtiLaw(L, Q, args.method, provenance=jsonable(prov), **names))
        out["saved"] = str(save)
        lines.append(f"law saved to {save}")
    emit(out, args.json, lines)
    return 0


# ----------------------------------------------------------------------------- check
def cmd_check(args) -> int:
    """The criterion (and E3/E6) of a saved law on a model or a measured FRF."""
    if len(args.plant) > 1 or args.uncertainty is not None or not isinstance(
            load_law(args.filter), LtiLaw):  # several FRFs / uncertainty box / an frf-inverse law
        return check_many(args)
    args.plant = args.plant[0]
    fields = load_fields(args.plant)
    frf = is_frf_file(fields)
    if frf:
        fields = frf_sampling_time(fields, args.ts, args.plant)
    elif args.ts is not None:
        raise OptionError(f"--ts is for FRF files without a sampling time; {args.plant} holds "
                          "a model (its Ts field is used)")
    target = load_frf(args.plant, fields) if frf else load_plant(args.plant)
    if not frf:
        _validate.require_stable(target, f"{args.plant}: the plant (process sensitivity SP)")
    law = load_law(args.filter)
    L = law.L
    if tuple(L.shape) != (target.shape[1], target.shape[0]):
        raise OptionError(f"{args.filter}: the law's L is {L.shape[0]} x {L.shape[1]} (inputs x "
                          f"errors) but {args.plant} is {target.shape[0]} x {target.shape[1]} "
                          f"(errors x inputs): it needs a {target.shape[1]} x {target.shape[0]} "
                          "L")
    if not np.isclose(L.Ts, target.Ts, rtol=1e-9, atol=0.0):
        raise OptionError(f"{args.filter}: the law is sampled at Ts = {L.Ts:g} s, {args.plant} "
                          f"at {target.Ts:g} s: a law applies only at its own sampling time")
    n_trial = _trial_length(args)
    Q = build_q(args, L.shape[0], L.Ts, law.Q)
    crit = args.criterion
    if crit is None:
        crit = str(law.provenance.get("design_options", {}).get("criterion") or "E3")
    crit = crit.upper()
    out = {"evaluated_on": "frf" if frf else "model", "Ts": L.Ts, "preview": L.preview,
           "method": law.method}
    out.update(q_json(Q))
    lines = [q_line(Q)]
    v, vlines = verdict(target, L, Q, crit, n_trial)
    out.update(v)
    lines += vlines
    r3 = criteria.criterion("E3", target, L, Q)
    out.update({"E3_max": r3.max, "E3_worst_w": r3.worst_w, "E3_worst_hz": r3.worst_hz})
    if crit != "E3":
        lines.append(r3.describe())
    e6, e6_lines = e6_report(target, L, Q, crit)  # informative only for a non-diagonal L
    out.update(e6)
    emit(out, args.json, lines + e6_lines)
    return 0


# ----------------------------------------------------------------------------- parsers
def _add_q_options(p, tune: bool) -> None:
    p.add_argument("--q-order", type=int, nargs="+", default=None, metavar="N",
                   help="Butterworth order of the prototype q_c (one, or one per channel)")
    p.add_argument("--q-cutoff", type=float, nargs="+", default=None, metavar="WC",
                   help="cut-off of q_c [rad/sample] (one, or one per channel)")
    if tune:
        p.add_argument("--q-tune", action="store_true",
                       help="tune the highest admissible cut-off (hinf: first on the MIMO "
                       "ZPETC inverse, H-infinity with that Q, then for its L)")
    p.add_argument("--q-passes", choices=PASSES, default=None,
                   help="order of the two zero-phase passes on a finite trial")
    p.add_argument("--q-squared", action=argparse.BooleanOptionalAction, default=None,
                   help="Q = (q_c~ q_c)^2 instead of q_c~ q_c")


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """Add ``zeros``, ``design`` and ``check`` to the parser.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The sub-parsers of ``mimoilc``.

    Examples
    --------
    The full parser (:func:`mimoilc.cli.build_parser`) routes ``check`` to this module:

    >>> from mimoilc.cli import build_parser
    >>> args = build_parser().parse_args(["check", "sp.npz", "--filter", "law.npz"])
    >>> args.command, args.func.__module__
    ('check', 'mimoilc.cli.design')
    """
    p = sub.add_parser("zeros", help="transmission zeros of a PLANT file")
    p.add_argument("plant")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_zeros)

    p = sub.add_parser("design", help="design a learning law for a PLANT file")
    p.add_argument("plant")
    p.add_argument("--method", required=True, choices=["multiloop-zpetc", "mimo-zpetc",
                                                          "mimo-zmetc", "hinf", "hinf-convex",
                                                          "norm-optimal", "frf-inverse"])
    p.add_argument("--preview", type=int, default=None, help="preview [samples] (hinf)")
    _add_q_options(p, tune=True)
    p.add_argument("--criterion", default="E3", choices=["E3", "E6", "E7", "E8"])
    p.add_argument("--margin", type=float, default=1e-3,
                   help="--q-tune keeps the criterion below 1 - M (default 1e-3)")
    p.add_argument("--trial-length", type=int, default=None, metavar="N",
                   help="also check trials of N samples (lifted operators; the verdict says what "
                        "it rests on); with "
                        "--q-tune, lower the cut-off until they converge")
    p.add_argument("--allow-nonconvergent", action="store_true",
                   help="keep (and save) a design that fails its criterion or diverges on "
                        "the checked trial, exit 0")
    add_weight_options(p)
    p.add_argument("--tune-on", nargs="+", default=None, metavar="FRF",
                   help="with --q-tune: tune Q to the worst case over these measured FRFs")
    p.add_argument("--uncertainty", type=float, default=None, metavar="K",
                   help="with FRFs holding data_std: verdicts over the K-std box")
    p.add_argument("--save", default=None, help="write the law (L and Q) to this .npz/.mat file")
    for k, what in (("f-names", "feedforward channel names"), ("f-units", "feedforward units"),
                    ("e-names", "error channel names"), ("e-units", "error units")):
        p.add_argument(f"--{k}", default=None, metavar="A,B,...",
                       help=f"{what} recorded in the law file (comma-separated)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_design)

    p = sub.add_parser("check", help="convergence of a saved law on a model or FRF")
    p.add_argument("plant", nargs="+", help="PLANT or FRF file; several FRFs (positions, "
                   "machines) give the worst case")
    p.add_argument("--uncertainty", type=float, default=None, metavar="K",
                   help="FRFs with data_std: E3 over the box of K standard deviations per entry")
    p.add_argument("--filter", required=True, metavar="LAW",
                   help="saved law or filter (.npz/.mat); its Q is used unless Q options "
                        "override it")
    _add_q_options(p, tune=False)
    p.add_argument("--criterion", default=None, choices=["E3", "E6", "E7", "E8"],
                   help="the criterion of the verdict (default: the law's, else E3)")
    p.add_argument("--trial-length", type=int, default=None, metavar="N")
    p.add_argument("--ts", type=float, default=None, metavar="SECONDS",
                   help="sampling time [s] of an FRF file that has none (a CSV without a "
                        "'# Ts = ...' line)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_check)
