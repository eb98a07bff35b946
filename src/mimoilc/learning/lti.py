"""The LTI learning law ``f_{j+1} = Q (f_j + L e_j)`` (E2) with everything a law file records.

``L = z^p Lbar`` is a :class:`~mimoilc.core.preview.PreviewFilter` (``q x p``: errors to
feedforward); ``Q`` a zero-phase :class:`~mimoilc.core.filters.ZeroPhaseFilter` ``q_c~ q_c I``
(Butterworth prototype order and cut-off, squared or not, pass order), a
:class:`~mimoilc.core.filters.DiagonalZeroPhaseFilter` (one order and cut-off per channel), or
``None`` (``Q = I``). The update is the one of :func:`mimoilc.analysis.trials.ilc_update`, the
same code the trial simulation runs.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mimoilc.analysis.trials import ilc_update
from mimoilc.core.filters import DiagonalZeroPhaseFilter, PreviewFilter, ZeroPhaseFilter
from mimoilc.core.systems import check_same_ts, check_signal
from mimoilc.errors import FileFormatError, MimoIlcError, ShapeError
from mimoilc.io import filter_from_fields, text_field
from mimoilc.learning.law import (
    LearningLaw,
    channel_names,
    json_fields,
    read_json_fields,
    register_law,
)

__all__ = ["LtiLaw", "describe_q", "q_from_description", "q_fields", "q_from_fields"]

PASSES = ("forward-backward", "backward-forward")


def describe_q(Q) -> dict[str, Any]:
    """The properties that rebuild ``Q`` exactly, as plain values (JSON-safe).

    ``q_type`` is ``"identity"`` (``Q = None``), ``"butterworth"`` (``q_order``, ``q_cutoff``
    [rad/sample], ``q_squared``, ``q_passes``), ``"diagonal-butterworth"`` (lists of orders and
    cut-offs, one per channel) or ``"coefficients"`` (``q_b``, ``q_a`` of a causal ``q_c``).

    Parameters
    ----------
    Q : ZeroPhaseFilter, DiagonalZeroPhaseFilter or None
        The robustness filter (``None`` is ``Q = I``).

    Returns
    -------
    dict
        ``q_type`` and the properties of that type.

    Examples
    --------
    >>> describe_q(ZeroPhaseFilter.butterworth(2, 0.3, 1, 1e-3, squared=True))["q_squared"]
    True
    """
    if Q is None:
        return {"q_type": "identity"}
    if isinstance(Q, DiagonalZeroPhaseFilter):
        return {"q_type": "diagonal-butterworth", "q_order": [int(c.order) for c in Q.channels],
                "q_cutoff": [float(c.cutoff) for c in Q.channels],
                "q_squared": bool(Q.is_squared), "q_passes": Q.passes}
    if not isinstance(Q, ZeroPhaseFilter):
        raise ShapeError(f"Q must be a ZeroPhaseFilter, a DiagonalZeroPhaseFilter or None, "
                         f"got {type(Q).__name__}")
    if Q.b.size == 1 and Q.a.size == 1 and Q.b[0] == 1.0:
        return {"q_type": "identity"}
    if Q.order and Q.cutoff is not None and Q.sos is not None:
        rebuilt = ZeroPhaseFilter.butterworth(Q.order, Q.cutoff, 1, Q.Ts, Q.passes, Q.is_squared)
        if rebuilt.sos.shape == Q.sos.shape and np.array_equal(rebuilt.sos, Q.sos):
            return {"q_type": "butterworth", "q_order": int(Q.order), "q_cutoff": float(Q.cutoff),
                    "q_squared": bool(Q.is_squared), "q_passes": Q.passes}
    return {"q_type": "coefficients", "q_b": Q.b.tolist(), "q_a": Q.a.tolist(),
            "q_passes": Q.passes}


def q_from_description(d: dict[str, Any], n_channels: int, Ts: float):
    """Inverse of :func:`describe_q` for a ``q x q`` filter with sampling time ``Ts``.

    Parameters
    ----------
    d : dict
        As returned by :func:`describe_q`.
    n_channels : int
        ``q``, the channels of the feedforward.
    Ts : float
        Sampling time [s].

    Returns
    -------
    ZeroPhaseFilter, DiagonalZeroPhaseFilter or None

    Examples
    --------
    The round trip with :func:`describe_q`:

    >>> d = {"q_type": "butterworth", "q_order": 2, "q_cutoff": 0.5, "q_squared": False,
    ...      "q_passes": "forward-backward"}
    >>> Q = q_from_description(d, 1, 0.001)
    >>> describe_q(Q) == d, Q.Ts
    (True, 0.001)
    >>> q_from_description({"q_type": "identity"}, 2, 0.001) is None
    True
    """
    kind = d.get("q_type", "identity")
    passes = d.get("q_passes", "forward-backward")
    if kind != "identity" and passes not in PASSES:
        raise FileFormatError(f"q_passes must be one of {', '.join(PASSES)}; got {passes!r}")
    if kind == "identity":
        return None
    if kind == "butterworth":
        return ZeroPhaseFilter.butterworth(int(d["q_order"]), float(d["q_cutoff"]), n_channels,
                                           Ts, passes, bool(d.get("q_squared", False)))
    if kind == "diagonal-butterworth":
        orders = [int(o) for o in np.atleast_1d(d["q_order"])]
        cutoffs = [float(c) for c in np.atleast_1d(d["q_cutoff"])]
        if len(orders) != n_channels or len(cutoffs) != n_channels:
            raise ShapeError(f"a diagonal Q needs {n_channels} orders and cut-offs, got "
                             f"{len(orders)} and {len(cutoffs)}")
        return DiagonalZeroPhaseFilter.butterworth(orders, cutoffs, Ts, passes,
                                                   bool(d.get("q_squared", False)))
    if kind == "coefficients":
        return ZeroPhaseFilter(np.asarray(d["q_b"], float), np.asarray(d["q_a"], float),
                               n_channels, Ts, passes=passes)
    raise FileFormatError(f"unknown q_type {kind!r} (identity, butterworth, "
                          "diagonal-butterworth or coefficients)")


def q_fields(Q) -> dict[str, Any]:
    """The ``q_*`` fields of a law file for ``Q`` (:func:`describe_q`, numbers as arrays).

    Parameters
    ----------
    Q : ZeroPhaseFilter or DiagonalZeroPhaseFilter, q x q, or None
        What the law file records (``None``: ``Q = I``, only ``q_type``).

    Returns
    -------
    dict
        ``q_type`` and, as the type needs, ``q_order``, ``q_cutoff``, ``q_b``, ``q_a`` (float
        arrays), ``q_squared`` (0.0 or 1.0) and ``q_passes``.

    Examples
    --------
    >>> q_fields(None)
    {'q_type': 'identity'}
    """
    d = describe_q(Q)
    out: dict[str, Any] = {"q_type": d["q_type"]}
    for k in ("q_order", "q_cutoff", "q_b", "q_a"):
        if k in d:
            out[k] = np.asarray(d[k], dtype=float)
    if "q_squared" in d:
        out["q_squared"] = float(d["q_squared"])
    if "q_passes" in d:
        out["q_passes"] = d["q_passes"]
    return out


def q_from_fields(fields: dict[str, Any], n_channels: int, Ts: float, what: str):
    """Inverse of :func:`q_fields`: the robustness filter a law file describes.

    Without ``q_*`` fields the filter is ``Q = I`` (``None``).

    Parameters
    ----------
    fields : dict
        The fields read from a law file.
    n_channels : int
        ``q``, the channels of the feedforward.
    Ts : float
        Sampling time [s].
    what : str
        The law, for the message (``"law file"``, ``"frf-inverse law"``).

    Returns
    -------
    ZeroPhaseFilter, DiagonalZeroPhaseFilter or None

    Raises
    ------
    FileFormatError
        Malformed ``q_*`` fields or a ``Q`` they do not describe.

    Examples
    --------
    >>> q = ZeroPhaseFilter.butterworth(2, 0.3, 1, 1e-3)
    >>> q_from_fields(q_fields(q), 1, 1e-3, "law file").cutoff
    0.3
    """
    d: dict[str, Any] = {"q_type": text_field(fields, "q_type", "identity")}
    try:
        for k in ("q_order", "q_cutoff", "q_b", "q_a"):
            if k in fields:
                v = np.asarray(fields[k], dtype=float).ravel()
                scalar = d["q_type"] == "butterworth" and k in ("q_order", "q_cutoff")
                d[k] = float(v[0]) if scalar else v.tolist()
        if "q_squared" in fields:
            d["q_squared"] = bool(np.asarray(fields["q_squared"], dtype=float).ravel()[0])
        d["q_passes"] = text_field(fields, "q_passes", "forward-backward")
        return q_from_description(d, n_channels, Ts)
    except FileFormatError:
        raise
    except MimoIlcError as exc:  # before ValueError: the typed errors are ValueErrors too
        raise FileFormatError(f"{what}: invalid Q: {exc}") from None
    except (KeyError, IndexError, TypeError, ValueError) as exc:
        raise FileFormatError(f"{what}: malformed Q fields ({exc})") from None


@register_law
@dataclass(frozen=True, eq=False)
class LtiLaw(LearningLaw):
    """LTI learning law ``f_{j+1} = Q (f_j + L e_j)`` (E2), the same every trial.

    Parameters
    ----------
    L : PreviewFilter, q x p
        Learning filter (errors ``e`` with ``p`` channels to feedforward ``f`` with ``q``).
    Q : ZeroPhaseFilter or DiagonalZeroPhaseFilter, q x q, optional
        Robustness filter; ``None`` is ``Q = I``.
    method : str
        The design method that produced ``L`` (informational).
    f_names, f_units, e_names, e_units : sequence of str, optional
        Channel names and units of the feedforward (``q``) and of the error (``p``); empty when
        unknown.
    provenance : dict
        How the law was made: ``design_options`` (a dict), ``plant_sha256``, ``plant_file``...
        (JSON-safe values).

    Examples
    --------
    >>> import numpy as np
    >>> from mimoilc import PreviewFilter, StateSpaceModel
    >>> law = LtiLaw(PreviewFilter(StateSpaceModel.gain(0.5, 1e-3)))
    >>> law.update(np.zeros((4, 1)), np.ones((4, 1)), 0)[:, 0]
    array([0.5, 0.5, 0.5, 0.5])
    """

    L: PreviewFilter
    Q: Any = None
    method: str = ""
    f_names: tuple = ()
    f_units: tuple = ()
    e_names: tuple = ()
    e_units: tuple = ()
    provenance: dict = field(default_factory=dict)

    law_type = "lti"

    def __post_init__(self) -> None:
        if not isinstance(self.L, PreviewFilter):
            raise ShapeError(f"L must be a PreviewFilter, got {type(self.L).__name__}")
        q, p = self.L.shape
        if self.Q is not None:
            describe_q(self.Q)  # type check
            check_same_ts(self.L.Ts, self.Q.Ts)
            if self.Q.n_channels != q:
                raise ShapeError(f"Q must be {q} x {q} (as many channels as f), got "
                                 f"{self.Q.n_channels} x {self.Q.n_channels}")
        object.__setattr__(self, "f_names", channel_names(self.f_names, q, "f_names"))
        object.__setattr__(self, "f_units", channel_names(self.f_units, q, "f_units"))
        object.__setattr__(self, "e_names", channel_names(self.e_names, p, "e_names"))
        object.__setattr__(self, "e_units", channel_names(self.e_units, p, "e_units"))
        object.__setattr__(self, "method", str(self.method or ""))
        try:
            json.dumps(self.provenance)
        except (TypeError, ValueError) as exc:
            raise ShapeError(f"provenance must be JSON-safe: {exc}") from None
        object.__setattr__(self, "provenance", dict(self.provenance))

    @property
    def n_inputs(self) -> int:
        """``q``: channels of the feedforward."""
        return self.L.shape[0]

    @property
    def n_outputs(self) -> int:
        """``p``: channels of the error."""
        return self.L.shape[1]

    @property
    def Ts(self) -> float:
        return self.L.Ts

    def update(self, f: np.ndarray, e: np.ndarray, trial: int) -> np.ndarray:
        """``f_{j+1} = Q (f_j + L e_j)`` (E2), exactly as :func:`mimoilc.run_trials` applies it.

        Parameters
        ----------
        f : ndarray, shape (N, q)
        e : ndarray, shape (N, p)
        trial : int
            Trial index ``j`` (unused: this law is the same in every trial).

        Returns
        -------
        ndarray, shape (N, q)
        """
        f = check_signal(f, self.n_inputs, "feedforward")
        e = check_signal(e, self.n_outputs, "error")
        if f.shape[0] != e.shape[0]:
            raise ShapeError(f"feedforward has {f.shape[0]} samples, error {e.shape[0]}")
        return ilc_update(f, e, self.L, self.Q)

    def describe_q(self) -> dict[str, Any]:
        """See :func:`describe_q`."""
        return describe_q(self.Q)

    def with_q(self, Q) -> LtiLaw:
        """The same law with another robustness filter."""
        return LtiLaw(self.L, Q, self.method, self.f_names, self.f_units, self.e_names,
                      self.e_units, self.provenance)

    # ------------------------------------------------------------------ file fields
    def to_fields(self) -> dict[str, Any]:
        """Named arrays and strings of a law file (see :mod:`mimoilc.learning.lawfile`)."""
        out: dict[str, Any] = {"law_type": self.law_type}
        out.update(self.L.to_npz_dict())
        out["method"] = self.method
        out.update(json_fields(self))
        out.update(q_fields(self.Q))
        return out

    @classmethod
    def from_fields(cls, fields: dict[str, Any]) -> LtiLaw:
        """Inverse of :meth:`to_fields`; a file holding only ``L`` gives ``Q = I``.

        Raises
        ------
        FileFormatError
            Missing or malformed fields.
        """
        L = filter_from_fields(fields, "law file")
        Q = q_from_fields(fields, L.shape[0], L.Ts, "law file")
        kw = read_json_fields(fields, "law file")
        try:
            return cls(L, Q, text_field(fields, "method", ""), **kw)
        except ShapeError as exc:
            raise FileFormatError(f"law file: {exc}") from None

