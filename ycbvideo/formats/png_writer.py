"""A fast writer of 8-bit RGB and RGBA PNGs: the Paeth filter and literal-only deflate, compiled with numba.

The file is a standard PNG (PNG specification, 3rd edition): the signature, IHDR (8-bit, colour type 2 RGB
or 6 RGBA, no interlace), one IDAT chunk holding a zlib stream (RFC 1950) and IEND, each chunk with its
CRC-32. Every scanline has the Paeth filter (type 4). The deflate stream (RFC 1951) holds dynamic-Huffman
blocks of literals only, one block per ``ROWS_PER_BLOCK`` scanlines with its own code, as zlib writes with
its ``Z_HUFFMAN_ONLY`` strategy: the synthetic frames' sensor noise defeats string matching, so matches
cost time and bits (ISA-L's deflate, which always matches, made these files 17-32 % larger; the Sub, Up
and Average filters 17-33 % larger: see benchmarks/RESULTS.md, "Colour PNG writer"). The kernels are in
``_png_kernels``.

Where numba is not installed (the ``fast`` extra), :func:`available` is False and the caller keeps its
OpenCV path (the same pixels).
"""

from __future__ import annotations

import struct
import zlib
from types import ModuleType

import numpy as np

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: scanlines per deflate block: 32 rows of a 640-wide RGBA frame are 82 kB, and each block's code follows
#: the image's local statistics: on 8 synth frames 340.3 kB with one block per image, 335.6 with 64 rows,
#: 335.3 with 32, 335.9 with 16, 337.2 with 8 (more blocks: more headers of ~200 bytes)
ROWS_PER_BLOCK = 32
_COLOUR_TYPE = {3: 2, 4: 6}  # channels -> IHDR colour type (RGB, RGBA)


def _kernels() -> ModuleType | None:
    """The compiled kernels module, or None where numba is not installed."""
    try:
        from ycbvideo.formats import _png_kernels
    except ImportError:
        return None
    return _png_kernels


def available() -> bool:
    """True where this writer can run (numba is installed)."""
    return _kernels() is not None


def _chunk(kind: bytes, data: bytes) -> bytes:
    """A PNG chunk: length, type, data, CRC-32 of type and data (big-endian)."""
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(data, zlib.crc32(kind)))


def zlib_literals(data: np.ndarray, block_bytes: int, kernels: ModuleType) -> bytes:
    """The zlib stream (RFC 1950: 32 K window, "fastest" flag, Adler-32) of ``data`` (uint8 (n,)) deflated as
    literal-only dynamic-Huffman blocks of ``block_bytes`` bytes (the last may be shorter)."""
    starts = np.append(np.arange(0, data.size, block_bytes, dtype=np.int64), data.size)
    out = np.empty(2 * data.size + 256 * len(starts), np.uint8)  # deflate_literals' bound
    n = kernels.deflate_literals(data, starts, out)
    return b"\x78\x01" + out[:n].tobytes() + struct.pack(">I", zlib.adler32(data))


def encode_png(img: np.ndarray) -> bytes:
    """The PNG file of ``img``: H x W x 3 (RGB) or H x W x 4 (RGBA) uint8, channels in PNG's order (not
    OpenCV's BGR). ValueError where numba is not installed (see :func:`available`) or ``img`` is not such
    an array."""
    kernels = _kernels()
    if kernels is None:
        raise ValueError("the fast PNG writer needs numba (the `fast` extra)")
    img = np.asarray(img)
    if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] not in _COLOUR_TYPE or 0 in img.shape:
        raise ValueError(f"expected H x W x 3 or 4 uint8 with H, W > 0, got {img.dtype} {img.shape}")
    h, w, c = img.shape
    rows = kernels.paeth_rows(np.ascontiguousarray(img).reshape(h, w * c), c)
    ihdr = struct.pack(">IIBBBBB", w, h, 8, _COLOUR_TYPE[c], 0, 0, 0)  # 8-bit, deflate, adaptive filters, no interlace
    idat = zlib_literals(rows.reshape(-1), ROWS_PER_BLOCK * rows.shape[1], kernels)
    return PNG_SIGNATURE + _chunk(b"IHDR", ihdr) + _chunk(b"IDAT", idat) + _chunk(b"IEND", b"")
