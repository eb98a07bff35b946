"""Learning laws: the trial-to-trial update ``f_{j+1} = law.update(f_j, e_j, j)``.

A law is everything needed to compute the next feedforward from the last one and the measured
error (E2 for the LTI law ``f_{j+1} = Q (f_j + L e_j)``). Every law type registers itself in
:data:`LAW_TYPES` under its ``law_type`` name with :func:`register_law`, so that a law file
(``law_type`` field) can be read back without knowing the type in advance. Law types: ``"lti"``
(``L`` a ``PreviewFilter`` and ``Q`` a ``ZeroPhaseFilter``), and those added by other modules
(``"norm-optimal"``, ``"frf-inverse"``).
"""

from __future__ import annotations

import abc
from typing import Any, ClassVar

import numpy as np

__all__ = ["LearningLaw", "LAW_TYPES", "register_law"]

#: ``law_type`` name -> class, filled by :func:`register_law`.
LAW_TYPES: dict[str, type[LearningLaw]] = {}


def register_law(cls: type[LearningLaw]) -> type[LearningLaw]:
    """Class decorator: make ``cls`` readable from law files under ``cls.law_type``."""
    LAW_TYPES[cls.law_type] = cls
    return cls


class LearningLaw(abc.ABC):
    """Base of every learning law; subclasses provide the attributes below.

    Attributes
    ----------
    law_type : str
        The registered name of the type (class attribute).
    n_inputs : int
        ``q``, channels of the feedforward ``f`` (columns of ``f``).
    n_outputs : int
        ``p``, channels of the error ``e`` (columns of ``e``).
    Ts : float
        Sampling time [s].
    n_samples : int or None
        The trial length the law was made for, or ``None`` if it works for any length.
    """

    law_type: ClassVar[str] = ""

    @property
    @abc.abstractmethod
    def n_inputs(self) -> int: ...

    @property
    @abc.abstractmethod
    def n_outputs(self) -> int: ...

    @property
    @abc.abstractmethod
    def Ts(self) -> float: ...

    @property
    def n_samples(self) -> int | None:
        return None

    @abc.abstractmethod
    def update(self, f: np.ndarray, e: np.ndarray, trial: int) -> np.ndarray:
        """The next feedforward.

        Parameters
        ----------
        f : ndarray, shape (N, n_inputs)
            The feedforward applied in trial ``trial``.
        e : ndarray, shape (N, n_outputs)
            The error measured in that trial.
        trial : int
            The trial index ``j`` (0 for the first), so a law may vary over trials.

        Returns
        -------
        ndarray, shape (N, n_inputs)
            ``f_{j+1}``.
        """

    @abc.abstractmethod
    def to_fields(self) -> dict[str, Any]:
        """The law as named arrays/scalars for a law file (``law_type`` included)."""

    @classmethod
    @abc.abstractmethod
    def from_fields(cls, fields: dict[str, Any]) -> LearningLaw:
        """Inverse of :meth:`to_fields`."""
