"""The Q options shared by ``design``, ``check`` and ``frf``: build the robustness filter from
``--q-order``, ``--q-cutoff``, ``--q-passes`` and ``--q-squared`` (each overriding one property of
a law's Q) and describe a Q for JSON and text output."""

from __future__ import annotations

import numpy as np

from mimoilc import _validate
from mimoilc.errors import OptionError
from mimoilc.learning.lti import describe_q, q_from_description

__all__ = ["build_q", "q_json", "q_line", "q_order", "MAX_Q_ORDER"]

#: Highest Butterworth order of ``q_c`` the options accept (beyond it the prototype's
#: coefficients overflow or lose every digit; orders 1-4 are the usual ones).
MAX_Q_ORDER = 20


def q_order(x) -> int:
    """``--q-order`` as an integer in ``[1, MAX_Q_ORDER]`` (:class:`OptionError` otherwise).

    Parameters
    ----------
    x : object
        The option's value.

    Examples
    --------
    >>> q_order(2)
    2
    """
    return _validate.integer(x, "--q-order", minimum=1, maximum=MAX_Q_ORDER)


def build_q(args, n: int, Ts: float, base=None):
    """The robustness filter from the Q options, each overriding one property of ``base``.

    ``base`` is the law's Q (``check``) or ``None``; ``--q-order`` and ``--q-cutoff`` take one
    value (``Q = q I``) or one per channel (diagonal ``Q``).

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options; absent ``q_order``, ``q_cutoff``, ``q_passes``, ``q_squared`` count
        as not given.
    n : int
        Channels of the feedforward (``Q`` is ``n x n``).
    Ts : float
        Sampling time [s].
    base : ZeroPhaseFilter, DiagonalZeroPhaseFilter or None, optional
        The Q the options modify (``None``: ``Q = I``).

    Returns
    -------
    ZeroPhaseFilter, DiagonalZeroPhaseFilter or None
        ``base`` itself when no Q option is given.

    Raises
    ------
    OptionError
        An order outside ``[1, MAX_Q_ORDER]``, a cut-off outside ``(0, pi)`` rad/sample, or an
        incomplete set of options.

    Examples
    --------
    >>> from argparse import Namespace
    >>> args = Namespace(q_order=[2], q_cutoff=[0.5], q_passes=None, q_squared=None)
    >>> Q = build_q(args, 1, 0.001)
    >>> q_json(Q)["q_order"], q_json(Q)["q_cutoff_rad_per_sample"]
    (2, 0.5)
    >>> build_q(Namespace(), 2, 0.001) is None
    True
    >>> from mimoilc.errors import MimoIlcError, OptionError
    >>> try:
    ...     build_q(Namespace(q_order=[2], q_cutoff=[4.0]), 1, 0.001)
    ... except OptionError as exc:
    ...     print(issubclass(OptionError, MimoIlcError), str(exc)[:47])
    True --q-cutoff must be in (0, pi) rad/sample, got 4
    """
    d = describe_q(base)
    given = {k: getattr(args, k, None) for k in ("q_order", "q_cutoff", "q_passes", "q_squared")}
    if all(v is None for v in given.values()):
        return base
    if d["q_type"] == "coefficients":
        if given["q_order"] is None or given["q_cutoff"] is None:
            raise OptionError("the law's Q is given by coefficients: give both --q-order and "
                              "--q-cutoff to replace it")
        d = {"q_type": "identity", "q_passes": d["q_passes"]}
    if d["q_type"] == "identity":
        if given["q_order"] is None or given["q_cutoff"] is None:
            raise OptionError("Q = I here: give --q-order N and --q-cutoff WC to define a "
                              "Butterworth Q (--q-passes / --q-squared alone modify one)")
        d = {"q_type": "butterworth", "q_squared": False, "q_passes": "forward-backward"}
    orders = given["q_order"] if given["q_order"] is not None else np.atleast_1d(d["q_order"])
    cutoffs = given["q_cutoff"] if given["q_cutoff"] is not None else np.atleast_1d(d["q_cutoff"])
    orders = [q_order(o) for o in orders]
    cutoffs = [_validate.positive(c, "--q-cutoff") for c in cutoffs]
    for c in cutoffs:
        if not c < np.pi:
            raise OptionError(f"--q-cutoff must be in (0, pi) rad/sample, got {c:g} (a cut-off "
                              f"in Hz is WC / (2 pi Ts))")
    if given["q_passes"] is not None:
        d["q_passes"] = given["q_passes"]
    if given["q_squared"] is not None:
        d["q_squared"] = bool(given["q_squared"])
    if len(orders) == 1 and len(cutoffs) == 1:
        d.update(q_type="butterworth", q_order=orders[0], q_cutoff=cutoffs[0])
    else:
        k = max(len(orders), len(cutoffs))
        if k != n or len(orders) not in (1, n) or len(cutoffs) not in (1, n):
            raise OptionError(f"a diagonal Q needs one --q-order and --q-cutoff per channel "
                              f"({n}), or one of each; got {len(orders)} and {len(cutoffs)}")
        d.update(q_type="diagonal-butterworth", q_order=orders * (n // len(orders)),
                 q_cutoff=cutoffs * (n // len(cutoffs)))
    return q_from_description(d, n, Ts)


def q_json(Q) -> dict:
    """The JSON description of a Q: its type and, for a Butterworth Q, order and cut-off.

    Parameters
    ----------
    Q : ZeroPhaseFilter, DiagonalZeroPhaseFilter or None
        The robustness filter (``None``: ``Q = I``).

    Returns
    -------
    dict
        ``q_type``; for a Butterworth Q also ``q_order``, ``q_cutoff_rad_per_sample``,
        ``q_cutoff_hz`` (``wc / (2 pi Ts)``) and ``q_squared``; ``q_passes`` unless ``Q = I``.

    Examples
    --------
    >>> from argparse import Namespace
    >>> Q = build_q(Namespace(q_order=[1], q_cutoff=[0.2 * 3.141592653589793]), 1, 0.001)
    >>> round(q_json(Q)["q_cutoff_hz"], 9)
    100.0
    >>> q_json(None)
    {'q_type': 'identity'}
    """
    d = describe_q(Q)
    out = {"q_type": d["q_type"]}
    if d["q_type"] in ("butterworth", "diagonal-butterworth"):
        out.update(q_order=d["q_order"], q_cutoff_rad_per_sample=d["q_cutoff"],
                   q_cutoff_hz=(np.asarray(d["q_cutoff"]) / (2 * np.pi * Q.Ts)).tolist(),
                   q_squared=d["q_squared"])
    if d["q_type"] != "identity":
        out["q_passes"] = d["q_passes"]
    return out


def q_line(Q) -> str:
    """One line of text describing a Q for the commands' text output.

    Parameters
    ----------
    Q : ZeroPhaseFilter, DiagonalZeroPhaseFilter or None
        The robustness filter (``None``: ``Q = I``).

    Returns
    -------
    str

    Examples
    --------
    >>> q_line(None)
    'Q = I'
    >>> from argparse import Namespace
    >>> q_line(build_q(Namespace(q_order=[2], q_cutoff=[0.5]), 1, 0.001))
    'Q: Butterworth order 2, cut-off 0.5 rad/sample (79.5775 Hz), passes forward-backward'
    """
    j = q_json(Q)
    if j["q_type"] == "identity":
        return "Q = I"
    if j["q_type"] == "coefficients":
        return f"Q: causal part from coefficients, passes {j['q_passes']}"
    sq = " squared (Q = (q_c~ q_c)^2)" if j["q_squared"] else ""
    if j["q_type"] == "butterworth":
        return (f"Q: Butterworth order {j['q_order']}{sq}, cut-off "
                f"{j['q_cutoff_rad_per_sample']:.6g} rad/sample ({j['q_cutoff_hz']:.6g} Hz), "
                f"passes {j['q_passes']}")
    return (f"Q: diagonal Butterworth, orders {j['q_order']}{sq}, cut-offs "
            f"{[float(f'{c:.6g}') for c in j['q_cutoff_rad_per_sample']]} rad/sample, "
            f"passes {j['q_passes']}")
