"""Automatic tuning of the zero-phase robustness filter ``Q = q I`` to a convergence criterion.

For a scalar ``Q = |q_c|^2 I`` every criterion factors as ``|q(e^{jw})| * base(w)`` with a base
curve that does not depend on ``Q``: ``sigma_max(I - L SP)`` for E3/E7/E8 (equal for scalar ``Q``)
and ``sigma_max(I - L diag(SP))`` for E6. The base is computed once on the grid; each candidate
cut-off then costs one vectorised magnitude evaluation. The highest cut-off for which
``max_w |q| base < 1 - margin`` is found by a log-spaced scan followed by bisection.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass

import numpy as np

from mimoilc import _validate
from mimoilc.analysis.criteria import (
    MAX_DENSE_LIFTED_ORDER,
    CriterionResult,
    format_criterion,
    frequency_data,
    refined_curve,
    sigma_max,
)
from mimoilc.analysis.lifted import lifted_operator
from mimoilc.analysis.qsearch import _bisect, _FiniteTrialSearch, _progress, _step_down
from mimoilc.analysis.radius import dense_radius_facts
from mimoilc.core.filters import ZeroPhaseFilter, butterworth_gain
from mimoilc.core.result import DesignResult
from mimoilc.core.threads import one_blas_thread
from mimoilc.errors import DesignError, OptionError, ShapeError

__all__ = ["QTuning", "tune_q", "limit_for_finite_trials", "DEFAULT_MARGIN"]


@dataclass(frozen=True, eq=False, repr=False)
class QTuning(DesignResult):
    """Result of :func:`tune_q`.

    Attributes
    ----------
    filter : ZeroPhaseFilter
        The tuned ``Q``, exactly: ``filter.order`` and ``filter.cutoff`` are the Butterworth
        prototype's and ``filter.is_squared`` says whether the causal part is its square, so
        ``ZeroPhaseFilter.butterworth(order, cutoff, n, Ts, passes, squared)`` rebuilds it.
    order : int
        Butterworth order of the prototype (not doubled when squared).
    cutoff : float
        Cut-off of ``q_c`` [rad/sample].
    criterion : CriterionResult
        The criterion curve at the chosen cut-off (``criterion.max < 1 - margin``).
    margin : float
    scan_cutoffs, scan_max : ndarray
        The scanned cut-offs [rad/sample] and the criterion maximum at each.
    limited_by_nyquist : bool
        True when even the highest cut-off tried satisfies the criterion.
    finite_n : int or None
        Trial length of the finite-trial check (:func:`limit_for_finite_trials`), if made.
    finite_spectral_radius : float or None
        Spectral radius of the lifted trial map ``Q_N (I - L_N SP_N)`` at the chosen cut-off:
        the largest dense eigenvalue modulus when ``finite_check`` is ``"dense"`` (exact when
        ``"structure"``), else the Arnoldi estimate.
    finite_check : {"dense", "structure", "bound"} or None
        What showed that the finite-trial map converges: dense eigenvalues with their accuracy
        (:func:`~mimoilc.analysis.radius.dense_radius_facts`: radius plus accuracy below
        ``finite_radius_below``), the structure of the map, or a proved bound
        ``finite_radius_below`` (the norm bound, or a Stein certificate of
        :func:`~mimoilc.analysis.radius.stein_certificate`). When the dense eigenvalues of
        the chosen cut-off are too inaccurate to show convergence, ``"dense"`` with
        ``finite_radius_below >= 1`` (the verdict of ``lifted_convergence`` then says "not
        certified").
    finite_radius_below : float or None
        The spectral radius is shown below this (``"bound"``, ``"dense"``).

    Examples
    --------
    The order, cut-off and form rebuild the tuned filter:

    >>> import numpy as np
    >>> from mimoilc import PreviewFilter, StateSpaceModel, ZeroPhaseFilter, tune_q
    >>> g = StateSpaceModel.from_zpk([], [0.5], 0.5, 1.0)
    >>> t = tune_q(g, PreviewFilter(StateSpaceModel.gain(1.0, 1.0)), 2)
    >>> q = ZeroPhaseFilter.butterworth(t.order, t.cutoff, 1, 1.0, t.filter.passes,
    ...                                 t.filter.is_squared)
    >>> w = np.linspace(0, np.pi, 7)
    >>> bool(np.allclose(q.freqresp(w), t.filter.freqresp(w))), t.finite_n is None
    (True, True)
    """

    method_name = "q-tuning"

    filter: ZeroPhaseFilter
    order: int
    cutoff: float
    criterion: CriterionResult
    margin: float
    scan_cutoffs: np.ndarray
    scan_max: np.ndarray
    limited_by_nyquist: bool
    finite_n: int | None = None
    finite_spectral_radius: float | None = None
    finite_check: str | None = None
    finite_radius_below: float | None = None

    @property
    def cutoff_hz(self) -> float:
        return self.cutoff / (2 * np.pi * self.filter.Ts)

    @property
    def squared(self) -> bool:
        """True when ``Q = (q_c~ q_c)^2`` (the filter's causal part is the prototype squared)."""
        return bool(self.filter.is_squared)


def _make(order, wc, n, Ts, squared, passes="forward-backward"):
    return ZeroPhaseFilter.butterworth(order, wc, n, Ts, passes, squared)


#: Default margin of :func:`tune_q`: the criterion must stay below ``1 - DEFAULT_MARGIN``.
DEFAULT_MARGIN = 1e-3


def tune_q(sp, L, order: int, *, criterion: str = "E3", margin: float = DEFAULT_MARGIN, w=None,
           squared: bool = False, cutoff_range: tuple = (1e-4 * np.pi, 0.999 * np.pi),
           n_scan: int = 200, rtol: float = 1e-6, refine: bool = True) -> QTuning:
    """Highest Butterworth cut-off for which the criterion holds with ``margin``.

    The criterion is checked on the grid and, for a model, on a grid refined around its
    maxima (:func:`mimoilc.analysis.criteria.refined_curve`): a maximum between two grid
    points that exceeds the bound lowers the cut-off (refinement points are added to the grid
    and the search repeated), so the reported maximum is the curve's, not the grid's.

    Parameters
    ----------
    sp : model or FRF, p x q
        The plant the criterion is evaluated on (design model, true plant or measured FRF).
    L : PreviewFilter (or model / FRF), q x p
    order : int
        Butterworth order of the prototype ``q_c`` (``Q = |q_c|^2``, or ``|q_c|^4`` squared).
    criterion : {"E3", "E6", "E7", "E8"}
        E3/E7/E8 coincide for a scalar ``Q``; E6 ignores the interaction.
    margin : float
        Require ``max < 1 - margin`` (default :data:`DEFAULT_MARGIN`).
    w : ndarray, optional
        Grid [rad/sample]; an FRF's own grid by default.
    squared : bool
        Use ``Q = q^2`` (the source's choice for the MIMO ZPETC design); the returned filter
        keeps the prototype's order and says ``is_squared``.
    cutoff_range : (float, float)
        Search interval [rad/sample], within ``(0, pi)``.
    n_scan : int
        Cut-offs of the log-spaced scan (``>= 2``).
    rtol : float
        Relative width at which the bisection of the first crossing stops.
    refine : bool
        Verify between grid points (models only).

    Raises
    ------
    DesignError
        When no cut-off in the range satisfies the criterion: the message gives the frequency
        and size of the violation at the lowest cut-off tried.
    OptionError
        Bad ``criterion``, ``margin``, ``order``, ``n_scan`` or ``cutoff_range``.

    Examples
    --------
    >>> from mimoilc import PreviewFilter, StateSpaceModel
    >>> g = StateSpaceModel.from_zpk([], [0.5], 0.5, 1.0)
    >>> t = tune_q(g, PreviewFilter(StateSpaceModel.gain(1.0, 1.0)), 2)
    >>> t.criterion.max < 1 - t.margin
    True
    """
    crit = str(criterion).upper()
    if crit not in ("E3", "E6", "E7", "E8"):
        raise OptionError(f"unknown criterion {criterion!r}; use E3, E6, E7 or E8")
    margin = _validate.nonnegative(margin, "margin")
    if margin >= 1:
        raise OptionError(f"margin must be in [0, 1), got {margin!r}")
    order = _validate.integer(order, "Butterworth order", minimum=1)
    n_scan = _validate.integer(n_scan, "n_scan", minimum=2)
    lo, hi = (float(c) for c in cutoff_range)
    if not 0 < lo < hi < np.pi:
        raise OptionError(f"cutoff_range must satisfy 0 < low < high < pi, got {cutoff_range!r}")
    w, G, Ld, _, Ts, kind = frequency_data(sp, L, None, w)
    p, q = G.shape[1:]
    if crit == "E6" and p != q:
        raise ShapeError("E6 needs a square SP")

    def base_on(x):
        _, Gx, Lx, _, _, _ = frequency_data(sp, L, None, x)
        if crit == "E6":
            Gx = np.einsum("fii->fi", Gx)[:, :, None] * np.eye(q)
        return sigma_max(np.eye(q) - Lx @ Gx)

    base = base_on(w)
    bound = 1.0 - margin
    power = 2 if squared else 1
    cands = np.geomspace(lo, hi, n_scan)

    def worst(wc, grid, b):
        wc = np.atleast_1d(wc)
        g = butterworth_gain(order, wc[:, None], grid[None, :]) ** power
        return np.max(g * b[None, :], axis=1)

    for _ in range(8):  # search on the grid, verify between its points, repeat if refuted
        vals = worst(cands, w, base)
        ok = vals < bound
        if not ok[0]:
            qf = _make(order, lo, q, Ts, squared)
            curve = qf.scalar_response(w) * base
            k = int(np.argmax(curve))
            raise DesignError(
                f"{crit} cannot be met with a Butterworth Q of order {order}: even at cut-off "
                f"{lo:.3g} rad/sample it is {format_criterion(curve[k])}, not below "
                f"{format_criterion(bound)}, at w = {w[k]:.4g} rad/sample "
                f"({w[k] / (2 * np.pi * Ts):.4g} Hz); sigma_max(I - L SP) there is "
                f"{format_criterion(base[k])}"
            )
        # first infeasible candidate after the feasible start (the criterion need not be
        # monotone in the cut-off; the first crossing keeps every lower cut-off admissible)
        bad = np.flatnonzero(~ok)
        if bad.size == 0:
            wc, at_top = hi, True
        else:
            a, b = cands[bad[0] - 1], cands[bad[0]]
            while b - a > rtol * b:
                mid = 0.5 * (a + b)
                if worst(mid, w, base)[0] < bound:
                    a = mid
                else:
                    b = mid
            wc, at_top = a, False
        if not refine or kind != "model":
            break
        wr, br = _refine_at(wc, order, power, w, base, base_on)
        if worst(wc, wr, br)[0] < bound:
            w, base = wr, br
            break
        w, base = wr, br  # the refined grid refuted wc: search again on it
    else:
        raise DesignError(f"{crit}: the tuned cut-off could not be verified between grid points")
    qf = _make(order, wc, q, Ts, squared)
    res = CriterionResult(crit, w, qf.scalar_response(w) * base, Ts, kind)
    if res.max >= bound:
        raise DesignError(f"{crit} with the tuned Q is {format_criterion(res.max)}, not below "
                          f"{format_criterion(bound)}")
    return QTuning(qf, int(order), float(wc), res, float(margin), cands, vals, at_top)


def _refine_at(wc, order, power, w, base, base_on):
    """Grid and base curve refined around the maxima of the criterion at cut-off ``wc``."""
    known = dict(zip(w.tolist(), base.tolist(), strict=True))

    def curve(x):
        b = base_on(x)
        known.update(zip(x.tolist(), b.tolist(), strict=True))
        return butterworth_gain(order, wc, x) ** power * b

    wr, _ = refined_curve(curve, w)
    return wr, np.array([known[x] for x in wr.tolist()])


def limit_for_finite_trials(model, L, tuning: QTuning, n_samples: int = 300, *,
                            margin: float = 0.0, n_bisect: int = 8,
                            passes: tuple = ("forward-backward", "backward-forward")) -> QTuning:
    """Lower a tuned cut-off until the *finite-trial* iteration converges (theory pages: Finite trials).

    E3 is the long-trial limit. With a learning filter of large high-frequency gain the lifted
    map ``Q_N (I - L_N SP_N)`` can keep an eigenvalue outside the unit circle for every ``N``
    (start-of-trial transients of the zero-phase ``Q`` meet the large ``L``): the Toeplitz
    truncations do not commute and their Hankel corrections do not vanish as ``N`` grows.
    If the tuned cut-off itself gives a lifted map on ``model`` with spectral radius
    ``< 1 - margin`` it is kept. Otherwise the cut-off is halved until the map converges and
    then bisected (geometrically, ``n_bisect`` steps) between that cut-off and the last one
    that failed, trying both orders of the zero-phase passes (``T^T T`` and ``T T^T``: same
    ``|Q|``, edge correction at either end) and keeping the better; ``n_samples`` only has to be
    long compared with the filters' time constants, since the edge modes do not depend on ``N``.

    The result is a *boundary*, not necessarily the highest admissible cut-off: finite-trial
    convergence is not monotone in the cut-off, so bisection returns a cut-off ``wc`` that
    converges next to a higher one, at most ``wc 2^(2^-n_bisect)`` (0.27 % higher for the
    default ``n_bisect = 8``), that does not; higher cut-offs beyond it may converge again.

    Cost: for ``N q <=`` :data:`GUIDED_FROM` every candidate is decided by dense eigenvalues
    (``finite_check == "dense"``, ``finite_radius_below`` from the accuracy of the chosen
    one's eigenvalues; the design's verdict says "not certified" if that is not below 1).
    Above it the search runs on Arnoldi estimates of the ``O(N)`` trial map (:class:`~mimoilc.analysis.trialmap.TrialMap`, ``Lbar SP``'s Markov
    parameters computed once and reused for every ``Q``), which only guide it: the returned
    cut-off is then *proved* to converge, by the first of the deterministic norm bound below
    ``1 - margin``, a Stein certificate of ``rho < 1 - margin``
    (:func:`~mimoilc.analysis.radius.stein_certificate`, on the unit circle or on the
    circle of the smallest symbol peak; both for either pass order, ``finite_check ==
    "bound"``, the reported radius is the Arnoldi estimate) or, up to the dense size
    (:data:`~mimoilc.analysis.criteria.MAX_DENSE_LIFTED_ORDER` and the memory limit), dense
    eigenvalues within their accuracy (``"dense"``); a proof is sought only where the
    estimate is below ``1 - margin``, and the pass order is the better one by the estimates.
    If no proof is found for the cut-off the estimates chose, the search steps down from it,
    by the bisection's resolution and then by doubling steps, until a cut-off is proved, and
    bisects the last step on proofs: the returned cut-off is then within that resolution of
    one that was not proved (which may still converge). If the estimates find nothing, the
    search is repeated with every candidate proved (or refused). On a terminal a counter of
    the checked cut-offs runs on stderr.

    Parameters
    ----------
    model : StateSpaceModel
        The plant of the check (usually the design model ``SP^``).
    L : PreviewFilter
    tuning : QTuning
        Result of :func:`tune_q`; its order and ``squared`` form are kept.
    n_samples : int
        Trial length of the lifted check.
    margin : float
        Require spectral radius ``< 1 - margin``.
    n_bisect : int
        Bisection steps after the first converging halving: the bracket ends within a factor
        ``2^(2^-n_bisect)``.
    passes : tuple of str
        The pass orders to try (both by default; one to keep a user's choice).

    Raises
    ------
    DesignError
        When even a cut-off 1000 times lower does not make the finite-trial map converge.

    Examples
    --------
    A cut-off whose finite-trial map already converges is kept:

    >>> from mimoilc import PreviewFilter, StateSpaceModel, tune_q
    >>> g = StateSpaceModel.from_zpk([], [0.5], 0.5, 1.0)
    >>> L = PreviewFilter(StateSpaceModel.gain(1.0, 1.0))
    >>> t = tune_q(g, L, 2)
    >>> f = limit_for_finite_trials(g, L, t, 50)
    >>> f.cutoff == t.cutoff, f.finite_n, f.finite_spectral_radius < 1
    (True, 50, True)
    """
    passes = tuple(_validate.choice(x, ("forward-backward", "backward-forward"), "passes")
                   for x in passes)
    n_samples = _validate.integer(n_samples, "trial length", minimum=L.preview + 1)
    bound = 1.0 - margin
    with one_blas_thread(), \
            _progress(f"finite-trial Q search, N = {n_samples}") as tick:
        search = _FiniteTrialSearch(model, L, tuning, n_samples, passes, bound, tick,
                                    dense_limit=MAX_DENSE_LIFTED_ORDER, guided_from=GUIDED_FROM)
        if search.exact_mode:
            found = _bisect(search.exact, tuning, n_samples, n_bisect, bound)
        else:
            found = None
            with contextlib.suppress(DesignError):  # estimates only guide: proofs decide
                found = _bisect(search.fast, tuning, n_samples, n_bisect, bound)
            proved = None if found is None else search.verify(found)
            if found is None:  # the estimates found nothing: search on proofs
                found = _bisect(search.certified, tuning, n_samples, n_bisect, bound)
            elif proved is None:  # no proof for the estimates' choice: step down from it
                found = _step_down(search.certified, found[2], tuning, n_samples, n_bisect,
                                   bound)
            else:
                found = (*proved, *found[2:])
    best_q, best_r, best_wc, _, tuned_kept = found
    if id(best_q) not in search.facts:  # exact mode: the chosen Q's accuracy, stated
        f = dense_radius_facts(lifted_operator(model, L, best_q, n_samples), L.shape[0],
                               level=bound)
        search.facts[id(best_q)] = (f["check"], f["below"])
    check, below = search.facts[id(best_q)]
    fin = dict(finite_n=int(n_samples), finite_spectral_radius=float(best_r),
               finite_check=check, finite_radius_below=below)
    if tuned_kept:  # the tuned Q, possibly with the passes in the other order
        return QTuning(best_q, tuning.order, tuning.cutoff, tuning.criterion,
                       tuning.margin, tuning.scan_cutoffs, tuning.scan_max,
                       tuning.limited_by_nyquist, **fin)
    crit = CriterionResult(tuning.criterion.name, tuning.criterion.w,
                           best_q.scalar_response(tuning.criterion.w)
                           * _base_from(tuning), tuning.criterion.Ts,
                           tuning.criterion.evaluated_on)
    return QTuning(best_q, tuning.order, float(best_wc), crit, tuning.margin,
                   tuning.scan_cutoffs, tuning.scan_max, False, **fin)


#: ``N q`` from which :func:`limit_for_finite_trials` searches on Arnoldi estimates and proves
#: the outcome (below it dense eigenvalues per candidate cost less; measured on Example 7 at
#: ``N q = 400``: 5.5 s guided against 23 s dense per candidate, same cut-offs).
GUIDED_FROM = 200


def _base_from(tuning: QTuning) -> np.ndarray:
    """The Q-independent base curve of a tuning (criterion divided by ``|q|``)."""
    qr = tuning.filter.scalar_response(tuning.criterion.w)
    with np.errstate(divide="ignore", invalid="ignore"):
        base = np.where(qr > 0, tuning.criterion.values / qr, 0.0)
    return base
