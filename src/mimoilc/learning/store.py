"""The campaign store: one SQLite file ``DIR/campaign.sqlite`` (standard library ``sqlite3``).

The tables:

``settings(key, value)``
    The law (the bytes of an ``.npz`` of its :meth:`~mimoilc.learning.LearningLaw.to_fields`),
    the trial length, channel counts, names and units, guard factor, actuator limits and the
    schema version. Values are JSON text, the law a BLOB.
``trials(j, ...)``
    One row per trial ``j``: the feedforward the law proposed (``f_candidate``, after
    clipping), the one handed out (``f``, with its ``source`` and time), the error recorded
    (``e``), its norms, the guard outcome, and the ``discarded`` flag.
``audit(id, at, action, trial, detail)``
    What was handed out when, what was recorded (with a SHA-256 of the error's bytes), what was
    discarded.

Arrays are stored exactly: a small header (magic, number of dimensions, each dimension) and
the float64 little-endian bytes, so a read gives the written array bit for bit.

Concurrency and crashes: the file is in WAL mode (readers never block the writer, nor the writer
the readers), every change is one transaction opened with ``BEGIN IMMEDIATE`` (the write lock is
taken at the start, so two writers never interleave), and ``synchronous=FULL`` makes a
committed transaction survive even a power loss. A process killed at any moment (``SIGKILL``
included) leaves the store as before or after its transaction: SQLite rolls back an unfinished
one when the file is next opened. A second writer waits up to ``timeout`` seconds for the lock
(``busy_timeout``) and is then refused with :class:`~mimoilc.errors.CampaignBusyError`.
"""

from __future__ import annotations

import contextlib
import datetime
import json
import os
import re
import sqlite3
import struct
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from mimoilc.errors import CampaignBusyError, CampaignError, FileFormatError

# encode_array / decode_array are the store's blob format (importable, not part of the API)
__all__ = ["CampaignStore", "STORE_NAME", "SCHEMA_VERSION"]

#: File name of the store inside a campaign folder.
STORE_NAME = "campaign.sqlite"
#: Version of the table layout written by this module.
SCHEMA_VERSION = 1

_MAGIC = b"MIA1"

_SCHEMA = """
CREATE TABLE settings (
    key   TEXT PRIMARY KEY,
    value BLOB NOT NULL
);
CREATE TABLE trials (
    j                 INTEGER PRIMARY KEY,
    f_candidate       BLOB NOT NULL,
    candidate_clipped TEXT NOT NULL,
    f                 BLOB,
    f_clipped         TEXT,
    source            TEXT,
    handed_out_at     TEXT,
    e                 BLOB,
    recorded_at       TEXT,
    error_norm        REAL,
    rms               BLOB,
    peak              BLOB,
    guard             TEXT,
    discarded         INTEGER NOT NULL DEFAULT 0,
    discarded_at      TEXT
);
CREATE TABLE audit (
    id     INTEGER PRIMARY KEY AUTOINCREMENT,
    at     TEXT NOT NULL,
    action TEXT NOT NULL,
    trial  INTEGER,
    detail TEXT NOT NULL
);
"""


def encode_array(a: np.ndarray) -> bytes:
    """``a`` as bytes: magic, ndim, shape (uint64 little-endian), float64 little-endian data."""
    a = np.ascontiguousarray(a, dtype="<f8")
    return (_MAGIC + struct.pack("<Q", a.ndim) + struct.pack(f"<{a.ndim}Q", *a.shape)
            + a.tobytes())


def decode_array(b: bytes) -> np.ndarray:
    """Inverse of :func:`encode_array` (a writable float64 array in native byte order)."""
    b = bytes(b)
    if b[:4] != _MAGIC:
        raise FileFormatError("campaign store: corrupt array (bad header)")
    (ndim,) = struct.unpack_from("<Q", b, 4)
    shape = struct.unpack_from(f"<{ndim}Q", b, 12)
    data = np.frombuffer(b, dtype="<f8", offset=12 + 8 * ndim)
    return data.reshape(shape).astype(float)


def now() -> str:
    """The current UTC time, ISO 8601 with microseconds."""
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="microseconds")


def _alive(pid: int) -> bool:
    """True unless process ``pid`` certainly does not exist (any doubt counts as alive)."""
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (OSError, OverflowError, ValueError):  # no permission (it exists), or no such call
        return True
    return True


def remove_stale_temporaries(file: Path) -> list[Path]:
    """Delete the temporary stores ``.NAME.PID.tmp*`` that a killed ``create`` left behind.

    :meth:`CampaignStore.create` builds the store under ``.campaign.sqlite.PID.tmp`` and links
    it into place; a process killed in between (``SIGKILL``, power cut) leaves that file (and
    its ``-wal``/``-shm``). Only files of processes that no longer run are removed, so a
    ``create`` running at the same time in another process is never disturbed.

    Parameters
    ----------
    file : Path
        The store file (``DIR/campaign.sqlite``).

    Returns
    -------
    list of Path
        The files removed.
    """
    removed = []
    pattern = re.compile(rf"^\.{re.escape(file.name)}\.(\d+)\.tmp(-wal|-shm|-journal)?$")
    try:
        names = os.listdir(file.parent)
    except OSError:
        return removed
    for name in names:
        m = pattern.match(name)
        if m and not _alive(int(m.group(1))):
            with contextlib.suppress(OSError):
                os.unlink(file.parent / name)
                removed.append(file.parent / name)
    return removed


class CampaignStore:
    """A connection to one campaign's SQLite file.

    Parameters
    ----------
    path : path-like
        The campaign folder (holding :data:`STORE_NAME`) or the ``.sqlite`` file itself.
    timeout : float
        Seconds a writer waits for another writer's lock before it is refused.

    Raises
    ------
    CampaignError
        No campaign at ``path``, or a store of another schema version.

    Examples
    --------
    A campaign's store (:attr:`mimoilc.Campaign.store`), or one opened on its folder: the raw
    trial rows behind the campaign's history and status.

    >>> import tempfile
    >>> from mimoilc import Campaign, PreviewFilter, StateSpaceModel
    >>> from mimoilc.learning import LtiLaw
    >>> folder = tempfile.mkdtemp()
    >>> c = Campaign.create(folder, LtiLaw(PreviewFilter(StateSpaceModel.gain(0.5, 1e-3))), 4)
    >>> _ = c.run(lambda f: 1.0 - f, 2)
    >>> store = CampaignStore(folder)
    >>> [(row["j"], row["error_norm"]) for row in store.trials(with_signals=False)]
    [(0, 2.0), (1, 1.0), (2, None)]

    (trial 2's feedforward is handed out, its error not recorded yet.)
    >>> store.settings()["n_samples"]
    4
    >>> store.close()
    """

    def __init__(self, path: str | os.PathLike, timeout: float = 10.0) -> None:
        self.file = self.file_of(path)
        if not self.file.is_file():
            left = remove_stale_temporaries(self.file) if self.file.parent.is_dir() else []
            raise CampaignError(f"{path}: no campaign here (no {STORE_NAME}"
                                + ("; the files of an interrupted campaign init were removed"
                                   if left else "") + "; create one with campaign init)")
        self.timeout = float(timeout)
        self._con = self._connect(self.file, self.timeout)
        try:
            version = self.get("schema_version")
        except sqlite3.DatabaseError as exc:
            self._con.close()
            raise FileFormatError(f"{self.file}: not a campaign store ({exc})") from None
        if version != SCHEMA_VERSION:
            self._con.close()
            raise CampaignError(f"{self.file}: schema version {version}, this mimoilc reads "
                                f"version {SCHEMA_VERSION}")

    # ------------------------------------------------------------------ creation
    @staticmethod
    def file_of(path: str | os.PathLike) -> Path:
        """The store file of a campaign folder (or ``path`` itself if it ends in ``.sqlite``)."""
        path = Path(path)
        return path if path.suffix == ".sqlite" else path / STORE_NAME

    @staticmethod
    def _connect(file: Path, timeout: float) -> sqlite3.Connection:
        con = sqlite3.connect(str(file), timeout=timeout, isolation_level=None)
        con.execute(f"PRAGMA busy_timeout = {int(timeout * 1000)}")
        con.execute("PRAGMA synchronous = FULL")
        return con

    @classmethod
    def create(cls, path: str | os.PathLike, settings: dict[str, Any], law_bytes: bytes,
               first_candidate: np.ndarray, first_clipped: list[int],
               timeout: float = 10.0) -> CampaignStore:
        """Write a new store with ``settings`` and trial 0's proposed feedforward, atomically.

        The file is built under a temporary name and linked into place, so a campaign folder
        either holds a complete store or none, and an existing store is never replaced.

        Raises
        ------
        CampaignError
            A campaign exists already at ``path``.
        """
        file = cls.file_of(path)
        if file.exists():
            raise CampaignError(f"{path}: a campaign exists already (remove {file} to start "
                                "over)")
        file.parent.mkdir(parents=True, exist_ok=True)
        remove_stale_temporaries(file)
        tmp = file.with_name(f".{file.name}.{os.getpid()}.tmp")
        for extra in ("", "-wal", "-shm", "-journal"):
            with contextlib.suppress(FileNotFoundError):
                os.unlink(str(tmp) + extra)
        try:
            con = cls._connect(tmp, timeout)
            con.execute("PRAGMA journal_mode = WAL")
            con.execute("BEGIN IMMEDIATE")
            for stmt in _SCHEMA.split(";"):
                if stmt.strip():
                    con.execute(stmt)
            rows = dict(settings, schema_version=SCHEMA_VERSION)
            for k, v in rows.items():
                con.execute("INSERT INTO settings VALUES (?, ?)", (k, json.dumps(v)))
            con.execute("INSERT INTO settings VALUES ('law', ?)", (law_bytes,))
            con.execute("INSERT INTO trials (j, f_candidate, candidate_clipped) VALUES (0, ?, ?)",
                        (encode_array(first_candidate), json.dumps(first_clipped)))
            con.execute("INSERT INTO audit (at, action, trial, detail) VALUES (?, ?, ?, ?)",
                        (now(), "created", None, json.dumps(
                            {k: v for k, v in rows.items() if k != "law"}, sort_keys=True)))
            con.execute("COMMIT")
            con.close()
            try:  # a hard link never replaces: of two simultaneous inits one wins, one is refused
                os.link(tmp, file)
            except FileExistsError:
                raise CampaignError(f"{path}: a campaign exists already") from None
            except OSError:  # a file system without hard links
                if file.exists():
                    raise CampaignError(f"{path}: a campaign exists already") from None
                os.replace(tmp, file)
        finally:
            for extra in ("", "-wal", "-shm"):
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(str(tmp) + extra)
        return cls(file, timeout)

    # ------------------------------------------------------------------ access
    def close(self) -> None:
        """Close the connection."""
        self._con.close()

    def get(self, key: str) -> Any:
        """A setting (JSON-decoded), or ``None`` if absent."""
        row = self._con.execute("SELECT value FROM settings WHERE key = ?", (key,)).fetchone()
        if row is None:
            return None
        return json.loads(row[0])

    def law_bytes(self) -> bytes:
        """The stored law (bytes of an ``.npz`` of its fields)."""
        row = self._con.execute("SELECT value FROM settings WHERE key = 'law'").fetchone()
        if row is None:
            raise FileFormatError(f"{self.file}: no law stored")
        return bytes(row[0])

    def settings(self) -> dict[str, Any]:
        """Every setting but the law, JSON-decoded."""
        rows = self._con.execute("SELECT key, value FROM settings WHERE key != 'law'")
        return {k: json.loads(v) for k, v in rows.fetchall()}

    def trials(self, with_signals: bool = True) -> list[dict[str, Any]]:
        """Every trial row as a dict (arrays decoded; ``None`` where not yet set)."""
        sig = ("f_candidate", "f", "e") if with_signals else ("NULL", "NULL", "NULL")
        cols = (f"j, {sig[0]}, candidate_clipped, {sig[1]}, f_clipped, source, handed_out_at, "
                f"{sig[2]}, recorded_at, error_norm, rms, peak, guard, discarded, discarded_at")
        rows = self._con.execute(f"SELECT {cols} FROM trials ORDER BY j").fetchall()
        return [self._row(r) for r in rows]

    def trial(self, j: int) -> dict[str, Any] | None:
        """One trial row, or ``None``."""
        r = self._con.execute("SELECT j, f_candidate, candidate_clipped, f, f_clipped, source, "
                              "handed_out_at, e, recorded_at, error_norm, rms, peak, guard, "
                              "discarded, discarded_at FROM trials WHERE j = ?",
                              (int(j),)).fetchone()
        return None if r is None else self._row(r)

    @staticmethod
    def _row(r) -> dict[str, Any]:
        def arr(b):
            return None if b is None else decode_array(b)

        def js(t):
            return None if t is None else json.loads(t)

        return {"j": r[0], "f_candidate": arr(r[1]), "candidate_clipped": js(r[2]),
                "f": arr(r[3]), "f_clipped": js(r[4]), "source": r[5], "handed_out_at": r[6],
                "e": arr(r[7]), "recorded_at": r[8], "error_norm": r[9], "rms": arr(r[10]),
                "peak": arr(r[11]), "guard": js(r[12]), "discarded": bool(r[13]),
                "discarded_at": r[14]}

    def audit(self) -> list[dict[str, Any]]:
        """The audit log, oldest first."""
        rows = self._con.execute("SELECT id, at, action, trial, detail FROM audit ORDER BY id")
        return [{"id": i, "at": at, "action": a, "trial": t, "detail": json.loads(d)}
                for i, at, a, t, d in rows.fetchall()]

    @contextlib.contextmanager
    def write(self) -> Iterator[sqlite3.Connection]:
        """One write transaction (``BEGIN IMMEDIATE`` ... ``COMMIT``; rolled back on error).

        Reads made through the yielded connection inside the block see the state this writer
        will change: no other writer can commit in between.

        Raises
        ------
        CampaignBusyError
            Another process held the write lock for longer than ``timeout``.
        """
        try:
            self._con.execute("BEGIN IMMEDIATE")
        except sqlite3.OperationalError as exc:
            if "locked" in str(exc) or "busy" in str(exc):
                raise CampaignBusyError(
                    f"{self.file.parent}: another process is writing this campaign (waited "
                    f"{self.timeout:g} s for it); nothing was changed, try again") from None
            raise
        try:
            yield self._con
        except BaseException:
            self._con.execute("ROLLBACK")
            raise
        try:
            self._con.execute("COMMIT")
        except sqlite3.OperationalError as exc:  # pragma: no cover - disk full, I/O error
            with contextlib.suppress(sqlite3.Error):
                self._con.execute("ROLLBACK")
            raise CampaignError(f"{self.file}: could not commit ({exc}); nothing was "
                                "changed") from None

    @staticmethod
    def log(con: sqlite3.Connection, action: str, trial: int | None, detail: dict) -> None:
        """Append an audit entry (inside a :meth:`write` block)."""
        con.execute("INSERT INTO audit (at, action, trial, detail) VALUES (?, ?, ?, ?)",
                    (now(), action, trial, json.dumps(detail, sort_keys=True)))
