"""Plant and filter files (``.npz``, MATLAB ``.mat``, ``.json``).

PLANT file
    Either ``A, B, C, D, Ts``: the system the learning filter inverts (usually ``SP``);
    or a plant and a controller, ``P_A, P_B, P_C, P_D, C_A, C_B, C_C, C_D, Ts``: the loop is
    closed here (:func:`mimoilc.closedloop.closed_loop`) and its ``SP`` is returned.
    ``.mat`` files saved from MATLAB with ``save('plant.mat', 'A', 'B', 'C', 'D', 'Ts')`` work
    as they are. A static part may be given with an empty ``A``.
FILTER file
    ``A, B, C, D, Ts, preview`` with ``L(z) = z^preview (C (zI - A)^-1 B + D)``.
FRF file (measured frequency response)
    ``Ts``, a grid ``w`` [rad/sample] or ``freq_hz`` [Hz], and the data either as complex
    ``data`` shaped ``(n_freq, p, q)`` or as ``data_re`` and ``data_im`` (for ``.json`` and for
    tools that do not store complex arrays).
"""

from __future__ import annotations

import json
import warnings
import zipfile
from pathlib import Path

import numpy as np

from mimoilc._files import atomic_path
from mimoilc.core.filters import PreviewFilter
from mimoilc.core.frf import FRF
from mimoilc.core.systems import StateSpaceModel
from mimoilc.errors import (
    ContinuousTimeError,
    FileFormatError,
    MimoIlcError,
    NonFiniteError,
    SamplingTimeError,
)
from mimoilc.ident.frffile import csv_fields, frf_from_fields, normalise_frf_fields, read_frf_csv

__all__ = ["read_frf", "load_fields", "load_plant", "load_filter", "save_filter", "load_frf", "is_frf_file",
           "prepare_output_dir", "filter_from_fields", "save_fields", "text_field", "warn_unknown_fields",
           "PLANT_FIELDS", "FRF_FIELDS", "FILTER_FIELDS"]

#: Fields a PLANT file may hold (others are ignored with a warning).
PLANT_FIELDS = frozenset(["A", "B", "C", "D", "Ts"] + [p + k for p in ("P_", "C_")
                                                        for k in "ABCD"])
#: Fields an FRF file may hold.
FRF_FIELDS = frozenset(["Ts", "w", "freq_hz", "data", "data_re", "data_im", "data_std",
                        "dropped_w", "dropped_reason"])
#: Fields of the old FILTER file (``L`` only).
FILTER_FIELDS = frozenset(["A", "B", "C", "D", "Ts", "preview"])


class UnknownFieldWarning(UserWarning):
    """A file holds a field mimoilc does not use (it is ignored)."""


def warn_unknown_fields(fields: dict, known, path) -> None:
    """Warn, naming them, about fields of ``path`` that are not in ``known`` (they are ignored).

    Parameters
    ----------
    fields : dict
        The fields read from the file (:func:`load_fields`).
    known : collection of str
        The field names the caller uses.
    path : str or os.PathLike
        The file (for the message).
    """
    extra = sorted(k for k in fields if k not in known)
    if extra:
        warnings.warn(f"{path}: ignoring unknown field(s) {', '.join(map(repr, extra))}",
                      UnknownFieldWarning, stacklevel=3)


def _json_value(v):
    """A JSON value as a numpy array when it is numeric (lists of numbers), else as it is."""
    if isinstance(v, str):
        return np.asarray(v)
    try:
        a = np.asarray(v, dtype=float)
    except (TypeError, ValueError):
        return v  # strings inside lists, objects: kept raw; loaders refuse or ignore them
    return a


def load_fields(path) -> dict:
    """Read a ``.npz``, ``.mat`` or ``.json`` file into a dict of numpy arrays.

    JSON values that are not numbers or lists of numbers are kept as they are (strings as 0-d
    string arrays); the loaders refuse them in the fields they use and ignore the others.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    dict of str to ndarray

    Raises
    ------
    FileFormatError
        Missing, unreadable or unsupported file, or a folder.
    """
    path = Path(path)
    if path.is_dir():
        raise FileFormatError(f"{path}: is a folder, not a file")
    if not path.is_file():
        raise FileFormatError(f"{path}: no such file")
    suffix = path.suffix.lower()
    if suffix == ".csv":  # FRF as CSV (freq_hz, re_ij, im_ij, std_ij; '# Ts = ...')
        return csv_fields(path)
    try:
        if suffix == ".npz":
            if not zipfile.is_zipfile(path):
                raise FileFormatError(f"{path}: not an .npz archive (the content is not the "
                                      "zip format numpy.savez writes)")
            with np.load(path, allow_pickle=False) as f:
                return {k: np.asarray(f[k]) for k in f.files}
        if suffix == ".mat":
            import scipy.io

            raw = scipy.io.loadmat(path)
            return {k: np.asarray(v) for k, v in raw.items() if not k.startswith("__")}
        if suffix == ".json":
            try:
                raw = json.loads(path.read_text(encoding="utf-8"))
            except UnicodeDecodeError:
                raise FileFormatError(f"{path}: not a JSON text file (not UTF-8)") from None
            except ValueError as exc:
                raise FileFormatError(f"{path}: not valid JSON ({exc})") from None
            if not isinstance(raw, dict):
                raise FileFormatError(f"{path}: expected a JSON object with fields")
            return {k: _json_value(v) for k, v in raw.items()}
    except FileFormatError:
        raise
    except ValueError as exc:
        if "pickle" in str(exc):
            raise FileFormatError(f"{path}: holds Python objects (pickled data), which mimoilc "
                                  "never loads; save plain numeric arrays") from None
        raise FileFormatError(f"{path}: cannot read ({type(exc).__name__}: {exc})") from None
    except Exception as exc:  # unreadable content of a supported type
        raise FileFormatError(f"{path}: cannot read ({type(exc).__name__}: {exc})") from None
    raise FileFormatError(f"{path}: unsupported file type {suffix!r} (use .npz, .mat, .json or "
                          ".csv)")


def _describe_kind(a: np.ndarray) -> str:
    if a.dtype.kind == "V" or a.dtype.names:
        return "a MATLAB struct"
    if a.dtype.kind in "US":
        return "text"
    if a.dtype.kind == "O":
        return "a cell array or object"
    if a.dtype.kind == "c":
        return "complex numbers"
    return str(a.dtype)


def _real_array(fields: dict, key: str, path, *, allow_complex: bool = False) -> np.ndarray:
    """Field ``key`` as a float (or complex) array, refusing text, structs, objects, complex."""
    a = fields[key]
    if not isinstance(a, np.ndarray):
        try:
            a = np.asarray(a, dtype=complex if allow_complex else float)
        except (TypeError, ValueError):
            raise FileFormatError(f"{path}: field {key!r} must be numeric, got {a!r:.60}") \
                from None
    if a.dtype.kind in "USOV" or a.dtype.names:
        raise FileFormatError(f"{path}: field {key!r} must be numeric, got {_describe_kind(a)}")
    if a.dtype.kind == "c" and not allow_complex:
        if np.any(np.imag(a) != 0):
            raise FileFormatError(f"{path}: field {key!r} must be real, got complex numbers")
        a = np.real(a)
    if a.dtype.kind == "b":
        raise FileFormatError(f"{path}: field {key!r} must be numeric, got booleans")
    return a.astype(complex if allow_complex and a.dtype.kind == "c" else float)


def _scalar(fields: dict, key: str, path) -> float:
    v = _real_array(fields, key, path).ravel()
    if v.size != 1:
        raise FileFormatError(f"{path}: field {key!r} must be a scalar, got {v.size} values")
    return float(v[0])


def _sampling_time(fields: dict, path) -> float:
    if "Ts" not in fields:
        raise FileFormatError(
            f"{path}: missing field Ts (sampling time in seconds; mimoilc needs discrete time)"
        )
    Ts = _scalar(fields, "Ts", path)
    if not np.isfinite(Ts):
        raise NonFiniteError(f"{path}: Ts is NaN or inf")
    if Ts == 0:
        raise ContinuousTimeError(f"{path}: Ts = 0 is continuous time; mimoilc needs a "
                                  "discrete-time model with a sampling time Ts > 0 [s]")
    if Ts < 0:
        raise SamplingTimeError(f"{path}: Ts must be > 0 (sampling time in seconds), got {Ts:g}")
    return Ts


def text_field(fields: dict, key: str, default=None):
    """Field ``key`` as a Python string (``.npz`` 0-d string array, ``.mat`` char array, JSON
    string), or ``default`` if absent.

    Parameters
    ----------
    fields : dict
        The fields read from a file (:func:`load_fields`).
    key : str
        Field name.
    default : str, optional
        Returned when the field is absent.
    """
    if key not in fields:
        return default
    v = fields[key]
    if isinstance(v, str):
        return v
    a = np.asarray(v)
    if a.dtype.kind not in "US":
        raise FileFormatError(f"field {key!r} must be text, got {_describe_kind(a)}")
    if a.size == 0:
        return ""
    if a.size != 1:
        raise FileFormatError(f"field {key!r} must be one string, got {a.size}")
    return str(a.ravel()[0])


def _model(fields: dict, prefix: str, Ts: float, path) -> StateSpaceModel:
    names = [prefix + k for k in "ABCD"]
    missing = [n for n in names if n not in fields]
    if missing:
        raise FileFormatError(f"{path}: missing field(s) {', '.join(missing)}")
    mats = [_real_array(fields, n, path) for n in names]
    try:
        return StateSpaceModel(*mats, Ts=Ts)
    except MimoIlcError as exc:
        raise type(exc)(f"{path}: {exc}") from None
    except (TypeError, ValueError) as exc:
        raise FileFormatError(f"{path}: {exc}") from None


def load_loop(path):
    """``(SP, S)`` from a PLANT file: ``S`` is the loop's sensitivity for a loop file (plant and
    controller) and ``None`` for a file that holds ``SP`` itself.

    Use it where the reference matters: with a loop file a reference ``r`` gives the trial-0
    error ``S r``; with an ``SP`` file the reference *is* the trial-0 error (``S = I``), as in
    :class:`mimoilc.IlcProblem`.

    Parameters
    ----------
    path : str or Path
        A PLANT file (see the module docstring).

    Returns
    -------
    (StateSpaceModel, StateSpaceModel or None)
        ``SP`` (p x q) and ``S`` (p x p) or ``None``.

    Examples
    --------
    >>> import numpy as np, tempfile, os
    >>> path = os.path.join(tempfile.mkdtemp(), "sp.npz")
    >>> np.savez(path, A=[[0.5]], B=[[1.0]], C=[[1.0]], D=[[0.0]], Ts=1e-3)
    >>> sp, s = load_loop(path)
    >>> sp.shape, s is None
    ((1, 1), True)
    """
    fields = load_fields(path)
    if "P_A" in fields or "C_A" in fields:
        from mimoilc.core.closedloop import closed_loop

        Ts = _sampling_time(fields, path)
        warn_unknown_fields(fields, PLANT_FIELDS, path)
        loop = closed_loop(_model(fields, "P_", Ts, path), _model(fields, "C_", Ts, path))
        return loop.SP, loop.S
    return load_plant(path), None


def load_plant(path) -> StateSpaceModel:
    """The system a learning filter is designed for, from a PLANT file (see module docstring).

    Fields other than those of :data:`PLANT_FIELDS` are ignored with a warning naming them.

    Parameters
    ----------
    path : str or os.PathLike
        A ``.npz``, ``.mat`` or ``.json`` PLANT file.

    Returns
    -------
    StateSpaceModel

    Raises
    ------
    FileFormatError
        Missing or non-numeric fields (text, MATLAB structs, complex matrices), unreadable file.
    ContinuousTimeError, SamplingTimeError, ShapeError, NonFiniteError, UnstableSystemError
        Invalid content (``Ts <= 0``, inconsistent shapes, NaN/inf, unstable closed loop).

    Examples
    --------
    >>> import os, tempfile
    >>> import numpy as np
    >>> path = os.path.join(tempfile.mkdtemp(), "sp.npz")
    >>> np.savez(path, A=[[0.5]], B=[[1.0]], C=[[0.5]], D=[[0.0]], Ts=1e-3)
    >>> load_plant(path)
    StateSpaceModel(p=1, q=1, n=1, Ts=0.001)
    """
    fields = load_fields(path)
    Ts = _sampling_time(fields, path)
    warn_unknown_fields(fields, PLANT_FIELDS, path)
    if "P_A" in fields or "C_A" in fields:
        from mimoilc.core.closedloop import closed_loop

        return closed_loop(_model(fields, "P_", Ts, path), _model(fields, "C_", Ts, path)).SP
    return _model(fields, "", Ts, path)


def is_frf_file(fields: dict) -> bool:
    """True if the fields describe an FRF (a grid and data) rather than a state-space model.

    Parameters
    ----------
    fields : dict
        The fields read from a file (:func:`load_fields`).
    """
    if "ResponseData" in fields and "Frequency" in fields:  # MATLAB frd parts
        return True
    return ("w" in fields or "freq_hz" in fields) and ("data" in fields or "data_re" in fields)


def load_frf(path, fields: dict | None = None):
    """A measured FRF from an FRF file (see module docstring).

    Parameters
    ----------
    path : str or os.PathLike
        The FRF file (also named in error messages).
    fields : dict, optional
        Its fields, if already read (:func:`load_fields`).

    Returns
    -------
    FRF

    Raises
    ------
    FileFormatError
        Missing grid, data or ``Ts``.
    ShapeError, NonFiniteError, SamplingTimeError
        Invalid content.
    """
    fields = normalise_frf_fields(load_fields(path) if fields is None else fields, path)
    Ts = _sampling_time(fields, path)
    warn_unknown_fields(fields, FRF_FIELDS, path)
    std = _real_array(fields, "data_std", path) if "data_std" in fields else None
    if "data" in fields:
        data = _real_array(fields, "data", path, allow_complex=True)
    elif "data_re" in fields and "data_im" in fields:
        data = _real_array(fields, "data_re", path) + 1j * _real_array(fields, "data_im", path)
    else:
        raise FileFormatError(f"{path}: missing field data (or data_re and data_im)")
    try:
        if "w" in fields:
            return FRF(_real_array(fields, "w", path).ravel(), data, Ts, std)
        if "freq_hz" in fields:
            f = _real_array(fields, "freq_hz", path).ravel()
            return FRF(2 * np.pi * Ts * f, data, Ts, std)
    except MimoIlcError as exc:
        raise type(exc)(f"{path}: {exc}") from None
    except (TypeError, ValueError) as exc:
        raise FileFormatError(f"{path}: {exc}") from None
    raise FileFormatError(f"{path}: missing frequency grid (w in rad/sample or freq_hz)")


def filter_from_fields(fields: dict, path) -> PreviewFilter:
    """``L = z^preview Lbar`` from the fields ``A, B, C, D, Ts, preview`` of a filter/law file.

    Parameters
    ----------
    fields : dict
        The fields read from the file (:func:`load_fields`).
    path : str or os.PathLike
        The file (for messages).

    Returns
    -------
    PreviewFilter
    """
    for k in ("Ts", "preview"):
        if k not in fields:
            raise FileFormatError(f"{path}: missing field {k}")
    Ts = _sampling_time(fields, path)
    preview = _scalar(fields, "preview", path)
    if not np.isfinite(preview) or preview != int(preview) or preview < 0:
        raise FileFormatError(f"{path}: preview must be an integer >= 0, got {preview:g}")
    return PreviewFilter(_model(fields, "", Ts, path), int(preview))


def load_filter(path) -> PreviewFilter:
    """A learning filter saved by :func:`save_filter` (or MATLAB with the same fields).

    A law file (:func:`mimoilc.save_law`) also holds these fields; this returns its ``L``.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    PreviewFilter
    """
    return filter_from_fields(load_fields(path), path)


def _suffix(path: Path) -> str:
    suf = path.suffix.lower()
    if suf not in (".npz", ".mat"):
        raise FileFormatError(f"{path}: filter and law files must end in .npz or .mat")
    return suf


def save_fields(path, fields: dict) -> Path:
    """Write named arrays/strings to ``path`` (``.npz`` or ``.mat`` by suffix, any case),
    atomically: a temporary file in the same folder renamed onto ``path``, so a failed write
    leaves the old file as it was. The file is written exactly at ``path`` (no suffix added).

    Parameters
    ----------
    path : str or os.PathLike
        Target, ending in ``.npz`` or ``.mat``.
    fields : dict of str to array_like or str

    Returns
    -------
    pathlib.Path

    Raises
    ------
    FileFormatError
        Another suffix, or the writer refused the content.
    OSError
        The folder is missing or not writable, the disk is full.
    """
    path = Path(path)
    suf = _suffix(path)
    if path.is_dir():
        raise FileFormatError(f"{path}: is a folder")
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            if suf == ".mat":
                import scipy.io

                try:
                    scipy.io.savemat(fh, fields)
                except (TypeError, ValueError) as exc:
                    raise FileFormatError(f"{path}: cannot write as .mat ({exc})") from None
            else:
                np.savez(fh, **fields)
    return path


def save_filter(path, L: PreviewFilter) -> Path:
    """Write ``L`` as ``A, B, C, D, Ts, preview`` (``.npz`` or ``.mat`` by suffix), atomically.

    Parameters
    ----------
    path : str or os.PathLike
        Target, ending in ``.npz`` or ``.mat``; an existing file is replaced, a folder refused.
    L : PreviewFilter

    Returns
    -------
    pathlib.Path
    """
    data = {k: np.asarray(v, dtype=float) for k, v in L.to_npz_dict().items()}
    return save_fields(path, data)


def prepare_output_dir(path, progress=None) -> Path:
    """Create ``path`` (and parents) for a study's outputs and say what happens to old files.

    An existing non-empty folder is used as it is: files with the names the study writes are
    replaced and the caller is told so through ``progress``; nothing else is deleted.

    Parameters
    ----------
    path : str or os.PathLike
        The folder; an existing file of that name is refused (:class:`FileFormatError`).
    progress : callable, optional
        ``progress(message)`` receives the note about replaced files.

    Returns
    -------
    pathlib.Path
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise FileFormatError(f"{path}: exists and is not a folder")
    if path.is_dir() and any(path.iterdir()) and progress is not None:
        progress(f"note: {path} already exists; files of the same name in it will be replaced")
    path.mkdir(parents=True, exist_ok=True)
    return path


def read_frf(path, Ts: float | None = None) -> FRF:
    """An FRF from a ``.csv``, ``.mat``, ``.npz`` or ``.json`` file (``Ts`` if the file has none).

    Parameters
    ----------
    path : path-like
    Ts : float, optional
        Sampling time [s] for files without one.

    Raises
    ------
    FileFormatError, ShapeError, NonFiniteError
        As :func:`read_frf_csv`.
    """
    if Path(path).suffix.lower() == ".csv":
        return read_frf_csv(path, Ts)
    return frf_from_fields(load_fields(path), Ts, path)
