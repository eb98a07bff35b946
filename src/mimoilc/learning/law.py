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
import json
from typing import Any, ClassVar

import numpy as np

from mimoilc.errors import FileFormatError, ShapeError
from mimoilc.io import text_field

__all__ = ["LearningLaw", "LAW_TYPES", "register_law", "channel_names", "json_fields",
           "read_json_fields", "CHANNEL_FIELDS"]

#: The per-channel name and unit fields a law records (JSON lists in its file).
CHANNEL_FIELDS = ("f_names", "f_units", "e_names", "e_units")

#: ``law_type`` name -> class, filled by :func:`register_law`.
LAW_TYPES: dict[str, type[LearningLaw]] = {}


def register_law(cls: type[LearningLaw]) -> type[LearningLaw]:
    """Class decorator: make ``cls`` readable from law files under ``cls.law_type``.

    Examples
    --------
    >>> lti = LAW_TYPES["lti"]
    >>> lti.law_type, register_law(lti) is lti
    ('lti', True)
    """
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

    Examples
    --------
    Every registered law type is a subclass; the base itself is abstract:

    >>> all(issubclass(cls, LearningLaw) for cls in LAW_TYPES.values())
    True
    >>> try:
    ...     LearningLaw()
    ... except TypeError:
    ...     print("abstract")
    abstract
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


def channel_names(x, n: int, what: str) -> tuple[str, ...]:
    """Channel names or units as a tuple of ``n`` strings (or none).

    Parameters
    ----------
    x : iterable of str or None
        The names (empty or ``None``: no names).
    n : int
        Number of channels.
    what : str
        The field, for the message.

    Returns
    -------
    tuple of str

    Raises
    ------
    ShapeError
        Names given, but not ``n`` of them.

    Examples
    --------
    >>> channel_names(["x", "y"], 2, "f_names")
    ('x', 'y')
    """
    t = tuple(str(v) for v in (x or ()))
    if t and len(t) != n:
        raise ShapeError(f"{what}: {len(t)} given for {n} channels")
    return t


def json_fields(law: Any, names: bool = True) -> dict[str, str]:
    """The JSON text fields of a law file: ``provenance`` and the channel names and units.

    The names and units are those of :data:`CHANNEL_FIELDS` (with ``names``).

    Parameters
    ----------
    law : LearningLaw
        A law with a ``provenance`` dict (and, with ``names``, the attributes of
        :data:`CHANNEL_FIELDS`).
    names : bool
        Include the channel names and units.

    Returns
    -------
    dict
        Field name -> JSON text.

    Examples
    --------
    >>> from types import SimpleNamespace
    >>> law = SimpleNamespace(provenance={"by": "me"}, f_names=("x",), f_units=("m",),
    ...                       e_names=(), e_units=())
    >>> json_fields(law)["f_names"], json_fields(law, names=False)
    ('["x"]', {'provenance': '{"by": "me"}'})
    >>> read_json_fields(json_fields(law), "law file")["provenance"]
    {'by': 'me'}
    """
    out = {"provenance": json.dumps(law.provenance, sort_keys=True)}
    if names:
        out.update({k: json.dumps(list(getattr(law, k))) for k in CHANNEL_FIELDS})
    return out


def read_json_fields(fields: dict[str, Any], what: str, names: bool = True) -> dict[str, Any]:
    """Inverse of :func:`json_fields`: keyword arguments of a law's constructor.

    Absent or empty fields give their defaults (no names, an empty provenance).

    Parameters
    ----------
    fields : dict
        The fields read from a law file.
    what : str
        The law, for the message (``"law file"``, ``"norm-optimal law"``).
    names : bool
        Read the channel names and units too.

    Returns
    -------
    dict
        ``provenance`` (a dict) and, with ``names``, the lists of :data:`CHANNEL_FIELDS`.

    Raises
    ------
    FileFormatError
        A field that is not text or not valid JSON, or a provenance that is not an object.

    Examples
    --------
    >>> read_json_fields({"f_names": '["x"]'}, "law file")["f_names"]
    ['x']
    """
    keys = (CHANNEL_FIELDS if names else ()) + ("provenance",)
    out: dict[str, Any] = {}
    for k in keys:
        txt = text_field(fields, k, None)
        try:
            out[k] = json.loads(txt) if txt else ({} if k == "provenance" else [])
        except ValueError:
            raise FileFormatError(f"{what}: field {k!r} is not valid JSON") from None
    if not isinstance(out["provenance"], dict):
        raise FileFormatError(f"{what}: provenance must be a JSON object")
    return out
