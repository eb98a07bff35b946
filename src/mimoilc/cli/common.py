"""Shared helpers of the command-line modules: output, number formatting."""

from __future__ import annotations

import json

import numpy as np

from mimoilc.core.result import jsonable

__all__ = ["pairs", "emit"]


def pairs(z) -> list:
    """Complex numbers as ``[re, im]`` pairs (JSON has no complex type).

    Parameters
    ----------
    z : complex or array_like of complex
        A number or a sequence of numbers.

    Returns
    -------
    list of [float, float]

    Examples
    --------
    >>> pairs(1 + 2j)
    [[1.0, 2.0]]
    >>> pairs([0.5, 2 - 1j])
    [[0.5, 0.0], [2.0, -1.0]]
    """
    return [[float(np.real(x)), float(np.imag(x))] for x in np.atleast_1d(z)]


def emit(obj: dict, as_json: bool, text_lines: list[str]) -> None:
    """Print ``obj`` as one JSON object (``--json``) or the text lines.

    Parameters
    ----------
    obj : dict
        The result for ``--json``; NaN and inf are written as ``null``, with a
        ``<key>_reason`` saying why (:func:`mimoilc.core.result.jsonable`).
    as_json : bool
        Print ``obj`` as JSON (else the text lines).
    text_lines : list of str
        The human-readable output.

    Examples
    --------
    >>> emit({"rho": float("nan"), "n": 2}, True, ["rho unknown"])
    {"rho": null, "n": 2, "rho_reason": "NaN: undefined (the quantity has no value here)"}
    >>> emit({"n": 2}, False, ["n = 2", "done"])
    n = 2
    done
    """
    if as_json:
        print(json.dumps(jsonable(obj), allow_nan=False))  # NaN/inf become null, never NaN
    else:
        print("\n".join(text_lines))
