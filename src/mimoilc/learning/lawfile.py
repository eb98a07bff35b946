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
    For an integrating loop (``L = L~ D^-1``, :mod:`mimoilc.core.integrators`), also
    ``integrator_multiplicity`` (``k_i`` per error channel) and ``Ltilde_A, Ltilde_B, Ltilde_C,
    Ltilde_D`` (the causal part of ``L~``), so that criteria on a loaded law evaluate
    ``L SP = L~ G~`` in factored form, exactly as on the design (schema version 2).

A file without ``law_type`` holding ``A, B, C, D, Ts, preview`` (a filter file of earlier
versions) loads as an LTI law with ``Q = I``; a schema-1 law file (no integrator fields) loads
as before.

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

import dataclasses
import hashlib
import os
from pathlib import Path

import numpy as np

from mimoilc.core.filters import PreviewFilter
from mimoilc.core.integrators import IntegratorFactor
from mimoilc.core.systems import StateSpaceModel
from mimoilc.errors import FileFormatError, MimoIlcError, ShapeError
from mimoilc.io import FILTER_FIELDS, load_fields, save_fields, text_field, warn_unknown_fields
from mimoilc.learning.law import LAW_TYPES, LearningLaw
from mimoilc.learning.lti import LtiLaw

__all__ = ["save_law", "load_law", "file_sha256", "law_fields", "with_integrator_fields",
           "SCHEMA_VERSION", "INTEGRATOR_FIELDS"]

#: Version of the law-file layout written by :func:`save_law`.
#: (1: L and Q; 2: adds the integrator factor of an integrating loop's law.)
SCHEMA_VERSION = 2

#: Fields of the integrator factor ``L = L~ D^-1`` (present only for an integrating loop).
INTEGRATOR_FIELDS = ("integrator_multiplicity", "Ltilde_A", "Ltilde_B", "Ltilde_C", "Ltilde_D")

_LTI_FIELDS = FILTER_FIELDS | set(INTEGRATOR_FIELDS) | {"law_type", "schema_version", "method", "f_names", "f_units",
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

    Examples
    --------
    >>> import os, tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "empty.npz")
    >>> _ = open(path, "wb").close()
    >>> file_sha256(path)                  # the SHA-256 of zero bytes
    'e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855'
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

    Examples
    --------
    >>> import os, tempfile
    >>> from mimoilc import PreviewFilter, StateSpaceModel
    >>> from mimoilc.learning import LtiLaw
    >>> law = LtiLaw(PreviewFilter(StateSpaceModel.gain(0.5, 1e-3)))
    >>> path = save_law(os.path.join(tempfile.mkdtemp(), "law.npz"), law)
    >>> path.name, load_law(path).law_type
    ('law.npz', 'lti')
    """
    if not isinstance(law, LearningLaw) or law.law_type not in LAW_TYPES:
        raise FileFormatError(f"not a registered learning law: {type(law).__name__}")
    return save_fields(path, {k: _encode(v) for k, v in law_fields(law).items()})


def law_fields(law: LearningLaw) -> dict:
    """Every field of ``law``'s file, as :func:`save_law` writes them.

    :meth:`~LearningLaw.to_fields`, ``law_type``, ``schema_version`` and, for an LTI law of an
    integrating loop, the integrator factor.

    Parameters
    ----------
    law : LearningLaw

    Returns
    -------
    dict
        Field name -> array or string (what :func:`save_law` writes).

    Examples
    --------
    >>> import os, tempfile
    >>> from mimoilc import PreviewFilter, StateSpaceModel
    >>> from mimoilc.learning import LtiLaw
    >>> law = LtiLaw(PreviewFilter(StateSpaceModel.gain(0.5, 1e-3)))
    >>> f = law_fields(law)
    >>> f["law_type"], f["schema_version"] == SCHEMA_VERSION
    ('lti', True)
    """
    fields = dict(law.to_fields())
    fields["law_type"] = law.law_type
    fields["schema_version"] = SCHEMA_VERSION
    L = getattr(law, "L", None)
    factor = getattr(L, "integrators", None)
    if isinstance(law, LtiLaw) and factor is not None:
        t = L.lbar_tilde
        fields.update(integrator_multiplicity=np.asarray(factor.multiplicity, dtype=float),
                      Ltilde_A=t.A, Ltilde_B=t.B, Ltilde_C=t.C, Ltilde_D=t.D)
    return fields


def with_integrator_fields(law: LearningLaw, fields: dict, path="law file") -> LearningLaw:
    """Attach the integrator factor stored in ``fields`` to the ``L`` of ``law``.

    Returns ``law`` unchanged when ``fields`` hold no integrator factor (schema-1 files, laws
    of loops without integral action).

    Parameters
    ----------
    law : LearningLaw
        As read by the law type's ``from_fields``.
    fields : dict
        The file's fields.
    path : str or path-like
        For messages.

    Returns
    -------
    LearningLaw

    Raises
    ------
    FileFormatError
        Incomplete or malformed integrator fields, or a factor that does not reproduce ``L``.

    Examples
    --------
    A law of a loop without integral action has no factor to attach:

    >>> from mimoilc import PreviewFilter, StateSpaceModel
    >>> law = LtiLaw(PreviewFilter(StateSpaceModel.gain(0.5, 1e-3)))
    >>> with_integrator_fields(law, law_fields(law)) is law
    True
    """
    present = [k for k in INTEGRATOR_FIELDS if k in fields]
    if not present:
        return law
    if len(present) != len(INTEGRATOR_FIELDS):
        missing = [k for k in INTEGRATOR_FIELDS if k not in fields]
        raise FileFormatError(f"{path}: incomplete integrator factor (missing "
                              f"{', '.join(missing)})")
    if not isinstance(law, LtiLaw):
        raise FileFormatError(f"{path}: integrator fields in a {law.law_type!r} law")
    L = law.L
    q, p = L.shape
    try:
        k = np.asarray(fields["integrator_multiplicity"], dtype=float).ravel()
        if k.size != p or not np.all(np.isfinite(k)) or np.any(k != np.round(k)) \
                or np.any(k < 0):
            raise FileFormatError(f"{path}: integrator_multiplicity must be {p} integers >= 0 "
                                  f"(one per error channel), got {k.tolist()}")
        A = np.asarray(fields["Ltilde_A"], dtype=float)
        n = A.shape[0] if A.size else 0
        A = A.reshape(n, n)
        B = np.asarray(fields["Ltilde_B"], dtype=float).reshape(n, p)
        C = np.asarray(fields["Ltilde_C"], dtype=float).reshape(q, n)
        D = np.asarray(fields["Ltilde_D"], dtype=float).reshape(q, p)
        tilde = StateSpaceModel(A, B, C, D, L.Ts)
        factor = IntegratorFactor(tuple(int(x) for x in k), L.Ts)
    except FileFormatError:
        raise
    except (ValueError, TypeError) as exc:
        raise FileFormatError(f"{path}: malformed integrator factor ({exc})") from None
    except MimoIlcError as exc:
        raise FileFormatError(f"{path}: malformed integrator factor ({exc})") from None
    if factor.is_trivial:
        return law
    # L~ D^-1 must be the stored L: compare the responses away from z = 1
    w = np.array([0.05, 0.5, 1.5, 3.0])
    rebuilt = (tilde @ factor.inverse_model()).freqresp(w)
    have = L.lbar.freqresp(w)
    if not np.allclose(rebuilt, have, rtol=1e-6, atol=1e-9 * max(np.max(np.abs(have)), 1e-300)):
        raise FileFormatError(f"{path}: the stored integrator factor does not reproduce L "
                              "(L~ D^-1 != L); the file was edited or damaged")
    return dataclasses.replace(law, L=PreviewFilter(L.lbar, L.preview, factor, tilde))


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

    Examples
    --------
    >>> import os, tempfile
    >>> from mimoilc import PreviewFilter, StateSpaceModel
    >>> from mimoilc.learning import LtiLaw
    >>> law = LtiLaw(PreviewFilter(StateSpaceModel.gain(0.5, 1e-3)))
    >>> import numpy as np
    >>> path = save_law(os.path.join(tempfile.mkdtemp(), "law.mat"), law)   # MATLAB file
    >>> back = load_law(path)
    >>> type(back).__name__, back.update(np.zeros((3, 1)), np.ones((3, 1)), 0).ravel().tolist()
    ('LtiLaw', [0.5, 0.5, 0.5])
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
        return with_integrator_fields(cls.from_fields(fields), fields, path)
    except FileFormatError as exc:
        msg = str(exc)
        if msg.startswith("law file"):
            msg = msg[len("law file"):].lstrip(": ")
        raise FileFormatError(f"{path}: {msg}") from None
    except ShapeError as exc:
        raise FileFormatError(f"{path}: {exc}") from None
