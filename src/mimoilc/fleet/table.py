"""A sweep: one design-and-verify row per input file, over many plants, FRFs or loops.

Each row is computed by :func:`sweep_row` from the input's path and a :class:`SweepSpec`
(the method and the Q options of ``mimoilc design``), independently of every other row, so
the rows can run anywhere (:mod:`mimoilc.fleet.engine`). A bad input never stops the sweep:
its row carries the refusal in ``error`` and the other columns empty.

Columns (:data:`COLUMNS`): ``input``, ``method``, ``preview``, ``q_order``,
``q_cutoff_rad_per_sample``, ``q_cutoff_hz``, ``criterion``, ``criterion_max``,
``criterion_worst_w``, ``criterion_holds`` (the named criterion, E3 by default, evaluated on the
input: on its model, or on its own grid for an FRF), ``trial_length``, ``finite_trial_norm``,
``finite_trial_spectral_radius``, ``finite_trial_converges`` (the finite-trial check of
:func:`mimoilc.lifted_convergence` for trials of ``trial_length`` samples, on models only; the
verdict is empty when not certified or not checked), ``finite_trial_method`` (``dense`` lifted
matrices or the ``operator``: then the norm is a Lanczos lower bound and
``finite_trial_norm_bound`` its proved upper bound), ``finite_trial_norm_bound``,
``finite_trial_radius_check`` (what the radius rests on: ``dense`` eigenvalues with their
accuracy, the map's ``structure``, a proved ``bound``, or an Arnoldi ``estimate``, which decides
nothing), ``initial_error_norm``, ``final_error_norm`` (``||e||_2`` of trial 0 and of the last
simulated trial when a reference is given), ``seconds`` and ``error``.

E6 is a verdict only for a diagonal (multi-loop) ``L``
(:func:`mimoilc.analysis.e6_scope.require_criterion_applies`): with ``criterion="E6"`` an input
whose designed ``L`` is not diagonal is refused (its row says why) before any tuning.
"""

from __future__ import annotations

import csv
import io as _io
import math
import os
import statistics
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mimoilc import _validate
from mimoilc._files import atomic_path, atomic_write_text
from mimoilc.analysis import criteria
from mimoilc.analysis.e6_scope import require_criterion_applies
from mimoilc.analysis.qtuning import tune_q
from mimoilc.analysis.trials import IlcProblem, run_trials
from mimoilc.core.filters import ZeroPhaseFilter
from mimoilc.errors import MimoIlcError, OptionError
from mimoilc.fleet.engine import TaskFailure, run_tasks

# the inputs of a sweep (files and the reference) are read in fleet.inputs (re-exported here)
from mimoilc.fleet.inputs import _load_reference, expand_inputs, read_reference
from mimoilc.io import is_frf_file, load_fields, load_frf, load_loop
from mimoilc.methods import available_methods, design, method_spec

__all__ = ["COLUMNS", "SweepSpec", "expand_inputs", "design_input", "read_reference",
           "sweep_row", "sweep", "summarise", "write_table"]

COLUMNS = (
    "input", "method", "preview", "q_order", "q_cutoff_rad_per_sample", "q_cutoff_hz",
    "criterion", "criterion_max", "criterion_worst_w", "criterion_holds", "trial_length",
    "finite_trial_norm", "finite_trial_spectral_radius", "finite_trial_converges",
    "finite_trial_method", "finite_trial_norm_bound", "finite_trial_radius_check",
    "initial_error_norm", "final_error_norm", "seconds", "error",
)
_CRITERIA = {"E3": criteria.e3, "E6": criteria.e6, "E7": criteria.e7, "E8": criteria.e8}


@dataclass(frozen=True)
class SweepSpec:
    """What to do with every input: the design and its verification.

    Parameters
    ----------
    method : str
        A design method of :func:`mimoilc.available_methods`.
    preview : int, optional
        Preview [samples] (H-infinity methods).
    q_order : int, optional
        Butterworth order of Q; ``None`` means ``Q = I``.
    q_cutoff : float, optional
        Fixed Q cut-off [rad/sample]; exclusive with ``q_tune``.
    q_tune : bool
        Tune the highest cut-off for which ``criterion`` holds (on each input).
    criterion : {"E3", "E6", "E7", "E8"}
        The criterion reported (and tuned to); E6 only for inputs whose ``L`` is diagonal.
    margin : float, optional
        Tuning margin: require ``max < 1 - margin`` (default that of :func:`mimoilc.tune_q`).
    trial_length : int, optional
        Also check trials of this many samples (:func:`mimoilc.lifted_convergence`: norm,
        spectral radius, what the radius rests on, and the verdict where it is certified).
    reference : str, optional
        A reference file (``.npy`` or ``.csv``, shape ``(N, p)``): with a loop input it is ``r``,
        with an ``SP`` input it is the trial-0 error; ``n_trials`` trials are simulated.
    n_trials : int
        Trials to simulate with ``reference``.

    Examples
    --------
    MIMO ZPETC on every input, Q of order 2 tuned to E3, and the finite-trial verdict for
    trials of 50 samples:

    >>> spec = SweepSpec("mimo-zpetc", q_order=2, q_tune=True, trial_length=50)
    >>> spec.criterion, spec.n_trials
    ('E3', 10)
    """

    method: str
    preview: int | None = None
    q_order: int | None = None
    q_cutoff: float | None = None
    q_tune: bool = False
    criterion: str = "E3"
    margin: float | None = None
    trial_length: int | None = None
    reference: str | None = None
    n_trials: int = 10

    def __post_init__(self) -> None:
        if not method_spec(self.method).lti:
            raise OptionError(
                f"method {self.method!r} is not an LTI learning filter (its law is applied "
                "by FFT or a Riccati sweep), so a sweep cannot judge it with E3-E8: design it "
                "per machine with `mimoilc design` (methods a sweep takes: "
                + ", ".join(m for m in available_methods() if method_spec(m).lti) + ")")
        _validate.choice(self.criterion, _CRITERIA, "criterion")
        if self.q_order is None and (self.q_cutoff is not None or self.q_tune):
            raise OptionError("a Q cut-off or Q tuning needs a Q order")
        if self.q_order is not None:
            _validate.integer(self.q_order, "q_order", minimum=1, maximum=12)
            if (self.q_cutoff is None) == (not self.q_tune):
                raise OptionError("with a Q order give exactly one of a cut-off or tuning")
        if self.q_cutoff is not None and not 0 < self.q_cutoff <= np.pi:
            raise OptionError(f"Q cut-off must be in (0, pi] rad/sample, got {self.q_cutoff!r}")
        if self.trial_length is not None:
            _validate.integer(self.trial_length, "trial_length", minimum=2)
        _validate.integer(self.n_trials, "n_trials", minimum=1)


def _q_filter(spec: SweepSpec, n_channels: int, Ts: float) -> ZeroPhaseFilter | None:
    if spec.q_cutoff is None:
        return None
    return ZeroPhaseFilter.butterworth(spec.q_order, spec.q_cutoff, n_channels, Ts)


def design_input(path: str, spec: SweepSpec):
    """Load one input and design its learning filter as :func:`sweep_row` does.

    Parameters
    ----------
    path : str
        A plant, loop or FRF file.
    spec : SweepSpec

    Returns
    -------
    target : StateSpaceModel or FRF
        ``SP`` (the model, or the measured FRF).
    s : StateSpaceModel or None
        The loop's ``S`` when the input is a loop file.
    model : StateSpaceModel or None
        ``target`` when it is a model (``None`` for an FRF).
    L : PreviewFilter
    q_fixed : ZeroPhaseFilter or None
        The fixed Q of ``spec`` (``None`` when tuned or ``Q = I``).

    Raises
    ------
    MimoIlcError, OSError
        The input cannot be read or designed; E6 asked for a non-diagonal ``L``.

    Examples
    --------
    >>> import os, tempfile
    >>> import numpy as np
    >>> plant = os.path.join(tempfile.mkdtemp(), "sp.npz")
    >>> np.savez(plant, A=[[0.5]], B=[[1.0]], C=[[0.5]], D=[[0.0]], Ts=1e-3)
    >>> target, s, model, L, q = design_input(plant, SweepSpec("mimo-zpetc"))
    >>> L.preview, model is target, q is None
    (1, True, True)
    """
    fields = load_fields(path)
    if is_frf_file(fields):
        target, s, model = load_frf(path, fields), None, None
    else:
        target, s = load_loop(path)
        model = target
    q_fixed = _q_filter(spec, target.shape[1], target.Ts)
    uses_preview = method_spec(spec.method).uses_preview
    d = design(target, spec.method, preview=spec.preview if uses_preview else None, Q=q_fixed)
    require_criterion_applies(spec.criterion, d.filter)  # E6: a diagonal L only
    return target, s, model, d.filter, q_fixed


def sweep_row(job: tuple[str, SweepSpec]) -> dict[str, Any]:
    """One row of the table: design for one input, verify, optionally simulate.

    Parameters
    ----------
    job : (str, SweepSpec)
        The input file and what to do with it.

    Returns
    -------
    dict
        One value per :data:`COLUMNS` entry (``None`` where not computed); a refused input has
        its message in ``"error"``.

    Examples
    --------
    >>> import os, tempfile
    >>> import numpy as np
    >>> folder = tempfile.mkdtemp()
    >>> plant = os.path.join(folder, "sp.npz")
    >>> np.savez(plant, A=[[0.5]], B=[[1.0]], C=[[0.5]], D=[[0.0]], Ts=1e-3)
    >>> spec = SweepSpec("mimo-zpetc", q_order=2, q_tune=True, trial_length=50)
    >>> row = sweep_row((plant, spec))
    >>> row["error"], row["criterion_holds"], row["finite_trial_converges"], row["q_cutoff_hz"]
    ('', True, True, 499.5)
    >>> sweep_row((os.path.join(folder, "missing.npz"), spec))["error"]
    'FileFormatError: .../missing.npz: no such file'
    """
    path, spec = job
    row: dict[str, Any] = dict.fromkeys(COLUMNS)
    row.update(input=path, method=spec.method, criterion=spec.criterion, error="")
    t0 = time.perf_counter()
    try:
        target, s, model, L, q_fixed = design_input(path, spec)
        row["preview"] = int(L.preview)
        if spec.q_tune:
            kw = {} if spec.margin is None else {"margin": spec.margin}
            t = tune_q(target, L, spec.q_order, criterion=spec.criterion, **kw)
            Q, res = t.filter, t.criterion
        else:
            Q = q_fixed
            res = _CRITERIA[spec.criterion](target, L, Q)
        if Q is not None:
            row.update(q_order=spec.q_order, q_cutoff_rad_per_sample=float(Q.cutoff),
                       q_cutoff_hz=float(Q.cutoff_hz))
        row.update(criterion_max=float(res.max), criterion_worst_w=float(res.worst_w),
                   criterion_holds=bool(res.max < 1.0))
        if spec.trial_length is not None:
            if model is None:
                raise OptionError("a finite-trial verdict needs a model, not an FRF")
            lc = criteria.lifted_convergence(model, L, Q, spec.trial_length)
            row.update(trial_length=int(spec.trial_length),
                       finite_trial_norm=float(lc.norm),
                       finite_trial_spectral_radius=(None if lc.spectral_radius is None
                                                     else float(lc.spectral_radius)),
                       finite_trial_converges=lc.converges,  # None: not certified
                       finite_trial_method=lc.method,
                       finite_trial_norm_bound=(None if lc.norm_bound is None
                                                else float(lc.norm_bound)),
                       finite_trial_radius_check=lc.radius_check)
        if spec.reference is not None:
            if model is None:
                raise OptionError("simulated trials need a model, not an FRF")
            r = _load_reference(spec.reference, model.n_outputs)
            hist = run_trials(IlcProblem(model, r, s), L, Q, spec.n_trials,
                              store_signals=False)
            row.update(initial_error_norm=float(hist.error_norm[0]),
                       final_error_norm=float(hist.error_norm[-1]))
    except (MimoIlcError, OSError) as exc:
        for k in COLUMNS[2:-2]:
            row[k] = None
        row["error"] = f"{type(exc).__name__}: {exc}".replace("\n", " ")
    row["seconds"] = time.perf_counter() - t0
    return row


def sweep(inputs: list[str], spec: SweepSpec, *, scheduler: str = "synchronous",
          workers: int | None = None, progress=None, notice=None) -> list[dict[str, Any]]:
    """Rows of :func:`sweep_row` for every input, in input order, on the chosen scheduler.

    Parameters
    ----------
    inputs : list of str
        Input files (see :func:`expand_inputs` for directories and patterns).
    spec : SweepSpec
        The design and verification.
    scheduler, workers, progress, notice
        As :func:`mimoilc.fleet.engine.run_tasks`.

    Returns
    -------
    list of dict
        One row per input; an input lost with its worker has ``error`` beginning
        ``"missing: "``.

    Examples
    --------
    >>> sweep([], SweepSpec("mimo-zpetc"))
    []
    """
    files = expand_inputs(inputs)
    results = run_tasks(sweep_row, [(f, spec) for f in files], scheduler=scheduler,
                        workers=workers, progress=progress, notice=notice)
    rows = []
    for f, r in zip(files, results):
        if isinstance(r, TaskFailure):
            reason = r.reason
            r = dict.fromkeys(COLUMNS)
            r.update(input=f, method=spec.method, criterion=spec.criterion,
                     error=f"missing: the task was lost ({reason})")
        rows.append(r)
    return rows


def _fmt(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ""
    return str(v)


def write_table(rows: list[dict[str, Any]], path: str | os.PathLike) -> Path:
    """Write the rows as CSV (``.csv``) or Parquet (``.parquet``), atomically.

    Parquet needs ``pyarrow`` (the ``mimoilc[parquet]`` extra).

    Parameters
    ----------
    rows : list of dict
        Rows of :func:`sweep` (the :data:`COLUMNS` are written, in that order).
    path : path-like
        Output file; its suffix chooses the format.

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    OptionError
        Another suffix, or Parquet without pyarrow.

    Examples
    --------
    >>> import os, tempfile
    >>> import numpy as np
    >>> folder = tempfile.mkdtemp()
    >>> plant = os.path.join(folder, "sp.npz")
    >>> np.savez(plant, A=[[0.5]], B=[[1.0]], C=[[0.5]], D=[[0.0]], Ts=1e-3)
    >>> spec = SweepSpec("mimo-zpetc", q_order=2, q_tune=True, trial_length=50)
    >>> out = write_table(sweep([plant], spec), os.path.join(folder, "fleet.csv"))
    >>> open(out).read().splitlines()[0].split(",")[:4]
    ['input', 'method', 'preview', 'q_order']
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".csv":
        buf = _io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(COLUMNS)
        for r in rows:
            w.writerow([_fmt(r.get(c)) for c in COLUMNS])
        atomic_write_text(path, buf.getvalue())
        return path
    if suffix == ".parquet":
        try:
            import pyarrow as pa
            import pyarrow.parquet as pq
        except ImportError:
            raise OptionError("Parquet output needs pyarrow: pip install 'mimoilc[parquet]'"
                              ) from None
        clean = [{c: (None if isinstance(r.get(c), float) and not math.isfinite(r[c])
                      else r.get(c)) for c in COLUMNS} for r in rows]
        table = pa.Table.from_pylist(clean)
        with atomic_path(path) as tmp:
            pq.write_table(table, tmp)
        return path
    raise OptionError(f"sweep table must be .csv or .parquet, got {path.name!r}")


def _quantiles(x: list[float]) -> dict[str, float] | None:
    if not x:
        return None
    x = sorted(x)
    q = statistics.quantiles(x, n=4, method="inclusive") if len(x) > 1 else [x[0]] * 3
    return {"min": x[0], "q25": q[0], "median": q[1], "q75": q[2], "max": x[-1]}


def summarise(rows: list[dict[str, Any]], spec: SweepSpec) -> dict[str, Any]:
    """Counts, the worst case, and the distribution of cut-offs and errors of a sweep.

    Parameters
    ----------
    rows : list of dict
        Rows of :func:`sweep`.
    spec : SweepSpec
        The spec the rows were made with.

    Returns
    -------
    dict
        JSON-safe: ``n_inputs``, ``n_designed``, ``n_refused``, ``n_missing``,
        ``n_criterion_holds``, ``n_finite_trial_checked`` (designed rows with a finite-trial
        check), ``n_finite_trial_converges`` (shown to converge),
        ``n_finite_trial_not_certified`` (neither shown to converge nor not to), ``worst``
        (input and value of the largest criterion maximum), ``q_cutoff_hz`` and
        ``final_error_norm`` quantiles, ``refused`` (input -> message), ``spec``.

    Examples
    --------
    >>> import os, tempfile
    >>> import numpy as np
    >>> folder = tempfile.mkdtemp()
    >>> plant = os.path.join(folder, "sp.npz")
    >>> np.savez(plant, A=[[0.5]], B=[[1.0]], C=[[0.5]], D=[[0.0]], Ts=1e-3)
    >>> spec = SweepSpec("mimo-zpetc", q_order=2, q_tune=True, trial_length=50)
    >>> rows = sweep([plant, os.path.join(folder, "missing.npz")], spec)
    >>> s = summarise(rows, spec)
    >>> s["n_inputs"], s["n_designed"], s["n_refused"], s["n_criterion_holds"]
    (2, 1, 1, 1)
    """
    ok = [r for r in rows if not r["error"]]
    missing = [r for r in rows if r["error"].startswith("missing:")]
    worst = max(ok, key=lambda r: r["criterion_max"], default=None)
    checked = [r for r in ok if r["trial_length"] is not None]
    return {
        "n_inputs": len(rows),
        "n_designed": len(ok),
        "n_refused": len(rows) - len(ok) - len(missing),
        "n_missing": len(missing),
        "n_criterion_holds": sum(bool(r["criterion_holds"]) for r in ok),
        "n_finite_trial_checked": len(checked),
        "n_finite_trial_converges": sum(r["finite_trial_converges"] is True for r in checked),
        "n_finite_trial_not_certified": sum(r["finite_trial_converges"] is None
                                            for r in checked),
        "worst": None if worst is None else {
            "input": worst["input"], "criterion": spec.criterion,
            "criterion_max": worst["criterion_max"],
            "criterion_worst_w": worst["criterion_worst_w"]},
        "q_cutoff_hz": _quantiles([r["q_cutoff_hz"] for r in ok
                                   if r["q_cutoff_hz"] is not None]),
        "final_error_norm": _quantiles([r["final_error_norm"] for r in ok
                                        if r["final_error_norm"] is not None]),
        "seconds_total": float(sum(r["seconds"] or 0.0 for r in rows)),
        "refused": {r["input"]: r["error"] for r in rows if r["error"]},
        "spec": asdict(spec),
    }
