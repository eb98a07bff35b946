"""Writing files so that nothing is lost: temporary name in the same folder, then rename.

``os.replace`` is atomic on POSIX within one file system, so a reader (or a crash at any moment,
``SIGKILL`` included) sees either the old file or the complete new one, never a mix.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

__all__ = ["atomic_path", "atomic_write_text", "atomic_write_bytes"]

_UMASK = os.umask(0o022)  # read once (os.umask only sets): new files get 0o666 & ~umask
os.umask(_UMASK)


def _final_mode(path: Path) -> int:
    """Permissions for the renamed file: the replaced file's, else ``0o666 & ~umask``.

    ``mkstemp`` creates its file with mode ``0o600``; without this an output would end up
    readable by its owner only, unlike a file written in place.
    """
    try:
        return path.stat().st_mode & 0o7777
    except OSError:
        return 0o666 & ~_UMASK


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success rename it onto ``path``.

    The temporary name keeps ``path``'s suffix (``suffix`` overrides it) so that writers which
    pick a format by extension (``np.savez``, ``scipy.io.savemat``, matplotlib) behave as for
    ``path``. On any exception the temporary file is removed and ``path`` is untouched. The
    renamed file gets the permissions of the file it replaces, or ``0o666`` less the umask for
    a new one (as a file written in place would), not ``mkstemp``'s ``0o600``.

    Parameters
    ----------
    path : str or os.PathLike
        The file to write (its folder must exist).
    suffix : str, optional
        Suffix of the temporary name (default: ``path``'s suffix).

    Yields
    ------
    Path
        The temporary path to write to.

    Examples
    --------
    >>> import numpy as np, tempfile, os
    >>> d = tempfile.mkdtemp()
    >>> with atomic_path(os.path.join(d, "x.npy")) as tmp:
    ...     np.save(tmp, np.zeros(3))
    >>> os.listdir(d)
    ['x.npy']
    """
    path = Path(path)
    suf = path.suffix if suffix is None else suffix
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp" + suf,
                               dir=path.parent if str(path.parent) else ".")
    os.close(fd)
    tmp = Path(tmp)
    try:
        yield tmp
        with contextlib.suppress(OSError):  # e.g. a file system without permissions
            os.chmod(tmp, _final_mode(path))
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (fsync before the rename).

    Parameters
    ----------
    path : str or os.PathLike
        The file to write (its folder must exist); replaced only once ``data`` is on disk.
    data : bytes
        The content.

    Examples
    --------
    >>> import os, tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "blob.bin")
    >>> atomic_write_bytes(path, b"\\x00\\x01")
    >>> open(path, "rb").read()
    b'\\x00\\x01'
    """
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically.

    Parameters
    ----------
    path : str or os.PathLike
        The file to write (its folder must exist).
    text : str
        The content, encoded as UTF-8.

    Examples
    --------
    >>> import os, tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "note.txt")
    >>> atomic_write_text(path, "E3 max 0.4444\\n")
    >>> open(path, encoding="utf-8").read()
    'E3 max 0.4444\\n'
    """
    atomic_write_bytes(path, text.encode("utf-8"))
