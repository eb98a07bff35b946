"""The drawing shortcuts behind :mod:`mimoilc.plots` (the same pixels, far less work).

Fixed margins instead of ``tight_layout``; no labels on minor ticks; curves thinned to each pixel
column's extremes (:func:`_thin`); ticks and grid lines with far fewer matplotlib objects
(:func:`_lean_ticks`), the labelled ticks made up front as copies of the axis' first one
(:func:`_more_ticks`); PNGs encoded without row filters at zlib level 3, as RGB when opaque
(:mod:`mimoilc.plots._png`); one mathtext parser per thread (:func:`_mathtext`: log tick labels
parsed once, not once per figure) and one Agg renderer per figure size (text extents measured
once), which keeps the fonts' line metrics, the strings' glyph layouts and the glyphs' bitmaps
it has drawn (:mod:`mimoilc.plots._text`).
"""

from __future__ import annotations

import functools
import os
import sys
import threading
from pathlib import Path

import numpy as np

from mimoilc._files import atomic_path
from mimoilc.plots._png import PNG_OPTIONS, _Discard, _write_png
from mimoilc.plots._text import _FontHeights, _Glyphs, _TextShapes

__all__ = ["warm_up", "forget_fonts", "reopen_fonts"]

#: Points per curve above which :func:`_thin` keeps only each pixel column's extremes.
MAX_POINTS = 1600


def _thin(x: np.ndarray, *ys: np.ndarray, n_cols: int = MAX_POINTS // 2):
    """``x`` and ``ys`` reduced to the first, min and max and last point of each of ``n_cols``
    equal slices (the envelope a line plot shows), unchanged if already short.

    Vectorised: the slices (lengths differ by at most one) are the rows of one padded index
    array, so the cost is a few array passes, not a Python loop over the columns.
    """
    x = np.asarray(x)
    ys = tuple(np.asarray(y) for y in ys)
    if x.size <= 2 * n_cols:
        return (x,) + ys
    edges = np.linspace(0, x.size, n_cols + 1).astype(int)
    start, length = edges[:-1], np.diff(edges)
    offs = np.arange(length.max())
    idx = start[:, None] + offs[None, :]
    pad = offs[None, :] >= length[:, None]
    idx[pad] = (start[:, None] + length[:, None] - 1).repeat(offs.size, axis=1)[pad]
    rows = np.arange(n_cols)
    keep = [np.array([0, x.size - 1]), start, edges[1:] - 1]
    for y in ys:
        seg = y[idx]  # padding repeats each slice's last point: extremes unchanged
        keep += [idx[rows, np.argmin(seg, axis=1)], idx[rows, np.argmax(seg, axis=1)]]
    keep = np.unique(np.concatenate(keep))
    return (x[keep],) + tuple(y[keep] for y in ys)


def _savefig(fig, path, dpi: int) -> None:
    """``fig.savefig`` with :data:`PNG_OPTIONS` for a PNG (other formats as matplotlib does).

    The file is written to a temporary name and renamed (:func:`mimoilc._files.atomic_path`).
    For a PNG the Agg renderer is made here, at the saving ``dpi`` (the one ``savefig`` would
    make and then reuses), and given the process' one mathtext parser (:func:`_mathtext`);
    ``savefig`` then draws the figure into it (its ``rgba`` format: the same drawing, no
    file) and :func:`_write_png` encodes its pixels.
    """
    png = Path(os.fspath(path)).suffix.lower() in ("", ".png")
    canvas = fig.canvas
    if png and hasattr(canvas, "get_renderer"):
        if fig.dpi != dpi:
            fig.set_dpi(dpi)
        key = (*canvas.get_width_height(physical=True), fig.dpi)
        shared = _LOCAL.__dict__.setdefault("renderers", {})
        renderer = shared.get(key)
        if renderer is not None and getattr(canvas, "_lastKey", None) is None:
            canvas.renderer, canvas._lastKey = renderer, key
        renderer = canvas.get_renderer()
        if hasattr(renderer, "mathtext_parser"):
            renderer.mathtext_parser = _mathtext()
        if len(shared) < 8:
            shared.setdefault(key, renderer)
        # the fonts' line metrics, read once per font and size for this figure (matplotlib 3.11
        # asks the renderer for them when it has this method; older ones read them themselves)
        renderer._get_font_height_metrics = _FontHeights(renderer.dpi)
        if "draw_text" not in vars(renderer) and _TextShapes.fits(renderer):
            renderer.draw_text = _TextShapes(renderer)
        if "_draw_text_glyphs_and_boxes" not in vars(renderer) and _Glyphs.fits(renderer):
            renderer._draw_text_glyphs_and_boxes = _Glyphs(renderer)
        if hasattr(renderer, "buffer_rgba"):
            fig.savefig(_Discard(), format="rgba", dpi=dpi)
            rgba = np.asarray(canvas.get_renderer().buffer_rgba())
            if rgba.ndim == 3 and rgba.shape[2] == 4:
                with atomic_path(path) as tmp:  # a failed write leaves the old file
                    _write_png(tmp, rgba, fig.dpi)
                return
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, **({"format": "png", "pil_kwargs": dict(PNG_OPTIONS)} if png
                                     else {}))


#: One Agg renderer per (width, height, dpi) and thread, shared by the figures of that size:
#: matplotlib caches text extents per renderer, so tick and axis labels that recur are measured
#: once (per thread: figures drawn at the same time never share a renderer).
_LOCAL = threading.local()


def _mathtext():
    """One mathtext parser for every figure drawn by this thread.

    matplotlib gives each renderer (each figure) its own parser, whose cache of parsed
    expressions dies with the figure: every log axis' tick labels (``10^{-3}``, in mathtext) were
    parsed anew for every figure, about a third of a Bode figure's drawing time. Shared, each
    label is parsed once per size and dpi (the parser's cache holds 50). Per thread, because a
    parsed expression holds matplotlib's fonts, which are per thread (FreeType objects used from
    two threads at once fail, e.g. ``FT_Load_Glyph ... too many hints``).
    """
    parser = getattr(_LOCAL, "mathtext", None)
    if parser is None:
        from matplotlib.mathtext import MathTextParser

        parser = _LOCAL.mathtext = MathTextParser("path")
    return parser


def forget_fonts() -> None:
    """Drop the fonts and parsers this process inherited (a forked child, before drawing).

    matplotlib reads glyphs from the font files through open file descriptors, and a forked
    child shares each descriptor's file offset with its parent: two processes loading glyphs
    from the same inherited font at once read each other's positions (``FT_Load_Glyph ...
    invalid outline`` or ``too many hints`` in either process). After this call the child
    opens its own files: matplotlib's font cache, its mathtext parse cache and this thread's
    shared renderers and parser (which hold fonts) are emptied. Nothing is imported.

    Examples
    --------
    >>> forget_fonts()
    """
    global _LOCAL
    _LOCAL = threading.local()
    for module, owner, name in (("matplotlib.font_manager", None, "_get_font"),
                                ("matplotlib.mathtext", "MathTextParser", "_parse_cached")):
        mod = sys.modules.get(module)
        obj = getattr(mod, owner, None) if owner else mod
        clear = getattr(getattr(obj, name, None), "cache_clear", None)
        if clear is not None:
            clear()


#: The font files :func:`reopen_fonts` gives a process its own descriptions of.
FONT_SUFFIXES = (".ttf", ".otf", ".ttc", ".afm", ".pfa", ".pfb")


def reopen_fonts() -> bool:
    """Give this (forked) process its own open file descriptions of the font files it inherited.

    The cheap alternative to :func:`forget_fonts` for a process forked from one that has drawn
    (the figure worker's helper): every descriptor of a font file opened for reading is replaced
    (``dup2``, same number, same offset) by a fresh ``open`` of the same file, whose offset is
    this process' alone. The fonts, their glyph caches and the parsed tick labels stay usable,
    nothing is parsed or loaded again. Linux only (``/proc/self/fd``).

    Returns
    -------
    bool
        ``True`` if every font descriptor was replaced; ``False`` (nothing to rely on: call
        :func:`forget_fonts`) where ``/proc/self/fd`` is missing or a replacement failed.

    Examples
    --------
    >>> isinstance(reopen_fonts(), bool)
    True
    """
    import fcntl

    fds = "/proc/self/fd"
    try:
        names = os.listdir(fds)
    except OSError:
        return False
    for name in names:
        fd = int(name)
        try:
            path = os.readlink(f"{fds}/{name}")
            if (not path.lower().endswith(FONT_SUFFIXES)
                    or fcntl.fcntl(fd, fcntl.F_GETFL) & os.O_ACCMODE != os.O_RDONLY):
                continue
            fresh = os.open(path, os.O_RDONLY | os.O_CLOEXEC)
        except OSError:
            continue  # (the listing's own descriptor, or one closed meanwhile)
        try:
            os.lseek(fresh, os.lseek(fd, 0, os.SEEK_CUR), os.SEEK_SET)
            os.dup2(fresh, fd, inheritable=os.get_inheritable(fd))
        except OSError:
            return False
        finally:
            os.close(fresh)
    return True


def warm_up() -> None:
    """Load now what the first figure would load (mathtext grammar, default font).

    A worker process waiting for its first figure calls it: the grammar, the font and a
    log-axis tick label at both dpis the figures use are then ready.

    Examples
    --------
    >>> warm_up()
    """
    import matplotlib as mpl
    from matplotlib.font_manager import FontProperties

    prop = FontProperties(size=mpl.rcParams["xtick.labelsize"])
    for dpi in (110, 120):
        _mathtext().parse(r"$\mathdefault{10^{0}}$", dpi, prop)


def _quiet_minor(ax) -> None:
    """No labels on minor ticks (log axes label them when a decade is short)."""
    from matplotlib.ticker import NullFormatter

    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.yaxis.set_minor_formatter(NullFormatter())


def _lean_ticks(*axs) -> None:
    """The same ticks and grid lines on ``axs``, with far fewer matplotlib objects.

    Call it last, when the limits are final, with all the axes that share an axis (shared
    axes share their locators). matplotlib draws every tick as its own ``Tick`` (five artists,
    created one by one, most of a Bode figure's drawing time): a log axis has eight minor
    ticks a decade, and every locator also returns locations outside the view, which get a
    ``Tick`` that is never drawn. Here the major locators become a ``FixedLocator`` of the
    drawn locations, and the (unlabelled) minor ticks, styled by the axis' own minor-tick
    template, become one marker line and one grid line (segments split by NaN) per axis, the
    minor locators a ``NullLocator``. Minor ticks with labels are left alone. The labelled
    major ticks the draw needs are made here, as copies of the axis' template
    (:func:`_more_ticks`). The major ticks of an axis that shows no tick labels (the inner
    axes of a shared axis) become lines in the same way, styled by its major-tick template
    (grid lines before marks, as a ``Tick`` draws them); that axis gets its own (null) major
    locator, the axes sharing it keep theirs.
    """
    from matplotlib.axis import Ticker
    from matplotlib.ticker import FixedLocator, NullFormatter, NullLocator

    todo, major, bare = [], [], []
    for ax in axs:
        for axis, which in ((ax.xaxis, "x"), (ax.yaxis, "y")):
            loc = axis.get_major_locator()
            if not isinstance(loc, (NullLocator, FixedLocator)):
                # matplotlib makes a Tick for every location its locator returns, also those
                # outside the view that it never draws: keep only the drawn ones
                locs = _in_view(axis, axis.get_majorticklocs())
                (bare if _unlabelled(axis, locs) else major).append((ax, axis, which, locs))
            if (isinstance(axis.get_minor_locator(), NullLocator)
                    or not isinstance(axis.get_minor_formatter(), NullFormatter)):
                continue
            # the minor locations matplotlib would draw (without those of major ticks)
            todo.append((ax, axis, which, _in_view(axis, axis.get_minorticklocs())))
    for _, axis, _, locs in major:
        if locs.size >= 2:  # (a linear formatter's decimals need two locations)
            axis.set_major_locator(FixedLocator(locs))
        _more_ticks(axis, len(axis.get_majorticklocs()))
    for ax, axis, which, locs in bare:  # before the minor lines, as matplotlib draws them
        tpl = axis.get_major_ticks(1)[0]
        axis.major = Ticker()  # its own: a shared axis' other axes keep their ticks
        axis.set_major_locator(NullLocator())
        axis.set_major_formatter(NullFormatter())
        if locs.size:
            ax.add_artist(_group_class()(_tick_lines(ax, which, locs, tpl, grid_first=True),
                                         axis.get_zorder()))
    for ax, axis, which, locs in todo:
        axis.set_minor_locator(NullLocator())
        if not locs.size:
            continue
        tpl = axis.get_minor_ticks(1)[0]  # the styled template matplotlib would copy
        ax.add_artist(_group_class()(_tick_lines(ax, which, locs, tpl), axis.get_zorder()))


#: The parts of a ``Tick`` (the artists :func:`_clone_tick` copies one by one).
TICK_PARTS = ("tick1line", "tick2line", "gridline", "label1", "label2")


def _more_ticks(axis, n: int) -> None:
    """Give ``axis`` ``n`` major ticks now, copies of its first (:func:`_clone_tick`).

    matplotlib makes the ticks a draw needs one by one, each a new ``Tick`` (five artists
    built from the rcParams) then styled as the first one (``Axis._copy_tick_props``, whose
    ``Line2D.update_from`` deep-copies the marker): about 1.4 ms a tick. A copy of the first
    costs an eighth of that (measured); the draw finds the ticks it needs and makes none.
    Nothing is done where a tick's parts are not the artists this copies (another
    matplotlib: it then makes its ticks itself).
    """
    ticks = axis.majorTicks  # (a list once read: matplotlib makes the first tick lazily)
    if not isinstance(ticks, list) or not ticks or len(ticks) >= n:
        return
    tpl = ticks[0]
    if not _clonable(tpl):
        return
    while len(ticks) < n:
        ticks.append(_clone_tick(tpl))


def _clonable(tick) -> bool:
    """``tick`` has the parts and state :func:`_clone_tick` copies (matplotlib >= 3.7)."""
    from matplotlib.lines import Line2D
    from matplotlib.text import Text

    if not hasattr(tick, "_callbacks"):
        return False
    for name in TICK_PARTS:
        part = getattr(tick, name, None)
        if not isinstance(part, Text if name.startswith("label") else Line2D):
            return False
        if not hasattr(part, "_callbacks") or getattr(part, "_bbox_patch", None) is not None:
            return False
    return True


def _clone_tick(tpl):
    """A new ``Tick`` like ``tpl``: what ``axis._get_tick`` then ``axis._copy_tick_props(tpl,
    new)`` make (those copy every property of ``tpl`` and its parts, including the transforms
    and the marker object), for an eighth of the work.

    Each artist is a shallow copy (``copy.copy``: matplotlib's ``__getstate__``, without the
    stale callback) with its own callback registry, sticky edges and font properties (what
    could be changed in place); the data and text that differ per tick are set anew by the
    draw (``update_position``, ``set_text``), which replaces them rather than changing them.
    """
    import copy

    from matplotlib.cbook import CallbackRegistry

    def one(artist):
        new = copy.copy(artist)
        new._callbacks = CallbackRegistry(signals=["pchanged"])
        if getattr(artist, "_sticky_edges", None) is not None:
            new._sticky_edges = None
            new.sticky_edges.x[:] = list(artist._sticky_edges.x)
            new.sticky_edges.y[:] = list(artist._sticky_edges.y)
        if hasattr(artist, "_fontproperties"):
            new._fontproperties = artist._fontproperties.copy()
        return new

    tick = one(tpl)
    for name in TICK_PARTS:
        setattr(tick, name, one(getattr(tpl, name)))
    return tick


def _unlabelled(axis, locs) -> bool:
    """``axis`` shows neither major tick labels nor an offset text at ``locs``."""
    tpl = axis.get_major_ticks(1)[0]
    if tpl.label1.get_visible() or tpl.label2.get_visible():
        return False
    if not axis.offsetText.get_visible():
        return True
    fmt = axis.get_major_formatter()
    fmt.set_locs(locs)
    return not fmt.get_offset()


def _tick_lines(ax, which: str, locs, tpl, grid_first: bool = False) -> list:
    """The tick marks and grid lines of ``tpl`` (a ``Tick``) at ``locs``, as two ``Line2D``."""
    from matplotlib.lines import Line2D

    transform = ax.get_xaxis_transform if which == "x" else ax.get_yaxis_transform
    mark = grid = None
    if tpl.tick1line.get_visible():
        mark = Line2D([], [])
        mark.update_from(tpl.tick1line)
        zeros = np.zeros_like(locs)
        mark.set_data((locs, zeros) if which == "x" else (zeros, locs))
        mark.set_transform(transform("tick1"))
        mark.set_clip_on(False)
    if tpl.gridline.get_visible():
        grid = Line2D([], [])
        grid.update_from(tpl.gridline)
        seg = np.column_stack([locs, locs, np.full_like(locs, np.nan)]).ravel()
        span = np.tile([0.0, 1.0, np.nan], locs.size)
        grid.set_data((seg, span) if which == "x" else (span, seg))
        grid.set_transform(transform("grid"))
        grid.set_clip_path(ax.patch)
    return [p for p in ((grid, mark) if grid_first else (mark, grid)) if p is not None]


def _in_view(axis, locs) -> np.ndarray:
    """The ``locs`` inside ``axis``' view, by matplotlib's own test (in the axis' scale, with a
    relative tolerance of 1e-10)."""
    locs = np.asarray(locs, dtype=float)
    lo, hi = sorted(axis.get_view_interval())
    tr = axis.get_transform()
    a, b = tr.transform([lo, hi])
    if not locs.size:
        return locs
    with np.errstate(all="ignore"):
        t = tr.transform(locs)
    tol = (b - a) * 1e-10
    return locs[np.isfinite(t) & (t >= a - tol) & (t <= b + tol)]


@functools.cache
def _group_class():
    from matplotlib.artist import Artist

    class Group(Artist):
        """Draws its lines in order; not a Line2D, so a legend's "best" place ignores it as
        it ignores ticks and grid lines."""

        def __init__(self, parts, zorder):
            super().__init__()
            self._parts = parts
            self.set_zorder(zorder)

        def set_figure(self, fig):
            super().set_figure(fig)
            for p in self._parts:
                p.set_figure(fig)

        def draw(self, renderer):
            for p in self._parts:
                p.draw(renderer)

    return Group
