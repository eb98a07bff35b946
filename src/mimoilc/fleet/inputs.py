"""The inputs of a sweep: the files named on the command line, and the reference signal.

:func:`expand_inputs` turns files, directories and glob patterns into the list of input files
(a directory contributes its ``.npz``, ``.mat`` and ``.json`` files); :func:`read_reference`
reads the reference of simulated trials once, so that an unreadable one is refused before the
sweep instead of in every row.
"""

from __future__ import annotations

import glob
import os
from pathlib import Path

import numpy as np

from mimoilc import _validate
from mimoilc.errors import FileFormatError, OptionError

__all__ = ["expand_inputs", "read_reference"]

_SUFFIXES = (".npz", ".mat", ".json")


def expand_inputs(inputs: list[str]) -> list[str]:
    """Files named by ``inputs`` (files, directories, glob patterns), in order, without repeats.

    A directory contributes its ``.npz``, ``.mat`` and ``.json`` files sorted by name; a pattern
    its matches sorted by name; a plain name is kept even if it does not exist (its row then
    says so).

    Parameters
    ----------
    inputs : list of str
        File names, directories and glob patterns, as given on the command line.

    Returns
    -------
    list of str
        The files, in the order given, each once.

    Examples
    --------
    >>> expand_inputs(["a.npz", "a.npz", "b.npz"])
    ['a.npz', 'b.npz']
    """
    out: list[str] = []
    for item in inputs:
        if os.path.isdir(item):
            found = sorted(str(p) for p in Path(item).iterdir()
                           if p.is_file() and p.suffix.lower() in _SUFFIXES)
        elif glob.has_magic(item):
            found = sorted(glob.glob(item))
        else:
            found = [item]
        out.extend(f for f in found if f not in out)
    return out


def read_reference(path: str) -> np.ndarray:
    r"""The reference file of a sweep (``.npy``, or CSV with one column per output), finite.

    Parameters
    ----------
    path : str
        ``.npy`` or CSV (``#`` comments).

    Returns
    -------
    ndarray, shape (N, p) or (N,)

    Raises
    ------
    FileFormatError
        The file cannot be read, or holds text where numbers belong.
    NonFiniteError
        NaN or infinite samples.

    Examples
    --------
    >>> import os, tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "r.csv")
    >>> _ = open(path, "w").write("0.0,1.0\n0.5,x\n")
    >>> read_reference(path)
    Traceback (most recent call last):
    ...
    mimoilc.errors.FileFormatError: reference .../r.csv: not numbers (could not convert string 'x'...
    """
    try:
        if path.lower().endswith(".npy"):
            r = np.load(path, allow_pickle=False)
        else:
            r = np.loadtxt(path, delimiter=",", ndmin=2, comments="#")
    except FileNotFoundError:
        raise FileFormatError(f"reference {path}: no such file") from None
    except (ValueError, OSError, EOFError) as exc:
        raise FileFormatError(f"reference {path}: not numbers ({exc})") from None
    if not np.issubdtype(np.asarray(r).dtype, np.number):
        raise FileFormatError(f"reference {path}: not numbers (dtype {np.asarray(r).dtype})")
    return _validate.finite_array(r, f"reference {path}")


def _load_reference(path: str, n_outputs: int) -> np.ndarray:
    r = read_reference(path)
    if r.ndim == 1:
        r = r[:, None]
    if r.ndim != 2 or r.shape[1] != n_outputs:
        raise OptionError(f"reference {path} must be (N, {n_outputs}), got {r.shape}")
    return r
