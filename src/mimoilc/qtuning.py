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

from .analysis import CriterionResult, frequency_data, sigma_max
from .errors import DesignError, ShapeError
from .filters import ZeroPhaseFilter

__all__ = ["QTuning", "tune_q"]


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
    """

    filter: ZeroPhaseFilter
    order: int
    cutoff: float
    criterion: CriterionResult
    margin: float
    scan_cutoffs: np.ndarray
    scan_max: np.ndarray
    limited_by_nyquist: bool

    @property
    def cutoff_hz(self) -> float:
        return self.cutoff / (2 * np.pi * self.filter.Ts)


def _make(order, wc, n, Ts, squared):
    qf = ZeroPhaseFilter.butterworth(order, wc, n, Ts)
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

    def worst(wc):
        return float(np.max(_make(order, wc, q, Ts, squared).scalar_response(w) * base))

    lo, hi = cutoff_range
    cands = np.geomspace(lo, hi, n_scan)
    vals = np.array([worst(c) for c in cands])
    ok = vals < bound
    if not ok[0]:
        qf = _make(order, lo, q, Ts, squared)
        curve = qf.scalar_response(w) * base
        k = int(np.argmax(curve))
        raise DesignError(
            f"{crit} cannot be met with a Butterworth Q of order {order}: even at cut-off "
            f"{lo:.3g} rad/sample it is {curve[k]:.4g} (> {bound:.4g}) at w = {w[k]:.4g} "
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
            if worst(mid) < bound:
                a = mid
            else:
                b = mid
        wc, at_top = a, False
    qf = _make(order, wc, q, Ts, squared)
    res = CriterionResult(crit if crit != "E7" else "E7", w, qf.scalar_response(w) * base, Ts,
                          kind)
    return QTuning(qf, int(order), float(wc), res, float(margin), cands, vals, at_top)
