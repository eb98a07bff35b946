"""FRF files in the formats engineers have: CSV, MATLAB ``.mat``, ``.npz``.

CSV
    An optional comment line ``# Ts = 0.001`` (seconds; else ``Ts`` is an argument), then a
    header line and one row per frequency::

        # Ts = 0.001
        freq_hz, re_11, im_11, re_12, im_12, re_21, im_21, re_22, im_22, std_11, ...

    ``re_ij``/``im_ij`` is entry ``(i, j)``: output ``i``, input ``j`` (1-based, output index
    first); for more than 9 channels write ``re_i_j``. The optional ``std_ij`` columns are the
    standard deviation of the complex error of the entry (``FRF.data_std``). Columns may come in
    any order; every entry of the ``p x q`` matrix needs its ``re`` and ``im``.
MAT / NPZ
    Fields ``Ts``, ``w`` [rad/sample] or ``freq_hz`` [Hz], complex ``data`` shaped
    ``(n_freq, p, q)`` (or ``data_re``, ``data_im``), optional ``data_std``, ``dropped_w``,
    ``dropped_reason``. From MATLAB, an ``frd`` object's parts work too:
    ``R = G.ResponseData; f = G.Frequency; Ts = G.Ts; save('g.mat', 'R', 'f', 'Ts')`` with
    ``ResponseData``/``R`` shaped ``(p, q, n_freq)`` and ``Frequency``/``f`` in rad/s (MATLAB's
    default unit; a field ``FrequencyUnit = 'Hz'`` says Hz).

Every writer is atomic (temporary file renamed onto the target).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from mimoilc._files import atomic_path
from mimoilc.core.frf import FRF
from mimoilc.core.systems import check_same_ts
from mimoilc.errors import FileFormatError, MimoIlcError, NonFiniteError, ShapeError

__all__ = ["frf_from_fields", "read_frf_csv", "write_frf_csv", "csv_fields", "normalise_frf_fields", "write_frf",
           "read_signals_csv", "write_signals_csv"]

# the signal files moved to their own module; still importable from here
from mimoilc.ident.signalfile import read_signals_csv, write_signals_csv  # noqa: E402

_TS_RE = re.compile(r"^#\s*Ts\s*[=:]\s*([^\s#]+)", re.IGNORECASE)
_COL_RE = re.compile(r"^(re|im|std)_(\d+)_?(\d+)?$")


def _entry_index(kind_ij: re.Match, name: str, path) -> tuple[int, int]:
    a, b = kind_ij.group(2), kind_ij.group(3)
    if b is None:
        if len(a) != 2:
            raise FileFormatError(f"{path}: column {name!r}: write re_i_j for indices above 9")
        a, b = a[0], a[1]
    i, j = int(a), int(b)
    if i < 1 or j < 1:
        raise FileFormatError(f"{path}: column {name!r}: indices start at 1")
    return i - 1, j - 1


def csv_fields(path) -> dict:
    """The fields of a CSV FRF file: ``freq_hz``, ``data``, optional ``data_std`` and ``Ts``.

    Parameters
    ----------
    path : path-like

    Returns
    -------
    dict
        ``freq_hz`` (n_freq,) [Hz], complex ``data`` (n_freq, p, q), ``data_std`` when the
        file has ``std_ij`` columns, ``Ts`` [s] when it has a ``# Ts`` line.

    Raises
    ------
    FileFormatError
        No header, unknown or missing columns, unparsable numbers, ragged rows.
    NonFiniteError
        NaN or inf in the numbers.

    Examples
    --------
    >>> import os, tempfile
    >>> p = os.path.join(tempfile.mkdtemp(), "g.csv")
    >>> _ = open(p, "w").write("# Ts = 0.001\\nfreq_hz, re_11, im_11\\n10, 1, 0\\n20, 0.5, -0.5\\n")
    >>> f = csv_fields(p)
    >>> sorted(f), f["data"].shape, float(f["Ts"])
    (['Ts', 'data', 'freq_hz'], (2, 1, 1), 0.001)
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise FileFormatError(f"{path}: not a text file (not UTF-8)") from None
    Ts = None
    header = None
    rows = []
    for n, line in enumerate(text.splitlines(), 1):
        s = line.strip()
        if not s:
            continue
        if s.startswith("#"):
            m = _TS_RE.match(s)
            if m:
                try:
                    Ts = float(m.group(1))
                except ValueError:
                    raise FileFormatError(f"{path}:{n}: cannot read Ts from {s!r}") from None
            continue
        cells = [c.strip() for c in s.split(",")]
        if header is None:
            header = [c.lower() for c in cells]
            continue
        if len(cells) != len(header):
            raise FileFormatError(f"{path}:{n}: {len(cells)} values, the header has "
                                  f"{len(header)} columns")
        try:
            rows.append([float(c) for c in cells])
        except ValueError:
            raise FileFormatError(f"{path}:{n}: not a number in {s!r}") from None
    if header is None or "freq_hz" not in header:
        raise FileFormatError(f"{path}: no header line with a freq_hz column (expected "
                              "freq_hz, re_11, im_11, ...)")
    if not rows:
        raise FileFormatError(f"{path}: no data rows")
    a = np.asarray(rows, dtype=float)
    if not np.all(np.isfinite(a)):
        raise NonFiniteError(f"{path}: NaN or inf in the data")
    cols: dict[str, dict[tuple[int, int], int]] = {"re": {}, "im": {}, "std": {}}
    for c, name in enumerate(header):
        if name == "freq_hz":
            continue
        m = _COL_RE.match(name)
        if not m:
            raise FileFormatError(f"{path}: unknown column {name!r} (expected freq_hz, re_ij, "
                                  "im_ij, std_ij)")
        ij = _entry_index(m, name, path)
        if ij in cols[m.group(1)]:
            raise FileFormatError(f"{path}: column {name!r} appears twice")
        cols[m.group(1)][ij] = c
    if not cols["re"]:
        raise FileFormatError(f"{path}: no re_ij columns")
    p = 1 + max(i for i, _ in cols["re"])
    q = 1 + max(j for _, j in cols["re"])
    need = {(i, j) for i in range(p) for j in range(q)}
    for kind in ("re", "im"):
        missing = sorted(need - set(cols[kind]))
        if missing or set(cols[kind]) - need:
            raise FileFormatError(f"{path}: {kind} columns do not form a {p} x {q} matrix "
                                  f"(missing {', '.join(f'{kind}_{i + 1}{j + 1}' for i, j in missing) or 'none'})")
    if cols["std"] and set(cols["std"]) != need:
        raise FileFormatError(f"{path}: give std_ij for every entry or for none")
    nf = a.shape[0]
    data = np.empty((nf, p, q), dtype=complex)
    for (i, j), c in cols["re"].items():
        data[:, i, j] = a[:, c] + 1j * a[:, cols["im"][(i, j)]]
    out = {"freq_hz": a[:, header.index("freq_hz")], "data": data}
    if cols["std"]:
        sd = np.empty((nf, p, q))
        for (i, j), c in cols["std"].items():
            sd[:, i, j] = a[:, c]
        out["data_std"] = sd
    if Ts is not None:
        out["Ts"] = np.asarray(Ts)
    return out


def _check_grid(f: np.ndarray, Ts: float, path) -> None:
    d = np.diff(f)
    if np.any(d == 0):
        k = int(np.flatnonzero(d == 0)[0])
        raise ShapeError(f"{path}: duplicate frequency {f[k]:g} Hz (rows {k + 1} and {k + 2})")
    if np.any(d < 0):
        k = int(np.flatnonzero(d < 0)[0])
        raise ShapeError(f"{path}: frequencies must increase; {f[k + 1]:g} Hz follows "
                         f"{f[k]:g} Hz")
    if np.any(f < 0):
        raise ShapeError(f"{path}: negative frequency {f.min():g} Hz")
    nyq = 1.0 / (2 * Ts)
    if f.max() > nyq * (1 + 1e-12):
        raise ShapeError(f"{path}: frequency {f.max():g} Hz is above the Nyquist frequency "
                         f"{nyq:g} Hz of Ts = {Ts:g} s")


def normalise_frf_fields(fields: dict, path="FRF") -> dict:
    """Map MATLAB ``frd`` parts (``ResponseData``/``R``, ``Frequency``/``f``) to FRF fields.

    Parameters
    ----------
    fields : dict
        Fields of a file (:func:`mimoilc.io.load_fields`).
    path : str
        For messages.

    Returns
    -------
    dict
        A copy of ``fields`` with ``data`` (n_freq, p, q) and ``freq_hz`` [Hz] in place of the
        ``frd`` parts (unchanged when there are none, or when ``data`` is already there).

    Examples
    --------
    A 1x1 ``frd`` saved from MATLAB (``ResponseData`` is ``(p, q, n_freq)``, ``Frequency`` in
    rad/s):

    >>> import numpy as np
    >>> parts = {"ResponseData": np.ones((1, 1, 2)), "Frequency": 2 * np.pi * np.array([10.0, 20.0]),
    ...          "Ts": 1e-3}
    >>> out = normalise_frf_fields(parts)
    >>> out["data"].shape, out["freq_hz"].tolist()
    ((2, 1, 1), [10.0, 20.0])
    """
    out = dict(fields)
    resp = next((k for k in ("ResponseData", "R") if k in fields), None)
    freq = next((k for k in ("Frequency", "f") if k in fields), None)
    if resp is None or freq is None or "data" in fields:
        return out
    r = np.asarray(fields[resp])
    if r.ndim == 2:
        r = r[None, :, :] if r.shape[0] == 1 else r[:, :, None]
    if r.ndim != 3:
        raise FileFormatError(f"{path}: {resp} must be shaped (p, q, n_freq)")
    f = np.asarray(fields[freq], dtype=float).ravel()
    unit = fields.get("FrequencyUnit")
    unit = "rad/s" if unit is None else str(np.asarray(unit).ravel()[0]).strip().lower()
    out.pop(resp)
    out.pop(freq)
    out.pop("FrequencyUnit", None)
    out["data"] = np.moveaxis(r, -1, 0)
    out["freq_hz"] = f if unit == "hz" else f / (2 * np.pi)
    return out


def read_frf_csv(path, Ts: float | None = None) -> FRF:
    """An FRF from a CSV file (see the module notes).

    Parameters
    ----------
    path : path-like
    Ts : float, optional
        Sampling time [s] when the file has no ``# Ts = ...`` line (must agree with it
        otherwise).

    Raises
    ------
    FileFormatError
        Bad layout, no ``Ts``.
    ShapeError
        Frequencies not increasing, duplicated, negative or above Nyquist.
    NonFiniteError
        NaN or inf.

    Examples
    --------
    >>> import tempfile, os, numpy as np
    >>> p = os.path.join(tempfile.mkdtemp(), "g.csv")
    >>> _ = open(p, "w").write("# Ts = 0.001\\nfreq_hz, re_11, im_11\\n10, 1, 0\\n20, 0.5, -0.5\\n")
    >>> read_frf_csv(p).data[:, 0, 0]
    array([1. +0.j , 0.5-0.5j])
    """
    return frf_from_fields(csv_fields(path), Ts, path)


def frf_from_fields(fields: dict, Ts, path) -> FRF:
    """An FRF from the fields of an FRF file (``Ts`` where the fields have none).

    Parameters
    ----------
    fields : dict
        Fields of an FRF file (module notes): ``data`` (or ``data_re``, ``data_im``), ``w``
        [rad/sample] or ``freq_hz`` [Hz], optional ``Ts``, ``data_std``; MATLAB ``frd`` parts
        are mapped first (:func:`normalise_frf_fields`).
    Ts : float or None
        Sampling time [s] when the fields have none (must agree with ``fields["Ts"]``
        otherwise).
    path : str or path-like
        For messages.

    Returns
    -------
    FRF

    Raises
    ------
    FileFormatError
        Missing data, grid or sampling time.
    SamplingTimeError
        ``Ts`` disagrees with the file's.
    ShapeError, NonFiniteError
        Bad grid or values.

    Examples
    --------
    >>> import numpy as np
    >>> frf = frf_from_fields({"freq_hz": [10.0, 20.0], "data": np.ones((2, 1, 1))}, 1e-3, "g")
    >>> frf.freq_hz.round(6).tolist(), frf.Ts
    ([10.0, 20.0], 0.001)
    """
    fields = normalise_frf_fields(fields, path)
    if "Ts" in fields:
        ts = float(np.asarray(fields["Ts"], dtype=float).ravel()[0])
        if Ts is not None:
            check_same_ts(ts, Ts)
    elif Ts is None:
        raise FileFormatError(f"{path}: no sampling time: add a line '# Ts = <seconds>' or "
                              "give Ts (--Ts)")
    else:
        ts = float(Ts)
    if not np.isfinite(ts) or ts <= 0:
        raise FileFormatError(f"{path}: Ts must be a positive number of seconds, got {ts!r}")
    if "data" in fields:
        data = np.asarray(fields["data"])
    elif "data_re" in fields and "data_im" in fields:
        data = np.asarray(fields["data_re"], dtype=float) + 1j * np.asarray(fields["data_im"],
                                                                             dtype=float)
    else:
        raise FileFormatError(f"{path}: missing field data (or data_re and data_im)")
    if "w" in fields:
        w = np.asarray(fields["w"], dtype=float).ravel()
        f = w / (2 * np.pi * ts)
    elif "freq_hz" in fields:
        f = np.asarray(fields["freq_hz"], dtype=float).ravel()
        w = 2 * np.pi * ts * f
    else:
        raise FileFormatError(f"{path}: missing frequency grid (w in rad/sample or freq_hz)")
    if not np.all(np.isfinite(f)):
        raise NonFiniteError(f"{path}: NaN or inf in the frequencies")
    _check_grid(f, ts, path)
    sd = fields.get("data_std")
    try:
        return FRF(np.minimum(w, np.pi), data, ts, None if sd is None else np.asarray(sd))
    except MimoIlcError as exc:
        raise type(exc)(f"{path}: {exc}") from None


def _csv_text(frf: FRF, *, with_std: bool = True) -> str:
    n, p, q = frf.data.shape
    sep = "_" if max(p, q) > 9 else ""
    names = ["freq_hz"]
    cols = [frf.freq_hz]
    for i in range(p):
        for j in range(q):
            names += [f"re_{i + 1}{sep}{j + 1}", f"im_{i + 1}{sep}{j + 1}"]
            cols += [frf.data[:, i, j].real, frf.data[:, i, j].imag]
    if with_std and frf.data_std is not None:
        for i in range(p):
            for j in range(q):
                names.append(f"std_{i + 1}{sep}{j + 1}")
                cols.append(frf.data_std[:, i, j])
    a = np.column_stack(cols)
    lines = [f"# Ts = {frf.Ts!r}", ", ".join(names)]
    lines += [", ".join(repr(float(x)) for x in row) for row in a]
    return "\n".join(lines) + "\n"


def write_frf_csv(path, frf: FRF) -> Path:
    """Write ``frf`` as CSV (full precision, ``# Ts`` line, ``std_ij`` when known), atomically.

    Parameters
    ----------
    path : path-like
    frf : FRF

    Returns
    -------
    Path
        ``path``.

    Examples
    --------
    >>> import os, tempfile
    >>> import numpy as np
    >>> from mimoilc import FRF
    >>> frf = FRF(np.array([0.1, 0.2]), np.ones((2, 1, 1), complex), 1e-3)
    >>> folder = tempfile.mkdtemp()
    >>> out = write_frf_csv(os.path.join(folder, "g.csv"), frf)
    >>> open(out).read().splitlines()[:2]
    ['# Ts = 0.001', 'freq_hz, re_11, im_11']
    >>> bool(np.allclose(read_frf_csv(out).data, frf.data))
    True
    """
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_text(_csv_text(frf), encoding="utf-8")
    return path


def write_frf(path, frf: FRF, *, dropped_w=None, dropped_reason=None) -> Path:
    """Write ``frf`` to ``.csv``, ``.npz`` or ``.mat`` (by suffix), atomically.

    ``.npz``/``.mat`` hold ``Ts, w, data`` and, when given/known, ``data_std``, ``dropped_w``,
    ``dropped_reason``; ``.mat`` also ``freq_hz`` for MATLAB users.

    Parameters
    ----------
    path : path-like
        Ends in ``.csv``, ``.npz`` or ``.mat``.
    frf : FRF
    dropped_w : array_like, optional
        Lines not estimated [rad/sample].
    dropped_reason : sequence of str, optional
        Why, per dropped line.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    FileFormatError
        Another suffix.

    Examples
    --------
    >>> import os, tempfile
    >>> import numpy as np
    >>> from mimoilc import FRF
    >>> frf = FRF(np.array([0.1, 0.2]), np.ones((2, 1, 1), complex), 1e-3)
    >>> folder = tempfile.mkdtemp()
    >>> from mimoilc import read_frf
    >>> out = write_frf(os.path.join(folder, "g.npz"), frf)
    >>> back = read_frf(out)
    >>> bool(np.allclose(back.w, frf.w)), bool(np.allclose(back.data, frf.data))
    (True, True)
    """
    path = Path(path)
    suf = path.suffix.lower()
    if suf == ".csv":
        return write_frf_csv(path, frf)
    if suf not in (".npz", ".mat"):
        raise FileFormatError(f"{path}: FRF files must end in .csv, .npz or .mat")
    fields = {"Ts": np.asarray(frf.Ts), "w": frf.w, "data": frf.data}
    if frf.data_std is not None:
        fields["data_std"] = frf.data_std
    if dropped_w is not None:
        fields["dropped_w"] = np.asarray(dropped_w, dtype=float)
        fields["dropped_reason"] = np.asarray(list(dropped_reason or []), dtype=str)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            if suf == ".mat":
                import scipy.io

                fields["freq_hz"] = frf.freq_hz
                if fields.get("dropped_reason") is not None and fields["dropped_reason"].size == 0:
                    fields["dropped_reason"] = np.zeros((0,))
                scipy.io.savemat(fh, fields)
            else:
                np.savez(fh, **fields)
    return path
