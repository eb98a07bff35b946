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
from pathlib import Path

import numpy as np

from mimoilc.core.filters import PreviewFilter
from mimoilc.core.systems import StateSpaceModel
from mimoilc.errors import FileFormatError, MimoIlcError

__all__ = ["load_fields", "load_plant", "load_filter", "save_filter", "load_frf", "is_frf_file",
           "prepare_output_dir"]


def load_fields(path) -> dict:
    """Read a ``.npz``, ``.mat`` or ``.json`` file into a dict of numpy arrays.

    Raises
    ------
    FileFormatError
        Missing, unreadable or unsupported file.
    """
    path = Path(path)
    if not path.is_file():
        raise FileFormatError(f"{path}: no such file")
    suffix = path.suffix.lower()
    try:
        if suffix == ".npz":
            with np.load(path, allow_pickle=False) as f:
                return {k: np.asarray(f[k]) for k in f.files}
        if suffix == ".mat":
            import scipy.io

            raw = scipy.io.loadmat(path)
            return {k: np.asarray(v) for k, v in raw.items() if not k.startswith("__")}
        if suffix == ".json":
            raw = json.loads(path.read_text())
            if not isinstance(raw, dict):
                raise FileFormatError(f"{path}: expected a JSON object with fields")
            return {k: np.asarray(v, dtype=float) for k, v in raw.items()}
    except FileFormatError:
        raise
    except Exception as exc:  # unreadable content of a supported type
        raise FileFormatError(f"{path}: cannot read ({type(exc).__name__}: {exc})") from None
    raise FileFormatError(f"{path}: unsupported file type {suffix!r} (use .npz, .mat or .json)")


def _scalar(fields: dict, key: str, path) -> float:
    v = np.asarray(fields[key], dtype=float).ravel()
    if v.size != 1:
        raise FileFormatError(f"{path}: field {key!r} must be a scalar")
    return float(v[0])


def _model(fields: dict, prefix: str, Ts: float, path) -> StateSpaceModel:
    names = [prefix + k for k in "ABCD"]
    missing = [n for n in names if n not in fields]
    if missing:
        raise FileFormatError(f"{path}: missing field(s) {', '.join(missing)}")
    try:
        return StateSpaceModel(*(np.asarray(fields[n], dtype=float) for n in names), Ts=Ts)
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

        if "Ts" not in fields:
            raise FileFormatError(f"{path}: missing field Ts (sampling time in seconds; "
                                  "mimoilc needs discrete time)")
        Ts = _scalar(fields, "Ts", path)
        loop = closed_loop(_model(fields, "P_", Ts, path), _model(fields, "C_", Ts, path))
        return loop.SP, loop.S
    return load_plant(path), None


def load_plant(path) -> StateSpaceModel:
    """The system a learning filter is designed for, from a PLANT file (see module docstring).

    Raises
    ------
    FileFormatError
        Missing fields, unreadable file.
    ContinuousTimeError, SamplingTimeError, ShapeError, NonFiniteError, UnstableSystemError
        Invalid content (``Ts <= 0``, inconsistent shapes, NaN/inf, unstable closed loop).
    """
    fields = load_fields(path)
    if "Ts" not in fields:
        raise FileFormatError(
            f"{path}: missing field Ts (sampling time in seconds; mimoilc needs discrete time)"
        )
    Ts = _scalar(fields, "Ts", path)
    if not np.isfinite(Ts):
        from mimoilc.errors import NonFiniteError

        raise NonFiniteError(f"{path}: Ts is NaN or inf")
    if "P_A" in fields or "C_A" in fields:
        from mimoilc.core.closedloop import closed_loop

        return closed_loop(_model(fields, "P_", Ts, path), _model(fields, "C_", Ts, path)).SP
    return _model(fields, "", Ts, path)


def is_frf_file(fields: dict) -> bool:
    """True if the fields describe an FRF (a grid and data) rather than a state-space model."""
    return ("w" in fields or "freq_hz" in fields) and ("data" in fields or "data_re" in fields)


def load_frf(path, fields: dict | None = None):
    """A measured FRF from an FRF file (see module docstring).

    Raises
    ------
    FileFormatError
        Missing grid, data or ``Ts``.
    ShapeError, NonFiniteError, SamplingTimeError
        Invalid content.
    """
    from mimoilc.core.frf import FRF

    fields = load_fields(path) if fields is None else fields
    if "Ts" not in fields:
        raise FileFormatError(f"{path}: missing field Ts (sampling time in seconds)")
    Ts = _scalar(fields, "Ts", path)
    if "data" in fields:
        data = np.asarray(fields["data"])
    elif "data_re" in fields and "data_im" in fields:
        data = np.asarray(fields["data_re"], dtype=float) + 1j * np.asarray(fields["data_im"],
                                                                             dtype=float)
    else:
        raise FileFormatError(f"{path}: missing field data (or data_re and data_im)")
    try:
        if "w" in fields:
            return FRF(np.asarray(fields["w"], dtype=float).ravel(), data, Ts)
        if "freq_hz" in fields:
            return FRF.from_hz(np.asarray(fields["freq_hz"], dtype=float).ravel(), data, Ts)
    except MimoIlcError as exc:
        raise type(exc)(f"{path}: {exc}") from None
    raise FileFormatError(f"{path}: missing frequency grid (w in rad/sample or freq_hz)")


def load_filter(path) -> PreviewFilter:
    """A learning filter saved by :func:`save_filter` (or MATLAB with the same fields)."""
    fields = load_fields(path)
    for k in ("Ts", "preview"):
        if k not in fields:
            raise FileFormatError(f"{path}: missing field {k}")
    Ts = _scalar(fields, "Ts", path)
    preview = _scalar(fields, "preview", path)
    if preview != int(preview) or preview < 0:
        raise FileFormatError(f"{path}: preview must be an integer >= 0")
    return PreviewFilter(_model(fields, "", Ts, path), int(preview))


def save_filter(path, L: PreviewFilter) -> Path:
    """Write ``L`` as ``A, B, C, D, Ts, preview`` (``.npz`` or ``.mat`` by suffix)."""
    path = Path(path)
    data = L.to_npz_dict()
    if path.suffix.lower() == ".mat":
        import scipy.io

        scipy.io.savemat(path, {k: np.asarray(v, dtype=float) for k, v in data.items()})
    else:
        if path.suffix.lower() != ".npz":
            raise FileFormatError(f"{path}: filter files must end in .npz or .mat")
        np.savez(path, **data)
    return path


def prepare_output_dir(path, progress=None) -> Path:
    """Create ``path`` (and parents) for a study's outputs and say what happens to old files.

    An existing non-empty folder is used as it is: files with the names the study writes are
    replaced and the caller is told so through ``progress``; nothing else is deleted.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise FileFormatError(f"{path}: exists and is not a folder")
    if path.is_dir() and any(path.iterdir()) and progress is not None:
        progress(f"note: {path} already exists; files of the same name in it will be replaced")
    path.mkdir(parents=True, exist_ok=True)
    return path
