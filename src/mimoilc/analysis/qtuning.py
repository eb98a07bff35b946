"""Automatic tuning of the zero-phase robustness filter ``Q = q I`` to a convergence criterion.

For a scalar ``Q = |q_c|^2 I`` every criterion factors as ``|q(e^{jw})| * base(w)`` with a base
curve that does not depend on ``Q``: ``sigma_max(I - L SP)`` for E3/E7/E8 (equal for scalar ``Q``)
and ``sigma_max(I - L diag(SP))`` for E6. The base is computed once on the grid; each candidate
cut-off then costs one vectorised magnitude evaluation. The highest cut-off for which
``max_w |q| base < 1 - margin`` is found by a log-spaced scan followed by bisection.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mimoilc.analysis.criteria import CriterionResult, frequency_data, sigma_max
from mimoilc.core.filters import ZeroPhaseFilter, butterworth_gain
from mimoilc.errors import DesignError, ShapeError

__all__ = ["QTuning", "tune_q", "limit_for_finite_trials"]


@dataclass(frozen=True, eq=False)
class QTuning:
    """Result of :func:`tune_q`.

    Attributes
    ----------
    filter : ZeroPhaseFilter
        The tuned ``Q`` (``q_c^2``-squared form when ``squared=True``).
    order : int
        Butterworth order of the causal ``q_c``.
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
        Spectral radius of the lifted trial map ``Q_N (I - L_N SP_N)`` at the chosen cut-off.
    """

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

    @property
    def cutoff_hz(self) -> float:
        return self.cutoff / (2 * np.pi * self.filter.Ts)


def _make(order, wc, n, Ts, squared, passes="forward-backward"):
    qf = ZeroPhaseFilter.butterworth(order, wc, n, Ts, passes)
    return qf.squared() if squared else qf


def tune_q(sp, L, order: int, *, criterion: str = "E3", margin: float = 0.0, w=None,
           squared: bool = False, cutoff_range: tuple = (1e-4 * np.pi, 0.999 * np.pi),
           n_scan: int = 200, rtol: float = 1e-6) -> QTuning:
    """Highest Butterworth cut-off for which the criterion holds with ``margin``.

    Parameters
    ----------
    sp : model or FRF, p x q
        The plant the criterion is evaluated on (design model, true plant or measured FRF).
    L : PreviewFilter (or model / FRF), q x p
    order : int
        Butterworth order of the causal ``q_c`` (``Q = |q_c|^2``).
    criterion : {"E3", "E6", "E7", "E8"}
        E3/E7/E8 coincide for a scalar ``Q``; E6 ignores the interaction.
    margin : float
        Require ``max < 1 - margin``.
    w : ndarray, optional
        Grid [rad/sample]; an FRF's own grid by default.
    squared : bool
        Use ``Q = q^2`` (the source's choice for the MIMO ZPETC design).
    cutoff_range : (float, float)
        Search interval [rad/sample].

    Raises
    ------
    DesignError
        When no cut-off in the range satisfies the criterion: the message gives the frequency
        and size of the violation at the lowest cut-off tried.
    """
    crit = criterion.upper()
    if crit not in ("E3", "E6", "E7", "E8"):
        raise ShapeError(f"unknown criterion {criterion!r}; use E3, E6, E7 or E8")
    if not 0 <= margin < 1:
        raise ShapeError("margin must be in [0, 1)")
    w, G, Ld, _, Ts, kind = frequency_data(sp, L, None, w)
    p, q = G.shape[1:]
    if crit == "E6":
        if p != q:
            raise ShapeError("E6 needs a square SP")
        Gd = np.einsum("fii->fi", G)[:, :, None] * np.eye(q)
        base = sigma_max(np.eye(q) - Ld @ Gd)
    else:
        base = sigma_max(np.eye(q) - Ld @ G)
    bound = 1.0 - margin

    power = 2 if squared else 1
    if int(order) != order or order < 1:
        raise ShapeError(f"Butterworth order must be an integer >= 1, got {order!r}")

    def worst(wc):
        wc = np.atleast_1d(wc)
        g = butterworth_gain(order, wc[:, None], w[None, :]) ** power
        return np.max(g * base[None, :], axis=1)

    lo, hi = cutoff_range
    cands = np.geomspace(lo, hi, n_scan)
    vals = worst(cands)
    ok = vals < bound
    if not ok[0]:
        qf = _make(order, lo, q, Ts, squared)
        curve = qf.scalar_response(w) * base
        k = int(np.argmax(curve))
        raise DesignError(
            f"{crit} cannot be met with a Butterworth Q of order {order}: even at cut-off "
            f"{lo:.3g} rad/sample it is {curve[k]:.6g}, not below {bound:.6g}, at w = {w[k]:.4g} "
            f"rad/sample ({w[k] / (2 * np.pi * Ts):.4g} Hz); sigma_max(I - L SP) there is "
            f"{base[k]:.4g}"
        )
    # first infeasible candidate after the feasible start (the criterion need not be monotone in
    # the cut-off; we take the first crossing, which keeps every lower cut-off admissible)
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
    qf = _make(order, wc, q, Ts, squared)
    res = CriterionResult(crit, w, qf.scalar_response(w) * base, Ts,
                          kind)
    return QTuning(qf, int(order), float(wc), res, float(margin), cands, vals, at_top)


def limit_for_finite_trials(model, L, tuning: QTuning, n_samples: int = 300, *,
                            margin: float = 0.0, n_bisect: int = 8) -> QTuning:
    """Lower a tuned cut-off until the *finite-trial* iteration converges (THEORY section 1).

    E3 is the long-trial limit. With a learning filter of large high-frequency gain the lifted
    map ``Q_N (I - L_N SP_N)`` can keep an eigenvalue outside the unit circle for every ``N``
    (start-of-trial transients of the zero-phase ``Q`` meet the large ``L``): the Toeplitz
    truncations do not commute and their Hankel corrections do not vanish as ``N`` grows.
    This finds the highest cut-off ``<= tuning.cutoff`` whose lifted map on ``model`` has
    spectral radius ``< 1 - margin``, by bisection on the cut-off, trying both orders of the
    zero-phase passes (``T^T T`` and ``T T^T``: same ``|Q|``, edge correction at either end) and
    keeping the better; ``n_samples`` only has to be long compared with the filters' time
    constants, since the edge modes do not depend on ``N``.

    Parameters
    ----------
    model : StateSpaceModel
        The plant of the check (usually the design model ``SP^``).
    L : PreviewFilter
    tuning : QTuning
        Result of :func:`tune_q`; its order and ``squared`` form are kept.
    n_samples : int
        Trial length of the lifted check.

    Raises
    ------
    DesignError
        When even a cut-off 1000 times lower does not make the finite-trial map converge.
    """
    from mimoilc.analysis.lifted import lifted_model, lifted_preview, lifted_zero_phase

    squared = tuning.filter.order is not None and tuning.filter.order == 2 * tuning.order
    q = tuning.filter.n_channels
    Ts = tuning.filter.Ts
    # I - L_N SP_N once; each candidate Q costs one product and one eigenvalue problem
    A = np.eye(n_samples * q) - lifted_preview(L, n_samples) @ lifted_model(model, n_samples)

    def rho(wc):
        # both orders of the zero-phase passes (same |Q|, edge correction at either end of the
        # trial); the better one is kept, forward-backward on a tie
        best = None
        for passes in ("forward-backward", "backward-forward"):
            qf = _make(tuning.order, wc, q, Ts, squared, passes)
            r = float(np.max(np.abs(np.linalg.eigvals(lifted_zero_phase(qf, n_samples) @ A))))
            if best is None or r < best[1] - 1e-12:
                best = (qf, r)
        return best

    bound = 1.0 - margin
    qf, r = rho(tuning.cutoff)
    if r < bound:  # qf: the tuned Q, possibly with the passes in the other order
        return QTuning(qf, tuning.order, tuning.cutoff, tuning.criterion,
                       tuning.margin, tuning.scan_cutoffs, tuning.scan_max,
                       tuning.limited_by_nyquist, int(n_samples), float(r))
    hi, lo = tuning.cutoff, tuning.cutoff
    while True:
        lo = lo / 2
        if lo < tuning.cutoff / 1000:
            raise DesignError(
                f"the finite-trial map (N = {n_samples}) does not converge for any cut-off down "
                f"to {lo:.3g} rad/sample (spectral radius {r:.4g} at {tuning.cutoff:.4g})"
            )
        ql, rl = rho(lo)
        if rl < bound:
            break
        hi = lo
    best_q, best_r, best_wc = ql, rl, lo
    for _ in range(n_bisect):
        mid = np.sqrt(lo * hi)
        qm, rm = rho(mid)
        if rm < bound:
            lo, best_q, best_r, best_wc = mid, qm, rm, mid
        else:
            hi = mid
    crit = CriterionResult(tuning.criterion.name, tuning.criterion.w,
                           best_q.scalar_response(tuning.criterion.w)
                           * _base_from(tuning), tuning.criterion.Ts,
                           tuning.criterion.evaluated_on)
    return QTuning(best_q, tuning.order, float(best_wc), crit, tuning.margin,
                   tuning.scan_cutoffs, tuning.scan_max, False, int(n_samples), float(best_r))


def _base_from(tuning: QTuning) -> np.ndarray:
    """The Q-independent base curve of a tuning (criterion divided by ``|q|``)."""
    qr = tuning.filter.scalar_response(tuning.criterion.w)
    with np.errstate(divide="ignore", invalid="ignore"):
        base = np.where(qr > 0, tuning.criterion.values / qr, 0.0)
    return base
