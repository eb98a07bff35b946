"""The industrial printer case study end to end (THEORY section 6; the source's Figures 6-11).

Pipeline: surrogate true plant ``P`` and design model ``P^`` (:mod:`mimoilc.printer_model`), a
simulated FRF measurement of ``P``, diagonal lead feedback (:mod:`mimoilc.feedback`), the
references (:mod:`mimoilc.reference`), the five designs of the source's table, and trials on the
*true* loop from ``f = 0``.

How each ``Q`` is derived (the source's rule, re-applied rather than copied): for each
Butterworth order ``1..4`` the highest cut-off for which the design's criterion holds against
the **measured FRF** of the true plant; among the orders whose cut-off is within
``ORDER_TIE`` (5 %) of the best, the lowest order. The criteria are E6 on the design model for
the multi-loop design ignoring interaction (``Q = I``, which ZPETC meets trivially), E8 for the
robust multi-loop design, and E3 for the MIMO designs. For the H-infinity design the learning
filter depends on ``Q``; its ``Q`` is first bounded by the model error (E3 with the exact
inverse ``L = SP^^-1`` on the unit circle, the best any ``L`` can do against that error), then
the H-infinity filter is synthesised for it and the cut-off lowered in 5 % steps until E3 holds
against the FRF with the synthesised filter.

Every design also gets the exact finite-trial verdict: the spectral radius of the lifted trial map
``Q_N (I - L_N SP_N)`` on the design model for ``N = FINITE_N`` (THEORY section 1).
"""

from __future__ import annotations

import csv
import json
import time

import numpy as np

from mimoilc.analysis import criteria as analysis
from mimoilc.analysis.qtuning import tune_q
from mimoilc.analysis.trials import IlcProblem, run_trials
from mimoilc.core.closedloop import closed_loop
from mimoilc.core.filters import PreviewFilter, ZeroPhaseFilter
from mimoilc.core.frf import FRF
from mimoilc.errors import DesignError
from mimoilc.inversion.zpetc import design_multiloop_zpetc

__all__ = ["PUBLISHED", "PrinterSetup", "printer_setup", "select_q", "run_printer_study"]

#: The source's table (THEORY section 6): Butterworth order, cut-off [Hz], preview.
PUBLISHED = {
    "multiloop_ignoring": {"q_order": None, "q_cutoff_hz": None, "preview": "per loop"},
    "multiloop_robust": {"q_order": 1, "q_cutoff_hz": 35.0, "preview": "per loop"},
    "mimo_zpetc": {"q_order": 4, "q_cutoff_hz": 23.5, "preview": 3},
    "mimo_hinf": {"q_order": 3, "q_cutoff_hz": 28.0, "preview": 3},
    "mimo_hinf_comp": {"q_order": 4, "q_cutoff_hz": 23.5, "preview": 3},
}
ORDER_TIE = 0.05
HINF_PREVIEW = 3
#: Level scan of the H-infinity synthesis in the study (see :func:`mimoilc.hinf.design_hinf`).
HINF_OPTIONS = {"n_scan": 4, "n_refine": 1}
HINF_MAX_STEPS = 6
#: Trial length of the lifted (finite-trial) check of each design on the design model.
FINITE_N = 200
TRIAL_SHOWN = 12


class PrinterSetup:
    """Everything the designs need: true and model loops, FRF, reference, grid."""

    def __init__(self, n_samples: int = 2001):
        from mimoilc.studies.printer.feedback import printer_feedback
        from mimoilc.studies.printer.model import (
            measured_frf,
            perturbed_parameters,
            printer_parameters,
            printer_plant,
        )
        from mimoilc.studies.printer.reference import printer_reference

        self.params_true = printer_parameters()
        self.params_model = perturbed_parameters()
        self.P = printer_plant(self.params_true)
        self.P_model = printer_plant(self.params_model)
        self.Ts = self.P.Ts
        self.C = printer_feedback(self.P)  # tuned on the machine, as in practice
        self.loop = closed_loop(self.P, self.C)
        self.loop_model = closed_loop(self.P_model, self.C)
        self.frf_P = measured_frf(self.params_true)
        # measured SP from the measured P and the known controller, on the FRF grid
        w = self.frf_P.w
        Pm = self.frf_P.data
        Cm = self.C.freqresp(w)
        self.frf_SP = FRF(w, np.linalg.solve(np.eye(Pm.shape[1]) + Pm @ Cm, Pm), self.Ts)
        self.reference = printer_reference(self.Ts, n_samples)
        self.problem = IlcProblem.from_loop(self.loop, self.reference)
        self.w = w

    @property
    def sp_model(self):
        return self.loop_model.SP


def printer_setup(n_samples: int = 2001) -> PrinterSetup:
    """Build the surrogate, feedback, FRF and reference of the study."""
    return PrinterSetup(n_samples)


def select_q(sp, L, *, criterion: str, orders=(1, 2, 3, 4), squared: bool = False,
             margin: float = 0.0):
    """The source's rule: highest cut-off per order; lowest order within ``ORDER_TIE`` of the best.

    Returns the :class:`~mimoilc.qtuning.QTuning` of the chosen order and the per-order table.
    """
    table = {}
    for n in orders:
        try:
            table[n] = tune_q(sp, L, n, criterion=criterion, squared=squared, margin=margin)
        except DesignError:
            continue
    if not table:
        raise DesignError(f"no Butterworth Q of order {orders} satisfies {criterion}")
    best = max(t.cutoff for t in table.values())
    chosen = min(n for n, t in table.items() if t.cutoff >= (1 - ORDER_TIE) * best)
    return table[chosen], {n: t.cutoff_hz for n, t in table.items()}


def _hinf_with_q_rule(setup: PrinterSetup, progress) -> tuple:
    """H-infinity design whose Q is bounded by the model error, then verified on the FRF."""
    from mimoilc.hinf.design import design_hinf

    sp_hat = setup.sp_model
    w = setup.w
    # exact inverse of SP^ on the unit circle (L-infinity, non-causal) as an FRF
    inv = FRF(w, np.linalg.inv(sp_hat.freqresp(w)), setup.Ts)
    t0, per_order = select_q(setup.frf_SP, inv, criterion="E3")
    order = t0.order

    def attempt(wc):
        q = ZeroPhaseFilter.butterworth(order, wc, 2, setup.Ts)
        d = design_hinf(sp_hat, HINF_PREVIEW, q, **HINF_OPTIONS)
        return q, d, analysis.e3(setup.frf_SP, d.filter, q)

    # the model-error bound is necessary, not sufficient: lower the cut-off in 5 % steps until
    # E3 holds on the FRF with the synthesised filter (each step is one synthesis)
    wc = t0.cutoff
    for _ in range(HINF_MAX_STEPS):
        q, design, crit = attempt(wc)
        if crit.holds:
            break
        wc *= 0.95
    else:
        raise DesignError(f"H-infinity design does not converge on the FRF after "
                          f"{HINF_MAX_STEPS} cut-off reductions ({crit.describe()})")
    progress(f"  H-inf Q rule: model-error bound per order {_fmt_orders(per_order)}; "
             f"order {order}, {q.cutoff_hz:.1f} Hz after verification")
    return q, design, crit, per_order


def _fmt_orders(d):
    return ", ".join(f"{n}: {hz:.1f} Hz" for n, hz in d.items())


def _entry(sp_model, name, L: PreviewFilter, Q, crit, hist, extra=None):
    norms = [float(x) for x in hist.error_norm]
    diverged_at = hist.first_trial_above(1.0)
    ent = {
        "q_order": None if Q is None else Q.order,
        "q_cutoff_hz": None if Q is None else float(Q.cutoff_hz),
        "preview": int(L.preview),
        "criterion": crit.name,
        "criterion_evaluated_on": crit.evaluated_on,
        "criterion_max": crit.max,
        "criterion_worst_hz": crit.worst_hz,
        "converges": bool(crit.holds),
        "error_norm": norms,
        "asymptotic_error_norm": None if diverged_at is not None else norms[-1],
        # first trial with an error larger than without learning (or the run's stop)
        "diverged_at_trial": diverged_at,
        "max_error_growth": float(max(norms) / norms[0]),
        "published": PUBLISHED[name],
    }
    if sp_model is not None:  # exact finite-trial verdict (lifted map) on the design model
        lc = analysis.lifted_convergence(sp_model, L, Q, FINITE_N)
        ent["finite_trial_n"] = FINITE_N
        ent["finite_trial_spectral_radius_design_model"] = lc.spectral_radius
    if extra:
        ent.update(extra)
    return ent


def run_printer_study(out_dir="printer_out", n_trials: int = 30, n_samples: int = 2001,
                      progress=print, figures: bool = True) -> dict:
    """Run the five designs on the surrogate printer; write figures, CSV and ``summary.json``.

    Parameters
    ----------
    out_dir : path or None
        Output folder (created; an existing one is reused with a note). ``None`` writes nothing.
    n_trials : int
        Trials after trial 0 (at least 20 for the study's figures).
    n_samples : int
        Samples per trial (2001 in the source).
    progress : callable or None
        Receives one line per step.

    Returns
    -------
    dict
        The summary (also ``summary.json``).
    """
    say = progress or (lambda s: None)
    t_start = time.perf_counter()
    su = printer_setup(n_samples)
    sp_hat = su.sp_model
    zu = sp_hat.unstable_zeros()
    say(f"printer surrogate: P {su.P.n_states} states, Ts = {su.Ts:g} s, N = {n_samples}; "
        f"SP^ unstable zeros {np.round(zu, 4)}")
    designs = {}
    hists = {}
    filters = {}
    w = su.w

    # 1. multi-loop, ignoring interaction: Q = I, E6 on the design model
    ml = design_multiloop_zpetc(sp_hat)
    c6 = analysis.e6(sp_hat, ml.filter, None, w)
    c3 = analysis.e3(su.frf_SP, ml.filter, None)
    h = run_trials(su.problem, ml.filter, None, n_trials)
    designs["multiloop_ignoring"] = _entry(sp_hat, "multiloop_ignoring", ml.filter, None, c3, h, {
        "E6_design_model_max": c6.max, "loop_previews": list(ml.loop_previews)})
    hists["multiloop_ignoring"], filters["multiloop_ignoring"] = h, (ml.filter, None)
    say(f"multiloop_ignoring: {c6.describe()}; {c3.describe()}; {h.message}")

    # 2. multi-loop, robust: E8 on the FRF
    t8, per8 = select_q(su.frf_SP, ml.filter, criterion="E8")
    c8 = analysis.e3(su.frf_SP, ml.filter, t8.filter)
    h8 = run_trials(su.problem, ml.filter, t8.filter, n_trials)
    designs["multiloop_robust"] = _entry(sp_hat, "multiloop_robust", ml.filter, t8.filter, c8, h8, {
        "cutoff_hz_per_order": per8, "loop_previews": list(ml.loop_previews)})
    hists["multiloop_robust"], filters["multiloop_robust"] = h8, (ml.filter, t8.filter)
    say(f"multiloop_robust: order {t8.order}, {t8.cutoff_hz:.1f} Hz (published 1st order, 35 Hz)"
        f"; {c8.describe()}; {h8.message}")

    # 3. MIMO ZPETC (E10): E3 on the FRF
    from mimoilc.inversion.mimo_zpetc import design_mimo_zpetc

    mz = design_mimo_zpetc(sp_hat)
    tz, perz = select_q(su.frf_SP, mz.filter, criterion="E3")
    cz = analysis.e3(su.frf_SP, mz.filter, tz.filter)
    hz = run_trials(su.problem, mz.filter, tz.filter, n_trials)
    designs["mimo_zpetc"] = _entry(sp_hat, "mimo_zpetc", mz.filter, tz.filter, cz, hz, {
        "cutoff_hz_per_order": perz, "smith_residual": float(mz.smith_residual)})
    hists["mimo_zpetc"], filters["mimo_zpetc"] = hz, (mz.filter, tz.filter)
    say(f"mimo_zpetc: preview {mz.filter.preview}, order {tz.order}, {tz.cutoff_hz:.1f} Hz "
        f"(published 4th order, 23.5 Hz); {cz.describe()}; {hz.message}")

    # 4. MIMO H-infinity, performance
    from mimoilc.hinf.design import design_hinf

    qh, dh, ch, perh = _hinf_with_q_rule(su, say)
    hh = run_trials(su.problem, dh.filter, qh, n_trials)
    designs["mimo_hinf"] = _entry(sp_hat, "mimo_hinf", dh.filter, qh, ch, hh, {
        "gamma": float(dh.gamma), "achieved_norm": float(dh.achieved_norm),
        "model_error_cutoff_hz_per_order": perh})
    hists["mimo_hinf"], filters["mimo_hinf"] = hh, (dh.filter, qh)
    say(f"mimo_hinf: order {qh.order}, {qh.cutoff_hz:.1f} Hz (published 3rd order, 28 Hz); "
        f"gamma {dh.gamma:.4g}; {ch.describe()}; {hh.message}")

    # 5. MIMO H-infinity with the ZPETC design's Q
    qc = tz.filter
    dc = design_hinf(sp_hat, HINF_PREVIEW, qc, **HINF_OPTIONS)
    cc = analysis.e3(su.frf_SP, dc.filter, qc)
    hc = run_trials(su.problem, dc.filter, qc, n_trials)
    designs["mimo_hinf_comp"] = _entry(sp_hat, "mimo_hinf_comp", dc.filter, qc, cc, hc, {
        "gamma": float(dc.gamma), "achieved_norm": float(dc.achieved_norm)})
    hists["mimo_hinf_comp"], filters["mimo_hinf_comp"] = hc, (dc.filter, qc)
    say(f"mimo_hinf_comp: same Q as mimo_zpetc; gamma {dc.gamma:.4g}; {cc.describe()}; "
        f"{hc.message}")

    a_z = designs["mimo_zpetc"]["asymptotic_error_norm"]
    a_c = designs["mimo_hinf_comp"]["asymptotic_error_norm"]
    a_r = designs["multiloop_robust"]["asymptotic_error_norm"]
    comparison = {
        "hinf_vs_zpetc_same_q_reduction_percent":
            None if (a_z is None or a_c is None) else 100.0 * (1 - a_c / a_z),
        "published_hinf_vs_zpetc_reduction_percent": 12.0,
        "mimo_zpetc_beats_multiloop_robust": None if (a_z is None or a_r is None) else a_z < a_r,
        "mimo_hinf_beats_multiloop_robust":
            None if (designs["mimo_hinf"]["asymptotic_error_norm"] is None or a_r is None)
            else designs["mimo_hinf"]["asymptotic_error_norm"] < a_r,
    }
    summary = {
        "Ts": su.Ts,
        "N": n_samples,
        "n_trials": n_trials,
        "plant_states": su.P.n_states,
        "sp_model_unstable_zeros": [[float(z.real), float(z.imag)] for z in zu],
        "designs": designs,
        "comparison": comparison,
        "criteria_evaluated_on": "measured FRF of the true plant (multi-loop E6: design model)",
        "asymptotic_error_norm_definition": "||e||_2 = sigma_max(E) of the last trial",
    }
    say("comparison: " + ", ".join(f"{k} = {v if not isinstance(v, float) else round(v, 2)}"
                                  for k, v in comparison.items()))
    if out_dir is not None:
        summary["outputs"] = _write_outputs(out_dir, su, designs, hists, filters, summary,
                                            figures, say)
    summary["runtime_s"] = time.perf_counter() - t_start
    if out_dir is not None:
        from pathlib import Path

        (Path(out_dir) / "summary.json").write_text(json.dumps(summary, indent=2))
    say(f"done in {summary['runtime_s']:.1f} s")
    return summary


def _write_outputs(out_dir, su: PrinterSetup, designs, hists, filters, summary, figures, say):
    from mimoilc.io import prepare_output_dir

    out = prepare_output_dir(out_dir, say)
    written = []
    with open(out / "error_norms.csv", "w", newline="") as fh:
        wr = csv.writer(fh)
        names = list(designs)
        wr.writerow(["trial"] + names)
        n = max(len(designs[k]["error_norm"]) for k in names)
        for j in range(n):
            wr.writerow([j] + [designs[k]["error_norm"][j] if j < len(designs[k]["error_norm"])
                               else "" for k in names])
    written.append(out / "error_norms.csv")
    if figures:
        written += _figures(out, su, designs, hists, filters)
    written.append(out / "summary.json")
    say("outputs: " + ", ".join(str(p) for p in written))
    return [str(p) for p in written]


def _figures(out, su: PrinterSetup, designs, hists, filters):
    from mimoilc.plots import plot_bode, plot_curves, plot_signals, plot_trial_norms
    from mimoilc.studies.printer.model import INPUT_NAMES, OUTPUT_NAMES

    w = su.w
    fhz = w / (2 * np.pi * su.Ts)
    files = []
    files.append(plot_bode(out / "fig6_bode_frf_P_Phat.png", fhz, {
        "FRF measurement": su.frf_P.data, "P (true)": su.P.freqresp(w),
        "P^ (design model)": su.P_model.freqresp(w)},
        in_names=INPUT_NAMES, out_names=OUTPUT_NAMES, mag_unit="[output/input]",
        title="Printer: FRF, true plant P and design model P^"))
    sp_hat = su.sp_model.freqresp(w)
    resp = {"SP^ (design model)": sp_hat}
    for name, label in (("mimo_zpetc", "L^-1, MIMO ZPETC"), ("mimo_hinf_comp", "L^-1, H-inf")):
        Lf = filters[name][0].freqresp(w)
        resp[label] = np.linalg.inv(Lf)
    files.append(plot_bode(out / "fig7_bode_Linv_vs_SPhat.png", fhz, resp,
                           in_names=tuple("f" + n[1:] for n in INPUT_NAMES),
                           out_names=OUTPUT_NAMES, mag_unit="[output/input]",
                           title="Inverse learning filters against SP^"))
    t = np.arange(su.reference.shape[0]) * su.Ts
    files.append(plot_signals(out / "fig8_references.png", t, {"reference": su.reference},
                              ylabels=("x [m]", "phi [rad]"),
                              title="Fourth-order references"))
    labels = {"multiloop_ignoring": "multi-loop, Q = I (E6)",
              "multiloop_robust": "multi-loop, robust (E8)",
              "mimo_zpetc": "MIMO ZPETC (E10)", "mimo_hinf": "MIMO H-inf (E11)",
              "mimo_hinf_comp": "MIMO H-inf, ZPETC's Q"}
    files.append(plot_trial_norms(out / "fig9_error_norms.png",
                                  {labels[k]: designs[k]["error_norm"] for k in designs},
                                  ylabel="||e_j||_2 = sigma_max(E_j) [m, rad]",
                                  title="Error norm over trials (true plant)"))
    shown, wild = {}, {}
    for k, h in hists.items():
        if h.n_trials > TRIAL_SHOWN:
            (wild if designs[k]["diverged_at_trial"] is not None else shown)[labels[k]] = \
                h.errors[TRIAL_SHOWN]
    if shown:
        files.append(plot_signals(out / "fig10_errors_trial12.png", t, shown,
                                  ylabels=("e_x [m]", "e_phi [rad]"),
                                  title=f"Errors of trial {TRIAL_SHOWN} (converging designs)"))
    if wild:
        files.append(plot_signals(out / "fig10b_errors_trial12_diverging.png", t, wild,
                                  ylabels=("e_x [m]", "e_phi [rad]"),
                                  title=f"Errors of trial {TRIAL_SHOWN} (diverging design)"))
    curves = {}
    for k in ("mimo_zpetc", "mimo_hinf_comp"):
        L, Q = filters[k]
        curves[labels[k]] = analysis.e3(su.frf_SP, L, Q).values
    files.append(plot_curves(out / "fig11_zpetc_vs_hinf_same_q.png", fhz, curves,
                             ylabel="sigma_max(Q (I - L SP)) [-] on the FRF",
                             title="ZPETC against H-inf with the same Q (E3)", hline=1.0,
                             ylim=(1e-8, 10.0)))
    return files
