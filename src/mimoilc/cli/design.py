"""``mimoilc zeros``, ``mimoilc design`` and ``mimoilc check``: learning filters for a plant file."""

from __future__ import annotations

import argparse

import numpy as np

from mimoilc.cli.common import emit, pairs
from mimoilc.errors import MimoIlcError

__all__ = ["add_parsers", "design_filter"]


# ----------------------------------------------------------------------------- zeros
def cmd_zeros(args) -> int:
    from mimoilc.io import load_plant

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


# ----------------------------------------------------------------------------- design
def design_filter(g, method: str, preview: int | None, q=None):
    """Run a design method through :func:`mimoilc.methods.design`.

    Returns ``(filter, extra_json_fields)``; the CLI's ZPETC-type methods ignore ``--preview``
    as before.
    """
    from mimoilc.methods import design, method_spec

    spec = method_spec(method)
    if spec.needs_preview and preview is None:
        raise MimoIlcError(f"--method {method} needs --preview P (samples)")
    d = design(g, method, preview=preview if spec.uses_preview else None, Q=q)
    if method == "multiloop-zpetc":
        return d.filter, {"loop_previews": list(d.loop_previews)}
    if method == "mimo-zpetc":
        return d.filter, {"smith_residual": float(d.smith_residual),
                          "uv_coefficient_bits": int(d.uv_coefficient_bits)}
    if method == "mimo-zmetc":
        return d.filter, {}
    if method == "hinf-convex":
        return d.filter, {"gamma": float(d.gamma), "achieved_norm": float(d.achieved_norm)}
    if method == "hinf":
        return d.filter, {"gamma": float(d.gamma), "achieved_norm": float(d.achieved_norm),
                          "regularisation": (d.regularisation.as_dict()
                                             if hasattr(d.regularisation, "as_dict")
                                             else str(d.regularisation))}
    return d.filter, {}


def cmd_design(args) -> int:
    from mimoilc.analysis import criteria as analysis
    from mimoilc.analysis.qtuning import limit_for_finite_trials, tune_q
    from mimoilc.core.filters import ZeroPhaseFilter
    from mimoilc.io import is_frf_file, load_fields, load_frf, load_plant, save_filter

    fields = load_fields(args.plant)
    if is_frf_file(fields):
        if args.method != "hinf-convex":
            raise MimoIlcError(f"{args.plant} holds an FRF: only --method hinf-convex designs "
                               "from measured data; the other methods need a model")
        return _design_from_frf(args, load_frf(args.plant, fields))
    g = load_plant(args.plant)
    if args.trial_length is not None and args.trial_length < 2:
        raise MimoIlcError("--trial-length must be at least 2 samples")
    if args.q_order is None and (args.q_cutoff is not None or args.q_tune):
        raise MimoIlcError("--q-cutoff / --q-tune need --q-order N")
    if args.q_order is not None and (args.q_cutoff is None) == (not args.q_tune):
        raise MimoIlcError("with --q-order give exactly one of --q-cutoff WC or --q-tune")
    q_fixed = None
    if args.q_cutoff is not None:
        q_fixed = ZeroPhaseFilter.butterworth(args.q_order, args.q_cutoff, g.n_inputs, g.Ts)
    L, extra = design_filter(g, args.method, args.preview, q_fixed)
    out = {"method": args.method, "preview": L.preview, "Ts": g.Ts, "stable": L.is_stable(),
           "n_states": L.lbar.n_states, "unstable_zeros": pairs(g.unstable_zeros())}
    out.update(extra)
    lines = [f"{args.method}: preview {L.preview} samples, {L.lbar.n_states} states, "
             f"{'stable' if out['stable'] else 'UNSTABLE'}, Ts = {g.Ts:g} s"]
    if args.q_order is not None:
        crit = args.criterion.upper()
        if args.q_tune:
            t = tune_q(g, L, args.q_order, criterion=crit, margin=args.margin)
            if args.trial_length is not None:
                out["q_cutoff_criterion_rad_per_sample"] = t.cutoff
                t = limit_for_finite_trials(g, L, t, args.trial_length, margin=args.margin)
            qf, res = t.filter, t.criterion
        else:
            qf = q_fixed
            fn = {"E3": analysis.e3, "E6": analysis.e6, "E7": analysis.e7, "E8": analysis.e8}
            res = fn[crit](g, L, qf)
        out.update({"q_order": args.q_order, "q_cutoff_rad_per_sample": qf.cutoff,
                    "q_cutoff_hz": qf.cutoff_hz, "criterion": crit,
                    "criterion_max": res.max, "criterion_worst_w": res.worst_w,
                    "converges": res.holds})
        lines.append(f"Q: Butterworth order {args.q_order}, cut-off {qf.cutoff:.6g} rad/sample "
                     f"({qf.cutoff_hz:.6g} Hz)")
        lines.append(res.describe())
    if args.trial_length is not None:
        qf = qf if args.q_order is not None else None
        lc = analysis.lifted_convergence(g, L, qf, args.trial_length)
        out.update({"trial_length": args.trial_length, "q_passes": None if qf is None else
                    qf.passes, "finite_trial_norm": lc.norm,
                    "finite_trial_spectral_radius": lc.spectral_radius,
                    "finite_trial_monotonic": lc.monotonic,
                    "finite_trial_converges": lc.converges})
        lines.append(f"trials of {args.trial_length} samples (lifted, on the plant file's model): "
                     f"||Q_N (I - L_N SP_N)||_2 = {lc.norm:.4g}, spectral radius "
                     f"{lc.spectral_radius:.4g} -> "
                     f"{'converges' if lc.converges else 'DIVERGES'}"
                     f"{', monotonically' if lc.monotonic else ''}")
    if args.save:
        save_filter(args.save, L)
        out["saved"] = str(args.save)
        lines.append(f"filter saved to {args.save}")
    emit(out, args.json, lines)
    return 0


def _design_from_frf(args, frf) -> int:
    """``design FRF --method hinf-convex``: E11 on measured data, E3 verified on the same grid."""
    from mimoilc.analysis import criteria as analysis
    from mimoilc.core.filters import ZeroPhaseFilter
    from mimoilc.io import save_filter

    if args.q_tune or args.trial_length is not None:
        raise MimoIlcError("with an FRF give Q as --q-order N --q-cutoff WC (no --q-tune or "
                           "--trial-length: they need a model)")
    if (args.q_order is None) != (args.q_cutoff is None):
        raise MimoIlcError("give both --q-order N and --q-cutoff WC, or neither (Q = I)")
    q = None
    if args.q_order is not None:
        q = ZeroPhaseFilter.butterworth(args.q_order, args.q_cutoff, frf.shape[1], frf.Ts)
    L, extra = design_filter(frf, args.method, args.preview, q)
    res = analysis.e3(frf, L, q)
    out = {"method": args.method, "preview": L.preview, "Ts": frf.Ts, "stable": L.is_stable(),
           "n_states": L.lbar.n_states, "designed_from": "frf", "n_freq": int(frf.w.size),
           "criterion": "E3", "criterion_max": res.max, "criterion_worst_w": res.worst_w,
           "converges": res.holds}
    if q is not None:
        out.update({"q_order": args.q_order, "q_cutoff_rad_per_sample": q.cutoff,
                    "q_cutoff_hz": q.cutoff_hz})
    out.update(extra)
    lines = [f"{args.method} from measured FRF ({frf.w.size} frequencies): preview "
             f"{L.preview}, {L.lbar.n_states} states", res.describe()]
    if args.save:
        save_filter(args.save, L)
        out["saved"] = str(args.save)
        lines.append(f"filter saved to {args.save}")
    emit(out, args.json, lines)
    return 0


def cmd_check(args) -> int:
    """E3 (and E6 for square systems) of a saved filter on a model or a measured FRF."""
    from mimoilc.analysis import criteria as analysis
    from mimoilc.core.filters import ZeroPhaseFilter
    from mimoilc.io import is_frf_file, load_fields, load_filter, load_frf, load_plant

    fields = load_fields(args.plant)
    target = load_frf(args.plant, fields) if is_frf_file(fields) else load_plant(args.plant)
    L = load_filter(args.filter)
    if (args.q_order is None) != (args.q_cutoff is None):
        raise MimoIlcError("give both --q-order N and --q-cutoff WC, or neither (Q = I)")
    q = None
    if args.q_order is not None:
        q = ZeroPhaseFilter.butterworth(args.q_order, args.q_cutoff, L.shape[0], L.Ts)
    r3 = analysis.e3(target, L, q)
    out = {"evaluated_on": r3.evaluated_on, "Ts": r3.Ts, "preview": L.preview,
           "E3_max": r3.max, "E3_worst_w": r3.worst_w, "E3_worst_hz": r3.worst_hz,
           "converges": r3.holds}
    lines = [r3.describe()]
    p, qq = target.shape
    if p == qq:
        r6 = analysis.e6(target, L, q)
        out.update({"E6_max": r6.max, "E6_worst_w": r6.worst_w})
        lines.append(r6.describe())
    if args.trial_length is not None:
        if r3.evaluated_on == "frf":
            raise MimoIlcError("--trial-length needs a model (the lifted operators), not an FRF")
        lc = analysis.lifted_convergence(target, L, q, args.trial_length)
        out.update({"trial_length": args.trial_length, "finite_trial_norm": lc.norm,
                    "finite_trial_spectral_radius": lc.spectral_radius})
        lines.append(f"trials of {args.trial_length} samples: spectral radius "
                     f"{lc.spectral_radius:.4g}, norm {lc.norm:.4g}")
    emit(out, args.json, lines)
    return 0


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """Add ``zeros``, ``design`` and ``check`` to the parser."""
    p = sub.add_parser("zeros", help="transmission zeros of a PLANT file")
    p.add_argument("plant")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_zeros)

    p = sub.add_parser("design", help="design a learning filter for a PLANT file")
    p.add_argument("plant")
    p.add_argument("--method", required=True, choices=["multiloop-zpetc", "mimo-zpetc",
                                                          "mimo-zmetc", "hinf", "hinf-convex"])
    p.add_argument("--preview", type=int, default=None, help="preview [samples] (hinf)")
    p.add_argument("--q-order", type=int, default=None, help="Butterworth order of Q")
    p.add_argument("--q-cutoff", type=float, default=None, help="Q cut-off [rad/sample]")
    p.add_argument("--q-tune", action="store_true", help="tune the highest admissible cut-off")
    p.add_argument("--criterion", default="E3", choices=["E3", "E6", "E7", "E8"])
    p.add_argument("--margin", type=float, default=0.0)
    p.add_argument("--trial-length", type=int, default=None, metavar="N",
                   help="also check trials of N samples exactly (lifted operators); with "
                        "--q-tune, lower the cut-off until they converge")
    p.add_argument("--save", default=None, help="write the filter to this .npz/.mat file")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_design)

    p = sub.add_parser("check", help="convergence (E3, E6) of a saved filter on a model or FRF")
    p.add_argument("plant", help="PLANT or FRF file")
    p.add_argument("--filter", required=True, help="saved filter (.npz/.mat)")
    p.add_argument("--q-order", type=int, default=None)
    p.add_argument("--q-cutoff", type=float, default=None, help="Q cut-off [rad/sample]")
    p.add_argument("--trial-length", type=int, default=None, metavar="N")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_check)
