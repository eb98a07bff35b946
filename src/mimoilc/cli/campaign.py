"""``mimoilc campaign ...``: learning trial by trial on a machine (or a model, for a dry run).

    mimoilc campaign init DIR --law LAW.npz --trial-length N [--initial FF] [--limit U...]
                          [--guard G] [--json]
    mimoilc campaign next DIR --out FF.csv [--force] [--json]
    mimoilc campaign record DIR --error E.csv [--json]
    mimoilc campaign status DIR [--json]
    mimoilc campaign report DIR --out FIGDIR
    mimoilc campaign export DIR --out FILE.npz|FILE.mat
    mimoilc campaign discard DIR --trial J [--json]
    mimoilc campaign simulate DIR --plant PLANT --trials K [--reference R] [--force] [--json]

Every command is a thin layer over :class:`mimoilc.learning.Campaign`. Errors print one line
and exit 2 with the campaign unchanged.
"""

from __future__ import annotations

import functools
import sqlite3
import sys
from pathlib import Path

import numpy as np

from mimoilc.analysis.noise import noise_from_options
from mimoilc.analysis.trials import IlcProblem
from mimoilc.cli.common import emit
from mimoilc.core.result import jsonable
from mimoilc.core.systems import check_same_ts
from mimoilc.errors import CampaignError, MimoIlcError, ShapeError
from mimoilc.io import load_loop, prepare_output_dir
from mimoilc.learning.campaign import Campaign
from mimoilc.learning.lawfile import file_sha256, law_fields, load_law
from mimoilc.learning.report import export_campaign, plot_last_trial, plot_norms
from mimoilc.learning.signals import SIGNAL_SUFFIXES, read_signal, write_signal

__all__ = ["add_parsers", "smooth_move"]


def smooth_move(n_samples: int, n_channels: int) -> np.ndarray:
    """The default dry-run reference: a unit move on every channel, shape (N, n).

    ``r(x) = 35 x^4 - 84 x^5 + 70 x^6 - 20 x^7`` for ``x = k / (0.6 (N - 1))`` over the first
    60 % of the trial (velocity, acceleration and jerk start and end at zero), then held at 1.

    Parameters
    ----------
    n_samples : int
        Trial length ``N`` [samples].
    n_channels : int
        Number of channels ``n`` (the same move on each).

    Returns
    -------
    ndarray, shape (n_samples, n_channels)

    Examples
    --------
    >>> r = smooth_move(11, 2)
    >>> r.shape, r[[0, 3, 6, 10], 0].round(4).tolist()
    ((11, 2), [0.0, 0.5, 1.0, 1.0])
    """
    k = np.arange(n_samples, dtype=float)
    x = np.clip(k / max(0.6 * (n_samples - 1), 1.0), 0.0, 1.0)
    r = x ** 4 * (35 - 84 * x + 70 * x ** 2 - 20 * x ** 3)
    return np.repeat(r[:, None], n_channels, axis=1)


def _guarded(fn):
    """Turn SQLite failures (a damaged or foreign file) into one-line errors."""
    @functools.wraps(fn)
    def run(args):
        try:
            return fn(args)
        except sqlite3.DatabaseError as exc:
            raise CampaignError(f"{args.dir}: campaign store unusable ({exc})") from None

    return run


def _open(args):

    return Campaign.open(args.dir)


def _labels(c, kind: str) -> dict:
    s = c.settings
    return {"names": s.get(f"{kind}_names") or (), "units": s.get(f"{kind}_units") or ()}


# ----------------------------------------------------------------------------- commands
@_guarded
def cmd_init(args) -> int:

    law = load_law(args.law)
    if args.trial_length < 1:
        raise MimoIlcError("--trial-length must be at least 1 sample")
    initial = None
    if args.initial is not None:
        initial = read_signal(args.initial, args.trial_length, law.n_inputs, kind="f",
                              names=getattr(law, "f_names", ()),
                              units=getattr(law, "f_units", ()))
    prov = {"law_file": str(args.law), "law_file_sha256": file_sha256(args.law)}
    with Campaign.create(args.dir, law, args.trial_length, initial=initial, limits=args.limit,
                         guard=args.guard, provenance=prov) as c:
        s = c.settings
        clipped = c.store.trial(0)["candidate_clipped"]
    out = {"campaign": str(args.dir), "law": str(args.law), **{k: s[k] for k in (
        "law_type", "n_samples", "n_inputs", "n_outputs", "Ts", "guard", "limits",
        "f_names", "e_names")}, "f0": s["f0_source"], "f0_samples_clipped": clipped}
    lines = [f"campaign created in {args.dir}: law {s['law_type']} ({s['n_outputs']} error -> "
             f"{s['n_inputs']} feedforward channel(s)), trials of {s['n_samples']} samples, "
             f"guard {s['guard']:g} x best"
             + (f", limits {s['limits']}" if s["limits"] else ", no actuator limits"),
             f"f_0 = {s['f0_source']}"
             + (f" (clipped to the limits: {clipped} sample(s) per channel)" if any(clipped)
                else "") + f"; next: mimoilc campaign next {args.dir} --out FF.csv"]
    note = _finite_trial_note(law, s["n_samples"], args.law)
    out["finite_trial_note"] = note
    if note:
        lines.append(f"note: {note}")
    emit(jsonable(out), args.json, lines)
    return 0


def _finite_trial_note(law, n: int, path) -> str:
    """What the law file says about trials of ``n`` samples: ``""`` when its design showed
    convergence for exactly ``n`` (the recorded verdict), else how to check it."""
    prov = getattr(law, "provenance", None) or {}
    opts, verdict = prov.get("design_options") or {}, prov.get("verdict") or {}
    if law.law_type != "lti" or not opts:  # norm-optimal: made for its N; frf-inverse: by FFT
        return ""
    if opts.get("trial_length") == n and verdict.get("converges") is True:
        return ""
    done = (f"its design checked trials of {opts['trial_length']} samples"
            if opts.get("trial_length") else "its design checked no finite trial")
    return (f"the law was not shown to converge on trials of {n} samples ({done}): "
            f"check it with mimoilc check PLANT --filter {path} --trial-length {n}")


@_guarded
def cmd_next(args) -> int:

    out_path = Path(args.out)
    if out_path.is_dir():
        raise MimoIlcError(f"{out_path}: is a folder; give a file name, e.g. {out_path / 'ff.csv'}")
    if out_path.suffix.lower() not in SIGNAL_SUFFIXES:  # refuse before anything is handed out
        raise MimoIlcError(f"{out_path}: unsupported signal file type {out_path.suffix!r} "
                           f"(use {', '.join(SIGNAL_SUFFIXES)})")
    if not out_path.parent.is_dir():
        raise MimoIlcError(f"{out_path}: folder {out_path.parent} does not exist")
    with _open(args) as c:
        f = c.next_feedforward(force=args.force)
        st = c.status()
        write_signal(args.out, f, kind="f", **_labels(c, "f"))
    nt = st.next_trial
    clip = next((x["samples_clipped"] for x in st.clipping if x["trial"] == nt["trial"]), None)
    out = {"trial": nt["trial"], "source": nt["source"], "out": str(args.out),
           "samples_clipped": clip or [0] * f.shape[1], "verdict": st.verdict,
           "peak": np.max(np.abs(f), axis=0)}
    lines = [f"trial {nt['trial']}: feedforward ({nt['source']}) written to {args.out}"]
    if clip:
        lines.append(f"clipped to the actuator limits: {clip} sample(s) per channel")
    if nt["source"] and nt["source"].startswith("guard"):
        lines.append(f"the last trial tripped the divergence guard ({st.verdict_reason}); this "
                     "is the best trial's feedforward (next --force hands out the law's)")
    lines.append(f"run the trial, then: mimoilc campaign record {args.dir} --error E.csv")
    emit(jsonable(out), args.json, lines)
    return 0


@_guarded
def cmd_record(args) -> int:

    with _open(args) as c:
        e = read_signal(args.error, c.n_samples, c.n_outputs, kind="e", **_labels(c, "e"))
        st = c.record(e)
    j = st.trials[-1]
    out = {"trial": j, "error_norm": st.error_norm[-1], "rms": st.rms[-1],
           "peak": st.peak[-1], "verdict": st.verdict, "verdict_reason": st.verdict_reason,
           "best_trial": st.best_trial,
           "guard": next((g for g in st.guard_events if g["trial"] == j), None),
           "n_trials": st.n_trials}
    lines = [f"trial {j} recorded: ||e||_2 = {st.error_norm[-1]:.6g}",
             f"verdict: {st.verdict} ({st.verdict_reason})"]
    if out["guard"]:
        lines.append("divergence guard tripped: the next feedforward will be the best trial's "
                     f"({st.best_trial}) unless next --force")
    emit(jsonable(out), args.json, lines)
    return 0


@_guarded
def cmd_status(args) -> int:
    with _open(args) as c:
        st = c.status()
    emit(st.as_dict(), args.json, [st.summary()])
    return 0


@_guarded
def cmd_report(args) -> int:

    with _open(args) as c:
        h = c.history
        s = c.settings
    if h.n_trials == 0:
        raise CampaignError(f"{args.dir}: no trial recorded yet; nothing to report")
    out = prepare_output_dir(args.out, progress=lambda m: print(m, file=sys.stderr))
    a = plot_norms(h, out / "error_norms.png", s["guard"], s)
    b = plot_last_trial(h, out / "last_trial.png", s["Ts"], s)
    emit({"figures": [str(a), str(b)]}, args.json, [f"wrote {a}", f"wrote {b}"])
    return 0


@_guarded
def cmd_export(args) -> int:

    if Path(args.out).is_dir():
        raise MimoIlcError(f"{args.out}: is a folder; give a file name, e.g. "
                           f"{Path(args.out) / 'campaign.mat'}")
    with _open(args) as c:
        h = c.history
        path = export_campaign(args.out, h, c.settings, law_fields(c.law))
    emit({"out": str(path), "n_trials": h.n_trials}, args.json,
         [f"{h.n_trials} trial(s) exported to {path}"])
    return 0


@_guarded
def cmd_discard(args) -> int:
    with _open(args) as c:
        c.discard(args.trial)
        st = c.status()
    out = {"discarded": list(st.discarded), "verdict": st.verdict,
           "best_trial": st.best_trial, "next_trial": st.next_trial}
    emit(jsonable(out), args.json,
         [f"trial {args.trial} discarded (its data are kept); verdict: {st.verdict}"])
    return 0


@_guarded
def cmd_simulate(args) -> int:
    from tqdm import tqdm


    if args.trials < 0:
        raise MimoIlcError("--trials must be >= 0")
    sp, s = load_loop(args.plant)
    with _open(args) as c:
        if sp.shape != (c.n_outputs, c.n_inputs):
            raise ShapeError(f"{args.plant}: the model is {sp.shape[0]} x {sp.shape[1]}, the "
                             f"campaign's law needs {c.n_outputs} x {c.n_inputs} (errors x "
                             "feedforward channels)")
        check_same_ts(sp.Ts, c.settings["Ts"])
        if args.reference is not None:
            r = read_signal(args.reference, c.n_samples, c.n_outputs,
                            kind="r" if s is not None else "e", **_labels(c, "e"))
        else:
            r = smooth_move(c.n_samples, c.n_outputs)
        problem = IlcProblem(sp, r, s)
        e0 = problem.initial_error()
        first = c.status().n_trials
        noise = noise_from_options(args.noise_std, args.disturbance_std, args.disturbance_filter,
                                   sp, s, args.seed)
        trial = [first]

        def machine(f):  # measured error = true error (d_j included) + v_j
            e = problem.error(f, e0)
            if noise is not None:
                v, d = noise.trial(trial[0], c.n_samples, c.n_outputs)
                e = e + d + v
            trial[0] += 1
            return e

        with tqdm(total=args.trials, desc="campaign simulate", unit="trial", file=sys.stderr,
                  leave=False, mininterval=0.5) as bar:
            c.run(machine, args.trials, force=args.force, progress=lambda j: bar.update(1))
        st = c.status()
    new = st.error_norm[first:]
    out = st.as_dict()
    out["simulated_trials"] = args.trials
    lines = [f"simulated {args.trials} trial(s) on {args.plant}"
             + (f": ||e||_2 from {new[0]:.6g} to {new[-1]:.6g}" if new else ""),
             st.summary()]
    emit(out, args.json, lines)
    return 0


# ----------------------------------------------------------------------------- parsers
def add_parsers(sub) -> None:
    """Add ``campaign`` and its sub-commands to the ``mimoilc`` parser.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The sub-parsers of ``mimoilc``.

    Examples
    --------
    >>> import argparse
    >>> parser = argparse.ArgumentParser(prog="mimoilc")
    >>> add_parsers(parser.add_subparsers(dest="command"))
    >>> args = parser.parse_args(["campaign", "status", "run1", "--json"])
    >>> args.campaign_command, str(args.dir), args.json
    ('status', 'run1', True)
    """
    p = sub.add_parser("campaign", help="learn trial by trial on a machine (or a model)",
                       description="Trial-by-trial learning: init, then next / record per trial.")
    csub = p.add_subparsers(dest="campaign_command", required=True)

    def cmd(name, fn, help_):
        q = csub.add_parser(name, help=help_, description=help_)
        q.add_argument("dir", type=Path, metavar="DIR", help="campaign folder")
        q.add_argument("--json", action="store_true", help="print one JSON object")
        q.set_defaults(func=fn)
        return q

    q = cmd("init", cmd_init, "start a campaign with a learning-law file")
    q.add_argument("--law", required=True, type=Path, metavar="LAW.npz",
                   help="learning-law file (design --save)")
    q.add_argument("--trial-length", required=True, type=int, metavar="N",
                   help="samples per trial")
    q.add_argument("--initial", type=Path, metavar="FF",
                   help="f_0 (.csv/.npy/.npz/.mat; default zeros)")
    q.add_argument("--limit", type=float, nargs="+", metavar="U",
                   help="actuator limits |f| <= U, one value or one per feedforward channel")
    q.add_argument("--guard", type=float, default=2.0, metavar="G",
                   help="divergence guard: factor of the best trial's error (default 2)")
    q = cmd("next", cmd_next, "write the feedforward for the next trial")
    q.add_argument("--out", required=True, type=Path, metavar="FF.csv")
    q.add_argument("--force", action="store_true",
                   help="hand out the law's feedforward even after a guard trip")
    q = cmd("record", cmd_record, "record the measured error of the trial handed out")
    q.add_argument("--error", required=True, type=Path, metavar="E.csv")
    cmd("status", cmd_status, "norms, best trial, verdict, guard events, clipping")
    q = cmd("report", cmd_report, "figures: norms over trials, last trial's signals")
    q.add_argument("--out", required=True, type=Path, metavar="FIGDIR")
    q = cmd("export", cmd_export, "every trial's e, f, norms, the law and the settings")
    q.add_argument("--out", required=True, type=Path, metavar="FILE.npz|FILE.mat")
    q = cmd("discard", cmd_discard, "discard a trial (e.g. after a machine fault); data kept")
    q.add_argument("--trial", required=True, type=int, metavar="J")
    q = cmd("simulate", cmd_simulate, "dry run: record trials simulated on a model")
    q.add_argument("--plant", required=True, type=Path, metavar="PLANT",
                   help="a loop file (P and C) or an SP file, as design accepts")
    q.add_argument("--trials", required=True, type=int, metavar="K")
    q.add_argument("--reference", type=Path, metavar="R",
                   help="r for a loop file, the trial-0 error e_0 for an SP file "
                        "(default: a smooth unit move on every channel)")
    q.add_argument("--force", action="store_true", help="learn past guard trips")
    q.add_argument("--noise-std", type=float, nargs="+", default=None, metavar="S",
                   help="white measurement noise v_j on the error, std per channel")
    q.add_argument("--disturbance-std", type=float, nargs="+", default=None, metavar="S",
                   help="trial-varying disturbance d_j of the true error, std per channel "
                        "(of the load with --disturbance-filter S or SP)")
    q.add_argument("--disturbance-filter", choices=["white", "S", "SP"], default="white",
                   help="d_j white, or a white load through S (output) or SP (input)")
    q.add_argument("--seed", type=int, default=0, help="noise seed (trial j uses [seed, j])")
