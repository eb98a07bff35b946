"""Figures. Plotting consumes result objects and arrays; it never computes the science.

Every function writes one PNG and returns its path. Frequency axes are logarithmic (as in the
ILC literature); error norms over trials are on a log scale.

Speed: the layout is fixed margins (``Figure.subplots_adjust``), not ``tight_layout``, which
draws every tick label once more only to measure it; minor ticks of log axes carry no labels;
curves with more points than the figure has pixel columns are thinned (:func:`_thin`, keeping
each column's extremes, so no peak the eye could see is lost); the ticks and grid lines are
drawn with far fewer matplotlib objects (:func:`_lean_ticks`: the same pixels), the labelled
ticks made up front as copies of the first; titles sit at a fixed height (matplotlib would
measure the tick labels to place them); PNGs are encoded without row filters at zlib level 3,
as RGB when the figure is opaque; the log axes' mathtext tick labels are parsed once per
thread, not once per figure, and each renderer keeps the font metrics, string layouts and
glyph bitmaps it has drawn (:mod:`mimoilc.plots._speed`, :mod:`mimoilc.plots._text`). The
printer study's figures come out pixel-identical to matplotlib's default path (one within one
colour level on 0.2 % of its pixels). A case study
may draw them in a worker process (:mod:`mimoilc.studies._render`; the functions below then
hand a figure over when called with a path that its staged outputs handed out).
"""

from __future__ import annotations

import contextvars
import functools
from pathlib import Path

import numpy as np

from mimoilc._files import atomic_path
from mimoilc.plots._speed import (  # noqa: F401 - PNG_OPTIONS, MAX_POINTS, _thin: tests, users
    MAX_POINTS,
    PNG_OPTIONS,
    _lean_ticks,
    _quiet_minor,
    _savefig,
    _thin,
    forget_fonts,
    reopen_fonts,
    warm_up,
)

__all__ = ["plot_curves", "plot_trial_norms", "plot_signals", "plot_bode", "plot_distribution",
           "import_matplotlib", "warm_up", "forget_fonts", "reopen_fonts"]


def import_matplotlib():
    """Import matplotlib with its file backend (Agg), as every plotting function does first.

    The import takes a good part of a second; a caller that times its steps calls this where
    the figures it draws are accounted for.

    Returns
    -------
    module
        ``matplotlib.pyplot``.

    Examples
    --------
    >>> import_matplotlib().get_backend().lower()
    'agg'
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


_plt = import_matplotlib

#: Set by a case study's figure renderer (:mod:`mimoilc.studies._render`): a callable
#: ``(plot, path, args, kwargs) -> bool`` that may take a figure over (draw it in its worker
#: process into ``path``, a temporary file it handed out); ``None``: draw here.
_HANDOVER: contextvars.ContextVar = contextvars.ContextVar("mimoilc_plots_handover",
                                                           default=None)


def _may_hand_over(plot):
    """Let an active renderer take ``plot``'s figure over (see :data:`_HANDOVER`)."""

    @functools.wraps(plot)
    def wrapper(path, *args, **kwargs):
        handover = _HANDOVER.get()
        if handover is not None and handover(wrapper, path, args, kwargs):
            return Path(path)
        return plot(path, *args, **kwargs)

    return wrapper



def _finish(plt, fig, ax, path, xlabel, ylabel, title) -> Path:
    """Labels, grid, legend; write the PNG and close the figure."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, y=1.0)  # a fixed y: matplotlib does not measure the ticks for it
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    _quiet_minor(ax)
    fig.subplots_adjust(left=0.14, right=0.97, bottom=0.12, top=0.91)
    _lean_ticks(ax)  # after the layout: the number of ticks depends on the axes' size
    _savefig(fig, path, 120)
    plt.close(fig)
    return Path(path)


@_may_hand_over
def plot_curves(path, freq, curves: dict, *, xlabel="frequency [Hz]", ylabel="",
                title="", logy=True, hline=None, vlines=None, ylim=None) -> Path:
    """Several curves over frequency (log x axis), written to a PNG.

    Parameters
    ----------
    path : str or Path
        The PNG to write.
    freq : ndarray, shape (n_freq,)
        Frequencies, in the unit of ``xlabel`` (Hz by default); points at ``freq <= 0`` are
        not drawn (log axis).
    curves : dict
        Label -> ndarray, shape (n_freq,).
    xlabel, ylabel, title : str
        Axis labels (with units) and title.
    logy : bool
        Log y axis (else linear).
    hline : float, optional
        A reference level (e.g. 1 for a convergence criterion).
    vlines : dict, optional
        Label -> frequency of a vertical marker line.
    ylim : (float, float), optional
        y axis limits.

    Returns
    -------
    Path
        ``path``.

    Examples
    --------
    >>> import os, tempfile
    >>> import numpy as np
    >>> folder = tempfile.mkdtemp()
    >>> f = np.logspace(-1, 2, 50)
    >>> out = plot_curves(os.path.join(folder, "e3.png"), f, {"E3": 0.5 + 0 * f}, hline=1.0,
    ...                   ylabel="sigma_max", title="E3")
    >>> out.name, out.stat().st_size > 0
    ('e3.png', True)
    """
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4.2))
    m = freq > 0
    if curves:  # set each scale once (every loglog call would set it, and its ticks, anew)
        ax.set_xscale("log")
        ax.set_yscale("log" if logy else "linear")
    for label, y in curves.items():
        ax.plot(*_thin(freq[m], np.asarray(y)[m]), label=label)
    if hline is not None:
        ax.axhline(hline, color="k", ls="--", lw=0.8, label=f"level {hline:g}")
    for label, f in (vlines or {}).items():
        ax.axvline(f, color="grey", ls=":", lw=1.0, label=label)
    if ylim is not None:
        ax.set_ylim(*ylim)
    return _finish(plt, fig, ax, path, xlabel, ylabel, title)


@_may_hand_over
def plot_trial_norms(path, norms: dict, *, ylabel="||e_j||_2", title="") -> Path:
    """Error norm over trials for several designs (log y), written to a PNG.

    A diverged run simply ends early (give the norms it has).

    Parameters
    ----------
    path : str or Path
        The PNG to write.
    norms : dict
        Label -> sequence of ``||e_j||_2``, trial 0 first (lengths may differ).
    ylabel, title : str
        y axis label and title.

    Returns
    -------
    Path
        ``path``.

    Examples
    --------
    >>> import os, tempfile
    >>> import numpy as np
    >>> folder = tempfile.mkdtemp()
    >>> out = plot_trial_norms(os.path.join(folder, "norms.png"),
    ...                        {"halving": 0.5 ** np.arange(10), "diverged": [1.0, 3.0, 9.0]})
    >>> out.name
    'norms.png'
    """
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4.2))
    if norms:
        ax.set_yscale("log")
    for label, y in norms.items():
        y = np.asarray(y, dtype=float)
        ax.plot(np.arange(y.size), y, "o-", ms=3, label=label)
    return _finish(plt, fig, ax, path, "trial j [-]", ylabel, title)


@_may_hand_over
def plot_signals(path, t, signals: dict, *, ylabels=(), title="") -> Path:
    """Time signals, one subplot per channel, written to a PNG.

    Parameters
    ----------
    path : str or Path
        The PNG to write.
    t : ndarray, shape (N,)
        Time [s].
    signals : dict
        Label -> ndarray, shape (N, n_channels) (the same channels for every label).
    ylabels : sequence of str
        One per channel (with units); ``"channel k"`` where missing.
    title : str
        Title of the first panel.

    Returns
    -------
    Path
        ``path``.

    Examples
    --------
    >>> import os, tempfile
    >>> import numpy as np
    >>> folder = tempfile.mkdtemp()
    >>> t = np.arange(100) * 1e-3
    >>> e = np.column_stack([np.sin(20 * t), np.cos(20 * t)])
    >>> plot_signals(os.path.join(folder, "e.png"), t, {"trial 0": e, "trial 5": 0.1 * e},
    ...              ylabels=("x [m]", "phi [rad]")).name
    'e.png'
    """
    plt = _plt()
    n_ch = next(iter(signals.values())).shape[1]
    fig, axes = plt.subplots(n_ch, 1, figsize=(7, 2.4 * n_ch + 0.6), sharex=True, squeeze=False)
    for label, y in signals.items():
        for c in range(n_ch):
            axes[c, 0].plot(*_thin(t, y[:, c]), label=label, lw=1.0)
    for c in range(n_ch):
        axes[c, 0].set_ylabel(ylabels[c] if c < len(ylabels) else f"channel {c + 1}")
        axes[c, 0].grid(True, alpha=0.3)
        axes[c, 0].legend(fontsize=7)
    axes[-1, 0].set_xlabel("time [s]")
    axes[0, 0].set_title(title, y=1.0)
    h = 2.4 * n_ch + 0.6
    fig.subplots_adjust(left=0.16, right=0.97, bottom=0.45 / h + 0.02, top=1 - 0.35 / h,
                        hspace=0.12)
    _lean_ticks(*axes.flat)  # after the layout: the number of ticks depends on the axes' size
    _savefig(fig, path, 120)
    plt.close(fig)
    return Path(path)


@_may_hand_over
def plot_bode(path, freq, responses: dict, *, in_names=(), out_names=(), title="",
              mag_unit="") -> Path:
    """Bode magnitude (log-log) and phase of MIMO responses, written to a PNG.

    One column per input, a magnitude and a phase row per output.

    Parameters
    ----------
    path : str or Path
        The PNG to write.
    freq : ndarray, shape (n_freq,)
        Frequencies [Hz]; points at ``freq <= 0`` are not drawn.
    responses : dict
        Label -> complex ndarray, shape (n_freq, p, q) (the same shape for every label).
    in_names, out_names : sequence of str
        Names of the inputs and outputs (numbers where missing).
    title : str
        Figure title.
    mag_unit : str
        Unit of the magnitude axis, e.g. ``"[m/N]"``.

    Returns
    -------
    Path
        ``path``.

    Examples
    --------
    >>> import os, tempfile
    >>> import numpy as np
    >>> folder = tempfile.mkdtemp()
    >>> from mimoilc import StateSpaceModel
    >>> sp = StateSpaceModel([[0.5]], [[1.0]], [[0.5]], [[0.0]], 1e-3)
    >>> f = np.logspace(0, 2.6, 80)                        # Hz
    >>> H = sp.freqresp(2 * np.pi * f * sp.Ts)             # rad/sample
    >>> plot_bode(os.path.join(folder, "sp.png"), f, {"SP": H}, mag_unit="[m/N]").name
    'sp.png'
    """
    plt = _plt()
    first = next(iter(responses.values()))
    p, q = first.shape[1:]
    fig, axes = plt.subplots(2 * p, q, figsize=(4.2 * q, 2.6 * 2 * p), sharex=True,
                             squeeze=False)
    m = freq > 0
    axes[0, 0].set_xscale("log")  # shared by all; each scale set once, not per curve
    for i in range(p):
        for j in range(q):
            axes[2 * i, j].set_yscale("log")
    for label, H in responses.items():
        for i in range(p):
            for j in range(q):
                h = H[m, i, j]
                f, mag, ph = _thin(freq[m], np.abs(h), np.degrees(np.unwrap(np.angle(h))))
                axes[2 * i, j].plot(f, mag, label=label, lw=1.0)
                axes[2 * i + 1, j].plot(f, ph, label=label, lw=1.0)
    for i in range(p):
        for j in range(q):
            name = (f"{out_names[i] if i < len(out_names) else i + 1} / "
                    f"{in_names[j] if j < len(in_names) else j + 1}")
            axes[2 * i, j].set_title(name, fontsize=9, y=1.0)
            axes[2 * i, j].set_ylabel(f"magnitude {mag_unit}".strip())
            axes[2 * i + 1, j].set_ylabel("phase [deg]")
            for a in (axes[2 * i, j], axes[2 * i + 1, j]):
                a.grid(True, which="both", alpha=0.3)
                _quiet_minor(a)
    axes[0, 0].legend(fontsize=7)
    for j in range(q):
        axes[-1, j].set_xlabel("frequency [Hz]")
    fig.suptitle(title)
    h = 2.6 * 2 * p
    fig.subplots_adjust(left=0.75 / (4.2 * q) + 0.04, right=0.98, bottom=0.5 / h + 0.01,
                        top=1 - 0.8 / h, wspace=0.3, hspace=0.35)
    _lean_ticks(*axes.flat)  # after the layout: the number of ticks depends on the axes' size
    _savefig(fig, path, 110)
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
        ``path``.

    Examples
    --------
    >>> import os, tempfile
    >>> import numpy as np
    >>> folder = tempfile.mkdtemp()
    >>> rho = {"ZPETC": [0.2, 0.5, 0.9, None], "H-infinity": [0.3, 0.4, 1.2]}
    >>> plot_distribution(os.path.join(folder, "rho.png"), rho, xlabel="spectral radius").name
    'rho.png'
    """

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
