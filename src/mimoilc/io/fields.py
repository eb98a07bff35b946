"""Fields of a file: reading ``.npz``/``.mat``/``.json``/``.csv`` into named arrays, typed
access to one field (numbers, scalars, text, ``Ts``), atomic writing, output folders.

The loaders of :mod:`mimoilc.io.models` and :mod:`mimoilc.io.frf` build on these; every refusal is
a :class:`~mimoilc.errors.FileFormatError` (or another typed error) naming the file and field.
"""

from __future__ import annotations

import json
import warnings
import zipfile
from pathlib import Path

import numpy as np

from mimoilc._files import atomic_path
from mimoilc.errors import ContinuousTimeError, FileFormatError, NonFiniteError, SamplingTimeError

__all__ = ["load_fields", "save_fields", "text_field", "warn_unknown_fields",
           "UnknownFieldWarning", "prepare_output_dir"]


class UnknownFieldWarning(UserWarning):
    """A file holds a field mimoilc does not use (it is ignored).

    Examples
    --------
    >>> issubclass(UnknownFieldWarning, UserWarning)
    True
    """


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

    Examples
    --------
    >>> import warnings
    >>> from mimoilc.errors import MimoIlcError
    >>> with warnings.catch_warnings(record=True) as caught:
    ...     warnings.simplefilter("always")
    ...     warn_unknown_fields({"Ts": 1.0, "gain": 2.0}, {"Ts"}, "plant.npz")
    >>> caught[0].category is UnknownFieldWarning, str(caught[0].message)
    (True, "plant.npz: ignoring unknown field(s) 'gain'")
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

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> from mimoilc.errors import FileFormatError, MimoIlcError
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> _ = save_fields(folder / "f.npz", {"Ts": 0.001, "A": np.eye(2)})
    >>> fields = load_fields(folder / "f.npz")
    >>> sorted(fields), fields["A"].shape
    (['A', 'Ts'], (2, 2))
    >>> try:
    ...     load_fields(folder / "missing.npz")
    ... except FileFormatError as exc:
    ...     print(issubclass(FileFormatError, MimoIlcError), str(exc).endswith("no such file"))
    True True
    """
    path = Path(path)
    if path.is_dir():
        raise FileFormatError(f"{path}: is a folder, not a file")
    if not path.is_file():
        if path.exists():  # a device, a pipe, a socket
            raise FileFormatError(f"{path}: not a regular file (a device, pipe or socket); "
                                  "give a .npz, .mat, .json or .csv file")
        raise FileFormatError(f"{path}: no such file")
    suffix = path.suffix.lower()
    if suffix == ".csv":  # FRF as CSV (freq_hz, re_ij, im_ij, std_ij; '# Ts = ...')
        from mimoilc.ident.frffile import csv_fields  # ident's package: imported for CSV only

        return csv_fields(path)
    try:
        if suffix == ".npz":
            if not zipfile.is_zipfile(path):
                raise FileFormatError(f"{path}: not an .npz archive (the content is not the "
                                      "zip format numpy.savez writes)")
            with np.load(path, allow_pickle=False) as f:
                return {k: np.asarray(f[k]) for k in f.files}
        if suffix == ".mat":
            import scipy.io  # a slow import (~35 ms): .mat files only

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
    """Field ``key`` as a Python string, or ``default`` if absent.

    Reads a ``.npz`` 0-d string array, a ``.mat`` char array or a JSON string.

    Parameters
    ----------
    fields : dict
        The fields read from a file (:func:`load_fields`).
    key : str
        Field name.
    default : str, optional
        Returned when the field is absent.

    Examples
    --------
    >>> import numpy as np
    >>> text_field({"name": np.asarray("zpetc")}, "name")
    'zpetc'
    >>> text_field({}, "name", default="none")
    'none'
    >>> from mimoilc.errors import FileFormatError
    >>> try:
    ...     text_field({"name": np.ones(2)}, "name")
    ... except FileFormatError as exc:
    ...     print(exc)
    field 'name' must be text, got float64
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


def _suffix(path: Path) -> str:
    suf = path.suffix.lower()
    if suf not in (".npz", ".mat"):
        raise FileFormatError(f"{path}: filter and law files must end in .npz or .mat")
    return suf


def save_fields(path, fields: dict) -> Path:
    """Write named arrays and strings to ``path`` atomically (``.npz`` or ``.mat``).

    The format follows the suffix (any case). The write is atomic: a temporary file in the
    same folder renamed onto ``path``, so a failed write leaves the old file as it was. The file is written exactly at ``path`` (no suffix added).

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
        The folder is missing or not writable, the disk is full, the file size limit is hit; the
        message names ``path`` and says that an existing file was left unchanged.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> path = save_fields(folder / "law.MAT", {"Ts": 0.01, "D": np.array([[2.0]])})
    >>> path.name, load_fields(path)["D"].tolist()
    ('law.MAT', [[2.0]])
    >>> from mimoilc.errors import FileFormatError
    >>> try:
    ...     save_fields(folder / "law.txt", {})
    ... except FileFormatError as exc:
    ...     print(exc.__class__.__name__, (folder / "law.txt").exists())
    FileFormatError False
    """
    path = Path(path)
    suf = _suffix(path)
    if path.is_dir():
        raise FileFormatError(f"{path}: is a folder")
    existed = path.exists()
    try:
        with atomic_path(path) as tmp:
            with open(tmp, "wb") as fh:
                if suf == ".mat":
                    import scipy.io  # a slow import (~35 ms): .mat files only

                    scipy.io.savemat(fh, fields)
                else:
                    np.savez(fh, **fields)
    except (TypeError, ValueError) as exc:  # the writer refused the content
        raise FileFormatError(f"{path}: cannot write as {suf} ({_one_line(exc)}); "
                              + _kept(existed)) from None
    except OSError as exc:
        raise OSError(exc.errno, f"{path}: cannot write ({exc.strerror or _one_line(exc)}); "
                      + _kept(existed)) from None
    return path


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def _kept(existed: bool) -> str:
    return "the existing file is unchanged" if existed else "nothing written"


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

    Examples
    --------
    >>> import tempfile, pathlib
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> out = prepare_output_dir(folder / "run" / "a")
    >>> out.is_dir()
    True
    >>> _ = (out / "old.json").write_text("{}")
    >>> notes = []
    >>> _ = prepare_output_dir(out, progress=notes.append)
    >>> len(notes), (out / "old.json").exists()
    (1, True)
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise FileFormatError(f"{path}: exists and is not a folder")
    if path.is_dir() and any(path.iterdir()) and progress is not None:
        progress(f"note: {path} already exists; files of the same name in it will be replaced")
    path.mkdir(parents=True, exist_ok=True)
    return path
