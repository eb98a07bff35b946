"""The starting ``Q`` of an H-infinity design whose ``Q`` is tuned (E11 after the E3 rule).

E11 needs ``Q`` before the synthesis, and ``Q = I`` is a poor start: on plants with a zero of
``SP`` at ``z = -1`` (an integrating chain behind a zero-order hold) E11's bound with ``Q = I``
is 1 (:mod:`mimoilc.hinf.limits`), and on badly scaled plants SB10DD's ``Q = I`` filter is far
from E11's optimum. The source's procedure (the printer study) is: ``Q`` from the cut-off rule
on the exact (ZPETC) inverse, then E11 with that ``Q``. :func:`start_q` is its first step; the
CLI (``mimoilc design --method hinf --q-tune``) then re-tunes ``Q`` for the H-infinity ``L``
and verifies E3 with the re-tuned ``Q``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mimoilc.analysis.qtuning import DEFAULT_MARGIN, QTuning, tune_q
from mimoilc.core.systems import as_model
from mimoilc.errors import DesignError
from mimoilc.inversion.mimo_zpetc import design_mimo_zpetc

__all__ = ["start_q", "start_note"]


def start_q(sp: Any, order: int, *, criterion: str = "E3", margin: float = DEFAULT_MARGIN,
            squared: bool = False) -> QTuning:
    """The starting ``Q`` of E11: the highest cut-off meeting E3 with the MIMO ZPETC inverse.

    The Butterworth ``Q`` of ``order`` with the highest cut-off for which the criterion (E3 by
    default) holds with the MIMO ZPETC inverse of ``sp``.

    Parameters
    ----------
    sp : StateSpaceModel or anything :func:`mimoilc.core.systems.as_model` accepts
        Stable process sensitivity ``SP`` (p x q).
    order : int
        Butterworth order of the prototype ``q_c``.
    criterion : {"E3", "E6", "E7", "E8"}
    margin : float
        As :func:`mimoilc.analysis.qtuning.tune_q`.
    squared : bool
        ``Q = q^2`` (as :func:`~mimoilc.analysis.qtuning.tune_q`).

    Returns
    -------
    QTuning
        ``filter`` is the starting ``Q``; ``criterion`` the curve of the ZPETC inverse with it.

    Raises
    ------
    DesignError
        The ZPETC inverse cannot be built, or no cut-off meets the criterion with it (the
        message says that it was the starting step).

    Examples
    --------
    >>> from mimoilc import StateSpaceModel
    >>> sp = StateSpaceModel([[0.5]], [[1.0]], [[0.5]], [[0.0]], 1e-3)  # 0.5 z^-1 / (1 - 0.5 z^-1)
    >>> t = start_q(sp, 2)
    >>> t.order, bool(t.criterion.max < 1)
    (2, True)
    """
    sp = as_model(sp)
    try:
        zp = design_mimo_zpetc(sp)
        return tune_q(sp, zp.filter, order, criterion=criterion, margin=margin,
                      squared=squared)
    except DesignError as exc:
        raise DesignError(f"the starting Q (cut-off rule on the MIMO ZPETC inverse) failed: "
                          f"{exc}") from exc


def start_note(q_start: Any, criterion: str, out: dict) -> list[str]:
    """The CLI's line (and ``out["q_start"]``) saying how an H-infinity ``--q-tune`` started.

    Parameters
    ----------
    q_start : ZeroPhaseFilter or None
        :func:`start_q`'s filter; ``None`` (no starting ``Q``: another method) gives no line.
    criterion : str
        The criterion the rule used.
    out : dict
        The command's JSON fields; ``q_start`` (order, cut-off in rad/sample and Hz, squared)
        is added.

    Returns
    -------
    list of str
        No line, or one.

    Examples
    --------
    >>> start_note(None, "E3", {})
    []
    """
    if q_start is None:
        return []
    wc = float(q_start.cutoff)
    hz = wc / (2.0 * np.pi * q_start.Ts)
    out["q_start"] = {"q_order": int(q_start.order), "q_cutoff_rad_per_sample": wc,
                      "q_cutoff_hz": hz, "q_squared": bool(q_start.is_squared),
                      "rule": f"{criterion} on the MIMO ZPETC inverse"}
    sq = " squared" if q_start.is_squared else ""
    return [f"q-tune (hinf): Q started at Butterworth order {q_start.order}{sq}, cut-off {wc:.6g} "
            f"rad/sample ({hz:.6g} Hz), the highest meeting {criterion} with the MIMO ZPETC "
            f"inverse; H-infinity designed with that Q, then Q re-tuned for the H-infinity L:"]
