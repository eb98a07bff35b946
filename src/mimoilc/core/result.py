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

__all__ = ["DesignResult", "jsonable"]


def jsonable(x: Any) -> Any:
    """``x`` made JSON-safe: arrays to lists, complex to ``[re, im]``, NaN/inf to ``None``.

    Examples
    --------
    >>> jsonable({"a": np.array([1.0, np.nan]), "z": 1 + 2j})
    {'a': [1.0, None], 'z': [1.0, 2.0]}
    """
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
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
    """

    #: Name of the design method (as registered in :mod:`mimoilc.methods`).
    method_name: str = ""

    def as_dict(self) -> dict:
        """The result's fields as a JSON-safe dict (arrays with more than 16 entries summarised)."""
        out: dict[str, Any] = {"method": getattr(self, "method", None) or self.method_name}
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            v = getattr(self, f.name)
            if f.name == "filter" and hasattr(v, "lbar"):  # a learning filter L = z^p Lbar
                out["filter"] = {"preview": int(v.preview), "n_states": int(v.lbar.n_states),
                                 "shape": list(v.shape), "Ts": float(v.Ts)}
                continue
            if f.name == "filter" and hasattr(v, "scalar_response"):  # a robustness filter Q
                out["filter"] = {"type": type(v).__name__, "order": v.order,
                                 "cutoff": jsonable(v.cutoff), "n_channels": int(v.n_channels),
                                 "Ts": float(v.Ts)}
                continue
            if isinstance(v, np.ndarray) and v.size > 16:
                out[f.name] = {"shape": list(v.shape), "dtype": str(v.dtype)}
                continue
            if hasattr(v, "A") and hasattr(v, "Ts") and not isinstance(v, np.ndarray):
                out[f.name] = {"type": type(v).__name__}
                continue
            out[f.name] = jsonable(v)
        return out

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
