"""PNG files of Agg's pixels, written with far less work than Pillow's encoder (lossless)."""

from __future__ import annotations

import zlib

import numpy as np

__all__ = ["PNG_OPTIONS"]

#: PNG encoder options: zlib level 3 instead of 6 encodes a figure in about two thirds of the
#: time, for files about 7 % larger (lossless either way: the same pixels). :func:`_png_bytes`
#: uses the level; Pillow gets these options for a figure it encodes (no Agg buffer).
PNG_OPTIONS = {"compress_level": 3}


class _Discard:
    """A file that forgets what is written to it (``savefig`` only draws)."""

    def write(self, data) -> int:
        return len(data)

    def seek(self, *args) -> int:  # (matplotlib takes an object with seek for a file)
        return 0


def _png_chunk(kind: bytes, data: bytes) -> bytes:
    return (len(data).to_bytes(4, "big") + kind + data
            + zlib.crc32(kind + data).to_bytes(4, "big"))


def _png_bytes(rgba: np.ndarray, dpi: float) -> bytes:
    """A PNG of the pixels ``rgba`` (shape (height, width, 4), uint8), as matplotlib writes one.

    The same pixels, metadata (``Software``) and resolution (``pHYs``) as ``savefig``'s PNG,
    encoded with far less work: no filter on the rows (Pillow tries all five on every row
    and keeps the best, most of its time; a figure's flat colours compress as well without),
    zlib at ``PNG_OPTIONS["compress_level"]``, and RGB (colour type 2) when every pixel is
    opaque (as a figure with an opaque face is), RGBA otherwise. Lossless either way.
    """
    import matplotlib as mpl

    height, width = rgba.shape[:2]
    opaque = bool(rgba[..., 3].min() == 255)
    depth = 3 if opaque else 4
    rows = np.empty((height, 1 + depth * width), dtype=np.uint8)
    rows[:, 0] = 0  # filter type None
    pixels = rows[:, 1:].reshape(height, width, depth)
    for c in range(depth):  # channel by channel: a fifth of the time of one strided copy
        pixels[..., c] = rgba[..., c]
    ppm = int(dpi / 0.0254 + 0.5).to_bytes(4, "big")
    software = f"Matplotlib version{mpl.__version__}, https://matplotlib.org/"
    level = PNG_OPTIONS.get("compress_level", 6)
    return b"".join([
        b"\x89PNG\r\n\x1a\n",
        _png_chunk(b"IHDR", width.to_bytes(4, "big") + height.to_bytes(4, "big")
                   + bytes([8, 2 if opaque else 6, 0, 0, 0])),
        _png_chunk(b"tEXt", b"Software\x00" + software.encode("latin-1")),
        _png_chunk(b"pHYs", ppm + ppm + b"\x01"),
        _png_chunk(b"IDAT", zlib.compress(rows, level)),
        _png_chunk(b"IEND", b""),
    ])


def _write_png(path, rgba: np.ndarray, dpi: float) -> None:
    """Write :func:`_png_bytes` of ``rgba`` to the file ``path``."""
    data = _png_bytes(rgba, dpi)
    with open(path, "wb") as fh:
        fh.write(data)
