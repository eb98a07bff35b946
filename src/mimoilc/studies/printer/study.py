"""The industrial printer case study end to end (the source's Figures 6-11; tutorial: Studies).

Pipeline: surrogate true plant ``P`` and design model ``P^``
(:mod:`~mimoilc.studies.printer.model`), a simulated FRF measurement of ``P``, diagonal lead
feedback (:mod:`~mimoilc.studies.printer.feedback`), the references
(:mod:`~mimoilc.studies.printer.reference`), the five designs of the source's table
(:data:`DESIGNS`, one step each), and trials on the *true* loop from ``f = 0``; each design is
reported as a :class:`~mimoilc.studies.report.DesignRecord`.

How each ``Q`` is derived (the source's rule, re-applied rather than copied): for each
Butterworth order ``1..4`` the highest cut-off for which the design's criterion holds against
the **measured FRF** of the true plant; among the orders whose cut-off is within
``ORDER_TIE`` (5 %) of the best, the lowest order (:mod:`~mimoilc.studies.printer.qrule`). The
criteria are E6 on the design model for the multi-loop design ignoring interaction (``Q = I``,
which ZPETC meets trivially), E8 for the robust multi-loop design, and E3 for the MIMO designs. For the H-infinity design the learning
filter depends on ``Q``; its ``Q`` is first bounded by the model error (E3 with the exact
inverse ``L = SP^^-1`` on the unit circle, the best any ``L`` can do against that error), then
the H-infinity filter is synthesised for it and the cut-off lowered in 5 % steps until E3 holds
against the FRF with the synthesised filter.

The figures (:mod:`~mimoilc.studies.printer.figures`) are drawn in a worker process
(:mod:`mimoilc.studies._render`), each as soon as its data is known, while this process computes
the next design; ``mimo_hinf_comp`` (it needs only MIMO ZPETC's ``Q``) is computed before
``mimo_hinf`` for that (the lines, the summary and the CSV keep the table's order), and the
finite-trial verdicts come after the last design's trials, while the last figures are drawn. The
output files are renamed into the folder together, after the last figure succeeded.

Every design also gets the finite-trial check: the spectral radius of the lifted trial map
``Q_N (I - L_N SP_N)`` on the design model for ``N = FINITE_N`` (theory pages: Finite trials),
with what it rests on (``finite_trial_radius_check`` and ``finite_trial_basis``: dense
eigenvalues with their accuracy, or the map's structure) and the verdict
``finite_trial_converges`` (``None`` when the radius is within its accuracy of 1).
"""

from __future__ import annotations

import contextlib
import csv
import time
from dataclasses import dataclass

import numpy as np

from mimoilc.analysis import criteria as analysis
from mimoilc.analysis.criteria import CriterionResult
from mimoilc.analysis.trials import IlcProblem, run_trials
from mimoilc.core.closedloop import closed_loop
from mimoilc.core.filters import PreviewFilter, ZeroPhaseFilter
from mimoilc.core.frf import FRF
from mimoilc.core.result import jsonable
from mimoilc.core.threads import one_blas_thread
from mimoilc.errors import DesignError
from mimoilc.hinf.design import design_hinf
from mimoilc.inversion.mimo_zpetc import design_mimo_zpetc
from mimoilc.inversion.zpetc import design_multiloop_zpetc
from mimoilc.studies._render import FigureRenderer, StagedFiles
from mimoilc.studies.printer.feedback import printer_feedback
from mimoilc.studies.printer.figures import (
    FIGURES,
    comparison_figures,
    setup_figures,
    trial_figures,
)
from mimoilc.studies.printer.model import (
    measured_frf,
    perturbed_parameters,
    printer_parameters,
    printer_plant,
)
from mimoilc.studies.printer.qrule import ORDER_TIE, select_q
from mimoilc.studies.printer.reference import printer_reference
from mimoilc.studies.report import FINITE_N, RunOutputs, design_record

__all__ = ["PUBLISHED", "PrinterSetup", "printer_setup", "select_q", "ORDER_TIE",
           "run_printer_study", "DESIGNS", "FINITE_N"]

#: The source's table (its published values): Butterworth order, cut-off [Hz], preview.
PUBLISHED = {
    "multiloop_ignoring": {"q_order": None, "q_cutoff_hz": None, "preview": "per loop"},
    "multiloop_robust": {"q_order": 1, "q_cutoff_hz": 35.0, "preview": "per loop"},
    "mimo_zpetc": {"q_order": 4, "q_cutoff_hz": 23.5, "preview": 3},
    "mimo_hinf": {"q_order": 3, "q_cutoff_hz": 28.0, "preview": 3},
    "mimo_hinf_comp": {"q_order": 4, "q_cutoff_hz": 23.5, "preview": 3},
}
HINF_PREVIEW = 3
#: Level scan of the H-infinity synthesis in the study (see :func:`mimoilc.hinf.design_hinf`).
HINF_OPTIONS = {"n_scan": 4, "n_refine": 1}
HINF_MAX_STEPS = 6


class PrinterSetup:
    """Everything the designs need: true and model loops, FRF, reference, grid.

    Parameters
    ----------
    n_samples : int
        Samples per trial of the reference.

    Examples
    --------
    The design model's loop differs from the true one (perturbed parameters), the feedback is
    the same:

    >>> s = PrinterSetup()
    >>> s.loop.SP.shape, s.sp_model.shape, s.C is not None
    ((2, 2), (2, 2), True)
    >>> bool(s.P.A.shape == s.P_model.A.shape and abs(s.P.A - s.P_model.A).max() > 0)
    True
    """

    def __init__(self, n_samples: int = 2001):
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
    """Build the surrogate, feedback, FRF and reference of the study.

    Parameters
    ----------
    n_samples : int
        Samples per trial of the reference (2001 in the source).

    Returns
    -------
    PrinterSetup

    Examples
    --------
    The measured ``SP`` (from the measured ``P`` and the known controller) agrees with the true
    loop's ``SP`` up to the measurement noise, a few percent of its peak:

    >>> import numpy as np
    >>> s = printer_setup()
    >>> s.reference.shape, s.Ts
    ((2001, 2), 0.001)
    >>> sp = s.loop.SP.freqresp(s.w)
    >>> rel = np.max(np.abs(s.frf_SP.data - sp)) / np.max(np.abs(sp))
    >>> bool(0 < rel < 0.05)
    True
    """
    return PrinterSetup(n_samples)


def _hinf_with_q_rule(setup: PrinterSetup, progress) -> tuple:
    """H-infinity design whose Q is bounded by the model error, then verified on the FRF."""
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


@dataclass(frozen=True)
class _Designed:
    """What one design step produced (the loop runs the trials and builds the record)."""

    L: PreviewFilter
    Q: ZeroPhaseFilter | None
    crit: CriterionResult
    extra: dict
    note: str


def _multiloop_ignoring(su: PrinterSetup, done: dict) -> _Designed:
    """Multi-loop ZPETC, ``Q = I``: E6 on the design model (met), E3 on the FRF (reported)."""
    ml = design_multiloop_zpetc(su.sp_model)
    done["multiloop"] = ml
    c6 = analysis.e6(su.sp_model, ml.filter, None, su.w)
    c3 = analysis.e3(su.frf_SP, ml.filter, None)
    return _Designed(ml.filter, None, c3, {"E6_max": c6.max,
                                           "loop_previews": list(ml.loop_previews)},
                     f"{c6.describe()}; {c3.describe()}")


def _multiloop_robust(su: PrinterSetup, done: dict) -> _Designed:
    """Multi-loop ZPETC with the ``Q`` of the source's rule for E8 on the FRF."""
    ml = done["multiloop"]
    t8, per8 = select_q(su.frf_SP, ml.filter, criterion="E8")
    c8 = analysis.e3(su.frf_SP, ml.filter, t8.filter)
    return _Designed(ml.filter, t8.filter, c8, {"cutoff_hz_per_order": per8,
                                                "loop_previews": list(ml.loop_previews)},
                     f"order {t8.order}, {t8.cutoff_hz:.1f} Hz (published 1st order, 35 Hz)"
                     f"; {c8.describe()}")


def _mimo_zpetc(su: PrinterSetup, done: dict) -> _Designed:
    """MIMO ZPETC (E10) with the ``Q`` of the source's rule for E3 on the FRF (its E3 reused)."""
    mz = design_mimo_zpetc(su.sp_model)
    tz, perz = select_q(su.frf_SP, mz.filter, criterion="E3")
    done["zpetc_q"] = tz.filter
    cz = tz.criterion  # E3 on the FRF with the tuned Q, as tune_q computed it
    return _Designed(mz.filter, tz.filter, cz, {"cutoff_hz_per_order": perz,
                                                "smith_residual": float(mz.smith_residual)},
                     f"preview {mz.filter.preview}, order {tz.order}, {tz.cutoff_hz:.1f} Hz "
                     f"(published 4th order, 23.5 Hz); {cz.describe()}")


def _mimo_hinf(su: PrinterSetup, done: dict) -> _Designed:
    """H-infinity (E11), ``Q`` bounded by the model error and verified on the FRF."""
    qh, dh, ch, perh = _hinf_with_q_rule(su, done["say"])
    return _Designed(dh.filter, qh, ch, {"gamma": float(dh.gamma),
                                         "achieved_norm": float(dh.achieved_norm),
                                         "model_error_cutoff_hz_per_order": perh},
                     f"order {qh.order}, {qh.cutoff_hz:.1f} Hz (published 3rd order, 28 Hz); "
                     f"gamma {dh.gamma:.4g}; {ch.describe()}")


def _mimo_hinf_comp(su: PrinterSetup, done: dict) -> _Designed:
    """H-infinity (E11) with the MIMO ZPETC design's ``Q``."""
    qc = done["zpetc_q"]
    dc = design_hinf(su.sp_model, HINF_PREVIEW, qc, **HINF_OPTIONS)
    cc = analysis.e3(su.frf_SP, dc.filter, qc)
    return _Designed(dc.filter, qc, cc, {"gamma": float(dc.gamma),
                                         "achieved_norm": float(dc.achieved_norm)},
                     f"same Q as mimo_zpetc; gamma {dc.gamma:.4g}; {cc.describe()}")


#: The five designs of the source's table, in order (later ones reuse earlier results).
DESIGNS = (
    ("multiloop_ignoring", _multiloop_ignoring),
    ("multiloop_robust", _multiloop_robust),
    ("mimo_zpetc", _mimo_zpetc),
    ("mimo_hinf", _mimo_hinf),
    ("mimo_hinf_comp", _mimo_hinf_comp),
)
#: The order the designs are computed in: ``mimo_hinf_comp`` (it needs only ``mimo_zpetc``'s
#: ``Q``) before ``mimo_hinf``, so that the figures comparing it with MIMO ZPETC are drawn while
#: ``mimo_hinf``'s ``Q`` rule runs; the lines, the summary and the CSV keep :data:`DESIGNS`' order.
COMPUTE_ORDER = ("multiloop_ignoring", "multiloop_robust", "mimo_zpetc", "mimo_hinf_comp",
                 "mimo_hinf")


def run_printer_study(out_dir="printer_out", n_trials: int = 30, n_samples: int = 2001,
                      progress=print, figures: bool = True, norm_optimal: bool = True,
                      finite_trial: bool = True, renderer: FigureRenderer | None = None) -> dict:
    """Run the five designs on the surrogate printer; write figures, CSV and ``summary.json``.

    Parameters
    ----------
    out_dir : path or None
        Output folder (created; an existing one is reused with a note, and only the files
        named by its previous ``summary.json`` manifest are replaced). ``None`` writes nothing.
    n_trials : int
        Trials after trial 0 (at least 20 for the study's figures).
    n_samples : int
        Samples per trial (2001 in the source).
    progress : callable or None
        Receives one line per step.
    figures : bool
        Write the figures (matplotlib).
    norm_optimal : bool
        Also compare with norm-optimal ILC and the per-factor MIMO ZPETC
        (:mod:`mimoilc.studies.printer.norm_optimal`; summary key ``norm_optimal``, figures
        ``printer_no_*.png``).
    finite_trial : bool
        The finite-trial check of every design (lifted map for ``N = FINITE_N`` on the design
        model, with what its radius rests on; most of the run time without figures).
        ``False`` leaves ``finite_trial_spectral_radius`` and the verdict ``None``.
    renderer : FigureRenderer, optional
        An enabled :class:`~mimoilc.studies._render.FigureRenderer` started by the caller (the
        command line starts it before importing the library), for this run only; the caller
        closes it. Default: the study starts its own.

    Returns
    -------
    dict
        The summary (also ``summary.json``); one :class:`~mimoilc.studies.report.DesignRecord`
        per design under ``designs``. Clocks [s]: ``runtime_s`` (the whole study),
        ``norm_optimal_runtime_s`` (the comparison, with its figures: it starts once the five
        designs' files are ready), ``five_designs_runtime_s`` (the rest), and with figures
        ``figures_runtime_s`` (the wall time the figures and the CSV cost this process: giving
        the figures to the worker, waiting for it after the last design, copying the files),
        ``figures_drawing_cpu_s`` (the drawing's CPU time, mostly on the worker's core) and
        ``figures_drawn_in_worker``.

    Examples
    --------
    A short run (two trials, no figures, no finite-trial verdict): the unstable sampling zeros
    of ``SP^``, and each design's ``Q`` by the source's rule with its criterion on the measured
    FRF, as in the README's table (ignoring interaction fails E3 by a factor of 8; H-infinity
    with MIMO ZPETC's ``Q`` just misses it):

    >>> import tempfile
    >>> from pathlib import Path
    >>> s = run_printer_study(tempfile.mkdtemp(), n_trials=2, progress=None, figures=False,
    ...                       norm_optimal=False, finite_trial=False)
    >>> [round(re, 3) for re, im in s["sp_model_unstable_zeros"]]
    [-1.439, -1.439]
    >>> for name, d in s["designs"].items():
    ...     q = "I" if d["q_order"] is None else f"{d['q_order']}, {d['q_cutoff_hz']:.1f} Hz"
    ...     e3 = "< 1" if d["criterion_holds"] else f"{d['criterion_max']:.4g}"
    ...     print(f"{name:18s} Q {q:11s} {d['criterion']} {e3}")
    multiloop_ignoring Q I           E3 8.224
    multiloop_robust   Q 4, 16.3 Hz  E3 < 1
    mimo_zpetc         Q 3, 17.7 Hz  E3 < 1
    mimo_hinf          Q 3, 17.7 Hz  E3 < 1
    mimo_hinf_comp     Q 3, 17.7 Hz  E3 1.007
    >>> sorted(Path(p).name for p in s["outputs"])
    ['error_norms.csv', 'summary.json']
    """
    # the study's linear algebra is small (16..60 states): one BLAS thread is faster than
    # several competing for the cores (the numbers are the same to the last digit or two)
    with one_blas_thread():  # also slycot's BLAS, loaded later by the H-inf design
        return _run(out_dir, n_trials, n_samples, progress, figures, norm_optimal, finite_trial,
                    renderer)


def _run(out_dir, n_trials, n_samples, progress, figures, norm_optimal, finite_trial,
         renderer) -> dict:
    """:func:`run_printer_study`'s steps; each figure goes to the renderer as soon as its data
    is known, so that it is drawn (in a worker process) while the next design is computed."""
    say = progress or (lambda s: None)
    t_start = time.perf_counter()
    draw = figures and out_dir is not None
    clock = _Clock()
    own = renderer is None or not draw or not renderer.enabled
    with FigureRenderer(enabled=draw) if own else contextlib.nullcontext(renderer) as fig:
        su = printer_setup(n_samples)
        sp_hat = su.sp_model
        zu = sp_hat.unstable_zeros()
        say(f"printer surrogate: P {su.P.n_states} states, Ts = {su.Ts:g} s, N = {n_samples}; "
            f"SP^ unstable zeros {np.round(zu, 4)}")
        drawn = []
        if draw:
            with clock:
                drawn += setup_figures(fig, su)
        steps, done, ran, said = dict(DESIGNS), {"say": say}, {}, set()
        for name in COMPUTE_ORDER:
            d = steps[name](su, done)
            ran[name] = (d, run_trials(su.problem, d.L, d.Q, n_trials))
            for k, _ in DESIGNS:  # one line per design, in the table's order
                if k not in ran:
                    break
                if k not in said:
                    say(f"{k}: {ran[k][0].note}; {ran[k][1].message}")
                    said.add(k)
            if draw:
                with clock:
                    fig.poll()
                    if name == "mimo_hinf_comp":
                        drawn += comparison_figures(fig, su, {k: (v[0].L, v[0].Q) for k, v
                                                              in ran.items()}, d.crit)
        hists = {k: ran[k][1] for k, _ in DESIGNS}
        filters = {k: (ran[k][0].L, ran[k][0].Q) for k, _ in DESIGNS}
        if draw:
            with clock:
                drawn += trial_figures(fig, su, hists)
        designs = {}
        for name, _ in DESIGNS:  # the finite-trial verdicts, while the last figures are drawn
            d, h = ran[name]
            designs[name] = design_record(d.L, d.Q, d.crit, h,
                                          finite_model=sp_hat if finite_trial else None,
                                          published=PUBLISHED[name], extra=d.extra).as_dict()
        summary = _summary(su, zu, designs, n_samples, n_trials)
        say("comparison: " + ", ".join(f"{k} = {v if not isinstance(v, float) else round(v, 2)}"
                                      for k, v in summary["comparison"].items()))
        out = RunOutputs(out_dir, say) if out_dir is not None else None
        # on an error the worker ends first, then the staged files are removed
        with (StagedFiles(out, fig) if out is not None else contextlib.nullcontext()) as staged, \
                fig.abort_on_error():
            if out is not None:
                with clock:
                    _stage_csv(staged, designs)
                    if draw:
                        fig.wait()
                        for name in drawn:
                            staged.copy(name, fig.scratch(name))
                if draw:
                    summary["figures_runtime_s"] = clock.total  # and the CSV (a few ms)
                    summary["figures_drawing_cpu_s"] = fig.drawing_cpu_s
                    summary["figures_drawn_in_worker"] = fig.in_worker
            t_added = 0.0  # designs added after the source's five report their own time
            if norm_optimal:
                t0 = time.perf_counter()
                # imported here: only this comparison needs the learning package (its import
                # is timed)
                from mimoilc.studies.printer.norm_optimal import printer_norm_optimal

                with fig.handing_over():
                    no = printer_norm_optimal(su, filters, hists, n_trials,
                                              staged if draw else None, say)
                if draw:
                    fig.wait()
                summary["norm_optimal"] = jsonable({k: v for k, v in no.items()
                                                    if k != "table_markdown"})
                t_added = time.perf_counter() - t0
                summary["norm_optimal_runtime_s"] = t_added
            if out is not None:
                staged.commit(order=list(summary.get("norm_optimal", {}).get("figures", []))
                              + ["error_norms.csv"] + [n for n in FIGURES if n in drawn])
        summary["runtime_s"] = time.perf_counter() - t_start
        summary["five_designs_runtime_s"] = summary["runtime_s"] - t_added
        if out is not None:
            out.write_manifest(summary)
            say("outputs: " + ", ".join(summary["outputs"]))
    say(f"done in {summary['runtime_s']:.1f} s (the source's five designs with figures "
        f"{summary['five_designs_runtime_s']:.1f} s"
        + (f", norm-optimal comparison {t_added:.1f} s)" if norm_optimal else ")"))
    return summary


class _Clock:
    """Adds up the wall time of the ``with`` blocks it times (the figures' share of the run)."""

    def __init__(self):
        self.total = 0.0

    def __enter__(self):
        self._t0 = time.perf_counter()

    def __exit__(self, *exc):
        self.total += time.perf_counter() - self._t0


def _summary(su: PrinterSetup, zu, designs: dict, n_samples: int, n_trials: int) -> dict:
    a_z = designs["mimo_zpetc"]["asymptotic_error_norm"]
    a_c = designs["mimo_hinf_comp"]["asymptotic_error_norm"]
    a_r = designs["multiloop_robust"]["asymptotic_error_norm"]
    a_h = designs["mimo_hinf"]["asymptotic_error_norm"]
    comparison = {
        "hinf_vs_zpetc_same_q_reduction_percent":
            None if (a_z is None or a_c is None) else 100.0 * (1 - a_c / a_z),
        "published_hinf_vs_zpetc_reduction_percent": 12.0,
        "mimo_zpetc_beats_multiloop_robust": None if (a_z is None or a_r is None) else a_z < a_r,
        "mimo_hinf_beats_multiloop_robust": None if (a_h is None or a_r is None) else a_h < a_r,
    }
    return {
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


def _stage_csv(staged, designs: dict) -> None:
    with staged.path("error_norms.csv") as tmp, open(tmp, "w", newline="") as fh:
        wr = csv.writer(fh)
        names = list(designs)
        wr.writerow(["trial"] + names)
        n = max(len(designs[k]["error_norm"]) for k in names)
        for j in range(n):
            wr.writerow([j] + [designs[k]["error_norm"][j] if j < len(designs[k]["error_norm"])
                               else "" for k in names])
