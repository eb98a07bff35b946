"""Figures. Plotting consumes result objects and arrays; it never computes the science.

Every function writes one PNG and returns its path. Frequency axes are logarithmic (as in the
ILC literature); error norms over trials are on a log scale.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["plot_curves", "plot_trial_norms", "plot_signals", "plot_bode", "plot_distribution"]


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _finish(plt, fig, ax, path, xlabel, ylabel, title) -> Path:
    """Labels, grid, legend; write the PNG and close the figure."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Path(path)


def plot_curves(path, freq, curves: dict, *, xlabel="frequency [Hz]", ylabel="",
                title="", logy=True, hline=None, vlines=None, ylim=None) -> Path:
    """Several curves over frequency (log x axis).

    Parameters
    ----------
    freq : ndarray, shape (n_freq,)
    curves : dict label -> ndarray (n_freq,)
    hline : float, optional
        A reference level (e.g. 1 for a convergence criterion).
    vlines : dict label -> frequency, optional
    ylim : (float, float), optional
    """
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4.2))
    m = freq > 0
    for label, y in curves.items():
        (ax.loglog if logy else ax.semilogx)(freq[m], np.asarray(y)[m], label=label)
    if hline is not None:
        ax.axhline(hline, color="k", ls="--", lw=0.8, label=f"level {hline:g}")
    for label, f in (vlines or {}).items():
        ax.axvline(f, color="grey", ls=":", lw=1.0, label=label)
    if ylim is not None:
        ax.set_ylim(*ylim)
    return _finish(plt, fig, ax, path, xlabel, ylabel, title)


def plot_trial_norms(path, norms: dict, *, ylabel="||e_j||_2", title="") -> Path:
    """Error norm over trials for several designs (log y); a diverged run simply ends early."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4.2))
    for label, y in norms.items():
        y = np.asarray(y, dtype=float)
        ax.semilogy(np.arange(y.size), y, "o-", ms=3, label=label)
    return _finish(plt, fig, ax, path, "trial j [-]", ylabel, title)


def plot_signals(path, t, signals: dict, *, ylabels=(), title="") -> Path:
    """Time signals, one subplot per channel.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Time [s].
    signals : dict label -> ndarray (N, n_channels)
    ylabels : sequence of str, one per channel (with units)
    """
    plt = _plt()
    n_ch = next(iter(signals.values())).shape[1]
    fig, axes = plt.subplots(n_ch, 1, figsize=(7, 2.4 * n_ch + 0.6), sharex=True, squeeze=False)
    for label, y in signals.items():
        for c in range(n_ch):
            axes[c, 0].plot(t, y[:, c], label=label, lw=1.0)
    for c in range(n_ch):
        axes[c, 0].set_ylabel(ylabels[c] if c < len(ylabels) else f"channel {c + 1}")
        axes[c, 0].grid(True, alpha=0.3)
        axes[c, 0].legend(fontsize=7)
    axes[-1, 0].set_xlabel("time [s]")
    axes[0, 0].set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Path(path)


def plot_bode(path, freq, responses: dict, *, in_names=(), out_names=(), title="",
              mag_unit="") -> Path:
    """Bode magnitude (log-log) and phase of MIMO responses, one column per input/output pair.

    Parameters
    ----------
    freq : ndarray, shape (n_freq,) [Hz]
    responses : dict label -> ndarray (n_freq, p, q) complex
    """
    plt = _plt()
    first = next(iter(responses.values()))
    p, q = first.shape[1:]
    fig, axes = plt.subplots(2 * p, q, figsize=(4.2 * q, 2.6 * 2 * p), sharex=True,
                             squeeze=False)
    m = freq > 0
    for label, H in responses.items():
        for i in range(p):
            for j in range(q):
                h = H[m, i, j]
                axes[2 * i, j].loglog(freq[m], np.abs(h), label=label, lw=1.0)
                axes[2 * i + 1, j].semilogx(freq[m], np.degrees(np.unwrap(np.angle(h))),
                                            label=label, lw=1.0)
    for i in range(p):
        for j in range(q):
            name = (f"{out_names[i] if i < len(out_names) else i + 1} / "
                    f"{in_names[j] if j < len(in_names) else j + 1}")
            axes[2 * i, j].set_title(name, fontsize=9)
            axes[2 * i, j].set_ylabel(f"magnitude {mag_unit}".strip())
            axes[2 * i + 1, j].set_ylabel("phase [deg]")
            for a in (axes[2 * i, j], axes[2 * i + 1, j]):
                a.grid(True, which="both", alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    for j in range(q):
        axes[-1, j].set_xlabel("frequency [Hz]")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def plot_distribution(path, samples: dict, *, xlabel: str = "", threshold: float | None = 1.0,
                      title: str = "", bins: int = 30) -> Path:
    """Histograms of one scalar per sample, one per named set (e.g. a verdict over a fleet).

    Parameters
    ----------
    path : str or Path
        The PNG to write (atomically).
    samples : dict
        Name -> sequence of floats (``None`` entries are skipped).
    xlabel : str
        Label of the value axis.
    threshold : float, optional
        A vertical line (for instance 1 for a spectral radius or a criterion).
    title : str
        Figure title.
    bins : int
        Histogram bins shared by all sets.

    Returns
    -------
    Path
    """
    from mimoilc._files import atomic_path

    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4))
    clean = {k: np.asarray([v for v in vals if v is not None], dtype=float)
             for k, vals in samples.items()}
    allv = np.concatenate([v for v in clean.values() if v.size] or [np.zeros(1)])
    lo, hi = float(np.min(allv)), float(np.max(allv))
    if threshold is not None:
        lo, hi = min(lo, threshold), max(hi, threshold)
    edges = np.linspace(lo, hi if hi > lo else lo + 1.0, bins + 1)
    for name, v in clean.items():
        if v.size:
            ax.hist(v, bins=edges, alpha=0.55, label=f"{name} ({v.size})")
    if threshold is not None:
        ax.axvline(threshold, color="k", lw=1, ls="--", label=f"{threshold:g}")
    ax.set_ylabel("machines")
    with atomic_path(path) as tmp:
        _finish(plt, fig, ax, tmp, xlabel, "machines", title)
    return Path(path)
