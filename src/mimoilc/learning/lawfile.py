"""Learning-law files: everything needed to run ``f_{j+1} = law.update(f_j, e_j, j)``.

A law file is a ``.npz`` (or MATLAB ``.mat``) file with named fields:

``law_type``
    The registered law type (``"lti"``: ``f_{j+1} = Q (f_j + L e_j)``, E2); readers refuse types
    they do not know instead of guessing.
``schema_version``
    The version of the field layout (:data:`SCHEMA_VERSION`); newer files are refused.
type-specific fields
    For ``"lti"``: ``A, B, C, D, Ts, preview`` (``L = z^preview Lbar``, as the old filter files),
    ``q_type``, ``q_order``, ``q_cutoff``, ``q_squared``, ``q_passes`` (the robustness filter,
    rebuilt exactly), ``method``, ``f_names``, ``f_units``, ``e_names``, ``e_units`` (JSON lists)
    and ``provenance`` (JSON: design options, ``plant_sha256`` of the plant file...).

A file without ``law_type`` holding ``A, B, C, D, Ts, preview`` (a filter file of earlier
versions) loads as an LTI law with ``Q = I``.

Examples
--------
>>> import os, tempfile
>>> from mimoilc import PreviewFilter, StateSpaceModel, ZeroPhaseFilter
>>> L = PreviewFilter(StateSpaceModel.gain(0.5, 1e-3))
>>> law = LtiLaw(L, ZeroPhaseFilter.butterworth(2, 0.3, 1, 1e-3, squared=True))
>>> path = save_law(os.path.join(tempfile.mkdtemp(), "law.npz"), law)
>>> load_law(path).Q.is_squared
True
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numpy as np

from mimoilc.errors import FileFormatError, ShapeError
from mimoilc.io import FILTER_FIELDS, load_fields, save_fields, text_field, warn_unknown_fields
from mimoilc.learning.law import LAW_TYPES, LearningLaw
from mimoilc.learning.lti import LtiLaw

__all__ = ["save_law", "load_law", "file_sha256", "SCHEMA_VERSION"]

#: Version of the law-file layout written by :func:`save_law`.
SCHEMA_VERSION = 1

_LTI_FIELDS = FILTER_FIELDS | {"law_type", "schema_version", "method", "f_names", "f_units",
                               "e_names", "e_units", "provenance", "q_type", "q_order",
                               "q_cutoff", "q_squared", "q_passes", "q_b", "q_a"}


def file_sha256(path: str | os.PathLike) -> str:
    """Hex SHA-256 of a file's bytes (the provenance of a law records its plant file's hash).

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    str
        64 hexadecimal digits.
    """
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _encode(v):
    if isinstance(v, str):
        return np.str_(v)
    if isinstance(v, (bool, np.bool_)):
        return np.float64(bool(v))
    return np.asarray(v, dtype=float)


def save_law(path: str | os.PathLike, law: LearningLaw) -> Path:
    """Write ``law`` to ``path`` (``.npz`` or ``.mat``, any case), atomically.

    The file is written to a temporary name in the same folder and renamed onto ``path``, so an
    interrupted write leaves an existing file as it was.

    Parameters
    ----------
    path : str or path-like
        Ends in ``.npz`` or ``.mat``; written exactly there (no suffix is appended).
    law : LearningLaw
        A law of a registered type (``LtiLaw``...).

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    FileFormatError
        Another suffix, an unregistered law type, or content the writer refuses.
    OSError
        Folder missing or not writable, disk full.
    """
    if not isinstance(law, LearningLaw) or law.law_type not in LAW_TYPES:
        raise FileFormatError(f"not a registered learning law: {type(law).__name__}")
    fields = dict(law.to_fields())
    fields["law_type"] = law.law_type
    fields["schema_version"] = SCHEMA_VERSION
    return save_fields(path, {k: _encode(v) for k, v in fields.items()})


def load_law(path: str | os.PathLike) -> LearningLaw:
    """Read a law file written by :func:`save_law` (or an old filter file: ``Q = I``).

    Parameters
    ----------
    path : str or path-like
        A ``.npz``, ``.mat`` (or ``.json``) law or filter file.

    Returns
    -------
    LearningLaw
        An instance of the class registered for the file's ``law_type``.

    Raises
    ------
    FileFormatError
        Unreadable file, unknown ``law_type``, a newer ``schema_version``, missing or malformed
        fields.
    """
    fields = load_fields(path)
    try:
        law_type = text_field(fields, "law_type", None)
    except FileFormatError as exc:
        raise FileFormatError(f"{path}: {exc}") from None
    if law_type is None:
        if not FILTER_FIELDS <= set(fields):
            missing = sorted(FILTER_FIELDS - set(fields))
            raise FileFormatError(f"{path}: not a law file (no law_type) and not a filter file "
                                  f"(missing {', '.join(missing)})")
        warn_unknown_fields(fields, FILTER_FIELDS, path)
        return _from_fields(LtiLaw, fields, path)
    if law_type not in LAW_TYPES:
        known = ", ".join(sorted(LAW_TYPES)) or "none"
        raise FileFormatError(f"{path}: unknown law type {law_type!r} (this version of mimoilc "
                              f"reads: {known})")
    if "schema_version" in fields:
        try:
            version = float(np.asarray(fields["schema_version"], dtype=float).ravel()[0])
        except (TypeError, ValueError, IndexError):
            raise FileFormatError(f"{path}: schema_version must be a number") from None
        if version > SCHEMA_VERSION:
            raise FileFormatError(f"{path}: law file schema_version {version:g} is newer than "
                                  f"this mimoilc reads ({SCHEMA_VERSION}); upgrade mimoilc")
    cls = LAW_TYPES[law_type]
    if cls is LtiLaw:
        warn_unknown_fields(fields, _LTI_FIELDS, path)
    return _from_fields(cls, fields, path)


def _from_fields(cls, fields, path) -> LearningLaw:
    try:
        return cls.from_fields(fields)
    except FileFormatError as exc:
        msg = str(exc)
        if msg.startswith("law file"):
            msg = msg[len("law file"):].lstrip(": ")
        raise FileFormatError(f"{path}: {msg}") from None
    except ShapeError as exc:
        raise FileFormatError(f"{path}: {exc}") from None
