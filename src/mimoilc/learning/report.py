"""Figures and exports of a campaign: norms over trials, the last trial's signals, a data file.

The figures consume a :class:`~mimoilc.learning.history.CampaignHistory` and compute nothing
but what they draw; matplotlib is imported (with the Agg backend) only when a figure is made.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from mimoilc._files import atomic_path
from mimoilc.errors import FileFormatError
from mimoilc.learning.history import CampaignHistory

__all__ = ["plot_norms", "plot_last_trial", "export_campaign"]


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _label(names, units, i: int, sym: str) -> str:
    name = names[i] if i < len(names) and names[i] else f"{sym}{i + 1}"
    unit = units[i] if i < len(units) and units[i] else ""
    return f"{name} [{unit}]" if unit else name


def plot_norms(history: CampaignHistory, path: str | os.PathLike, guard: float | None = None,
               names: dict | None = None) -> Path:
    """Figure of ``||e_j||_2`` and the per-channel RMS over the trials, written to a PNG.

    Log scale; discarded trials and guard trips are marked. The file is written atomically.

    Parameters
    ----------
    history : CampaignHistory
        The campaign's trials (:attr:`mimoilc.Campaign.history`).
    path : path-like
        Output PNG.
    guard : float, optional
        The guard factor, shown in the legend of the tripped trials.
    names : dict, optional
        ``e_names`` and ``e_units`` (sequences of str) for the legend, as in the campaign's
        settings.

    Returns
    -------
    Path
        ``path``.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> from mimoilc import Campaign, PreviewFilter, StateSpaceModel
    >>> from mimoilc.learning import LtiLaw
    >>> law = LtiLaw(PreviewFilter(StateSpaceModel.gain(0.5, 1e-3)))
    >>> folder = Path(tempfile.mkdtemp())
    >>> c = Campaign.create(folder, law, 4)
    >>> _ = c.run(lambda f: 1.0 - f, 3)
    >>> plot_norms(c.history, folder / "norms.png", guard=2.0).name
    'norms.png'
    """
    names = names or {}
    plt = _pyplot()
    fig, ax = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    j = history.trial
    ok = ~history.discarded
    ax[0].semilogy(j[ok], history.error_norm[ok], "o-", label=r"$\|e_j\|_2$ ($\sigma_{max}$)")
    if np.any(history.discarded):
        ax[0].semilogy(j[~ok], history.error_norm[~ok], "x", color="grey", label="discarded")
    if np.any(history.guard_tripped):
        g = history.guard_tripped
        ax[0].semilogy(j[g], history.error_norm[g], "s", mfc="none", color="red", ms=10,
                       label=f"guard tripped ({guard:g} x best)" if guard else "guard tripped")
    ax[0].set_xlabel("trial j")
    ax[0].set_ylabel("error norm")
    ax[0].set_title("Error norm over trials")
    ax[0].grid(True, which="both", alpha=0.3)
    ax[0].legend()
    for c in range(history.rms.shape[1]):
        ax[1].semilogy(j[ok], history.rms[ok, c], "o-", ms=3,
                       label=_label(names.get("e_names", ()), names.get("e_units", ()), c, "e"))
    ax[1].set_xlabel("trial j")
    ax[1].set_ylabel("RMS error")
    ax[1].set_title("Per-channel RMS error")
    ax[1].grid(True, which="both", alpha=0.3)
    ax[1].legend()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
    return Path(path)


def plot_last_trial(history: CampaignHistory, path: str | os.PathLike, Ts: float,
                    names: dict | None = None) -> Path:
    """Figure of the last recorded trial's error and feedforward against time, written to a PNG.

    One panel per error channel and one per feedforward channel; time in seconds. The file is
    written atomically.

    Parameters
    ----------
    history : CampaignHistory
        The campaign's trials (:attr:`mimoilc.Campaign.history`); the last one is drawn.
    path : path-like
        Output PNG.
    Ts : float
        Sampling time [s].
    names : dict, optional
        ``e_names``, ``e_units``, ``f_names``, ``f_units`` (sequences of str) for the labels.

    Returns
    -------
    Path
        ``path``.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> from mimoilc import Campaign, PreviewFilter, StateSpaceModel
    >>> from mimoilc.learning import LtiLaw
    >>> law = LtiLaw(PreviewFilter(StateSpaceModel.gain(0.5, 1e-3)))
    >>> folder = Path(tempfile.mkdtemp())
    >>> c = Campaign.create(folder, law, 4)
    >>> _ = c.run(lambda f: 1.0 - f, 3)
    >>> plot_last_trial(c.history, folder / "last.png", 1e-3).name
    'last.png'
    """
    plt = _pyplot()
    names = names or {}
    e, f = history.e[-1], history.f[-1]
    p, q = e.shape[1], f.shape[1]
    t = np.arange(e.shape[0]) * Ts
    n = max(p, q)
    fig, ax = plt.subplots(n, 2, figsize=(10, 2.4 * n + 0.6), squeeze=False, sharex=True,
                           constrained_layout=True)
    j = int(history.trial[-1])
    for c in range(n):
        if c < p:
            ax[c, 0].plot(t, e[:, c], lw=1)
            ax[c, 0].set_ylabel(_label(names.get("e_names", ()), names.get("e_units", ()), c, "e"))
            ax[c, 0].grid(True, alpha=0.3)
        else:
            ax[c, 0].axis("off")
        if c < q:
            ax[c, 1].plot(t, f[:, c], lw=1, color="C1")
            ax[c, 1].set_ylabel(_label(names.get("f_names", ()), names.get("f_units", ()), c, "f"))
            ax[c, 1].grid(True, alpha=0.3)
        else:
            ax[c, 1].axis("off")
    ax[0, 0].set_title(f"Error e_{j} (trial {j})")
    ax[0, 1].set_title(f"Feedforward f_{j} (trial {j})")
    ax[-1, 0].set_xlabel("time [s]")
    ax[-1, 1].set_xlabel("time [s]")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
    return Path(path)


def export_campaign(path: str | os.PathLike, history: CampaignHistory, settings: dict,
                    law_fields: dict) -> Path:
    """Write every trial's ``e``, ``f``, norms, the law and the settings to ``.npz`` / ``.mat``.

    Fields: ``e`` (n_trials, N, p), ``f`` (n_trials, N, q), ``error_norm`` (n_trials,),
    ``rms``, ``peak`` (n_trials, p), ``trial``, ``discarded``, ``guard_tripped``, ``clipped``
    (n_trials,), ``settings`` (JSON text) and the law's fields prefixed ``law_``
    (``law_law_type``, ``law_A``, ...), which :func:`mimoilc.load_law` style readers rebuild
    after removing the prefix.

    Parameters
    ----------
    path : path-like
        Output file, ``.npz`` or ``.mat`` (MATLAB, via :func:`scipy.io.savemat`).
    history : CampaignHistory
        The campaign's trials.
    settings : dict
        JSON-safe settings (:attr:`mimoilc.Campaign.settings`).
    law_fields : dict
        The law's fields (:meth:`mimoilc.learning.LearningLaw.to_fields`).

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    FileFormatError
        A suffix other than ``.npz`` or ``.mat``.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> from mimoilc import Campaign, PreviewFilter, StateSpaceModel
    >>> from mimoilc.learning import LtiLaw
    >>> law = LtiLaw(PreviewFilter(StateSpaceModel.gain(0.5, 1e-3)))
    >>> folder = Path(tempfile.mkdtemp())
    >>> c = Campaign.create(folder, law, 4)
    >>> _ = c.run(lambda f: 1.0 - f, 3)
    >>> out = export_campaign(folder / "run.npz", c.history, c.settings, c.law.to_fields())
    >>> import numpy as np
    >>> with np.load(out) as z:
    ...     z["e"].shape, z["error_norm"].tolist()
    ((3, 4, 1), [2.0, 1.0, 0.5])
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".npz", ".mat"):
        raise FileFormatError(f"{path}: export to .npz or .mat")
    out = {"e": history.e, "f": history.f, "error_norm": history.error_norm,
           "rms": history.rms, "peak": history.peak, "trial": history.trial.astype(float),
           "discarded": history.discarded.astype(float),
           "guard_tripped": history.guard_tripped.astype(float),
           "clipped": history.clipped.astype(float),
           "settings": json.dumps(settings, sort_keys=True)}
    for k, v in law_fields.items():
        out[f"law_{k}"] = np.asarray(v)
    with atomic_path(path) as tmp:
        if suffix == ".npz":
            np.savez(tmp, **out)
        else:
            import scipy.io

            scipy.io.savemat(tmp, out, long_field_names=True)
    return path
