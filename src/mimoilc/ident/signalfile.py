"""Signal files as CSV: one column per channel, a header line of channel names.

These are the feedforward and error files a campaign exchanges with a machine
(``mimoilc frf excite`` writes the excitation this way). Samples are rows, in order;
the shape convention is ``(n_samples, channels)``. Every writer is atomic (temporary
file renamed onto the target).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mimoilc._files import atomic_path
from mimoilc.errors import FileFormatError, NonFiniteError

__all__ = ["read_signals_csv", "write_signals_csv"]


def read_signals_csv(path, name: str = "signal") -> np.ndarray:
    """Time signals from a CSV file: one row per sample, one column per channel.

    ``#`` comment lines and one header line (column names) are skipped.

    Parameters
    ----------
    path : path-like
    name : str
        What the signals are (for messages).

    Returns
    -------
    ndarray, shape (n_samples, n_channels)

    Raises
    ------
    FileFormatError
        Missing file, ragged rows, text in the numbers.
    NonFiniteError
        NaN or inf.

    Examples
    --------
    >>> import os, tempfile
    >>> p = os.path.join(tempfile.mkdtemp(), "u.csv")
    >>> _ = open(p, "w").write("# logged at 1 kHz\\nu1, u2\\n0.0, 1.0\\n0.5, 1.5\\n")
    >>> read_signals_csv(p, "feedforward")
    array([[0. , 1. ],
           [0.5, 1.5]])
    """
    path = Path(path)
    if not path.is_file():
        raise FileFormatError(f"{path}: no such file")
    rows = []
    width = None
    header_seen = False
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise FileFormatError(f"{path}: not a text file (not UTF-8)") from None
    for n, line in enumerate(text.splitlines(), 1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        cells = [c.strip() for c in s.split(",")]
        try:
            vals = [float(c) for c in cells]
        except ValueError:
            if not header_seen and not rows:
                header_seen = True
                continue
            raise FileFormatError(f"{path}:{n}: not a number in {s!r}") from None
        if width is None:
            width = len(vals)
        elif len(vals) != width:
            raise FileFormatError(f"{path}:{n}: {len(vals)} values, earlier rows have {width}")
        rows.append(vals)
    if not rows:
        raise FileFormatError(f"{path}: no {name} samples")
    a = np.asarray(rows, dtype=float)
    if not np.all(np.isfinite(a)):
        raise NonFiniteError(f"{path}: NaN or inf in the {name}")
    return a


def write_signals_csv(path, x: np.ndarray, names) -> Path:
    """Write signals ``(n_samples, n_channels)`` with a header line, atomically.

    Parameters
    ----------
    path : path-like
    x : ndarray, shape (n_samples, n_channels)
    names : sequence of str
        Column names.

    Returns
    -------
    Path
        ``path``.

    Examples
    --------
    >>> import os, tempfile
    >>> import numpy as np
    >>> p = os.path.join(tempfile.mkdtemp(), "f.csv")
    >>> out = write_signals_csv(p, np.array([[0.0, 1.0], [0.5, 1.5]]), ["f1", "f2"])
    >>> open(out).read().splitlines()
    ['f1, f2', '0.0, 1.0', '0.5, 1.5']
    >>> read_signals_csv(out).shape
    (2, 2)
    """
    path = Path(path)
    x = np.atleast_2d(np.asarray(x, dtype=float))
    lines = [", ".join(names)] + [", ".join(repr(float(v)) for v in row) for row in x]
    with atomic_path(path) as tmp:
        tmp.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path
