"""What a campaign holds, as typed frozen results: its history of trials and its status.

Both are computed from the store's trial rows by :func:`history_from_rows` and
:func:`status_from_rows`; the guard test that :meth:`mimoilc.learning.Campaign.record` runs
is :func:`guard_check`, so the status and the record agree by construction.

Definitions (used by the status, the guard and the report):

error norm
    ``||e_j||_2 = sigma_max(E_j)`` of the ``N x p`` error matrix (as in every mimoilc
    trial history, :func:`mimoilc.analysis.trials.error_norm`).
RMS, peak
    Per error channel: ``sqrt(mean(e^2))`` and ``max |e|`` over the trial.
best trial
    The recorded, not discarded trial with the smallest error norm among those that did not
    trip the guard.
guard
    Trial ``j`` trips the guard when its error norm exceeds ``guard x`` the best earlier
    trial's, or one channel's RMS exceeds ``guard x`` the smallest RMS of that channel in the
    earlier (usable) trials. Exception: when trial ``j``'s feedforward was clipped by the
    actuator limits and its error norm is not above the best trial's, a channel above its
    threshold is reported (``channels_exempt``) but does not trip the guard. Clipping changes
    the feedforward the law computed, so the coupling it would have cancelled reaches the other
    channels: a channel with a small error can double while the trial is the best so far
    overall. Tripping there would hand out the best trial's feedforward, whose update gives the
    same clipped feedforward again, and the campaign would alternate between the two without
    learning. A clipped feedforward is bounded by the limits, so this exemption cannot let a
    channel run away; a trial that is worse overall than the best one still trips on any
    channel. Floor: a trial whose error norm (channel RMS) is at most :data:`GUARD_FLOOR`
    times the first usable trial's does not trip (overall, on that channel): down there the
    differences are the arithmetic floor of the data (a noise-free simulation's round-off, the
    digits of a CSV file), not divergence; a real divergence trips once it rises above the floor.
verdict
    ``"not started"`` (nothing recorded), ``"first trial"`` (one usable trial: nothing to
    compare), ``"diverging"`` (the last usable trial tripped the guard), ``"learning"`` (its
    error norm is below that of the previous usable trial within the guard) or
    ``"not improving"`` (it is not below, but within the guard). Usable: recorded and not
    discarded.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from mimoilc.analysis.trials import error_norm
from mimoilc.core.result import jsonable

# The result types are public; guard_check, history_from_rows, status_from_rows and
# signal_norms are what mimoilc.learning.campaign computes them with (importable, not API).
__all__ = ["CampaignHistory", "CampaignStatus", "GUARD_FLOOR"]

#: Errors at most this times the first usable trial's (norm; RMS per channel) never trip the
#: guard (module docstring). No machine's ILC gets there: measurement noise stops it orders of
#: magnitude earlier; a noise-free simulation does, and its round-off then doubles freely.
GUARD_FLOOR = 1e-6


def signal_norms(e: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """``(error norm, per-channel RMS, per-channel peak)`` of one trial's error ``e`` (N, p)."""
    return (error_norm(e), np.sqrt(np.mean(e ** 2, axis=0)), np.max(np.abs(e), axis=0))


def _usable(rows: list[dict]) -> list[dict]:
    return [r for r in rows if r["recorded_at"] is not None and not r["discarded"]]


def _best(rows: list[dict]) -> dict | None:
    cands = [r for r in _usable(rows) if not (r["guard"] or {}).get("tripped")]
    if not cands:
        return None
    return min(cands, key=lambda r: (r["error_norm"], r["j"]))


def guard_check(rows: list[dict], norm: float, rms: np.ndarray, factor: float,
                clipped: bool = False) -> dict[str, Any]:
    """The guard's outcome for a new trial with ``norm`` and ``rms`` after the earlier ``rows``.

    Parameters
    ----------
    rows : list of dict
        The store's earlier trial rows.
    norm : float
        The new trial's error norm.
    rms : ndarray, shape (p,)
        Its per-channel RMS.
    factor : float
        The guard factor.
    clipped : bool
        The new trial's feedforward was clipped by the actuator limits (see the module
        docstring: channel exceedances are then exempt while the trial is the best overall).

    Returns
    -------
    dict
        ``tripped`` (bool), ``overall`` (bool: the error norm exceeded the threshold),
        ``channels`` (error channels whose RMS exceeded theirs and trip), ``channels_exempt``
        (channels above theirs that do not trip: clipped feedforward, best trial overall),
        ``channel_rms`` and ``channel_threshold`` (per channel), ``best_trial``,
        ``best_error_norm``, ``threshold`` (``factor x`` the best trial's error norm),
        ``factor``, ``floor`` (:data:`GUARD_FLOOR` x the first usable trial's error norm) and
        ``below_floor`` (above the threshold, but not above the floor: not tripped).
    """
    best = _best(rows)
    if best is None:
        return {"tripped": False, "overall": False, "channels": [], "channels_exempt": [],
                "best_trial": None, "threshold": None, "factor": factor}
    use = _usable(rows)
    prev = [r for r in use if not (r["guard"] or {}).get("tripped")]
    best_rms = np.min(np.array([r["rms"] for r in prev]), axis=0)
    floor, floor_rms = GUARD_FLOOR * use[0]["error_norm"], GUARD_FLOOR * np.asarray(use[0]["rms"])
    overall = bool(norm > factor * best["error_norm"] and norm > floor)
    above = [int(c) for c in np.flatnonzero((rms > factor * best_rms) & (rms > floor_rms))]
    exempt = above if (clipped and norm <= best["error_norm"]) else []
    channels = [c for c in above if c not in exempt]
    return {"tripped": overall or bool(channels), "overall": overall, "channels": channels,
            "channels_exempt": exempt, "channel_rms": [float(x) for x in rms],
            "channel_threshold": [float(factor * x) for x in best_rms],
            "best_trial": int(best["j"]), "best_error_norm": float(best["error_norm"]),
            "threshold": factor * best["error_norm"], "factor": factor, "floor": float(floor),
            "below_floor": bool(norm > factor * best["error_norm"] and not overall)}


def _channel_text(g: dict, chans: list[int]) -> str:
    """``channel 1 RMS 0.0533 > 0.016`` for each channel (numbers when the row has them)."""
    if "channel_rms" not in g:  # stored by an earlier version: no per-channel numbers
        return f"RMS of channel(s) {', '.join(map(str, chans))} above {g['factor']:g} x their best"
    return ", ".join(f"channel {c} RMS {g['channel_rms'][c]:.6g} > {g['factor']:g} x its best "
                     f"= {g['channel_threshold'][c]:.6g}" for c in chans)


@dataclass(frozen=True, eq=False)
class CampaignHistory:
    """Every recorded trial of a campaign (discarded ones included, flagged).

    Attributes
    ----------
    trial : ndarray of int, shape (n_trials,)
        Trial indices ``j``.
    e : ndarray, shape (n_trials, N, p)
        Recorded errors.
    f : ndarray, shape (n_trials, N, q)
        Feedforwards handed out for them (after clipping: what the machine received).
    error_norm : ndarray, shape (n_trials,)
        ``sigma_max`` of each ``N x p`` error matrix.
    rms, peak : ndarray, shape (n_trials, p)
        Per-channel RMS and peak absolute error.
    discarded, guard_tripped, clipped : ndarray of bool, shape (n_trials,)
        Flags: discarded by the user; tripped the divergence guard; its feedforward was clipped.
    source : tuple of str
        Where each trial's feedforward came from (``"zeros"``, ``"initial"``, ``"law"``,
        ``"guard: best trial k"``, ...).

    Examples
    --------
    :attr:`mimoilc.Campaign.history` of a campaign of three trials (a gain law ``L = 0.5`` on
    the "machine" ``e = 1 - f``):

    >>> import tempfile
    >>> from mimoilc import Campaign, PreviewFilter, StateSpaceModel
    >>> from mimoilc.learning import LtiLaw
    >>> law = LtiLaw(PreviewFilter(StateSpaceModel.gain(0.5, 1e-3)))
    >>> c = Campaign.create(tempfile.mkdtemp(), law, 4)
    >>> _ = c.run(lambda f: 1.0 - f, 3)
    >>> h = c.history
    >>> h.n_trials, h.e.shape, h.source
    (3, (3, 4, 1), ('zeros', 'law', 'law'))
    >>> h.error_norm.tolist()
    [2.0, 1.0, 0.5]
    """

    trial: np.ndarray
    e: np.ndarray
    f: np.ndarray
    error_norm: np.ndarray
    rms: np.ndarray
    peak: np.ndarray
    discarded: np.ndarray
    guard_tripped: np.ndarray
    clipped: np.ndarray
    source: tuple

    @property
    def n_trials(self) -> int:
        """Number of recorded trials."""
        return int(self.trial.size)


def _ro(a: np.ndarray) -> np.ndarray:
    a = np.array(a)
    a.setflags(write=False)
    return a


def history_from_rows(rows: list[dict], n_samples: int, p: int, q: int) -> CampaignHistory:
    """The :class:`CampaignHistory` of the store's trial rows (recorded ones only)."""
    rec = [r for r in rows if r["recorded_at"] is not None]
    n = len(rec)
    return CampaignHistory(
        trial=_ro(np.array([r["j"] for r in rec], dtype=int)),
        e=_ro(np.array([r["e"] for r in rec]).reshape(n, n_samples, p)),
        f=_ro(np.array([r["f"] for r in rec]).reshape(n, n_samples, q)),
        error_norm=_ro(np.array([r["error_norm"] for r in rec], dtype=float)),
        rms=_ro(np.array([r["rms"] for r in rec]).reshape(n, p)),
        peak=_ro(np.array([r["peak"] for r in rec]).reshape(n, p)),
        discarded=_ro(np.array([r["discarded"] for r in rec], dtype=bool)),
        guard_tripped=_ro(np.array([bool((r["guard"] or {}).get("tripped")) for r in rec],
                                   dtype=bool)),
        clipped=_ro(np.array([any(r["f_clipped"] or []) for r in rec], dtype=bool)),
        source=tuple(r["source"] for r in rec),
    )


@dataclass(frozen=True, eq=False)
class CampaignStatus:
    """Where a campaign stands (see the module docstring for the definitions).

    Attributes
    ----------
    n_trials : int
        Recorded trials (discarded ones included).
    trials : tuple of int
        Their indices ``j`` (``0 .. n_trials - 1``).
    error_norm : tuple of float
        ``||e_j||_2`` of each recorded trial.
    rms, peak : tuple of tuple of float
        Per trial, per error channel.
    best_trial : int or None
    verdict : str
    verdict_reason : str
        The comparison behind the verdict, with its numbers.
    discarded : tuple of int
    guard_events : tuple of dict
        One per trial that tripped the guard: ``trial``, ``overall``, ``channels``,
        ``error_norm``, ``threshold``, ``best_trial``.
    clipping : tuple of dict
        One per handed-out feedforward that the limits clipped: ``trial`` and
        ``samples_clipped`` per input channel.
    guard_exempt : tuple of dict
        One per trial whose feedforward was clipped and that was the best overall while
        channels exceeded their guard threshold (not a trip): ``trial``, ``channels``,
        ``channel_rms``, ``channel_threshold``.
    next_trial : dict
        The trial to run next: ``trial``, ``handed_out`` (bool), ``source`` (if handed out).
    settings : dict
        Trial length, channel counts, names, units, guard factor, limits.

    Examples
    --------
    :meth:`mimoilc.Campaign.status` after three trials that each halved the error:

    >>> import tempfile
    >>> from mimoilc import Campaign, PreviewFilter, StateSpaceModel
    >>> from mimoilc.learning import LtiLaw
    >>> law = LtiLaw(PreviewFilter(StateSpaceModel.gain(0.5, 1e-3)))
    >>> c = Campaign.create(tempfile.mkdtemp(), law, 4)
    >>> _ = c.run(lambda f: 1.0 - f, 3)
    >>> s = c.status()
    >>> s.n_trials, s.best_trial, s.verdict
    (3, 2, 'learning')
    >>> s.as_dict()["error_norm"]
    [2.0, 1.0, 0.5]
    """

    n_trials: int
    trials: tuple
    error_norm: tuple
    rms: tuple
    peak: tuple
    best_trial: int | None
    verdict: str
    verdict_reason: str
    discarded: tuple
    guard_events: tuple
    clipping: tuple
    next_trial: dict
    settings: dict
    guard_exempt: tuple = ()

    def as_dict(self) -> dict[str, Any]:
        """JSON-safe dict of every field."""
        return jsonable({k: getattr(self, k) for k in self.__dataclass_fields__})

    def summary(self) -> str:
        """A few lines a person reads."""
        s = self.settings
        lines = [f"campaign: {self.n_trials} trial(s) recorded, {s['n_samples']} samples, "
                 f"{s['n_outputs']} error / {s['n_inputs']} feedforward channel(s)",
                 f"verdict: {self.verdict} ({self.verdict_reason})"]
        if self.best_trial is not None:
            lines.append(f"best trial: {self.best_trial} "
                         f"(||e||_2 = {self.error_norm[self._pos(self.best_trial)]:.6g})")
        for j, nrm in zip(self.trials, self.error_norm):
            flags = []
            if j in self.discarded:
                flags.append("discarded")
            if any(g["trial"] == j for g in self.guard_events):
                flags.append("guard tripped")
            if any(c["trial"] == j for c in self.clipping):
                flags.append("feedforward clipped")
            lines.append(f"  trial {j}: ||e||_2 = {nrm:.6g}"
                         + (f"  [{', '.join(flags)}]" if flags else ""))
        for g in self.guard_events:
            what = (["overall norm"] if g["overall"] else []) + \
                [f"channel {c}" for c in g["channels"]]
            lines.append(f"guard: trial {g['trial']} above {s['guard']:g} x best trial "
                         f"{g['best_trial']} ({', '.join(what)})")
        for x in self.guard_exempt:
            lines.append(f"guard: trial {x['trial']} not tripped although channel(s) "
                         f"{', '.join(map(str, x['channels']))} exceeded {s['guard']:g} x their "
                         "best: its feedforward was clipped and it is the best trial overall")
        nt = self.next_trial
        lines.append(f"next: trial {nt['trial']}, "
                     + (f"handed out ({nt['source']})" if nt["handed_out"] else
                        "not handed out yet (campaign next)"))
        return "\n".join(lines)

    def _pos(self, j: int) -> int:
        return list(self.trials).index(j)


def _verdict(rows: list[dict]) -> tuple[str, str]:
    use = _usable(rows)
    if not use:
        return "not started", "no usable trial recorded"
    last = use[-1]
    g = last["guard"] or {}
    if g.get("tripped"):
        parts = []
        if g["overall"]:
            parts.append(f"||e_{last['j']}||_2 = {last['error_norm']:.6g} > "
                         f"{g['factor']:g} x ||e_{g['best_trial']}||_2 = {g['threshold']:.6g}")
        if g["channels"]:
            parts.append(_channel_text(g, g["channels"]))
        return "diverging", "; ".join(parts)
    note = ""
    if g.get("channels_exempt"):
        note = (f"; {_channel_text(g, g['channels_exempt'])}, not a guard trip: the "
                "feedforward was clipped and the trial is the best overall")
    if len(use) == 1:
        return "first trial", f"||e_{last['j']}||_2 = {last['error_norm']:.6g}, nothing to " \
                              "compare with yet"
    earlier = [r for r in use[:-1] if not (r["guard"] or {}).get("tripped")]
    if not earlier:
        return "first trial", f"||e_{last['j']}||_2 = {last['error_norm']:.6g}, no earlier " \
                              "trial within the guard to compare with" + note
    prev = earlier[-1]
    a, b = last["error_norm"], prev["error_norm"]
    sa, sb = distinct_digits(a, b)
    rel = f"||e_{last['j']}||_2 = {sa} {'<' if a < b else '>='} ||e_{prev['j']}||_2 = {sb}"
    if g.get("below_floor"):
        note += (f"; above {g['factor']:g} x the best trial but below the guard's floor "
                 f"{GUARD_FLOOR:g} x the first trial's error (the data's arithmetic floor)")
    return ("learning" if a < b else "not improving"), rel + note


def distinct_digits(a: float, b: float, digits: int = 6) -> tuple[str, str]:
    """``a`` and ``b`` printed with ``digits`` significant digits, or more until they differ
    (up to 17, which tells any two different float64 apart)."""
    for d in range(digits, 18):
        sa, sb = f"{a:.{d}g}", f"{b:.{d}g}"
        if sa != sb or a == b:
            return sa, sb
    return sa, sb


def status_from_rows(rows: list[dict], settings: dict) -> CampaignStatus:
    """The :class:`CampaignStatus` of the store's trial rows and settings."""
    rec = [r for r in rows if r["recorded_at"] is not None]
    best = _best(rows)
    verdict, reason = _verdict(rows)
    events, exempt = [], []
    for r in rec:
        g = r["guard"] or {}
        if g.get("tripped"):
            events.append({"trial": r["j"], "overall": g["overall"], "channels": g["channels"],
                           "error_norm": r["error_norm"], "threshold": g["threshold"],
                           "best_trial": g["best_trial"]})
        if g.get("channels_exempt"):
            exempt.append({"trial": r["j"], "channels": g["channels_exempt"],
                           "channel_rms": [g["channel_rms"][c] for c in g["channels_exempt"]],
                           "channel_threshold": [g["channel_threshold"][c]
                                                 for c in g["channels_exempt"]]})
    clipping = [{"trial": r["j"], "samples_clipped": r["f_clipped"]} for r in rows
                if r["handed_out_at"] is not None and any(r["f_clipped"] or [])]
    pend = rows[-1]
    nxt = {"trial": pend["j"], "handed_out": pend["handed_out_at"] is not None,
           "source": pend["source"]}
    if pend["recorded_at"] is not None:  # cannot happen: record always adds the next row
        nxt = {"trial": pend["j"] + 1, "handed_out": False, "source": None}
    keep = {k: settings[k] for k in ("n_samples", "n_inputs", "n_outputs", "Ts", "law_type",
                                     "f_names", "f_units", "e_names", "e_units", "guard",
                                     "limits", "provenance") if k in settings}
    return CampaignStatus(
        n_trials=len(rec), trials=tuple(int(r["j"]) for r in rec),
        error_norm=tuple(float(r["error_norm"]) for r in rec),
        rms=tuple(tuple(float(x) for x in r["rms"]) for r in rec),
        peak=tuple(tuple(float(x) for x in r["peak"]) for r in rec),
        best_trial=None if best is None else int(best["j"]),
        verdict=verdict, verdict_reason=reason,
        discarded=tuple(int(r["j"]) for r in rec if r["discarded"]),
        guard_events=tuple(events), guard_exempt=tuple(exempt), clipping=tuple(clipping),
        next_trial=nxt,
        settings=keep)
