"""Monte Carlo robustness of the printer designs over a spread of machine parameters.

A fleet of printers is built to one drawing, but every machine differs a little. This module
draws ``K`` surrogate machines around the nominal (true) parameters of
:class:`~mimoilc.studies.printer.parameters.PrinterParameters` — each listed parameter multiplied by
``exp(sigma z)`` with ``z`` standard normal (log-normal, so masses and stiffnesses stay positive;
``sigma`` is the relative standard deviation for small spreads) — closes each with the study's
lead feedback (tuned once on the nominal machine, as a production line would ship it), and
asks, for learning laws designed once on the nominal design model: does the finite trial of
``N`` samples converge on this machine (spectral radius of the lifted trial map
``Q_N (I - L_N SP_N)`` shown below 1 by :func:`mimoilc.lifted_convergence`: dense eigenvalues
with their accuracy, the map's structure or a proved bound; a machine where it is not certified
is counted apart), and does E3 hold on it?

Laws compared: multi-loop ZPETC with its E8-tuned Q, MIMO ZPETC with its E3-tuned Q (both
tuned on the nominal design model's ``SP``, which is what an engineer with one machine has), and
one robust law: the MIMO ZPETC filter with the highest Q cut-off that satisfies E3 on *every*
drawn machine (:func:`mimoilc.fleet.robust_q`), which by construction converges in the E3 sense
on all of them.

The draws are made up front from one seeded generator, so the result does not depend on the
scheduler that evaluates them.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass

import numpy as np

from mimoilc import _validate
from mimoilc.analysis import criteria
from mimoilc.analysis.qtuning import tune_q
from mimoilc.core.closedloop import closed_loop
from mimoilc.errors import MimoIlcError, OptionError
from mimoilc.fleet.engine import TaskFailure, run_tasks
from mimoilc.fleet.robust import robust_q
from mimoilc.inversion.mimo_zpetc import design_mimo_zpetc
from mimoilc.inversion.zpetc import design_multiloop_zpetc
from mimoilc.studies.printer.feedback import printer_feedback
from mimoilc.studies.printer.model import (
    PrinterParameters,
    perturbed_parameters,
    printer_parameters,
    printer_plant,
)

__all__ = ["DEFAULT_SPREAD", "draw_parameters", "MonteCarloResult", "printer_monte_carlo",
           "load_spread"]

#: Relative standard deviations of the default spread (a production tolerance per parameter).
DEFAULT_SPREAD: dict[str, float] = {
    "drive_mass": 0.03, "gantry_mass": 0.03, "gantry_yaw_inertia": 0.03,
    "carriage_mass": 0.05, "carriage_offset": 0.10, "drive_stiffness": 0.10,
    "carriage_stiffness": 0.10, "bending_stiffness": 0.10, "drive_damping": 0.20,
    "carriage_damping": 0.20, "bending_damping_ratio": 0.20, "guide_friction": 0.20,
    "motor_constant_1": 0.03, "motor_constant_2": 0.03,
}


def load_spread(path: str) -> dict[str, float]:
    """A spread file: JSON object of parameter name -> relative standard deviation (>= 0).

    Parameters
    ----------
    path : str or Path
        The JSON file.

    Returns
    -------
    dict
        Parameter name -> relative standard deviation [-].

    Raises
    ------
    OptionError
        Not a JSON object, an unknown parameter name (the message lists the known ones), or a
        negative or non-numeric deviation.

    Examples
    --------
    >>> import json, os, tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "spread.json")
    >>> with open(path, "w") as fh:
    ...     json.dump({"gantry_mass": 0.05}, fh)
    >>> load_spread(path)
    {'gantry_mass': 0.05}
    >>> from mimoilc.errors import MimoIlcError, OptionError
    >>> with open(path, "w") as fh:
    ...     json.dump({"gantry_mass": -0.05}, fh)
    >>> try:
    ...     load_spread(path)
    ... except OptionError as exc:
    ...     print(issubclass(OptionError, MimoIlcError))
    True
    """
    try:
        with open(path, encoding="utf-8") as fh:
            spread = json.load(fh)
    except json.JSONDecodeError as exc:
        raise OptionError(f"{path}: not valid JSON ({exc.msg} at line {exc.lineno})") from None
    if not isinstance(spread, dict):
        raise OptionError(f"{path}: a spread is a JSON object of parameter -> relative std")
    return _check_spread(spread, path)


def _check_spread(spread: dict, where: str = "spread") -> dict[str, float]:
    names = {f.name for f in dataclasses.fields(PrinterParameters)}
    out = {}
    for k, v in spread.items():
        if k not in names:
            raise OptionError(f"{where}: unknown printer parameter {k!r}; known: "
                              + ", ".join(sorted(names)))
        out[k] = _validate.nonnegative(v, f"{where}: {k}")
    return out


def draw_parameters(n: int, seed: int, spread: dict[str, float] | None = None,
                    nominal: PrinterParameters | None = None) -> list[PrinterParameters]:
    """``n`` machines drawn around ``nominal`` with log-normal relative spreads.

    Parameters
    ----------
    n : int
        Number of machines.
    seed : int
        Seed of ``numpy.random.default_rng``; the same seed gives the same machines.
    spread : dict, optional
        Parameter -> relative standard deviation; default :data:`DEFAULT_SPREAD`.
    nominal : PrinterParameters, optional
        Default: the study's true machine.

    Returns
    -------
    list of PrinterParameters

    Examples
    --------
    >>> a = draw_parameters(3, 7)
    >>> b = draw_parameters(3, 7)
    >>> a == b and a[0] != a[1]
    True
    """
    n = _validate.integer(n, "number of machines", minimum=1)
    spread = _check_spread(DEFAULT_SPREAD if spread is None else spread)
    nominal = printer_parameters() if nominal is None else nominal
    rng = np.random.default_rng(_validate.integer(seed, "seed", minimum=0))
    names = sorted(spread)
    z = rng.standard_normal((n, len(names)))
    out = []
    for k in range(n):
        changes = {name: getattr(nominal, name) * float(np.exp(spread[name] * z[k, j]))
                   for j, name in enumerate(names)}
        out.append(dataclasses.replace(nominal, **changes))
    return out


@dataclass(frozen=True)
class MonteCarloResult:
    """Per-law convergence over the drawn machines.

    Attributes
    ----------
    laws : dict
        Law name -> ``{"q_order", "q_cutoff_hz", "n_evaluated",
        "fraction_finite_trial_converges", "n_finite_trial_not_certified", "fraction_e3_holds",
        "spectral_radius": [...], "radius_check": [...], "finite_trial_converges": [...],
        "e3_max": [...]}`` (lists in draw order; ``None`` for a machine whose evaluation
        failed). ``radius_check`` says what each radius rests on (``"dense"``, ``"structure"``,
        ``"bound"``, ``"estimate"``, as :class:`mimoilc.LiftedConvergence`);
        ``finite_trial_converges`` is the verdict (``None``: not certified), and the fraction
        counts the machines shown to converge.
    n_machines : int
        ``K``.
    trial_length : int
        ``N`` of the finite-trial check.
    seed : int
        The generator's seed.
    spread : dict
        The relative standard deviations used.
    failures : dict
        Machine index -> why it could not be evaluated (e.g. an unstable closed loop).
    robust_limiting : int or None
        Index of the machine that limits the robust law's cut-off.

    Examples
    --------
    A result of two machines, the second of which could not be evaluated: its entries are
    ``None`` and the reason is kept; :meth:`as_dict` is plain JSON (``None`` is ``null``):

    >>> import json
    >>> law = {"q_order": 3, "q_cutoff_hz": 15.7, "n_evaluated": 1,
    ...        "fraction_finite_trial_converges": 1.0, "fraction_e3_holds": 1.0,
    ...        "spectral_radius": [0.008, None], "e3_max": [0.93, None]}
    >>> r = MonteCarloResult({"mimo-zpetc": law}, 2, 200, 1, {"gantry_mass": 0.03},
    ...                      {1: "DesignError: the closed loop is unstable"}, 0)
    >>> json.dumps(r.as_dict()["laws"]["mimo-zpetc"]["e3_max"]), r.failures[1]
    ('[0.93, null]', 'DesignError: the closed loop is unstable')
    """

    laws: dict
    n_machines: int
    trial_length: int
    seed: int
    spread: dict
    failures: dict
    robust_limiting: int | None

    def as_dict(self) -> dict:
        """JSON-safe dict of the fields."""
        return dataclasses.asdict(self)


def _machine_sp(params: PrinterParameters, C):
    return closed_loop(printer_plant(params), C).SP


def _evaluate(job):
    """One machine: E3 maximum, finite-trial spectral radius, its basis and the verdict of
    every law on its SP."""
    index, params, C, laws, n = job
    try:
        sp = _machine_sp(params, C)
    except MimoIlcError as exc:
        return {"index": index, "error": f"{type(exc).__name__}: {exc}"}
    out = {"index": index}
    for name, (L, Q) in laws.items():
        e3 = float(criteria.e3(sp, L, Q).max)
        lc = criteria.lifted_convergence(sp, L, Q, n)
        rho = None if lc.spectral_radius is None else float(lc.spectral_radius)
        out[name] = (e3, rho, lc.radius_check, lc.converges)
    return out


def printer_monte_carlo(n_machines: int, seed: int = 0, *, spread: dict | None = None,
                        trial_length: int = 200, scheduler: str = "synchronous",
                        workers: int | None = None, progress=None,
                        notice=None) -> MonteCarloResult:
    """Draw ``n_machines`` printers and check the nominal and the robust laws on each.

    Parameters
    ----------
    n_machines : int
        ``K`` machines to draw.
    seed : int
        Generator seed (reproducible).
    spread : dict, optional
        Parameter -> relative standard deviation (:data:`DEFAULT_SPREAD`).
    trial_length : int
        ``N`` of the finite-trial check (the study's lifted check uses 200 samples).
    scheduler, workers, progress, notice
        As :func:`mimoilc.fleet.run_tasks`.

    Returns
    -------
    MonteCarloResult

    Examples
    --------
    Two machines and a short finite trial: the laws tuned on the nominal design model do not
    meet E3 on the drawn machines (the multi-loop one was tuned with E8, the MIMO one on the
    model, which has no model error, up to 431 Hz), although their trials of 20 samples
    converge; the robust ``Q`` meets E3 on every machine, by construction:

    >>> r = printer_monte_carlo(2, seed=1, trial_length=20)
    >>> for name, d in r.laws.items():
    ...     print(f"{name:38s} {d['q_cutoff_hz']:5.1f} Hz  E3 holds on "
    ...           f"{d['fraction_e3_holds']:.0%}, N = 20 converges on "
    ...           f"{d['fraction_finite_trial_converges']:.0%}")
    multiloop-zpetc (E8, nominal)           17.2 Hz  E3 holds on 0%, N = 20 converges on 100%
    mimo-zpetc (E3, nominal)               431.5 Hz  E3 holds on 0%, N = 20 converges on 100%
    mimo-zpetc (E3, robust over the draws)  15.7 Hz  E3 holds on 100%, N = 20 converges on 100%
    >>> r.n_machines, r.failures, r.robust_limiting in (0, 1)
    (2, {}, True)
    """
    N = _validate.integer(trial_length, "trial_length", minimum=2)
    draws = draw_parameters(n_machines, seed, spread)
    C = printer_feedback(printer_plant(printer_parameters()))
    sp_hat = closed_loop(printer_plant(perturbed_parameters()), C).SP
    ml = design_multiloop_zpetc(sp_hat).filter
    mz = design_mimo_zpetc(sp_hat).filter
    t_ml = tune_q(sp_hat, ml, 4, criterion="E8", margin=0.05)
    t_mz = tune_q(sp_hat, mz, 3, criterion="E3", margin=0.05)
    sps, failures = [], {}
    for k, p in enumerate(draws):
        try:
            sps.append((k, _machine_sp(p, C)))
        except MimoIlcError as exc:
            failures[k] = f"{type(exc).__name__}: {exc}"
    rob = robust_q([(str(k), sp) for k, sp in sps], mz, 3, criterion="E3", margin=0.05)
    laws = {"multiloop-zpetc (E8, nominal)": (ml, t_ml.filter),
            "mimo-zpetc (E3, nominal)": (mz, t_mz.filter),
            "mimo-zpetc (E3, robust over the draws)": (mz, rob.Q)}
    jobs = [(k, draws[k], C, laws, N) for k, _ in sps]
    results = run_tasks(_evaluate, jobs, scheduler=scheduler, workers=workers,
                        progress=progress, notice=notice)
    per = {name: {"q_order": Q.order if hasattr(Q, "order") else None,
                  "q_cutoff_hz": float(Q.cutoff_hz), "spectral_radius": [None] * n_machines,
                  "radius_check": [None] * n_machines,
                  "finite_trial_converges": [None] * n_machines,
                  "e3_max": [None] * n_machines} for name, (L, Q) in laws.items()}
    evaluated = [False] * n_machines
    for job, res in zip(jobs, results):
        k = job[0]
        if isinstance(res, TaskFailure):
            failures[k] = "missing: " + res.reason
            continue
        if "error" in res:
            failures[k] = res["error"]
            continue
        evaluated[k] = True
        for name in laws:
            d = per[name]
            (d["e3_max"][k], d["spectral_radius"][k], d["radius_check"][k],
             d["finite_trial_converges"][k]) = res[name]
    for d in per.values():
        verdicts = [c for c, ok in zip(d["finite_trial_converges"], evaluated) if ok]
        e3 = [e for e in d["e3_max"] if e is not None]
        d["n_evaluated"] = len(verdicts)
        d["fraction_finite_trial_converges"] = (sum(c is True for c in verdicts)
                                                / len(verdicts) if verdicts else None)
        d["n_finite_trial_not_certified"] = sum(c is None for c in verdicts)
        d["fraction_e3_holds"] = sum(e < 1 for e in e3) / len(e3) if e3 else None
    return MonteCarloResult(per, int(n_machines), N, int(seed),
                            dict(DEFAULT_SPREAD if spread is None else spread),
                            {int(k): v for k, v in failures.items()}, int(rob.limiting))
