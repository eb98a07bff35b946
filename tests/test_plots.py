"""The figures' speed-ups draw what matplotlib would: the envelope thinning against a naive loop,
the batched minor ticks against matplotlib's own minor ticks (positions and pixels)."""

from __future__ import annotations

import numpy as np
import pytest

from mimoilc import plots

matplotlib = pytest.importorskip("matplotlib")
matplotlib.use("Agg")


def _thin_naive(x, *ys, n_cols):
    """The envelope one slice at a time (the definition)."""
    x = np.asarray(x)
    if x.size <= 2 * n_cols:
        return (x,) + tuple(np.asarray(y) for y in ys)
    edges = np.linspace(0, x.size, n_cols + 1).astype(int)
    keep = [0, x.size - 1]
    for y in ys:
        for a, b in zip(edges[:-1], edges[1:]):
            seg = np.asarray(y)[a:b]
            keep += [a, a + int(np.argmin(seg)), a + int(np.argmax(seg)), b - 1]
    idx = np.unique(keep)
    return (x[idx],) + tuple(np.asarray(y)[idx] for y in ys)


@pytest.mark.parametrize("n", [10, 1601, 2001, 4999, 20000])
def test_thin_keeps_each_slices_extremes_like_the_naive_loop(n):
    rng = np.random.default_rng(n)
    x = np.arange(n) * 1e-3
    y1 = np.cumsum(rng.standard_normal(n))
    y2 = np.sin(x * 50) + 0.01 * rng.standard_normal(n)
    y2[n // 3] = np.nan if n > 100 else y2[n // 3]  # argmin/argmax pick a NaN first
    y1[n // 2: n // 2 + 5] = y1[n // 2]  # ties: the first occurrence
    got = plots._thin(x, y1, y2, n_cols=800)
    want = _thin_naive(x, y1, y2, n_cols=800)
    assert len(got) == 3
    for g, w in zip(got, want):
        np.testing.assert_array_equal(g, w)
    if n > 4000:
        assert got[0].size < n  # something was dropped
        assert np.nanmax(got[1]) == np.nanmax(y1) and np.nanmin(got[2]) == np.nanmin(y2)


def _locs_matplotlib_draws(ax, which="minor"):
    """Tick positions matplotlib itself would draw (its Axis._update_ticks)."""
    out = []
    for axis in (ax.xaxis, ax.yaxis):
        ticks = axis._update_ticks()
        pool = axis.minorTicks if which == "minor" else axis.majorTicks
        locs = {t.get_loc() for t in ticks if t in pool}
        out.append(np.sort(np.asarray(sorted(locs), dtype=float)))
    return out


def _figure(logy=True):
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, sharex=True)
    f = np.logspace(-0.3, 2.7, 200)
    axes[0].loglog(f, 1 / f ** 2)
    (axes[1].loglog if logy else axes[1].semilogx)(f, np.sin(f))
    for a in axes:
        a.grid(True, which="both", alpha=0.3)
        plots._quiet_minor(a)
    fig.canvas.draw()  # final limits
    return plt, fig, axes


def test_lean_ticks_are_at_matplotlibs_minor_tick_positions():
    plt, fig, axes = _figure()
    want = [_locs_matplotlib_draws(a) for a in axes]
    want_major = [_locs_matplotlib_draws(a, "major") for a in axes]
    created = [len(a.xaxis.majorTicks) + len(a.yaxis.majorTicks) for a in axes]
    assert not axes[0].xaxis.get_major_ticks(1)[0].label1.get_visible()  # (shared x)
    plots._lean_ticks(*axes)
    groups = [[c._parts for c in a.get_children() if hasattr(c, "_parts")] for a in axes]
    # the major ticks: the same drawn locations, and no Tick made for an undrawn one; the top
    # axes' x axis shows no labels: its major ticks are lines (grid, then marks), no Tick
    for a, (wx, wy), g, bare in zip(axes, want_major, groups, (True, False)):
        if bare:
            assert len(a.xaxis.get_majorticklocs()) == 0
            grid, mark = g.pop(0)
            np.testing.assert_allclose(np.sort(mark.get_xdata()), wx)
            x = grid.get_xdata()
            np.testing.assert_allclose(np.sort(x[np.isfinite(x)][::2]), wx)
        else:
            np.testing.assert_array_equal(np.sort(a.xaxis.get_majorticklocs()), wx)
        np.testing.assert_array_equal(np.sort(a.yaxis.get_majorticklocs()), wy)
    # the bottom axes keep their labelled x ticks although the top one's became lines
    assert axes[1].xaxis.get_majorticklocs().size == want_major[1][0].size > 0
    assert sum(wx.size + wy.size for wx, wy in want_major) < sum(created)
    for a, (wx, wy), g in zip(axes, want, groups):
        assert wx.size > 10 and wy.size > 5
        gx, gy = g
        np.testing.assert_allclose(np.sort(gx[0].get_xdata()), wx)  # tick marks
        np.testing.assert_allclose(np.sort(gy[0].get_ydata()), wy)
        grid_x = gx[1].get_xdata()
        np.testing.assert_allclose(np.sort(grid_x[np.isfinite(grid_x)][::2]), wx)
        # matplotlib no longer draws minor ticks of its own (no double marks)
        for axis in (a.xaxis, a.yaxis):
            assert not [t for t in axis._update_ticks() if t in axis.minorTicks]
    plt.close(fig)


def test_lean_ticks_render_the_same_pixels(tmp_path):
    from PIL import Image

    images = []
    for batched in (False, True):
        plt, fig, axes = _figure(logy=False)
        if batched:
            plots._lean_ticks(*axes)
        path = tmp_path / f"{batched}.png"
        fig.savefig(path, dpi=80)
        plt.close(fig)
        images.append(np.asarray(Image.open(path).convert("RGB"), dtype=int))
    a, b = images
    assert a.shape == b.shape
    differ = np.abs(a - b).max(axis=2)
    # anti-aliasing may round a level differently where lines cross; nothing visible moves
    assert differ.max() <= 2, differ.max()


def _log_figure(decades=(-8, 1)):
    """A log-log figure drawn with plain matplotlib (its own renderer and mathtext parser)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7, 4.2))
    ax = fig.subplots()
    f = np.logspace(-1, 2.7, 300)
    ax.loglog(f, np.logspace(*decades, 300), label="E3")
    ax.set_title("mathtext tick labels")
    ax.legend()
    return fig


def test_shared_mathtext_and_renderers_draw_the_same_pixels(tmp_path):
    """The process-wide mathtext parser and per-size renderers of ``_savefig`` change nothing:
    the same figure saved cold (matplotlib's default path), after other figures that filled the
    caches, and again, has the same pixels."""
    from matplotlib.image import imread

    fig = _log_figure()
    fig.savefig(tmp_path / "default.png", dpi=120)  # matplotlib alone
    for k, decades in enumerate([(-8, 1), (-3, 2), (-8, 1)]):
        plots._savefig(_log_figure(decades), tmp_path / f"shared{k}.png", 120)
    plots._savefig(_log_figure(), tmp_path / "other_dpi.png", 110)  # another renderer
    ref = imread(tmp_path / "default.png")
    assert np.array_equal(imread(tmp_path / "shared0.png"), ref)
    assert np.array_equal(imread(tmp_path / "shared2.png"), ref)
    assert not np.array_equal(imread(tmp_path / "shared1.png"), ref)  # the test can fail
    assert imread(tmp_path / "other_dpi.png").shape[:2] == (462, 770)
    assert plots._speed._mathtext()._parse_cached.cache_info().hits > 0


def test_figures_drawn_in_threads_do_not_share_a_renderer(tmp_path):
    """Two threads drawing figures of the same size at once get the pixels of one thread."""
    import threading

    from matplotlib.image import imread

    plots._savefig(_log_figure(), tmp_path / "alone.png", 120)
    errors = []

    def draw(k):
        try:
            for j in range(3):
                plots._savefig(_log_figure(), tmp_path / f"t{k}_{j}.png", 120)
        except Exception as exc:  # pragma: no cover - reported below
            errors.append(exc)

    threads = [threading.Thread(target=draw, args=(k,)) for k in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    ref = imread(tmp_path / "alone.png")
    for k in range(2):
        for j in range(3):
            assert np.array_equal(imread(tmp_path / f"t{k}_{j}.png"), ref), (k, j)


def test_the_shared_mathtext_parser_is_per_thread():
    """matplotlib's fonts are per thread, and a parsed expression holds fonts: a parser shared by
    two threads let one use the other's FreeType objects (``FT_Load_Glyph ... too many hints``
    after figures drawn in two threads)."""
    import threading

    from mimoilc.plots import _speed

    mine = _speed._mathtext()
    assert _speed._mathtext() is mine
    other = []
    t = threading.Thread(target=lambda: other.append(_speed._mathtext()))
    t.start()
    t.join()
    assert other and other[0] is not mine


def _pyplot_log_figure(transparent=False):
    """A log-log figure on matplotlib's Agg canvas (the canvas the plotting functions use)."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3))
    f = np.logspace(-1, 2.7, 300)
    ax.loglog(f, 1 / (1 + f ** 2), label="E3")
    ax.set_title("png")
    ax.legend()
    if transparent:
        fig.patch.set_alpha(0.0)
        ax.patch.set_alpha(0.3)
    return plt, fig


@pytest.mark.parametrize("transparent", [False, True])
def test_our_png_encoder_writes_matplotlibs_pixels_and_metadata(tmp_path, transparent):
    """``_savefig``'s own PNG (no row filters, RGB when opaque) holds the pixels, resolution and
    Software text of ``savefig``'s PNG (Pillow's encoder)."""
    from PIL import Image

    out = {}
    for ours in (False, True):
        plt, fig = _pyplot_log_figure(transparent)
        path = tmp_path / f"{ours}.png"
        if ours:
            plots._savefig(fig, path, 120)
        else:
            fig.savefig(path, dpi=120)
        plt.close(fig)
        out[ours] = Image.open(path)
        out[ours].load()
    ref, got = out[False], out[True]
    assert ref.mode == "RGBA" and got.mode == ("RGBA" if transparent else "RGB")
    a, b = np.asarray(ref), np.asarray(got.convert("RGBA"))
    assert a.shape == b.shape == (360, 600, 4)
    assert np.array_equal(a, b)
    assert (a[..., 3] < 255).any() == transparent  # (an opaque figure loses nothing as RGB)
    assert got.info["Software"] == ref.info["Software"]
    np.testing.assert_allclose(got.info["dpi"], ref.info["dpi"])
    assert got.info["dpi"][0] == pytest.approx(120, abs=0.02)


def test_png_bytes_round_trip_any_pixels():
    """Random pixels (opaque and not) come back unchanged through Pillow's PNG decoder."""
    import io

    from PIL import Image

    from mimoilc.plots import _png

    rng = np.random.default_rng(3)
    rgba = rng.integers(0, 256, size=(37, 53, 4), dtype=np.uint8)
    opaque = rgba.copy()
    opaque[..., 3] = 255
    for pixels, mode in ((rgba, "RGBA"), (opaque, "RGB")):
        im = Image.open(io.BytesIO(_png._png_bytes(pixels, 96)))
        assert im.mode == mode and im.size == (53, 37)
        assert np.array_equal(np.asarray(im.convert("RGBA")), pixels)


def _same_property(a, b) -> bool:
    """Two artist property values equal (arrays, transforms, markers, paths by value)."""
    from matplotlib.markers import MarkerStyle
    from matplotlib.path import Path as MplPath
    from matplotlib.transforms import BboxBase, Transform

    if isinstance(a, BboxBase) and isinstance(b, BboxBase):
        return np.array_equal(a.get_points(), b.get_points(), equal_nan=True)
    if isinstance(a, Transform) and isinstance(b, Transform):
        return np.array_equal(a.get_matrix(), b.get_matrix()) and type(a) is type(b)
    if isinstance(a, MarkerStyle) and isinstance(b, MarkerStyle):
        return (a.get_marker() == b.get_marker() and a.get_fillstyle() == b.get_fillstyle()
                and _same_property(a.get_path(), b.get_path())
                and _same_property(a.get_transform(), b.get_transform()))
    if isinstance(a, MplPath) and isinstance(b, MplPath):
        return np.array_equal(a.vertices, b.vertices, equal_nan=True)
    if isinstance(a, (np.ndarray, list, tuple)) and not isinstance(a, str):
        try:
            return np.array_equal(np.asarray(a), np.asarray(b), equal_nan=True)
        except (TypeError, ValueError):
            return len(a) == len(b) and all(_same_property(x, y) for x, y in zip(a, b))
    if hasattr(a, "get_window_extent") or callable(a):  # (a figure, an axes: the same one)
        return a is b
    return bool(a == b)


@pytest.mark.parametrize("which", ["x", "y"])
def test_cloned_tick_has_the_properties_of_the_tick_matplotlib_makes(which):
    """``_clone_tick`` of an axis' first tick against ``Axis._get_tick`` +
    ``Axis._copy_tick_props`` (what matplotlib does when a draw needs one more tick)."""
    import matplotlib.pyplot as plt

    from mimoilc.plots import _speed

    fig, ax = plt.subplots()
    ax.set_xscale("log")
    ax.grid(True, which="both", alpha=0.3)
    ax.tick_params(labelsize=7, colors="tab:red")
    axis = ax.xaxis if which == "x" else ax.yaxis
    tpl = axis.get_major_ticks(1)[0]
    tpl.update_position(3.0)
    assert _speed._clonable(tpl)
    ref = axis._get_tick(major=True)
    axis._copy_tick_props(tpl, ref)
    new = _speed._clone_tick(tpl)
    for tick in (ref, new):  # as the draw does for each tick it uses
        tick.update_position(4.0)
        tick.label1.set_text("4")
    for got, want in [(new, ref)] + [(getattr(new, n), getattr(ref, n)) for n in _speed.TICK_PARTS]:
        assert type(got) is type(want)
        pg, pw = got.properties(), want.properties()
        assert pg.keys() == pw.keys()
        for key in pw:
            if key in ("children", "tightbbox", "window_extent"):
                continue
            assert _same_property(pg[key], pw[key]), (type(want).__name__, key)
        if got is not new:  # its own state: changing the copy leaves the template alone
            assert got._callbacks is not getattr(tpl, _part_name(tpl, got, new))._callbacks
    new.label1.set_fontsize(20)
    new.update_position(5.0)
    assert tpl.label1.get_fontsize() == 7 and tpl.get_loc() == 3.0
    plt.close(fig)


def _part_name(tpl, part, tick):
    from mimoilc.plots import _speed

    return next(n for n in _speed.TICK_PARTS if getattr(tick, n) is part)


def _bode_inputs():
    f = np.logspace(-1, 2.5, 500)
    s = 2j * np.pi * f
    H = np.empty((f.size, 2, 2), complex)
    for i in range(2):
        for j in range(2):
            H[:, i, j] = (1 + i) / (s * (s + 3 + j) + 40)
    return f, {"P": H, "Phat": 1.1 * H}


def test_plot_bode_with_cloned_ticks_has_the_pixels_of_matplotlibs_ticks(tmp_path,
                                                                        monkeypatch):
    """A Bode figure drawn with the ticks made up front by ``_more_ticks`` (clones) has the
    pixels of the one whose ticks matplotlib makes while drawing, and matplotlib then makes
    no major tick of its own beyond each axis' first."""
    from matplotlib.axis import Axis
    from matplotlib.image import imread

    from mimoilc.plots import _speed

    f, resp = _bode_inputs()
    made = []
    real = Axis._get_tick
    monkeypatch.setattr(Axis, "_get_tick", lambda self, major: made.append(major)
                        or real(self, major))
    plots.plot_bode(tmp_path / "clones.png", f, resp, title="clones")
    with_clones = list(made)
    made.clear()
    monkeypatch.setattr(_speed, "_more_ticks", lambda axis, n: None)
    plots.plot_bode(tmp_path / "mpl.png", f, resp, title="clones")
    assert np.array_equal(imread(tmp_path / "clones.png"), imread(tmp_path / "mpl.png"))
    # matplotlib alone made more major ticks; with the clones only the first of each axis
    assert made.count(True) > with_clones.count(True)
    assert with_clones.count(True) <= 16  # 8 axes, 2 axes each


def test_font_heights_lay_text_out_as_matplotlib_does():
    """``_FontHeights`` (the renderer's font line metrics, read once per font and size) gives
    every text the layout matplotlib computes from the font's tables itself: one and several
    lines, sizes, families, weights, a rotation, mathtext."""
    import matplotlib.pyplot as plt

    from mimoilc.plots import _text

    fig, ax = plt.subplots(figsize=(4, 3))
    texts = [ax.text(0.1, 0.2, "frequency [Hz]"), ax.set_title("one\ntwo lines", fontsize=15),
             ax.text(0.5, 0.5, "bold\nserif", family="serif", weight="bold", rotation=30),
             ax.text(0.2, 0.8, r"$10^{-3}$ and text", fontsize=7, linespacing=2.0),
             ax.set_ylabel("monospace", family="monospace")]
    renderer = fig.canvas.get_renderer()
    assert not hasattr(renderer, "_get_font_height_metrics")
    want = [repr(t._get_layout(renderer)) for t in texts]
    renderer._get_font_height_metrics = heights = _text._FontHeights(renderer.dpi)
    got = [repr(t._get_layout(renderer)) for t in texts]
    got_again = [repr(t._get_layout(renderer)) for t in texts]  # from the cache
    del renderer._get_font_height_metrics
    assert got == want and got_again == want
    if heights:  # (a matplotlib that asks the renderer: one entry per font and size)
        assert len(heights) == 5
        assert all(None not in v for v in heights.values())
    plt.close(fig)


def _labelled_figure(shift=0.0):
    """Text that recurs (tick and axis labels on several panels), in a figure of its own."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(5, 4))
    t = np.linspace(0, 1, 50)
    for k, ax in enumerate(axes.flat):
        ax.plot(t, np.sin(6 * t + k) + shift, label=f"trial {k}")
        ax.set_xlabel("time [s]")
        ax.set_ylabel("x [m]")
        ax.legend(fontsize=7)
    fig.suptitle("shaped once")
    return plt, fig


def test_kept_text_layouts_draw_matplotlibs_pixels(tmp_path):
    """Figures drawn by ``_savefig`` one after another (the second one's strings shaped by the
    first: ``_TextShapes``) have the pixels of matplotlib's own ``savefig``."""
    from PIL import Image

    from mimoilc.plots import _text

    def pixels(path):
        return np.asarray(Image.open(path).convert("RGBA"))

    for k, shift in enumerate((0.0, 0.0, 0.3)):
        for ours in (True, False):
            plt, fig = _labelled_figure(shift)
            path = tmp_path / f"{k}_{ours}.png"
            if ours:
                plots._savefig(fig, path, 100)
                renderer = fig.canvas.get_renderer()
            else:
                fig.savefig(path, dpi=100)
            plt.close(fig)
        assert np.array_equal(pixels(tmp_path / f"{k}_True.png"),
                              pixels(tmp_path / f"{k}_False.png")), k
    assert not np.array_equal(pixels(tmp_path / "0_True.png"), pixels(tmp_path / "2_True.png"))
    if _text._TextShapes.fits(renderer):  # (matplotlib 3.11's Agg draw_text)
        kept = renderer.draw_text.layouts
        assert any(key[3] == "x [m]" for key in kept) and len(kept) < 40


def _text_figure():
    """Glyphs that recur at many sub-pixel offsets: rotated, unantialiased and mathtext with
    rules (fraction bars, drawn as boxes)."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(4, 3))
    for k in range(12):
        ax.text(0.013 * k + 0.01, 0.071 * k + 0.05, "0.25 phase [deg]", fontsize=6 + k % 4)
        ax.text(0.6 + 0.011 * k, 0.08 * k + 0.02, r"$\frac{1}{2} 10^{-3}$", fontsize=9)
    ax.text(0.3, 0.3, "rotated 30", rotation=30)
    ax.text(0.3, 0.6, "rotated 30", rotation=30)
    ax.text(0.05, 0.9, "not antialiased 000", antialiased=False)
    ax.text(0.05, 0.8, "not antialiased 000", antialiased=False)
    ax.set_ylabel("x [m]")
    return plt, fig


def test_kept_glyph_bitmaps_draw_matplotlibs_pixels(tmp_path):
    """``_Glyphs`` (bitmaps kept per glyph and sub-pixel offset, drawn shifted by whole pixels)
    draws the pixels of matplotlib's own ``savefig``, twice (the second time from kept
    bitmaps only)."""
    from PIL import Image

    from mimoilc.plots import _text

    got, sizes = [], []
    for ours in (False, True, True):
        plt, fig = _text_figure()
        path = tmp_path / f"{len(got)}.png"
        if ours:
            plots._savefig(fig, path, 110)
            renderer = fig.canvas.get_renderer()
            sizes.append(len(getattr(renderer._draw_text_glyphs_and_boxes, "bitmaps", ())))
        else:
            fig.savefig(path, dpi=110)
        plt.close(fig)
        got.append(np.asarray(Image.open(path).convert("RGBA")))
    assert np.array_equal(got[1], got[0]) and np.array_equal(got[2], got[0])
    if _text._Glyphs.fits(renderer):  # (matplotlib 3.11's Agg text drawing)
        kept = renderer._draw_text_glyphs_and_boxes.bitmaps
        assert any(not key[5] for key in kept)  # (the unantialiased ones)
        assert sizes[0] > 0 and sizes[1] == sizes[0]  # the second figure: no new bitmap


def test_a_glyph_moved_by_whole_pixels_renders_the_same_bitmap():
    """The property ``_Glyphs`` rests on, checked with FreeType itself: the same glyph at
    offsets differing by whole pixels (64 units) gives the same bitmap, moved."""
    from matplotlib.font_manager import FontProperties, fontManager, get_font

    font = get_font(fontManager._find_fonts_by_props(FontProperties(size=10)))
    if not hasattr(font, "_render_glyph"):
        pytest.skip("matplotlib before 3.11 renders whole strings")
    from matplotlib.backends.backend_agg import get_hinting_flag
    from matplotlib.ft2font import RenderMode

    rng = np.random.default_rng(5)
    for glyph in (17, 36, 68, 81):
        for angle in (0.0, 90.0, 30.0):
            c, s = np.cos(np.radians(angle)), np.sin(np.radians(angle))
            matrix = (0x10000 * np.array([[c, -s], [s, c]])).round().astype(int)
            tx, ty = (int(v) for v in rng.integers(0, 64 * 800, 2))
            kx, ky = (int(v) for v in rng.integers(-200, 200, 2))
            out = []
            for ox, oy in ((tx, ty), (tx + 64 * kx, ty + 64 * ky)):
                font.set_size(10, 110)
                font._set_transform(matrix, [ox, oy])
                b = font._render_glyph(glyph, get_hinting_flag(), RenderMode.NORMAL)
                out.append((np.array(b.buffer), b.left, b.top))
            assert np.array_equal(out[0][0], out[1][0]) and out[0][0].any()
            assert (out[1][1] - out[0][1], out[1][2] - out[0][2]) == (kx, ky)


def test_a_failed_figure_write_leaves_the_old_file(tmp_path, monkeypatch):
    """The PNG is written to a temporary name and renamed: a write that fails leaves the file
    that was there, whole, and no temporary file."""
    from mimoilc.plots import _speed

    path = tmp_path / "c.png"
    f = np.logspace(0, 2, 50)
    plots.plot_curves(path, f, {"a": 1.0 / f})
    before = path.read_bytes()

    def broken(tmp, rgba, dpi):
        with open(tmp, "wb") as fh:
            fh.write(b"\x89PNG half")
        raise OSError("disk full")

    monkeypatch.setattr(_speed, "_write_png", broken)
    with pytest.raises(OSError, match="disk full"):
        plots.plot_curves(path, f, {"b": 2.0 / f})
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.png"]
