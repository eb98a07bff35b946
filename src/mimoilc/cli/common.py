"""Shared helpers of the command-line modules: output, number formatting."""

from __future__ import annotations

import json

import numpy as np

from mimoilc.core.result import jsonable

__all__ = ["pairs", "emit"]


def pairs(z) -> list:
    """Complex numbers as ``[re, im]`` pairs (JSON has no complex type)."""
    return [[float(np.real(x)), float(np.imag(x))] for x in np.atleast_1d(z)]


def emit(obj: dict, as_json: bool, text_lines: list[str]) -> None:
    """Print ``obj`` as one JSON object (``--json``) or the text lines."""
    if as_json:
        print(json.dumps(jsonable(obj), allow_nan=False))  # NaN/inf become null, never NaN
    else:
        print("\n".join(text_lines))
