"""FRF files (measured frequency response): ``.npz``, ``.mat``, ``.json`` or ``.csv``.

An FRF file holds ``Ts``, a grid ``w`` [rad/sample] or ``freq_hz`` [Hz], and the data either as
complex ``data`` shaped ``(n_freq, p, q)`` or as ``data_re`` and ``data_im`` (for ``.json`` and
for tools that do not store complex arrays); optionally ``data_std`` (same shape, the standard
deviation of each entry). MATLAB ``frd`` parts (``ResponseData``, ``Frequency``) are read too.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mimoilc.core.frf import FRF
from mimoilc.errors import FileFormatError, MimoIlcError
from mimoilc.io.fields import _real_array, _sampling_time, load_fields, warn_unknown_fields

__all__ = ["read_frf", "load_frf", "is_frf_file", "FRF_FIELDS"]

#: Fields an FRF file may hold.
FRF_FIELDS = frozenset(["Ts", "w", "freq_hz", "data", "data_re", "data_im", "data_std",
                        "dropped_w", "dropped_reason"])


def is_frf_file(fields: dict) -> bool:
    """True if the fields describe an FRF (a grid and data) rather than a state-space model.

    Parameters
    ----------
    fields : dict
        The fields read from a file (:func:`load_fields`).

    Examples
    --------
    >>> import numpy as np
    >>> is_frf_file({"w": np.ones(3), "data": np.ones((3, 1, 1)), "Ts": 1.0})
    True
    >>> is_frf_file({"A": np.eye(1), "B": np.ones((1, 1)), "Ts": 1.0})
    False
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

    Examples
    --------
    >>> import os, tempfile
    >>> import numpy as np
    >>> path = os.path.join(tempfile.mkdtemp(), "frf.npz")
    >>> w = np.array([0.1, 0.2, 0.4])
    >>> np.savez(path, Ts=0.001, w=w, data=(1 / (1 + 1j * w)).reshape(3, 1, 1))
    >>> frf = load_frf(path)
    >>> frf.data.shape, bool(np.allclose(frf.data[:, 0, 0], 1 / (1 + 1j * w)))
    ((3, 1, 1), True)
    >>> from mimoilc.errors import FileFormatError, MimoIlcError
    >>> np.savez(path, Ts=0.001, w=w)
    >>> try:
    ...     load_frf(path)
    ... except FileFormatError as exc:
    ...     print(issubclass(FileFormatError, MimoIlcError), str(exc).endswith("data_im)"))
    True True
    """
    from mimoilc.ident.frffile import normalise_frf_fields  # ident: imported on read only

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

    Examples
    --------
    >>> import os, tempfile
    >>> import numpy as np
    >>> path = os.path.join(tempfile.mkdtemp(), "frf.npz")
    >>> np.savez(path, Ts=0.001, freq_hz=[10.0, 100.0], data=np.full((2, 1, 1), 2.0 + 0j))
    >>> frf = read_frf(path)
    >>> frf.w.round(6).tolist(), frf.data[:, 0, 0].real.tolist()
    ([0.062832, 0.628319], [2.0, 2.0])
    """
    from mimoilc.ident.frffile import frf_from_fields, read_frf_csv  # ident: imported on read only

    if Path(path).suffix.lower() == ".csv":
        return read_frf_csv(path, Ts)
    return frf_from_fields(load_fields(path), Ts, path)
