"""A trial-varying learning gain around any law: ``f_{j+1} = f_j + g_j (law(f_j, e_j) - f_j)``.

With trial-varying noise a constant law keeps injecting the measured noise into the feedforward
(:mod:`mimoilc.analysis.noise`): the feedforward's covariance settles at
``Phi_f = A Phi_f A^H + B Phi_n B^H``. A gain ``g_j`` that decreases after the error has
converged averages the noise over trials instead: with ``sum g_j = inf`` and ``sum g_j^2 < inf``
(the harmonic schedule ``g_j = 1 / (1 + (j - j0) / s)`` for ``j >= j0``) the feedforward
converges to the law's noise-free fixed point and the noise part of the error falls towards the
feedback-only level ``Phi_d``. The fixed point is the base law's (the scheduled map has the same
fixed points); convergence slows as the gain falls, so start decreasing once the deterministic
error has converged (``start``).

Examples
--------
>>> import numpy as np
>>> from mimoilc import PreviewFilter, StateSpaceModel
>>> from mimoilc.learning.lti import LtiLaw
>>> law = ScheduledLaw(LtiLaw(PreviewFilter(StateSpaceModel.gain(1.0, 1e-3))), start=2, scale=1)
>>> [round(law.gain(j), 3) for j in range(5)]
[1.0, 1.0, 1.0, 0.5, 0.333]
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mimoilc import _validate
from mimoilc.errors import FileFormatError
from mimoilc.learning.law import LAW_TYPES, LearningLaw, register_law

__all__ = ["ScheduledLaw"]

_PREFIX = "base."


@register_law
class ScheduledLaw(LearningLaw):
    """``f_{j+1} = f_j + g_j (base.update(f_j, e_j, j) - f_j)`` with a harmonic gain.

    Parameters
    ----------
    base : LearningLaw
        The law whose step is scaled (an :class:`~mimoilc.learning.lti.LtiLaw`, a
        :class:`~mimoilc.learning.norm_optimal.NormOptimalLaw`, ...).
    start : int
        Trials with the full gain ``g_j = 1`` (``j <= start``).
    scale : float
        ``g_j = 1 / (1 + (j - start) / scale)`` after ``start`` [trials].
    floor : float
        Lowest gain (``0``: none; a positive floor keeps tracking slow changes).

    Examples
    --------
    On a static unit gain with ``We = Wd = 1`` the base step is ``e / 2``; with ``start=0`` and
    ``scale=1`` trial 1 takes half of it (``g_1 = 1 / 2``):

    >>> import numpy as np
    >>> from mimoilc.core.systems import StateSpaceModel
    >>> from mimoilc.learning.norm_optimal import NormOptimalLaw
    >>> base = NormOptimalLaw(StateSpaceModel([[0.0]], [[0.0]], [[0.0]], [[1.0]], 0.001), 4)
    >>> law = ScheduledLaw(base, start=0, scale=1.0)
    >>> f, e = np.zeros((4, 1)), np.arange(4.0).reshape(4, 1)
    >>> law.update(f, e, 0).ravel(), law.update(f, e, 1).ravel()
    (array([0. , 0.5, 1. , 1.5]), array([0.  , 0.25, 0.5 , 0.75]))
    """

    law_type = "scheduled"

    def __init__(self, base: LearningLaw, start: int = 10, scale: float = 5.0,
                 floor: float = 0.0) -> None:
        if not isinstance(base, LearningLaw):
            raise _validate.OptionError(f"base must be a learning law, got {type(base).__name__}")
        self.base = base
        self.start = _validate.integer(start, "start", minimum=0)
        self.scale = _validate.positive(scale, "scale")
        self.floor = _validate.nonnegative(floor, "floor")
        if self.floor > 1:
            raise _validate.OptionError(f"floor must be <= 1, got {floor!r}")

    @property
    def n_inputs(self) -> int:
        return self.base.n_inputs

    @property
    def n_outputs(self) -> int:
        return self.base.n_outputs

    @property
    def Ts(self) -> float:
        return self.base.Ts

    @property
    def n_samples(self) -> int | None:
        return self.base.n_samples

    def gain(self, trial: int) -> float:
        """``g_j`` of trial ``j``."""
        j = _validate.integer(trial, "trial", minimum=0)
        g = 1.0 if j <= self.start else 1.0 / (1.0 + (j - self.start) / self.scale)
        return max(g, self.floor)

    def update(self, f: np.ndarray, e: np.ndarray, trial: int) -> np.ndarray:
        """The base law's next feedforward, its step scaled by :meth:`gain`.

        Parameters
        ----------
        f : ndarray, shape (N, q)
        e : ndarray, shape (N, p)
        trial : int

        Returns
        -------
        ndarray, shape (N, q)
        """
        f = np.asarray(f, dtype=float)
        nxt = self.base.update(f, e, trial)
        g = self.gain(trial)
        return nxt if g == 1.0 else f + g * (nxt - f)

    def to_fields(self) -> dict[str, Any]:
        """The schedule and the base law's fields (prefixed ``base.``)."""
        out: dict[str, Any] = {"law_type": self.law_type, "schedule_start": self.start,
                               "schedule_scale": self.scale, "schedule_floor": self.floor}
        for k, v in self.base.to_fields().items():
            out[_PREFIX + k] = v
        return out

    @classmethod
    def from_fields(cls, fields: dict[str, Any]) -> ScheduledLaw:
        """Inverse of :meth:`to_fields`."""
        base_fields = {k[len(_PREFIX):]: v for k, v in fields.items() if k.startswith(_PREFIX)}
        t = base_fields.get("law_type")
        t = str(np.asarray(t).ravel()[0]) if t is not None and not isinstance(t, str) else t
        if t not in LAW_TYPES:
            raise FileFormatError(f"scheduled law: unknown or missing base law type {t!r}")
        try:
            start, scale, floor = (float(np.asarray(fields[k], float).ravel()[0]) for k in
                                   ("schedule_start", "schedule_scale", "schedule_floor"))
        except KeyError as exc:
            raise FileFormatError(f"scheduled law: missing field {exc}") from None
        return cls(LAW_TYPES[t].from_fields(base_fields), start, scale, floor)
