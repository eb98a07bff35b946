"""A forked figure worker must not read glyphs through its parent's font files.

matplotlib keeps each font file open and reads glyphs on demand; a forked child shares the
descriptor's file offset with its parent, so both loading glyphs at once read garbage
(``FT_Load_Glyph ... invalid outline``). ``plots.forget_fonts`` makes the child open its own.
"""

import os
import sys

import pytest

from mimoilc import plots

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="fork, /proc")


def _font_fds(path):
    out = {}
    for fd in os.listdir("/proc/self/fd"):
        try:
            if os.readlink(f"/proc/self/fd/{fd}") == path:
                out[int(fd)] = os.lseek(int(fd), 0, os.SEEK_CUR)
        except OSError:
            pass
    return out


def _child_moves_parent_offset(forget: bool, reopen: bool = False) -> bool:
    """The parent parses a label with this thread's shared mathtext parser (the cached result
    names its fonts, which hold the font file open); after a fork the child (after
    ``forget_fonts`` or ``reopen_fonts`` if asked) parses it again and loads other glyphs through the fonts it
    names. True if that moved the offset of the parent's descriptor of the font file."""
    plots.import_matplotlib()
    from matplotlib import font_manager as fm
    from matplotlib.font_manager import FontProperties

    from mimoilc.plots import _speed

    prop = FontProperties(family="DejaVu Sans", size=10)
    path = fm.findfont(prop)
    plots.forget_fonts()  # fresh fonts: the descriptor they open is the one to watch
    earlier = set(_font_fds(path))
    _speed._mathtext().parse(r"$\mathdefault{10^{0}}$", 100, prop)
    fds = sorted(set(_font_fds(path)) - earlier)
    assert len(fds) == 1, "matplotlib reads the font through one new open descriptor"
    os.lseek(fds[0], 0, os.SEEK_SET)
    pid = os.fork()
    if pid == 0:
        try:
            if forget:
                plots.forget_fonts()
            if reopen and not plots.reopen_fonts():
                os._exit(3)
            # the same label again (a cached parse: its glyphs name their fonts), then other
            # glyphs through those fonts, as a drawing would load them
            out = _speed._mathtext().parse(r"$\mathdefault{10^{0}}$", 100, prop)
            for font in {id(g[0]): g[0] for g in out.glyphs}.values():
                for c in range(0x21, 0x250):
                    font.load_char(c)
        finally:
            os._exit(0)
    _, status = os.waitpid(pid, 0)
    assert os.waitstatus_to_exitcode(status) == 0, "the child parsed and loaded its glyphs"
    return os.lseek(fds[0], 0, os.SEEK_CUR) != 0


def test_the_hazard_is_real_without_forgetting():
    """The premise: an inherited parser's fonts move the parent's file offset."""
    assert _child_moves_parent_offset(forget=False)


def test_forget_fonts_leaves_the_parents_offset_alone():
    assert not _child_moves_parent_offset(forget=True)


def test_forget_fonts_empties_the_caches():
    plots.import_matplotlib()
    from matplotlib import font_manager as fm

    fm.get_font(fm.findfont("DejaVu Sans"))
    plots.forget_fonts()
    assert fm._get_font.cache_info().currsize == 0


def test_reopen_fonts_leaves_the_parents_offset_alone():
    """The helper's way: the inherited fonts (and the parse that names them) are kept, their
    files reopened under the same descriptor numbers, so the child's reads move only its own
    offset."""
    assert not _child_moves_parent_offset(forget=False, reopen=True)


def test_reopen_fonts_keeps_numbers_offsets_and_other_files(tmp_path):
    """Each font descriptor keeps its number and offset; a font file opened for writing and
    other files are left alone (the same open file description as before)."""
    font = tmp_path / "a.ttf"
    font.write_bytes(bytes(range(256)))
    other = tmp_path / "b.txt"
    other.write_bytes(b"x" * 100)
    r = os.open(font, os.O_RDONLY)
    w = os.open(font, os.O_WRONLY)
    o = os.open(other, os.O_RDONLY)
    try:
        for fd in (r, w, o):
            os.lseek(fd, 17, os.SEEK_SET)
        pid = os.fork()
        if pid == 0:
            code = 1
            try:
                if plots.reopen_fonts():
                    os.lseek(r, 99, os.SEEK_SET)  # the child's own description
                    os.lseek(w, 55, os.SEEK_SET)  # shared with the parent
                    os.lseek(o, 66, os.SEEK_SET)  # shared with the parent
                    code = 0 if os.read(r, 1) == bytes([99]) else 2
            finally:
                os._exit(code)
        _, status = os.waitpid(pid, 0)
        assert os.waitstatus_to_exitcode(status) == 0
        assert os.lseek(r, 0, os.SEEK_CUR) == 17  # not moved by the child's read
        assert os.lseek(w, 0, os.SEEK_CUR) == 55
        assert os.lseek(o, 0, os.SEEK_CUR) == 66
    finally:
        for fd in (r, w, o):
            os.close(fd)
