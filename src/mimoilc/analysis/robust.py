"""Robust convergence verdicts on measured FRFs: uncertainty boxes and sets of FRFs.

Uncertainty box
---------------
An FRF estimate with ``data_std`` (:func:`mimoilc.ident.estimate_frf`) defines, for ``K``
standard deviations, the entrywise box ``|SP_ij - SP^_ij| <= K std_ij`` at every measured line.
For any error ``Delta`` in the box, ``sigma_max(Delta) <= ||Delta||_F <= delta(w) =
||K std(w)||_F``. Since ``Q (I - L SP) = Q (I - L SP^) - Q L Delta``,

    sigma(Q (I - L SP)) <= sigma(Q (I - L SP^)) + sigma(Q L) delta(w)          (robust E3)

and ``sup_w`` of the right-hand side ``< 1`` is a sufficient condition for E3 to hold for *every*
plant in the box (on the measured lines). It is tighter than
``sigma(Q) (sigma(I - L SP^) + sigma(L) delta)``; for a scalar ``Q = q I`` both coincide, which is
the E8 form. For E6 only the diagonal error enters: ``delta_d(w) = K max_i std_ii(w)``.

Coverage
--------
For a circular complex Gaussian error with ``E|e|^2 = std^2``, ``|e|^2 / std^2`` is exponential
with mean 1, so one entry lies inside its disk of radius ``K std`` with probability
``1 - exp(-K^2)`` (0.98168 for K = 2, 0.99988 for K = 3). For all ``n`` entries of all lines
jointly the union bound gives at least ``1 - n exp(-K^2)``; it holds whatever the correlation
between entries (entries of one line are correlated through the inverted input matrix, so
independence is not assumed). The probabilities are those of the estimated standard deviations
being the true ones; with few periods the sample spread is itself uncertain. Nothing is said
between the measured lines.

Sets of FRFs
------------
For several FRFs (positions, machines) every verdict is evaluated on each and the worst case is
reported with the FRF and frequency where it occurs; :func:`tune_q_worst` tunes a scalar
Butterworth ``Q`` so that the (robust) criterion holds on all of them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mimoilc.analysis.criteria import CriterionResult, format_criterion, frequency_data
from mimoilc.analysis.qtuning import QTuning, _make
from mimoilc.core.filters import ZeroPhaseFilter, butterworth_gain
from mimoilc.core.frf import FRF, as_frf, is_frd
from mimoilc.core.linalg import sigma_max
from mimoilc.errors import DesignError, OptionError, ShapeError

__all__ = ["coverage_probability", "robust_criterion", "RobustResult", "MultiResult",
           "check_frfs", "tune_q_worst"]


def coverage_probability(K: float, n_entries: int = 1) -> tuple[float, float]:
    """``(per_entry, joint)`` probability that the ``K``-std disks cover the true entries.

    ``per_entry = 1 - exp(-K^2)`` (circular complex Gaussian error); ``joint`` is the union
    bound ``max(0, 1 - n_entries exp(-K^2))`` for all entries together.

    Parameters
    ----------
    K : float
        Radius of each entry's disk in standard deviations, ``>= 0``.
    n_entries : int
        Number of entries the joint statement covers.

    Examples
    --------
    >>> round(coverage_probability(3.0)[0], 5)
    0.99988
    """
    K = float(K)
    if not np.isfinite(K) or K < 0:
        raise OptionError(f"uncertainty K must be a number >= 0, got {K!r}")
    tail = float(np.exp(-K * K))
    return 1.0 - tail, max(0.0, 1.0 - int(n_entries) * tail)


@dataclass(frozen=True, eq=False)
class RobustResult:
    """A criterion on an FRF, nominal and over its uncertainty box.

    Attributes
    ----------
    nominal : CriterionResult
        The criterion on the estimate ``SP^``.
    robust : CriterionResult or None
        The sufficient bound over the box (``None`` when the FRF has no ``data_std`` or
        ``K`` is ``None``).
    K : float or None
    delta : ndarray or None, shape (n_freq,)
        ``delta(w)``, the bound on ``sigma_max`` of any error in the box.
    coverage_entry, coverage_joint : float or None
        See :func:`coverage_probability` (joint over all entries of all lines, union bound).
    n_entries : int or None
        Number of uncertain entries the joint statement covers.

    Examples
    --------
    Returned by :func:`robust_criterion`; the robust curve adds ``sigma_max(L) delta``:

    >>> import numpy as np
    >>> from mimoilc import FRF, PreviewFilter, StateSpaceModel
    >>> a = FRF([0.1, 0.2], [1.0, 1.0], 1e-3, data_std=[0.01, 0.01])
    >>> b = FRF([0.1, 0.2], [1.2, 0.9], 1e-3, data_std=[0.01, 0.01])
    >>> L = PreviewFilter(StateSpaceModel.gain(0.5, 1e-3), 0)
    >>> r = robust_criterion(a, L, K=3.0)
    >>> r.delta.tolist(), r.nominal.max, round(r.robust.max, 6), r.verdict is r.robust
    ([0.03, 0.03], 0.5, 0.515, True)
    """

    nominal: CriterionResult
    robust: CriterionResult | None
    K: float | None
    delta: np.ndarray | None
    coverage_entry: float | None
    coverage_joint: float | None
    n_entries: int | None = None

    @property
    def verdict(self) -> CriterionResult:
        """The robust curve when there is one, else the nominal."""
        return self.robust if self.robust is not None else self.nominal

    def as_dict(self) -> dict:
        """JSON-ready numbers."""
        n = self.nominal
        out = {"criterion": n.name, "nominal_max": n.max, "nominal_worst_w": n.worst_w,
               "nominal_worst_hz": n.worst_hz, "nominal_holds": n.holds,
               "uncertainty_K": self.K}
        if self.robust is not None:
            r = self.robust
            out.update({"robust_max": r.max, "robust_worst_w": r.worst_w,
                        "robust_worst_hz": r.worst_hz, "robust_holds": r.holds,
                        "coverage_per_entry": self.coverage_entry,
                        "coverage_joint_union_bound": self.coverage_joint})
        return out

    def describe(self) -> str:
        """One or two lines with the verdicts and the coverage statement; the numbers carry the
        digits that matter (a bound of ``0.9999996`` is not printed as ``1``)."""
        lines = [self.nominal.describe() + " (estimate)"]
        if self.robust is not None:
            r = self.robust
            holds = ("holds for every plant in the box" if r.holds
                     else "not shown for the whole box")
            lines.append(
                f"{r.name} over the {self.K:g}-std box: bound {format_criterion(r.max)} at "
                f"{r.worst_hz:.4g} Hz -> {holds}; each entry is inside its disk with probability "
                f"{format_criterion(self.coverage_entry)}, all {self.n_entries} entries jointly "
                + (f"with at least {format_criterion(self.coverage_joint)} (union bound)"
                   if self.coverage_joint > 0 else
                   "with a probability the union bound cannot bound from below (too many "
                   "entries for this K)"))
        return "\n".join(lines)


def _as_frf(sp):
    return as_frf(sp) if is_frd(sp) else sp


def robust_criterion(sp, L, Q=None, *, K: float | None = 3.0, criterion: str = "E3",
                     w=None) -> RobustResult:
    """E3 (or E6/E7/E8) on an FRF and, with ``data_std``, over its ``K``-std box.

    Parameters
    ----------
    sp : FRF (with ``data_std`` for the robust verdict), FrequencyResponseData or model
    L : PreviewFilter (or model/FRF), q x p
    Q : ZeroPhaseFilter (or model/FRF), q x q, optional
        For ``"E8"`` a scalar ``ZeroPhaseFilter``.
    K : float or None
        Standard deviations per entry; ``None`` gives the nominal verdict only.
    criterion : {"E3", "E6", "E7", "E8"}
    w : ndarray, optional
        Only for models; an FRF is evaluated on its own lines.

    Returns
    -------
    RobustResult

    Examples
    --------
    >>> import numpy as np
    >>> from mimoilc import FRF, PreviewFilter, StateSpaceModel
    >>> sp = FRF([0.1, 0.2], [1.0, 1.0], 1e-3, data_std=[0.01, 0.01])
    >>> L = PreviewFilter(StateSpaceModel.gain(0.5, 1e-3), 0)
    >>> r = robust_criterion(sp, L, K=3.0)
    >>> round(r.robust.max, 6)   # |1 - 0.5| + 0.5 * 3 * 0.01
    0.515
    """
    crit = str(criterion).upper()
    if crit not in ("E3", "E6", "E7", "E8"):
        raise OptionError(f"unknown criterion {criterion!r}; use E3, E6, E7 or E8")
    sp = _as_frf(sp)
    if crit == "E8":
        if Q is not None and not isinstance(Q, ZeroPhaseFilter):
            raise ShapeError("E8 needs a scalar zero-phase filter Q = q I (ZeroPhaseFilter)")
        wq, G, Ld, _, Ts, kind = frequency_data(sp, L, None, w)
        qn = G.shape[2]
        qs = np.ones(wq.size) if Q is None else Q.scalar_response(wq)
        Qd = qs[:, None, None] * np.eye(qn)
    else:
        wq, G, Ld, Qd, Ts, kind = frequency_data(sp, L, Q, w)
    p, q = G.shape[1:]
    if crit in ("E6",):
        if p != q:
            raise ShapeError("E6 needs a square SP")
        Gm = np.einsum("fii->fi", G)[:, :, None] * np.eye(q)
    else:
        Gm = G
    nominal = CriterionResult(crit, wq, sigma_max(Qd @ (np.eye(q) - Ld @ Gm)), Ts, kind)
    std = getattr(sp, "data_std", None) if isinstance(sp, FRF) else None
    if K is None or std is None:
        return RobustResult(nominal, None, None if K is None else float(K), None, None, None)
    pe, _ = coverage_probability(K)
    if crit == "E6":
        delta = float(K) * np.max(np.einsum("fii->fi", std), axis=1)
        n_ent = std.shape[0] * p
    else:
        delta = float(K) * np.sqrt(np.sum(std ** 2, axis=(1, 2)))
        n_ent = std.size
    _, pj = coverage_probability(K, n_ent)
    bound = nominal.values + sigma_max(Qd @ Ld) * delta
    robust = CriterionResult(crit, wq, bound, Ts, kind)
    return RobustResult(nominal, robust, float(K), delta, pe, pj, int(n_ent))


@dataclass(frozen=True, eq=False)
class MultiResult:
    """Criteria over several FRFs: each result and the worst case.

    Attributes
    ----------
    results : list of RobustResult
    names : list of str
    worst_index : int
        The FRF with the largest (robust when available) criterion.

    Examples
    --------
    Returned by :func:`check_frfs` and :func:`tune_q_worst`:

    >>> import numpy as np
    >>> from mimoilc import FRF, PreviewFilter, StateSpaceModel
    >>> a = FRF([0.1, 0.2], [1.0, 1.0], 1e-3, data_std=[0.01, 0.01])
    >>> b = FRF([0.1, 0.2], [1.2, 0.9], 1e-3, data_std=[0.01, 0.01])
    >>> L = PreviewFilter(StateSpaceModel.gain(0.5, 1e-3), 0)
    >>> m = check_frfs([a, b], L, K=3.0, names=["position 1", "position 2"])
    >>> m.names[m.worst_index], round(m.worst.robust.max, 6), m.holds
    ('position 2', 0.565, True)
    """

    results: list
    names: list
    worst_index: int

    @property
    def worst(self) -> RobustResult:
        return self.results[self.worst_index]

    @property
    def holds(self) -> bool:
        """True when the (robust where available) criterion is below 1 on every FRF."""
        return all(r.verdict.holds for r in self.results)

    def as_dict(self) -> dict:
        v = self.worst.verdict
        return {"frfs": [dict(name=n, **r.as_dict()) for n, r in zip(self.names, self.results)],
                "worst_frf": self.names[self.worst_index], "worst_max": v.max,
                "worst_w": v.worst_w, "worst_hz": v.worst_hz, "holds_on_all": self.holds}


def check_frfs(frfs, L, Q=None, *, K: float | None = None, criterion: str = "E3",
               names=None) -> MultiResult:
    """:func:`robust_criterion` on each FRF of a set; the worst case and where it is.

    Parameters
    ----------
    frfs : sequence of FRF (or FrequencyResponseData, models)
    L : PreviewFilter (or model/FRF), q x p
    Q : ZeroPhaseFilter, optional
    K : float, optional
        Standard deviations of the uncertainty box (FRFs with ``data_std``).
    criterion : {"E3", "E6", "E7", "E8"}
    names : list of str, optional
        One per FRF (default ``"FRF 1"``, ...).

    Returns
    -------
    MultiResult

    Raises
    ------
    OptionError
        An empty set, or names of another length.

    Examples
    --------
    One measurement per machine position; the worst is ``|1 - 0.5 * 1.2| + 0.5 * 3 * 0.01``:

    >>> import numpy as np
    >>> from mimoilc import FRF, PreviewFilter, StateSpaceModel
    >>> a = FRF([0.1, 0.2], [1.0, 1.0], 1e-3, data_std=[0.01, 0.01])
    >>> b = FRF([0.1, 0.2], [1.2, 0.9], 1e-3, data_std=[0.01, 0.01])
    >>> L = PreviewFilter(StateSpaceModel.gain(0.5, 1e-3), 0)
    >>> m = check_frfs([a, b], L, K=3.0, names=["position 1", "position 2"])
    >>> m.as_dict()["worst_frf"], round(m.as_dict()["worst_max"], 6), m.holds
    ('position 2', 0.565, True)
    """
    frfs = [_as_frf(f) for f in frfs]
    if not frfs:
        raise OptionError("no FRFs given")
    names = [f"FRF {i + 1}" for i in range(len(frfs))] if names is None else list(names)
    if len(names) != len(frfs):
        raise OptionError(f"{len(names)} names for {len(frfs)} FRFs")
    res = [robust_criterion(f, L, Q, K=K, criterion=criterion) for f in frfs]
    worst = int(np.argmax([r.verdict.max for r in res]))
    return MultiResult(res, names, worst)


def _base(sp, L, K, crit):
    """``Q``-independent curve for a scalar ``Q``: ``sigma(I - L SP^) + sigma(L) delta``."""
    r = robust_criterion(sp, L, None, K=K, criterion="E6" if crit == "E6" else "E3")
    return r.verdict


def tune_q_worst(frfs, L, order: int, *, K: float | None = None, criterion: str = "E3",
                 margin: float = 0.0, squared: bool = False,
                 cutoff_range: tuple = (1e-4 * np.pi, 0.999 * np.pi), n_scan: int = 200,
                 rtol: float = 1e-6, names=None) -> tuple[QTuning, MultiResult]:
    """Highest Butterworth cut-off for which the criterion holds on *every* FRF of a set.

    The same scan and bisection as :func:`mimoilc.analysis.qtuning.tune_q` (whose single-FRF,
    ``K = None`` result it reproduces), on the union of the FRFs' curves; with ``K`` the robust
    bound of :func:`robust_criterion` is used for the FRFs that carry ``data_std``.

    Parameters
    ----------
    frfs : sequence of FRF (or models)
    L : PreviewFilter
    order : int
        Butterworth order of ``q_c``.
    K : float, optional
        Standard deviations of the uncertainty box.
    criterion : {"E3", "E6", "E7", "E8"}
    margin, squared, cutoff_range, n_scan, rtol
        As :func:`~mimoilc.analysis.qtuning.tune_q`.
    names : list of str, optional

    Returns
    -------
    (QTuning, MultiResult)
        The tuning (its ``criterion`` is the worst FRF's curve) and the per-FRF verdicts at the
        chosen ``Q``.

    Raises
    ------
    DesignError
        No cut-off in the range makes the criterion hold on all FRFs; the message names the FRF
        and frequency of the violation.

    Examples
    --------
    A second measurement whose gain grows with frequency (2.5 times the model's at Nyquist)
    limits Q; E3 then holds on both:

    >>> import numpy as np
    >>> import mimoilc as mi
    >>> sp = mi.StateSpaceModel([[0.5]], [[1.0]], [[0.5]], [[0.0]], 1e-3)
    >>> L = mi.design(sp, "mimo-zpetc").filter
    >>> w = np.linspace(0.01, 3.1, 300)
    >>> f1 = mi.FRF.from_model(sp, w)
    >>> f2 = mi.FRF(w, f1.data * (1 + 1.5 * w / np.pi)[:, None, None], 1e-3)
    >>> t, m = tune_q_worst([f1, f2], L, 2, names=["nominal", "resonant"])
    >>> round(t.cutoff / np.pi, 3), m.names[m.worst_index], m.holds
    (0.844, 'resonant', True)
    """
    crit = str(criterion).upper()
    if crit not in ("E3", "E6", "E7", "E8"):
        raise OptionError(f"unknown criterion {criterion!r}; use E3, E6, E7 or E8")
    if int(order) != order or order < 1:
        raise OptionError(f"Butterworth order must be an integer >= 1, got {order!r}")
    if not 0 <= margin < 1:
        raise OptionError("margin must be in [0, 1)")
    frfs = [_as_frf(f) for f in frfs]
    if not frfs:
        raise OptionError("no FRFs given")
    names = [f"FRF {i + 1}" for i in range(len(frfs))] if names is None else list(names)
    curves = [_base(f, L, K, crit) for f in frfs]
    Ts = curves[0].Ts
    for c in curves[1:]:
        if abs(c.Ts - Ts) > 1e-9 * Ts:
            raise ShapeError("all FRFs must have the same sampling time")
    w_all = np.concatenate([c.w for c in curves])
    base = np.concatenate([c.values for c in curves])
    owner = np.concatenate([np.full(c.w.size, i) for i, c in enumerate(curves)])
    power = 2 if squared else 1
    bound = 1.0 - margin

    def worst(wc):
        wc = np.atleast_1d(wc)
        g = butterworth_gain(order, wc[:, None], w_all[None, :]) ** power
        return np.max(g * base[None, :], axis=1)

    lo, hi = cutoff_range
    cands = np.geomspace(lo, hi, n_scan)
    vals = worst(cands)
    ok = vals < bound
    if not ok[0]:
        g = butterworth_gain(order, lo, w_all) ** power * base
        k = int(np.argmax(g))
        raise DesignError(
            f"{crit} cannot be met on all FRFs with a Butterworth Q of order {order}: even at "
            f"cut-off {lo:.3g} rad/sample it is {g[k]:.6g}, not below {bound:.6g}, on "
            f"{names[owner[k]]} at {w_all[k] / (2 * np.pi * Ts):.4g} Hz")
    bad = np.flatnonzero(~ok)
    if bad.size == 0:
        wc, at_top = hi, True
    else:
        a, b = cands[bad[0] - 1], cands[bad[0]]
        while b - a > rtol * b:
            mid = 0.5 * (a + b)
            if worst(mid)[0] < bound:
                a = mid
            else:
                b = mid
        wc, at_top = a, False
    n_ch = L.shape[0]
    qf = _make(order, wc, n_ch, Ts, squared)
    multi = check_frfs(frfs, L, qf, K=K, criterion=crit, names=names)
    tuning = QTuning(qf, int(order), float(wc), multi.worst.verdict, float(margin), cands, vals,
                     at_top)
    return tuning, multi
