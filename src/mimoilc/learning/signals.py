"""Trial signals in the formats engineers have: ``.csv``, ``.npy``, ``.npz``, MATLAB ``.mat``.

A signal is ``N`` samples of ``n`` channels, shape ``(N, n)`` (one column per channel).

``.csv``
    ``N`` rows, one column per channel, separated by commas (or semicolons, tabs or spaces); an
    optional first line of channel names, each optionally with its unit in brackets
    (``x [m], y [m]``); lines starting with ``#`` are comments. Written with 17 significant
    digits, which read back to the same float64 bit for bit.
``.npy``
    The array itself (a 1-D array is one channel).
``.npz`` and ``.mat`` (MATLAB ``save``)
    The variable ``e`` (an error) or ``f`` (a feedforward), or else the only numeric variable;
    optional ``names`` and ``units`` (string arrays / cell arrays of strings).

When a file carries channel names or units and the law has them too, they must agree.
Writes are atomic (:func:`mimoilc._files.atomic_path`).
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from mimoilc._files import atomic_path
from mimoilc.errors import FileFormatError, NonFiniteError, ShapeError

__all__ = ["read_signal", "write_signal", "SIGNAL_SUFFIXES"]

#: File types :func:`read_signal` and :func:`write_signal` handle.
SIGNAL_SUFFIXES = (".csv", ".npy", ".npz", ".mat")

_UNIT = re.compile(r"^\s*(.*?)\s*\[(.*)\]\s*$")


def _number(tok: str) -> float | None:
    try:
        return float(tok)
    except ValueError:
        return None


def _split(line: str, sep: str | None) -> list[str]:
    return [t.strip() for t in (line.split(sep) if sep else line.split())]


def _read_csv(path: Path) -> tuple[np.ndarray, list[str], list[str]]:
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise FileFormatError(f"{path}: cannot read ({type(exc).__name__}: {exc})") from None
    lines = [(i + 1, ln) for i, ln in enumerate(text.splitlines())
             if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise FileFormatError(f"{path}: no data")
    first = lines[0][1]
    sep = next((s for s in (",", ";", "\t") if s in first), None)
    names: list[str] = []
    units: list[str] = []
    toks = _split(first, sep)
    if all(_number(t) is None for t in toks):  # a header line of channel names
        for t in toks:
            m = _UNIT.match(t)
            names.append(m.group(1) if m else t)
            units.append(m.group(2).strip() if m else "")
        lines = lines[1:]
        if not any(units):
            units = []
    if not lines:
        raise FileFormatError(f"{path}: a header line but no data rows")
    rows = []
    width = None
    for lineno, ln in lines:
        toks = _split(ln, sep)
        if width is None:
            width = len(toks)
        if len(toks) != width:
            raise FileFormatError(f"{path}: line {lineno} has {len(toks)} columns, the first "
                                  f"data line {width}")
        vals = []
        for col, t in enumerate(toks, 1):
            v = _number(t)
            if v is None:
                raise FileFormatError(f"{path}: line {lineno}, column {col}: {t!r} is not a "
                                      "number")
            vals.append(v)
        rows.append(vals)
    return np.array(rows, dtype=float), names, units


def _strings(v) -> list[str]:
    a = np.asarray(v)
    if a.dtype.kind == "O":
        return [str(np.asarray(x).ravel()[0]) if np.asarray(x).size else "" for x in a.ravel()]
    return [str(x).strip() for x in a.ravel()]


def _read_fields(path: Path, kind: str) -> tuple[np.ndarray, list[str], list[str]]:
    suffix = path.suffix.lower()
    try:
        if suffix == ".npy":
            return np.load(path, allow_pickle=False), [], []
        if suffix == ".npz":
            with np.load(path, allow_pickle=False) as z:
                fields = {k: np.asarray(z[k]) for k in z.files}
        else:
            import scipy.io

            fields = {k: v for k, v in scipy.io.loadmat(path).items() if not k.startswith("__")}
    except Exception as exc:
        raise FileFormatError(f"{path}: cannot read ({type(exc).__name__}: {exc})") from None
    names = _strings(fields.pop("names")) if "names" in fields else []
    units = _strings(fields.pop("units")) if "units" in fields else []
    if kind in fields:
        data = fields[kind]
    elif len(fields) == 1:
        data = next(iter(fields.values()))
    else:
        raise FileFormatError(f"{path}: no variable {kind!r} and more than one variable "
                              f"({', '.join(sorted(fields)) or 'none'}): name the signal {kind!r}")
    return data, names, units


def read_signal(path: str | os.PathLike, n_samples: int, n_channels: int, *, kind: str = "e",
                names=(), units=()) -> np.ndarray:
    """Read a trial signal of ``n_samples`` x ``n_channels`` from ``path`` (format by suffix).

    Parameters
    ----------
    path : path-like
        ``.csv``, ``.npy``, ``.npz`` or ``.mat`` (see the module docstring).
    n_samples, n_channels : int
        Expected shape ``(N, n)``.
    kind : {"e", "f"}
        The variable name looked for in ``.npz`` / ``.mat`` files.
    names, units : sequence of str, optional
        The law's channel names and units; checked against the file's when both have them.

    Returns
    -------
    ndarray, shape (n_samples, n_channels), float64

    Raises
    ------
    FileFormatError
        Missing or unreadable file, unsupported type, text in a numeric field, names or units
        that differ from the law's.
    ShapeError
        Wrong number of samples or channels.
    NonFiniteError
        NaN or inf (the first one's sample and channel are named).

    Examples
    --------
    >>> import tempfile, os
    >>> p = os.path.join(tempfile.mkdtemp(), "e.csv")
    >>> _ = open(p, "w").write("x [m],y [m]\\n0.5,1\\n-2,3e-3\\n")
    >>> read_signal(p, 2, 2, names=["x", "y"]).tolist()
    [[0.5, 1.0], [-2.0, 0.003]]
    """
    path = Path(path)
    if path.is_dir():
        raise FileFormatError(f"{path}: is a folder; give the signal file itself "
                              f"({', '.join(SIGNAL_SUFFIXES)})")
    if not path.is_file():
        raise FileFormatError(f"{path}: no such file" if not path.exists() else
                              f"{path}: not a regular file")
    suffix = path.suffix.lower()
    if suffix not in SIGNAL_SUFFIXES:
        raise FileFormatError(f"{path}: unsupported signal file type {suffix!r} (use "
                              f"{', '.join(SIGNAL_SUFFIXES)})")
    if suffix == ".csv":
        data, fnames, funits = _read_csv(path)
    else:
        data, fnames, funits = _read_fields(path, kind)
    data = np.asarray(data)
    if data.dtype.kind not in "biuf":
        raise FileFormatError(f"{path}: the signal must be real numbers, got "
                              f"{'complex' if data.dtype.kind == 'c' else 'text'} data")
    data = data.astype(float)
    if data.ndim == 1 and n_channels == 1:
        data = data[:, None]
    if data.ndim != 2 or data.shape != (n_samples, n_channels):
        hint = " (transposed? one row per sample, one column per channel)" \
            if data.shape == (n_channels, n_samples) else ""
        raise ShapeError(f"{path}: expected {n_samples} samples x {n_channels} channel(s), got "
                         f"shape {data.shape}{hint}")
    bad = np.argwhere(~np.isfinite(data))
    if bad.size:
        i, c = bad[0]
        raise NonFiniteError(f"{path}: NaN or inf at sample {i}, channel {c} "
                             f"({len(bad)} non-finite value(s))")
    _check_labels(path, "channel names", fnames, list(names), n_channels)
    _check_labels(path, "units", funits, list(units), n_channels)
    return np.ascontiguousarray(data)


def _check_labels(path: Path, what: str, got: list[str], want: list[str], n: int) -> None:
    if got and len(got) != n:
        raise ShapeError(f"{path}: {len(got)} {what} for {n} channel(s)")
    if got and want and any(g and w and g != w for g, w in zip(got, want)):
        raise FileFormatError(f"{path}: {what} {', '.join(got)} do not match the law's "
                              f"({', '.join(want)})")


def write_signal(path: str | os.PathLike, x: np.ndarray, *, kind: str = "f", names=(),
                 units=()) -> Path:
    """Write signal ``x`` (N, n) to ``path`` atomically (format by suffix).

    Parameters
    ----------
    path : path-like
        ``.csv``, ``.npy``, ``.npz`` or ``.mat``.
    x : ndarray, shape (N, n)
    kind : {"e", "f"}
        The variable name in ``.npz`` / ``.mat`` files.
    names, units : sequence of str, optional
        Channel names and units (a ``.csv`` header ``name [unit]``; ``names``/``units``
        variables in ``.npz``/``.mat``).

    Returns
    -------
    Path

    Raises
    ------
    FileFormatError
        Unsupported suffix.

    Examples
    --------
    >>> import os, tempfile
    >>> import numpy as np
    >>> path = os.path.join(tempfile.mkdtemp(), "f.csv")
    >>> x = np.array([[1.0, 2.0], [3.0, 4.0]])
    >>> _ = write_signal(path, x, names=("x", "y"), units=("N", "N"))
    >>> open(path).readline().strip()
    'x [N],y [N]'
    >>> bool(np.array_equal(read_signal(path, 2, 2), x))
    True
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in SIGNAL_SUFFIXES:
        raise FileFormatError(f"{path}: unsupported signal file type {suffix!r} (use "
                              f"{', '.join(SIGNAL_SUFFIXES)})")
    x = np.asarray(x, dtype=float)
    names, units = [str(n) for n in names], [str(u) for u in units]
    extra = {}
    if names:
        extra["names"] = np.array(names)
    if units:
        extra["units"] = np.array(units)
    with atomic_path(path) as tmp:
        if suffix == ".csv":
            cols = names or [f"{kind}{i + 1}" for i in range(x.shape[1])]
            head = [f"{c} [{u}]" if u else c for c, u in zip(cols, units or [""] * len(cols))]
            with open(tmp, "w", encoding="utf-8") as fh:
                fh.write(",".join(head) + "\n")
                np.savetxt(fh, x, fmt="%.17g", delimiter=",")
        elif suffix == ".npy":
            np.save(tmp, x)
        elif suffix == ".npz":
            np.savez(tmp, **{kind: x}, **extra)
        else:
            import scipy.io

            mat = {kind: x}
            mat.update({k: np.array(v, dtype=object) for k, v in extra.items()})
            scipy.io.savemat(tmp, mat)
    return path
