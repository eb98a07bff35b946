"""Text drawn by matplotlib's Agg renderer with less work, the same pixels (matplotlib 3.11).

Each renderer :func:`mimoilc.plots._speed._savefig` makes keeps what recurs between the texts
it draws: a font's line metrics (:class:`_FontHeights`), a string's glyph layout
(:class:`_TextShapes`) and a glyph's bitmap at a sub-pixel offset (:class:`_Glyphs`). Each is
installed on the renderer object only (not on matplotlib's classes: other figures and
threads are untouched), and only where the renderer's own method is the one it repeats;
elsewhere matplotlib draws as it always does.
"""

from __future__ import annotations

import numpy as np

__all__: list[str] = []


class _FontHeights(dict):
    """``renderer._get_font_height_metrics``: a font's ascent, descent and line gap at its size
    and ``dpi`` (pixels), as ``Text._get_layout`` computes them from the font's tables, once
    per font and size instead of for every text laid out (each lookup finds the font and reads
    three tables). For one figure's draw (fonts are looked up by the rcParams of the moment).
    ``(None, None, None)``, matplotlib's own computation, where something is not as expected.
    """

    TABLES = (("OS/2", "sTypoLineGap", "sTypoAscender", "sTypoDescender"),
              ("hhea", "lineGap", "ascent", "descent"))

    def __init__(self, dpi: float):
        super().__init__()
        self.dpi = dpi

    def __call__(self, prop):
        key = prop.copy()
        got = self.get(key)
        if got is None:
            got = self[key] = self._read(prop)
        return got

    def _read(self, prop):
        try:
            from matplotlib.font_manager import fontManager, get_font

            font = get_font(fontManager._find_fonts_by_props(prop))
            for table_name, gap_key, ascent_key, descent_key in self.TABLES:
                table = font.get_sfnt_table(table_name)
                if table is None:
                    continue
                units_per_em = font.get_sfnt_table("head")["unitsPerEm"]
                scale = 1 / units_per_em * prop.get_size_in_points() * self.dpi / 72
                return (table[ascent_key] * scale, -table[descent_key] * scale,
                        table[gap_key] * scale)
        except (AttributeError, ImportError, KeyError, TypeError):
            pass
        return (None, None, None)


class _TextShapes:
    """``renderer.draw_text`` (matplotlib 3.11's Agg ``draw_text``) with each string's glyph
    layout (``FT2Font._layout``: text shaping, about 1 ms a string) kept per font, size, dpi
    and string: the tick labels and axis labels that recur (``"phase [deg]"`` on every panel,
    ``"0.00"`` on every axis) are shaped once per renderer (per figure size and thread, like the
    text extents matplotlib keeps per renderer). Only for the Agg ``draw_text`` it repeats
    (:meth:`fits`); the glyphs are drawn by the renderer's own code.
    """

    #: Layouts kept per renderer before the store is emptied.
    MAX = 4000

    def __init__(self, renderer):
        self.renderer = renderer
        self.layouts: dict = {}

    @staticmethod
    def fits(renderer) -> bool:
        """``renderer``'s ``draw_text`` is the one this repeats (prepare the font, shape with
        ``_layout``, draw with ``_draw_text_glyphs_and_boxes``)."""
        code = getattr(getattr(type(renderer), "draw_text", None), "__code__", None)
        names = set(getattr(code, "co_names", ()))
        return ({"_prepare_font", "_layout", "_draw_text_glyphs_and_boxes", "get_hinting_flag",
                 "draw_mathtext", "get_size_in_points"} <= names
                and hasattr(renderer, "_draw_text_glyphs_and_boxes"))

    def __call__(self, gc, x, y, s, prop, angle, ismath=False, mtext=None):
        from matplotlib.backends.backend_agg import get_hinting_flag

        r = self.renderer
        if ismath:
            return r.draw_mathtext(gc, x, y, s, prop, angle)
        font = r._prepare_font(prop)
        flags = get_hinting_flag()
        features = mtext.get_fontfeatures() if mtext is not None else None
        language = mtext.get_language() if mtext is not None else None
        key = (font, prop.get_size_in_points(), r.dpi, s, flags, features, language)
        try:
            items = self.layouts.get(key)
        except TypeError:  # (an unhashable language or features: shaped every time)
            key = items = None
        if items is None:
            items = font._layout(s, flags=flags, features=features, language=language)
            if key is not None:
                if len(self.layouts) >= self.MAX:
                    self.layouts.clear()
                self.layouts[key] = items
        size = prop.get_size_in_points()
        r._draw_text_glyphs_and_boxes(
            gc, x, y, angle,
            ((item.ft_object, size, item.glyph_index, 0, 1, item.x, item.y) for item in items),
            [])


class _Glyphs:
    """``renderer._draw_text_glyphs_and_boxes`` (matplotlib 3.11's Agg text drawing) with each
    rendered glyph bitmap kept per font, size, dpi, glyph, hinting, rotation and position
    within a pixel (1/64 of a pixel, FreeType's unit).

    FreeType renders a glyph moved by whole pixels into the same bitmap, moved (exactly:
    integer arithmetic on the outline), so a glyph at the same sub-pixel offset is drawn from
    the kept bitmap, shifted; about a third of the printer figures' glyphs recur so (the digits
    of tick labels, the letters of recurring labels). The font is given the size and transform
    matplotlib would give it either way; the glyphs are drawn, and the boxes (mathtext rules)
    drawn, by the renderer's own code. Only for the Agg method it repeats (:meth:`fits`).
    """

    #: Bitmaps kept per renderer before the store is emptied.
    MAX = 8000

    def __init__(self, renderer):
        self.renderer = renderer
        self.bitmaps: dict = {}

    @staticmethod
    def fits(renderer) -> bool:
        """``renderer``'s method is the one this repeats (glyphs rendered one by one with
        ``_set_transform`` and ``_render_glyph``, drawn with ``draw_text_image``)."""
        code = getattr(getattr(type(renderer), "_draw_text_glyphs_and_boxes", None),
                       "__code__", None)
        names = set(getattr(code, "co_names", ()))
        return ({"_set_transform", "_render_glyph", "draw_text_image", "set_size",
                 "get_hinting_flag", "new_gc"} <= names
                and code.co_varnames[:7] == ("self", "gc", "x", "y", "angle", "glyphs", "boxes")
                and hasattr(renderer, "_renderer"))

    def __call__(self, gc, x, y, angle, glyphs, boxes):
        import math

        from matplotlib.backends.backend_agg import get_hinting_flag
        from matplotlib.ft2font import RenderMode

        r = self.renderer
        cos = math.cos(math.radians(angle))
        sin = math.sin(math.radians(angle))
        load_flags = get_hinting_flag()
        antialiased = gc.get_antialiased()
        mode = RenderMode.NORMAL if antialiased else RenderMode.MONO
        height = r.height
        kept = self.bitmaps
        matrices: dict = {}  # (slant, extend) -> the glyph transform, as matplotlib makes it
        for font, size, glyph_index, slant, extend, dx, dy in glyphs:  # dy is upwards
            got = matrices.get((slant, extend))
            if got is None:
                matrix = (0x10000 * np.array([[cos, -sin], [sin, cos]])
                          @ [[extend, extend * slant], [0, 1]]).round().astype(int)
                got = matrices[slant, extend] = (matrix, tuple(matrix.ravel().tolist()))
            matrix, entries = got
            tx = round(0x40 * (x + dx * cos - dy * sin))
            ty = round(0x40 * (height - y + dx * sin + dy * cos))  # FreeType's y is upwards
            font.set_size(size, r.dpi)
            font._set_transform(matrix, [tx, ty])
            key = (font, size, r.dpi, glyph_index, load_flags, antialiased, entries,
                   tx & 63, ty & 63)
            got = kept.get(key)
            if got is None:
                bitmap = font._render_glyph(glyph_index, load_flags, mode)
                buffer = np.array(bitmap.buffer)
                if not antialiased:
                    buffer *= 0xff
                if len(kept) >= self.MAX:
                    kept.clear()
                got = kept[key] = (buffer, bitmap.left - (tx >> 6), bitmap.top - (ty >> 6))
            buffer, left, top = got
            # draw_text_image's y is downwards & the bitmap bottom side
            r._renderer.draw_text_image(buffer, left + (tx >> 6),
                                        int(height) - (top + (ty >> 6)) + buffer.shape[0],
                                        0, gc)
        if boxes:
            type(r)._draw_text_glyphs_and_boxes(r, gc, x, y, angle, (), boxes)
