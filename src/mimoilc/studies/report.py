"""What the case studies report: one record per design, one builder, and the run's output folder.

Both studies (the printer, Example 7) describe each design by a :class:`DesignRecord` built by
:func:`design_record`, so their ``summary.json`` files share the same keys: the robustness
filter in both units (``q_cutoff_hz`` and ``q_cutoff_rad_per_sample``), the criterion that was
checked and where (``criterion_evaluated_on``; ``criterion_holds`` is its verdict), the
trials, and the finite-trial check (spectral radius of the lifted trial map
``Q_N (I - L_N SP_N)`` for ``N = FINITE_N``, theory pages: Finite trials) with what it rests on
(``finite_trial_radius_check``: dense eigenvalues with their accuracy, the map's structure, a
proved bound or an estimate; ``finite_trial_basis`` says it in words) and its verdict
``finite_trial_converges`` (``None``: not certified). A value that was not computed is ``None``.

:class:`RunOutputs` writes every file of a run atomically (:func:`mimoilc._files.atomic_path`)
and ``summary.json`` last, as the manifest of the run (``manifest``: the file names written). A
new run in the same folder first deletes the files the previous manifest names, and only those:
a figure that a run does not produce again (e.g. the diverging-design figure) cannot be mistaken
for a result of the new run, and user files in the folder are never touched.
"""

from __future__ import annotations

import contextlib
import json
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mimoilc._files import atomic_path, atomic_write_text
from mimoilc.analysis import criteria
from mimoilc.core.result import jsonable
from mimoilc.errors import FileFormatError
from mimoilc.io import prepare_output_dir

__all__ = ["FINITE_N", "DesignRecord", "design_record", "RunOutputs"]

#: Trial length of the finite-trial (lifted) check of every design in the studies.
FINITE_N = 200


@dataclass(frozen=True)
class DesignRecord:
    """One design of a case study, as reported in ``summary.json``.

    Attributes
    ----------
    preview : int
        Preview of ``L`` [samples].
    stable : bool
        ``Lbar`` has all poles strictly inside the unit circle.
    q_order, q_cutoff_hz, q_cutoff_rad_per_sample, q_passes, q_squared
        The robustness filter ``Q`` (all ``None`` for ``Q = I``): Butterworth order of the
        prototype, cut-off [Hz] and [rad/sample], order of the zero-phase passes, whether the
        causal part is the prototype squared.
    criterion, criterion_evaluated_on, criterion_max, criterion_worst_w, criterion_worst_hz
        The convergence criterion checked (E3, E6, E7 or E8), on what (``"model"`` or
        ``"frf"``), its maximum and where [rad/sample], [Hz].
    criterion_holds : bool
        ``criterion_max < 1``: the criterion's verdict (sufficient for convergence of long
        trials), not a claim about the simulated or the finite trials (the same key as in
        ``mimoilc design --json``; the finite-trial verdict is ``finite_trial_spectral_radius``).
    error_norm : list of float
        ``||e_j||_2 = sigma_max(E_j)`` of trials ``0 .. n_trials``.
    asymptotic_error_norm : float or None
        The last trial's error norm, if no trial exceeded trial 0's.
    asymptotic_error_norm_lifted : float or None
        ``||e_inf||_2`` of the finite-trial fixed point (lifted, E5 for finite ``N``, one dense
        solve), where computed.
    diverged_at_trial : int or None
        First trial with an error norm above trial 0's (learning made it worse).
    max_error_growth : float
        ``max_j ||e_j|| / ||e_0||``.
    asymptotic_error_gain_max : float or None
        Largest gain of the frequency-domain fixed point (E5), where computed.
    finite_trial_n : int or None
        ``N`` of the finite-trial check.
    finite_trial_spectral_radius : float or None
        Spectral radius of ``Q_N (I - L_N SP_N)`` on ``finite_trial_evaluated_on``, as
        ``finite_trial_radius_check`` obtained it.
    finite_trial_evaluated_on : str or None
        The plant of that check (``"design model"``).
    finite_trial_radius_check : {"dense", "structure", "bound", "estimate"} or None
        What the radius rests on: dense eigenvalues (accurate to what ``finite_trial_basis``
        says), the structure of the map (exact), a proved upper bound
        (``finite_trial_radius_below``; the value is then an estimate) or an Arnoldi estimate
        alone (no verdict); ``None`` when the caller gave a radius without its basis.
    finite_trial_radius_below : float or None
        Proved: the spectral radius is below this.
    finite_trial_converges : bool or None
        The verdict: True when the radius is shown below 1, False when shown at or above 1,
        ``None`` when not certified (or not checked).
    finite_trial_basis : str or None
        The basis in words (e.g. ``"dense eigenvalues, accurate to 1e-12"``).
    published : dict or None
        The source's values for this design, where it gives them.
    extra : dict
        Design-specific values (e.g. ``gamma``, ``loop_previews``), merged into the JSON.

    Examples
    --------
    Built by :func:`design_record`; :meth:`as_dict` merges the extras and is strict JSON:

    >>> import json
    >>> import numpy as np
    >>> import mimoilc as mi
    >>> sp = mi.StateSpaceModel([[0.5]], [[1.0]], [[0.5]], [[0.0]], 1e-3)
    >>> L = mi.design(sp, "multiloop-zpetc").filter
    >>> hist = mi.run_trials(mi.IlcProblem(sp, np.ones((20, 1))), L, None, 2)
    >>> rec = design_record(L, None, mi.e3(sp, L), hist, extra={"gamma": float("nan")})
    >>> d = rec.as_dict()
    >>> d["gamma"], d["gamma_reason"][:4], d["q_order"], "q_order_reason" in d  # Q = I: no order
    (None, 'NaN:', None, False)
    >>> _ = json.dumps(d, allow_nan=False)
    """

    preview: int
    stable: bool
    q_order: int | None
    q_cutoff_hz: float | None
    q_cutoff_rad_per_sample: float | None
    q_passes: str | None
    q_squared: bool | None
    criterion: str
    criterion_evaluated_on: str
    criterion_max: float
    criterion_worst_w: float
    criterion_worst_hz: float
    criterion_holds: bool
    error_norm: list
    asymptotic_error_norm: float | None
    asymptotic_error_norm_lifted: float | None
    diverged_at_trial: int | None
    max_error_growth: float
    asymptotic_error_gain_max: float | None
    finite_trial_n: int | None
    finite_trial_spectral_radius: float | None
    finite_trial_evaluated_on: str | None
    finite_trial_radius_check: str | None = None
    finite_trial_radius_below: float | None = None
    finite_trial_converges: bool | None = None
    finite_trial_basis: str | None = None
    published: dict | None = None
    extra: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        """Plain JSON-ready dict (extras merged in, no NaN)."""
        out = {k: getattr(self, k) for k in self.__dataclass_fields__ if k != "extra"}
        out.update(self.extra)
        return jsonable(out)


def _basis_of_check(lc) -> dict:
    """The record's finite-trial fields from a :class:`LiftedConvergence`."""
    check, r, err = lc.radius_check, lc.spectral_radius, lc.radius_error
    note = f" ({lc.radius_note})" if lc.radius_note else ""
    if check == "structure":
        basis = ("exact by the structure of the map" if r is not None else
                 f"shown >= {lc.radius_at_least:.7g} by the structure of the map") + note
    elif check in ("dense", "exact"):
        basis = ("dense eigenvalues of the lifted map, " + (
            f"accurate to {err:.1g}" if err is not None and np.isfinite(err) else
            "accuracy unknown" if err is not None else "accuracy not estimated"))
        tried = (lc.radius_note or "").find("no Stein certificate")
        if tried >= 0:
            basis += "; " + lc.radius_note[tried:]
    elif check == "bound" and lc.radius_below is not None:
        basis = f"proved below {lc.radius_below:.7g}{note}" + (
            "" if lc.method == "dense" and lc.radius_error is not None
            else "; the value is an Arnoldi estimate")
    else:
        basis = "Arnoldi estimate, not a certificate"
    return {"spectral_radius": r, "check": check, "below": lc.radius_below,
            "converges": lc.converges, "basis": basis}


def _basis_of_tuning(r: float, check: str | None, below: float | None) -> dict:
    """The fields for a radius reused from :func:`limit_for_finite_trials` (its ``finite_check``)."""
    if check is None:  # a value given without its basis: no verdict claimed
        return {"spectral_radius": r, "check": None, "below": None, "converges": None,
                "basis": None}
    if check == "structure":
        return {"spectral_radius": r, "check": check, "below": below,
                "converges": bool(r < 1.0), "basis": "exact by the structure of the map"}
    shown = below is not None and below <= 1.0
    if check == "dense":
        basis = ("dense eigenvalues of the lifted map" + (
            f", accurate to {below - r:.1g}" if below is not None and below >= r else ""))
    else:
        basis = (f"proved below {below:.7g}; the value is an Arnoldi estimate"
                 if below is not None else "Arnoldi estimate, not a certificate")
    return {"spectral_radius": r, "check": check, "below": below,
            "converges": True if shown else None, "basis": basis}


def design_record(L, Q, crit, hist, *, finite_model=None, finite_n: int | None = None,
                  finite_spectral_radius: float | None = None,
                  finite_check: str | None = None, finite_radius_below: float | None = None,
                  fixed_point_model=None,
                  w=None, lifted_problem=None, published: dict | None = None,
                  extra: dict | None = None) -> DesignRecord:
    """Build the :class:`DesignRecord` of one design from what the study computed.

    Parameters
    ----------
    L : PreviewFilter
        The learning filter.
    Q : ZeroPhaseFilter or None
        The robustness filter (``None``: ``Q = I``).
    crit : CriterionResult
        The criterion reported (for instance E3 on the measured FRF).
    hist : TrialHistory
        The simulated trials.
    finite_model : StateSpaceModel, optional
        Compute the finite-trial check on this model for ``N = FINITE_N``
        (:func:`mimoilc.lifted_convergence`, with what its radius rests on), unless
        ``finite_spectral_radius`` is given (e.g. by :func:`limit_for_finite_trials`).
    finite_n, finite_spectral_radius : optional
        An already computed finite-trial radius (reused, not recomputed).
    finite_check, finite_radius_below : optional
        What that radius rests on (``QTuning.finite_check`` and ``finite_radius_below``):
        without them the record carries the value but no basis and no verdict.
    fixed_point_model : StateSpaceModel, optional
        With ``w``: the largest gain of the frequency-domain fixed point E5 when ``crit`` holds.
    w : ndarray, optional
        Frequency grid [rad/sample] of that fixed point.
    lifted_problem : IlcProblem, optional
        The finite-trial fixed point's error norm (lifted, one dense solve), when the trials
        did not diverge.
    published, extra : dict, optional
        The source's values; design-specific values merged into the JSON.

    Returns
    -------
    DesignRecord

    Examples
    --------
    A first-order plant inverted exactly (E9): E3 is zero and the error vanishes after one
    trial, but with a preview and ``Q = I`` the last sample of a finite trial never learns, so
    the lifted map has the eigenvalue 1 (theory pages: Finite trials):

    >>> import numpy as np
    >>> import mimoilc as mi
    >>> sp = mi.StateSpaceModel([[0.5]], [[1.0]], [[0.5]], [[0.0]], 1e-3)
    >>> L = mi.design(sp, "multiloop-zpetc").filter
    >>> r = np.sin(np.linspace(0.0, np.pi, 50))[:, None]
    >>> hist = mi.run_trials(mi.IlcProblem(sp, r), L, None, 3)
    >>> rec = design_record(L, None, mi.e3(sp, L), hist, finite_model=sp)
    >>> rec.criterion_holds, rec.preview, rec.diverged_at_trial, rec.finite_trial_n
    (True, 1, None, 200)
    >>> rec.error_norm[1] < 1e-12 * rec.error_norm[0], round(rec.finite_trial_spectral_radius, 9)
    (True, 1.0)
    >>> rec.finite_trial_radius_check, rec.finite_trial_converges
    ('structure', False)
    """
    norms = [float(x) for x in hist.error_norm]
    diverged_at = hist.first_trial_above(1.0)
    fin = None
    if finite_spectral_radius is not None:
        fin = _basis_of_tuning(float(finite_spectral_radius), finite_check, finite_radius_below)
    elif finite_model is not None:
        finite_n = FINITE_N
        fin = _basis_of_check(criteria.lifted_convergence(finite_model, L, Q, FINITE_N))
    gain_max = None
    if fixed_point_model is not None and crit.holds:
        fp = criteria.fixed_points(fixed_point_model, L, Q, w=w)
        gain_max = float(np.max(fp.error_gain()))
    e_lifted = None
    if lifted_problem is not None and diverged_at is None:
        e_lifted = float(np.linalg.norm(criteria.lifted_fixed_point(lifted_problem, L, Q)[1], 2))
    return DesignRecord(
        preview=int(L.preview),
        stable=bool(L.is_stable()),
        q_order=None if Q is None else Q.order,
        q_cutoff_hz=None if Q is None else float(Q.cutoff_hz),
        q_cutoff_rad_per_sample=None if Q is None else float(Q.cutoff),
        q_passes=None if Q is None else Q.passes,
        q_squared=None if Q is None else bool(Q.is_squared),
        criterion=crit.name,
        criterion_evaluated_on=crit.evaluated_on,
        criterion_max=crit.max,
        criterion_worst_w=crit.worst_w,
        criterion_worst_hz=crit.worst_hz,
        criterion_holds=bool(crit.holds),
        error_norm=norms,
        asymptotic_error_norm=None if diverged_at is not None else norms[-1],
        asymptotic_error_norm_lifted=e_lifted,
        diverged_at_trial=diverged_at,
        max_error_growth=float(max(norms) / norms[0]),
        asymptotic_error_gain_max=gain_max,
        finite_trial_n=None if fin is None else int(finite_n),
        finite_trial_spectral_radius=(None if fin is None or fin["spectral_radius"] is None
                                      else float(fin["spectral_radius"])),
        finite_trial_evaluated_on=None if fin is None else "design model",
        finite_trial_radius_check=None if fin is None else fin["check"],
        finite_trial_radius_below=(None if fin is None or fin["below"] is None
                                   else float(fin["below"])),
        finite_trial_converges=None if fin is None else fin["converges"],
        finite_trial_basis=None if fin is None else fin["basis"],
        published=published,
        extra=dict(extra or {}),
    )


class RunOutputs:
    """The output folder of one study run: atomic files, ``summary.json`` last as the manifest.

    Parameters
    ----------
    out_dir : path
        Created if needed. Files named by the manifest of a previous run in it are deleted
        first (only plain file names inside the folder; nothing else is touched).
    say : callable
        Receives notes (an existing folder, files removed).

    Examples
    --------
    A run records each file it writes; ``summary.json`` comes last and names them all:

    >>> import json, tempfile
    >>> out = RunOutputs(tempfile.mkdtemp(), say=print)
    >>> with out.path("e.csv") as tmp:
    ...     _ = tmp.write_text("1,2")
    >>> out.write_manifest({"study": "demo"})["manifest"]
    ['e.csv', 'summary.json']
    >>> json.loads((out.dir / "summary.json").read_text())["study"]
    'demo'
    """

    MANIFEST = "summary.json"

    def __init__(self, out_dir, say: Callable[[str], Any] = print):
        self.dir = prepare_output_dir(out_dir, say)
        self.files: list[str] = []
        removed = self._remove_previous()
        if removed:
            say(f"removed {len(removed)} file(s) of the previous run in {self.dir}: "
                + ", ".join(removed))

    def _previous_names(self) -> list[str]:
        path = self.dir / self.MANIFEST
        if not path.is_file():
            return []
        try:
            old = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise FileFormatError(f"{path}: not a readable summary of a previous run ({exc}); "
                                  "move it away or choose another --out folder") from None
        names = old.get("manifest") if isinstance(old, dict) else None
        if names is None and isinstance(old, dict):  # summaries written before the manifest
            names = [Path(str(p)).name for p in old.get("outputs", [])]
        return [n for n in (names or []) if isinstance(n, str)]

    def _remove_previous(self) -> list[str]:
        removed = []
        for name in self._previous_names():
            if name != Path(name).name or name in ("", ".", "..") or name == self.MANIFEST:
                continue  # only plain file names inside the folder
            p = self.dir / name
            if p.is_file() and not p.is_symlink():
                p.unlink()
                removed.append(name)
        return removed

    @contextlib.contextmanager
    def path(self, name: str) -> Iterator[Path]:
        """A temporary path to write ``name`` to; renamed onto it (and recorded) on success."""
        with atomic_path(self.dir / name) as tmp:
            yield tmp
        self.files.append(name)

    def final(self, name: str) -> str:
        """The final path of an output file, as a string."""
        return str(self.dir / name)

    def write_manifest(self, summary: dict) -> dict:
        """Write ``summary.json`` last: ``outputs`` (paths) and ``manifest`` (names) included."""
        names = self.files + [self.MANIFEST]
        summary["outputs"] = [self.final(n) for n in names]
        summary["manifest"] = names
        atomic_write_text(self.dir / self.MANIFEST, json.dumps(jsonable(summary), indent=2))
        return summary
