"""One law for a set of plants: the learning filter of a nominal design, and the highest Q
cut-off for which the criterion holds on every member of the set (models or measured FRFs).

For each member the highest admissible cut-off of the given Butterworth order is found by
:func:`mimoilc.tune_q`; the robust cut-off is the lowest of them, and it is then *verified* on
every member (admissibility need not be monotone in the cut-off, so the minimum alone is not a
certificate): while some member fails, the cut-off is lowered in 1 % steps, at most
``max_steps`` times. The member with the lowest admissible cut-off is the one that limits the
law.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from mimoilc import _validate
from mimoilc.analysis import criteria
from mimoilc.analysis.e6_scope import require_criterion_applies
from mimoilc.analysis.qtuning import DEFAULT_MARGIN, tune_q
from mimoilc.core.filters import PreviewFilter, ZeroPhaseFilter
from mimoilc.core.result import DesignResult
from mimoilc.errors import DesignError

__all__ = ["RobustLaw", "robust_q"]

_CRITERIA = {"E3": criteria.e3, "E6": criteria.e6, "E7": criteria.e7, "E8": criteria.e8}

#: The highest cut-off :func:`mimoilc.tune_q` searches [rad/sample].
TOP_CUTOFF = 0.999 * np.pi


@dataclass(frozen=True, repr=False)
class RobustLaw(DesignResult):
    """A learning filter with one Q that satisfies the criterion on every member of a set.

    Attributes
    ----------
    filter : PreviewFilter
        The learning filter (designed on the nominal member).
    Q : ZeroPhaseFilter
        The robust Q.
    cutoff : float
        Its cut-off [rad/sample].
    order : int
        Its Butterworth order.
    criterion : str
        The criterion verified on every member.
    limiting : str
        Name of the member with the lowest admissible cut-off (see ``at_search_top``).
    member_cutoffs : dict
        Member name -> its own highest admissible cut-off [rad/sample] (``None`` if none).
    member_max : dict
        Member name -> the criterion's maximum with the robust Q (all ``< 1 - margin``),
        verified as ``design`` and ``check`` do (refined between grid points on models).
    at_search_top : bool
        Every member admits the top of the searched range (:data:`TOP_CUTOFF`): no member
        limits the law, ``limiting`` is then only the first of them.

    Examples
    --------
    Returned by :func:`robust_q`; here a filter designed on the nominal plant, checked on a
    member whose gain is 20 % lower:

    >>> import mimoilc as mi
    >>> sp = mi.StateSpaceModel([[0.5]], [[1.0]], [[0.5]], [[0.0]], 1e-3)
    >>> L = mi.design(sp, "mimo-zpetc").filter
    >>> law = robust_q([("nominal", sp), ("light", sp.scaled(0.8))], L, 2)
    >>> law.order, law.criterion, round(law.member_max["light"], 3)
    (2, 'E3', 0.2)
    """

    filter: PreviewFilter
    Q: ZeroPhaseFilter
    cutoff: float
    order: int
    criterion: str
    limiting: str
    member_cutoffs: dict
    member_max: dict
    at_search_top: bool = False
    method_name = "robust-q"


def robust_q(members: Sequence[tuple[str, Any]], L: PreviewFilter, order: int, *,
             criterion: str = "E3", margin: float | None = None, max_steps: int = 200) -> RobustLaw:
    """The highest Q cut-off (Butterworth ``order``) that satisfies ``criterion`` on all members.

    Parameters
    ----------
    members : sequence of (str, model or FRF)
        Named plants ``SP`` (p x q) the law must converge on.
    L : PreviewFilter
        The learning filter (q x p).
    order : int
        Butterworth order of Q.
    criterion : {"E3", "E6", "E7", "E8"}
        Criterion to satisfy on every member (E6 only for a diagonal ``L``: it ignores the
        interaction, so it is the condition of a multi-loop law only).
    margin : float, optional
        Require ``max < 1 - margin`` on every member (default that of :func:`mimoilc.tune_q`).
    max_steps : int
        Most 1 % reductions of the cut-off while verifying.

    Returns
    -------
    RobustLaw

    Raises
    ------
    DesignError
        No member admits any cut-off, or the verification fails after ``max_steps`` steps.
    OptionError
        E6 for a non-diagonal ``L``.

    Examples
    --------
    >>> import mimoilc as mi
    >>> from mimoilc.studies.example7 import example7_plant
    >>> G = example7_plant()
    >>> L = mi.design_mimo_zpetc(G).filter
    >>> law = robust_q([("a", G), ("b", G.scaled(1.1))], L, 2)
    >>> law.limiting in ("a", "b") and all(v < 1 for v in law.member_max.values())
    True
    """
    _validate.choice(criterion, _CRITERIA, "criterion")
    require_criterion_applies(criterion, L)
    margin = DEFAULT_MARGIN if margin is None else margin
    order = _validate.integer(order, "order", minimum=1, maximum=12)
    if not members:
        raise DesignError("a robust law needs at least one member")
    cut: dict[str, float | None] = {}
    for name, sp in members:
        try:
            cut[name] = float(tune_q(sp, L, order, criterion=criterion, margin=margin).cutoff)
        except DesignError:
            cut[name] = None
    bad = [n for n, c in cut.items() if c is None]
    if bad:
        raise DesignError(f"no Butterworth Q of order {order} satisfies {criterion} on "
                          + ", ".join(bad[:5]) + (" ..." if len(bad) > 5 else ""))
    limiting = min(cut, key=lambda n: cut[n])
    wc = cut[limiting]
    at_top = bool(wc >= TOP_CUTOFF * (1 - 1e-9))  # the search's ceiling: no member limits it
    n_ch = L.shape[0]
    for _ in range(max_steps + 1):
        Q = ZeroPhaseFilter.butterworth(order, wc, n_ch, L.Ts)
        # verified as design and check verify: refined between grid points on models
        mx = {name: float(criteria.criterion(criterion, sp, L, Q).max) for name, sp in members}
        if max(mx.values()) < 1.0 - margin:
            return RobustLaw(L, Q, float(wc), order, criterion, limiting, cut, mx, at_top)
        wc *= 0.99
    raise DesignError(f"{criterion} still fails on some member after lowering the cut-off "
                      f"{max_steps} times (last maximum {max(mx.values()):.7g})")
