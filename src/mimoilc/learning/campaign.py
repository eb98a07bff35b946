"""Campaigns: trial-by-trial learning on a real (or simulated) machine (E1, E2).

A campaign keeps, in one SQLite store (:mod:`mimoilc.learning.store`), a learning law, every
feedforward it handed out and every error the machine returned::

    f_0 = 0 (or an initial feedforward)
    trial j:  next_feedforward() -> f_j      (run the machine with f_j, measure e_j)
              record(e_j)                    (stores e_j, computes f_{j+1} = law.update(f_j, e_j, j))

The stored ``f_j`` is the one handed out (clipped to the actuator limits), so learning continues
from what the machine received. Each call is one transaction: a process killed at any moment
leaves the campaign as it was before the call or after it, and a campaign opened later (in
another process) continues exactly where it stopped. An interrupted and retried campaign ends
on the same feedforward, bit for bit, as one that ran straight through, because every update
is a deterministic function of the stored arrays.

Safety, because the output drives a machine: ``record`` refuses (a typed error, the campaign
unchanged) an error of the wrong shape, NaN/inf, or a campaign with nothing handed out; a
divergence guard (see :mod:`mimoilc.learning.history`) makes ``next_feedforward`` hand out the
best trial's feedforward after a trial whose error grew more than ``guard x`` the best one,
unless ``force=True``; actuator limits clip every feedforward handed out.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

# every law type of the package registers itself when its module is imported
import mimoilc.learning.frf_inverse  # noqa: F401, E402
import mimoilc.learning.lti  # noqa: F401, E402
import mimoilc.learning.norm_optimal  # noqa: F401, E402
import mimoilc.learning.schedule  # noqa: F401, E402
from mimoilc import _validate
from mimoilc.errors import CampaignError, FileFormatError, ShapeError
from mimoilc.learning.history import (
    CampaignHistory,
    CampaignStatus,
    guard_check,
    history_from_rows,
    signal_norms,
    status_from_rows,
)
from mimoilc.learning.law import LAW_TYPES, LearningLaw
from mimoilc.learning.lawfile import law_fields, with_integrator_fields
from mimoilc.learning.store import CampaignStore, encode_array, now

# law_to_bytes / law_from_bytes are internals of the store (importable, not part of the API)
__all__ = ["Campaign"]


def law_to_bytes(law: LearningLaw) -> bytes:
    """The law's file fields (:func:`~mimoilc.learning.lawfile.law_fields`: its
    :meth:`~LearningLaw.to_fields` and an integrating loop's factor) as the bytes of an
    ``.npz`` (exact)."""
    buf = io.BytesIO()
    fields = {k: np.asarray(v) for k, v in law_fields(law).items()}
    if any(a.dtype.kind == "O" for a in fields.values()):
        raise ShapeError(f"{type(law).__name__}.to_fields() returned a non-array field")
    np.savez(buf, **fields)
    return buf.getvalue()


def law_from_bytes(b: bytes) -> LearningLaw:
    """Inverse of :func:`law_to_bytes` (the law type must be registered).

    Raises
    ------
    FileFormatError
        Unreadable bytes or an unknown law type.
    """
    try:
        with np.load(io.BytesIO(b), allow_pickle=False) as z:
            fields = {k: np.asarray(z[k]) for k in z.files}
    except Exception as exc:
        raise FileFormatError(f"stored law unreadable ({type(exc).__name__}: {exc})") from None
    kind = str(fields.get("law_type", "lti"))
    if kind not in LAW_TYPES:
        raise FileFormatError(f"law type {kind!r} is not known to this mimoilc (known: "
                              f"{', '.join(sorted(LAW_TYPES)) or 'none'})")
    return with_integrator_fields(LAW_TYPES[kind].from_fields(fields), fields, "stored law")


def _names(law: LearningLaw, attr: str) -> list[str]:
    return [str(x) for x in (getattr(law, attr, None) or ())]


def _limits(limits: Any, q: int) -> np.ndarray | None:
    if limits is None:
        return None
    lim = _validate.finite_array(np.atleast_1d(limits), "limits").ravel()
    if lim.size == 1:
        lim = np.full(q, lim[0])
    if lim.size != q:
        raise ShapeError(f"limits: give one value or one per feedforward channel ({q}), got "
                         f"{lim.size}")
    if np.any(lim <= 0):
        raise _validate.OptionError(f"limits must be > 0, got {lim.tolist()}")
    return lim


def _clip(f: np.ndarray, lim: np.ndarray | None) -> tuple[np.ndarray, list[int]]:
    """``f`` clipped to ``|f| <= lim`` per channel, and the samples clipped per channel."""
    if lim is None:
        return f, [0] * f.shape[1]
    counts = [int(c) for c in np.sum(np.abs(f) > lim, axis=0)]
    return (np.minimum(np.maximum(f, -lim), lim) if any(counts) else f), counts


class Campaign:
    """A learning campaign stored in a folder (``DIR/campaign.sqlite``).

    Make one with :meth:`create`, reopen it (in any process) with :meth:`open`; the constructor
    is what both call.

    Parameters
    ----------
    store : CampaignStore
        The opened store of the campaign folder (:mod:`mimoilc.learning.store`); the settings
        and the law are read from it.

    Examples
    --------
    >>> import tempfile, numpy as np
    >>> from mimoilc import PreviewFilter, StateSpaceModel
    >>> from mimoilc.learning import LtiLaw
    >>> law = LtiLaw(PreviewFilter(StateSpaceModel.gain(0.5, 1e-3)))
    >>> c = Campaign.create(tempfile.mkdtemp(), law, 4)
    >>> machine = lambda f: 1.0 - f          # e = r - f with r = 1
    >>> h = c.run(machine, 3)
    >>> h.error_norm.round(3).tolist()
    [2.0, 1.0, 0.5]
    """

    def __init__(self, store: CampaignStore) -> None:
        self._store = store
        s = store.settings()
        self.n_samples: int = int(s["n_samples"])
        self.n_inputs: int = int(s["n_inputs"])
        self.n_outputs: int = int(s["n_outputs"])
        self.guard: float = float(s["guard"])
        self.limits = None if s["limits"] is None else np.asarray(s["limits"], float)
        self._settings = s
        self.law: LearningLaw = law_from_bytes(store.law_bytes())

    # ------------------------------------------------------------------ making and opening
    @classmethod
    def create(cls, path: str | os.PathLike, law: LearningLaw, n_samples: int, *,
               initial: np.ndarray | None = None, limits: Any = None, guard: float = 2.0,
               provenance: dict | None = None, timeout: float = 10.0) -> Campaign:
        """Start a campaign in folder ``path`` (created if needed).

        Parameters
        ----------
        path : path-like
            Campaign folder; it must not hold a campaign already.
        law : LearningLaw
            The update ``f_{j+1} = law.update(f_j, e_j, j)`` (q feedforward, p error channels).
        n_samples : int
            Trial length ``N`` [samples]; must equal ``law.n_samples`` when the law has one.
        initial : ndarray, shape (N, q), optional
            ``f_0``; zeros by default. Clipped to ``limits`` like every feedforward.
        limits : float or sequence of q floats, optional
            Actuator limits: every feedforward handed out has ``|f[:, i]| <= limits[i]``.
        guard : float
            Divergence guard factor (> 1), see :mod:`mimoilc.learning.history`.
        provenance : dict, optional
            JSON-safe facts stored with the settings (the CLI stores the law file's name and
            SHA-256).
        timeout : float
            Seconds a writer waits for another writer before it is refused.

        Returns
        -------
        Campaign

        Raises
        ------
        CampaignError
            A campaign exists already at ``path``.
        ShapeError, NonFiniteError, OptionError
            Bad trial length, initial feedforward, limits or guard.
        """
        if not isinstance(law, LearningLaw):
            raise ShapeError(f"law must be a LearningLaw, got {type(law).__name__}")
        N = _validate.integer(n_samples, "trial length", minimum=1)
        if law.n_samples is not None and int(law.n_samples) != N:
            raise ShapeError(f"the law was made for trials of {law.n_samples} samples, not {N}")
        guard = _validate.positive(guard, "guard")
        if guard <= 1:
            raise _validate.OptionError(f"guard must be > 1 (a factor of the best trial's "
                                        f"error), got {guard:g}")
        q, p = int(law.n_inputs), int(law.n_outputs)
        _validate.require_memory(4 * 8.0 * N * (p + q), f"trials of {N} samples")
        lim = _limits(limits, q)
        if initial is None:
            f0, source = np.zeros((N, q)), "zeros"
        else:
            f0 = _validate.finite_array(initial, "initial feedforward")
            if f0.ndim == 1 and q == 1:
                f0 = f0[:, None]
            if f0.shape != (N, q):
                raise ShapeError(f"initial feedforward must be {N} x {q} (samples x channels), "
                                 f"got {f0.shape}")
            source = "initial"
        f0, counts = _clip(f0, lim)
        blob = law_to_bytes(law)
        law_from_bytes(blob)  # refuse a law that does not read back before anything is stored
        settings = {"n_samples": N, "n_inputs": q, "n_outputs": p, "Ts": float(law.Ts),
                    "law_type": law.law_type, "f_names": _names(law, "f_names"),
                    "f_units": _names(law, "f_units"), "e_names": _names(law, "e_names"),
                    "e_units": _names(law, "e_units"), "guard": guard,
                    "limits": None if lim is None else lim.tolist(), "f0_source": source,
                    "provenance": dict(provenance or {})}
        try:
            json.dumps(settings)
        except (TypeError, ValueError) as exc:
            raise ShapeError(f"provenance must be JSON-safe: {exc}") from None
        return cls(CampaignStore.create(path, settings, blob, f0, counts, timeout))

    @classmethod
    def open(cls, path: str | os.PathLike, timeout: float = 10.0) -> Campaign:
        """Open the campaign in folder ``path``.

        Raises
        ------
        CampaignError
            No campaign at ``path``.
        """
        return cls(CampaignStore(path, timeout))

    def close(self) -> None:
        """Close the store's connection."""
        self._store.close()

    def __enter__(self) -> Campaign:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def path(self) -> Path:
        """The campaign folder."""
        return self._store.file.parent

    @property
    def settings(self) -> dict[str, Any]:
        """Trial length, channel counts, names, units, guard factor, limits, law type."""
        return dict(self._settings)

    @property
    def store(self) -> CampaignStore:
        """The underlying store (for audits and exports)."""
        return self._store

    # ------------------------------------------------------------------ the trial cycle
    def next_feedforward(self, force: bool = False) -> np.ndarray:
        """The feedforward ``f_j`` for the next trial, shape (N, q).

        Idempotent: asking again before :meth:`record` returns the same array (bit for bit).
        After a trial that tripped the guard the best trial's feedforward is handed out
        instead of the law's, unless ``force`` is true; ``force`` also replaces such a
        substitute if it was already handed out (the audit log records both).
        """
        with self._store.write() as con:
            rows = self._store.trials(with_signals=False)
            pend = self._store.trial(rows[-1]["j"])
            j = pend["j"]
            prev = rows[-2] if len(rows) > 1 else None
            guarded = (prev is not None and not prev["discarded"]
                       and bool((prev["guard"] or {}).get("tripped")))
            if pend["handed_out_at"] is not None:
                if not (force and guarded and pend["source"].startswith("guard")):
                    self._store.log(con, "handed out again", j, {"source": pend["source"]})
                    return pend["f"]
            if j == 0:
                f, clipped, source = (pend["f_candidate"], pend["candidate_clipped"],
                                      self._settings.get("f0_source", "zeros"))
            elif prev["discarded"]:
                f, clipped, source = (pend["f_candidate"], pend["candidate_clipped"],
                                      f"repeat of trial {prev['j']} (discarded)")
            elif guarded and not force:
                b = prev["guard"]["best_trial"]
                f, clipped = self._store.trial(b)["f"], [0] * self.n_inputs
                source = f"guard: best trial {b}"
            else:
                f, clipped = pend["f_candidate"], pend["candidate_clipped"]
                source = "law (forced past the guard)" if guarded else "law"
            when = now()
            con.execute("UPDATE trials SET f = ?, f_clipped = ?, source = ?, handed_out_at = ? "
                        "WHERE j = ?", (encode_array(f), _json(clipped), source, when, j))
            self._store.log(con, "handed out", j, {"source": source, "at": when,
                                                  "samples_clipped": clipped,
                                                  "sha256": _sha(f)})
        return f

    def record(self, e: np.ndarray) -> CampaignStatus:
        """Store the error ``e_j`` of the trial handed out and compute ``f_{j+1}``.

        Parameters
        ----------
        e : ndarray, shape (N, p)
            The measured error of the trial run with the last handed-out feedforward.

        Returns
        -------
        CampaignStatus
            The status after the record (its verdict says ``"diverging"`` when the guard
            tripped; the record still succeeds).

        Raises
        ------
        ShapeError, NonFiniteError, OptionError
            Wrong length or channel count, NaN/inf, non-numeric data (campaign unchanged).
        CampaignError
            No feedforward handed out (campaign unchanged).
        CampaignBusyError
            Another process held the write lock too long (campaign unchanged).
        """
        e = self._check_error(e)
        norm, rms, peak = signal_norms(e)
        with self._store.write() as con:
            rows = self._store.trials(with_signals=False)  # the guard needs norms only
            j = rows[-1]["j"]
            pend = self._store.trial(j)
            if pend["handed_out_at"] is None:
                raise CampaignError(f"no feedforward handed out for trial {j}: run campaign "
                                    "next (next_feedforward) before recording its error")
            guard = guard_check(rows[:-1], norm, rms, self.guard,
                                clipped=any(pend["f_clipped"] or []))
            raw = np.asarray(self.law.update(pend["f"], e, j), dtype=float)
            if raw.shape != (self.n_samples, self.n_inputs) or not np.all(np.isfinite(raw)):
                raise CampaignError(f"the law's update for trial {j} gave "
                                    + ("NaN/inf" if raw.shape == (self.n_samples, self.n_inputs)
                                       else f"shape {raw.shape}") + "; nothing was recorded")
            f_next, counts = _clip(raw, self.limits)
            when = now()
            con.execute("UPDATE trials SET e = ?, recorded_at = ?, error_norm = ?, rms = ?, "
                        "peak = ?, guard = ? WHERE j = ?",
                        (encode_array(e), when, norm, encode_array(rms), encode_array(peak),
                         _json(guard), j))
            con.execute("INSERT INTO trials (j, f_candidate, candidate_clipped) VALUES (?, ?, ?)",
                        (j + 1, encode_array(f_next), _json(counts)))
            self._store.log(con, "recorded", j, {"at": when, "sha256": _sha(e),
                                                "error_norm": norm, "guard": guard,
                                                "next_samples_clipped": counts})
        return self.status()

    def discard(self, trial: int) -> None:
        """Mark recorded trial ``trial`` discarded (e.g. after a machine fault); data are kept.

        A discarded trial no longer counts for the best trial, the guard and the verdict. If
        it is the last recorded trial and the next feedforward has not been handed out yet, the
        next trial repeats its feedforward (its error, being faulty, teaches nothing).

        Raises
        ------
        CampaignError
            No such recorded trial, or already discarded.
        """
        j = _validate.integer(trial, "trial", minimum=0)
        with self._store.write() as con:
            row = self._store.trial(j)
            if row is None or row["recorded_at"] is None:
                raise CampaignError(f"trial {j} has not been recorded; nothing to discard")
            if row["discarded"]:
                raise CampaignError(f"trial {j} is already discarded")
            con.execute("UPDATE trials SET discarded = 1, discarded_at = ? WHERE j = ?",
                        (now(), j))
            pend = self._store.trial(j + 1)
            repeat = pend["recorded_at"] is None and pend["handed_out_at"] is None
            if repeat:
                con.execute("UPDATE trials SET f_candidate = ?, candidate_clipped = ? WHERE j = ?",
                            (encode_array(row["f"]), _json([0] * self.n_inputs), j + 1))
            self._store.log(con, "discarded", j, {"next_repeats_it": repeat})

    # ------------------------------------------------------------------ reading
    @property
    def history(self) -> CampaignHistory:
        """Every recorded trial's ``e``, ``f`` and norms (a frozen :class:`CampaignHistory`)."""
        n = len(self._store.trials(with_signals=False))
        _validate.require_memory(2 * 8.0 * n * self.n_samples * (self.n_inputs + self.n_outputs),
                                 "the campaign history")
        return history_from_rows(self._store.trials(), self.n_samples, self.n_outputs,
                                 self.n_inputs)

    def status(self) -> CampaignStatus:
        """Where the campaign stands: norms, best trial, verdict, guard events, clipping."""
        return status_from_rows(self._store.trials(with_signals=False), self._settings)

    def audit(self) -> list[dict[str, Any]]:
        """The audit log: what was handed out when, what was recorded, what was discarded."""
        return self._store.audit()

    def run(self, machine: Callable[[np.ndarray], np.ndarray], n_trials: int, *,
            force: bool = False, progress: Callable[[int], None] | None = None
            ) -> CampaignHistory:
        """Run ``n_trials`` trials on ``machine(f) -> e`` (hand out, run, record).

        Parameters
        ----------
        machine : callable
            Takes ``f`` (N, q) and returns the measured error ``e`` (N, p).
        n_trials : int
        force : bool
            Passed to :meth:`next_feedforward` (hand out the law's feedforward past the guard).
        progress : callable, optional
            Called with the trial index after each recorded trial.

        Returns
        -------
        CampaignHistory
        """
        n = _validate.integer(n_trials, "n_trials", minimum=0)
        for _ in range(n):
            f = self.next_feedforward(force=force)
            e = machine(f.copy())
            self.record(e)
            if progress is not None:
                progress(self.status().n_trials - 1)
        return self.history

    # ------------------------------------------------------------------ helpers
    def _check_error(self, e: Any) -> np.ndarray:
        e = _validate.finite_array(e, "error")
        if e.ndim == 1 and self.n_outputs == 1:
            e = e[:, None]
        if e.ndim != 2 or e.shape[1] != self.n_outputs:
            raise ShapeError(f"error must have {self.n_outputs} channel(s) (columns), got shape "
                             f"{e.shape}")
        if e.shape[0] != self.n_samples:
            raise ShapeError(f"error must have {self.n_samples} samples (the trial length), "
                             f"got {e.shape[0]}")
        return np.ascontiguousarray(e, dtype=float)


def _json(x: Any) -> str:
    return json.dumps(x, sort_keys=True)


def _sha(a: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(a, dtype="<f8").tobytes()).hexdigest()
