"""The source's rule for the printer's robustness filter ``Q`` (shared by the study and the
norm-optimal comparison).

For each Butterworth order the highest cut-off for which the design's criterion holds
(:func:`mimoilc.analysis.qtuning.tune_q`); among the orders whose cut-off is within
:data:`ORDER_TIE` of the best, the lowest order.
"""

from __future__ import annotations

from mimoilc.analysis.qtuning import tune_q
from mimoilc.errors import DesignError

__all__ = ["ORDER_TIE", "select_q"]

#: Relative cut-off tolerance within which a lower Butterworth order is preferred (5 %).
ORDER_TIE = 0.05


def select_q(sp, L, *, criterion: str, orders=(1, 2, 3, 4), squared: bool = False,
             margin: float = 0.0):
    """The source's rule: highest cut-off per order; lowest order within ``ORDER_TIE`` of the best.

    Parameters
    ----------
    sp : StateSpaceModel or FRF
        The loop ``SP`` the criterion is checked on (the printer: the measured FRF).
    L : filter
        The learning filter.
    criterion : {"E3", "E6", "E8", ...}
        The criterion ``Q`` must satisfy (see :func:`mimoilc.analysis.qtuning.tune_q`).
    orders : tuple of int
        Butterworth orders tried.
    squared : bool
        Passed to :func:`~mimoilc.analysis.qtuning.tune_q`.
    margin : float
        Passed to :func:`~mimoilc.analysis.qtuning.tune_q`.

    Returns
    -------
    tuple
        The :class:`~mimoilc.analysis.qtuning.QTuning` of the chosen order and the per-order
        table ``order -> cut-off [Hz]``.

    Raises
    ------
    DesignError
        No order has a cut-off for which the criterion holds.

    Examples
    --------
    The printer's MIMO ZPETC filter against the measured FRF: the 4th order reaches the highest
    cut-off, but the 3rd is within 5 % of it and is chosen (the README's 3rd order, 17.7 Hz):

    >>> from mimoilc.inversion.mimo_zpetc import design_mimo_zpetc
    >>> from mimoilc.studies.printer.study import printer_setup
    >>> s = printer_setup()
    >>> L = design_mimo_zpetc(s.sp_model).filter
    >>> t, per_order = select_q(s.frf_SP, L, criterion="E3")
    >>> {n: round(hz, 1) for n, hz in per_order.items()}
    {1: 14.0, 2: 16.7, 3: 17.7, 4: 18.2}
    >>> t.order, round(t.cutoff_hz, 1), t.criterion.holds
    (3, 17.7, True)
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
