"""The shared face of every design result: method, what was verified, ``as_dict``, ``summary``.

Design results are frozen dataclasses that inherit :class:`DesignResult` (declared with
``repr=False`` so that the short :meth:`DesignResult.__repr__` is used instead of an array
dump). Designs that produce an LTI learning filter ``L = z^p Lbar`` also have ``filter`` and
``preview``; designs without one (a lifted or FFT-based law) leave ``filter`` at ``None``.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

__all__ = ["DesignResult", "jsonable", "null_reason", "REASON_SUFFIX"]


#: Suffix of the sibling field that says why a field is (or holds) JSON ``null``.
REASON_SUFFIX = "_reason"


def _scalar_reason(v: float) -> str:
    if math.isnan(v):
        return "NaN: undefined (the quantity has no value here)"
    return f"{'+' if v > 0 else '-'}inf: unbounded"


def null_reason(x: Any) -> str | None:
    """Why :func:`jsonable` turns (part of) ``x`` into ``null``, or ``None`` if it does not.

    A non-finite number gives its kind (``NaN: undefined``, ``+inf: unbounded``); an array or
    list of numbers with non-finite entries gives their count, kinds and first positions.
    Nested objects (dicts) carry their own reasons.

    Parameters
    ----------
    x : object
        A value :func:`jsonable` converts.

    Returns
    -------
    str or None

    Examples
    --------
    >>> null_reason(float("inf"))
    '+inf: unbounded'
    >>> null_reason(np.array([1.0, np.nan, np.nan]))
    '2 of 3 entries are null: NaN: undefined (the quantity has no value here), at [1, 2]'
    >>> null_reason(0.5) is None
    True
    """
    if isinstance(x, (bool, np.bool_, int, np.integer, str)) or x is None:
        return None
    if isinstance(x, (float, np.floating)):
        return None if math.isfinite(float(x)) else _scalar_reason(float(x))
    if isinstance(x, (complex, np.complexfloating)):
        bad = [float(v) for v in (np.real(x), np.imag(x)) if not math.isfinite(float(v))]
        return None if not bad else _scalar_reason(bad[0])
    if isinstance(x, (list, tuple, np.ndarray)):
        try:
            a = np.asarray(x)
        except (ValueError, TypeError):
            return None
        if a.dtype.kind not in "fc" or a.size == 0:
            return None
        flat = a.ravel()
        bad_mask = ~(np.isfinite(flat.real) & np.isfinite(flat.imag)) if a.dtype.kind == "c" \
            else ~np.isfinite(flat)
        idx = np.flatnonzero(bad_mask)
        if idx.size == 0:
            return None
        kinds = []
        vals = flat[idx].real if a.dtype.kind == "c" else flat[idx]
        if np.any(np.isnan(vals)) or a.dtype.kind == "c":
            kinds.append(_scalar_reason(float("nan")))
        kinds += sorted({_scalar_reason(float(v)) for v in vals if np.isinf(v)})
        where = [list(np.unravel_index(i, a.shape)) if a.ndim > 1 else int(i)
                 for i in idx[:5]]
        where_text = ", ".join(str(w) for w in where) + (", ..." if idx.size > 5 else "")
        return (f"{idx.size} of {a.size} entries are null: {'; '.join(kinds)}, "
                f"at [{where_text}]")
    return None


def jsonable(x: Any) -> Any:
    """``x`` made JSON-safe: arrays to lists, complex to ``[re, im]``, NaN/inf to ``None``.

    A ``null`` always carries its reason: in a dict, a field ``key`` that is (or holds) a
    non-finite number gets a sibling field ``key_reason`` (:func:`null_reason`), unless the
    caller already gave one (a more specific reason is kept).

    Parameters
    ----------
    x : object
        A value: dict, list, tuple, ndarray, number, ``None``, str, or an object with an
        ``as_dict()`` method; anything else becomes ``str(x)``.

    Returns
    -------
    object
        The same structure made of dicts, lists, floats, ints, bools, str and ``None``.

    Examples
    --------
    >>> jsonable({"a": np.array([1.0, np.nan]), "z": 1 + 2j})
    {'a': [1.0, None], 'z': [1.0, 2.0], 'a_reason': '1 of 2 entries are null: NaN: undefined \
(the quantity has no value here), at [1]'}
    >>> jsonable({"e3": float("inf"), "e3_reason": "pole of L SP on the unit circle"})
    {'e3': None, 'e3_reason': 'pole of L SP on the unit circle'}
    """
    if isinstance(x, dict):
        out = {str(k): jsonable(v) for k, v in x.items()}
        for k, v in x.items():
            key = f"{k}{REASON_SUFFIX}"
            if key not in out and not isinstance(v, dict):
                reason = null_reason(v)
                if reason is not None:
                    out[key] = reason
        return out
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return [jsonable(v) for v in x.tolist()]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        v = float(x)
        return v if math.isfinite(v) else None
    if isinstance(x, (complex, np.complexfloating)):
        return [jsonable(float(np.real(x))), jsonable(float(np.imag(x)))]
    if x is None or isinstance(x, str):
        return x
    if hasattr(x, "as_dict"):
        return jsonable(x.as_dict())
    return str(x)


class DesignResult:
    """Mixin of every design result (a frozen dataclass).

    Subclasses list their fields as dataclass fields; :meth:`as_dict` turns the scalar and small
    fields into JSON-safe values (large arrays and model objects are summarised by shape),
    :meth:`summary` prints them one per line and ``repr`` stays one short line.

    Examples
    --------
    >>> import dataclasses
    >>> @dataclasses.dataclass(frozen=True, repr=False)
    ... class Gain(DesignResult):
    ...     method_name = "gain"
    ...     gain: float
    ...     poles: np.ndarray
    >>> Gain(0.5, np.array([0.2, 0.5])).as_dict()   # JSON-safe values
    {'method': 'gain', 'gain': 0.5, 'poles': [0.2, 0.5]}
    >>> r = Gain(0.5, np.zeros(20))
    >>> r.as_dict()["poles"]   # more than 16 entries: summarised by shape
    {'shape': [20], 'dtype': 'float64'}
    >>> print(r.summary().splitlines()[0])
    Gain (gain)
    """

    #: Name of the design method (as registered in :mod:`mimoilc.methods`).
    method_name: str = ""

    def as_dict(self) -> dict:
        """The result's fields as a JSON-safe dict (arrays with more than 16 entries summarised).

        A field that is not finite becomes ``null`` with a ``<field>_reason`` beside it (as
        :func:`jsonable` does everywhere).
        """
        out: dict[str, Any] = {"method": getattr(self, "method", None) or self.method_name}
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            v = getattr(self, f.name)
            if f.name == "filter" and hasattr(v, "lbar"):  # a learning filter L = z^p Lbar
                out["filter"] = {"preview": int(v.preview), "n_states": int(v.lbar.n_states),
                                 "shape": list(v.shape), "Ts": float(v.Ts)}
                continue
            if f.name == "filter" and hasattr(v, "scalar_response"):  # a robustness filter Q
                out["filter"] = {"type": type(v).__name__, "order": v.order,
                                 "cutoff": v.cutoff, "n_channels": int(v.n_channels),
                                 "Ts": float(v.Ts)}
                continue
            if isinstance(v, np.ndarray) and v.size > 16:
                out[f.name] = {"shape": list(v.shape), "dtype": str(v.dtype)}
                continue
            if hasattr(v, "A") and hasattr(v, "Ts") and not isinstance(v, np.ndarray):
                out[f.name] = {"type": type(v).__name__}
                continue
            out[f.name] = v
        return jsonable(out)  # one pass, so every null gets its '<key>_reason' sibling

    def summary(self) -> str:
        """A few lines a person reads: the method and each field of :meth:`as_dict`."""
        d = self.as_dict()
        lines = [f"{type(self).__name__} ({d.get('method')})"]
        for k, v in d.items():
            if k != "method":
                lines.append(f"  {k}: {v}")
        return "\n".join(lines)

    def __repr__(self) -> str:
        parts = []
        filt = getattr(self, "filter", None)
        if hasattr(filt, "lbar"):
            parts.append(f"preview={filt.preview}, n_states={filt.lbar.n_states}")
        for name in ("gamma", "achieved_norm", "cutoff", "order"):
            v = getattr(self, name, None)
            if isinstance(v, (int, float, np.floating)):
                parts.append(f"{name}={float(v):.6g}")
        return f"{type(self).__name__}({', '.join(parts)})"
