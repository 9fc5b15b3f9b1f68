"""Fast PNG writers: 8-bit RGB and RGBA (the Paeth filter and literal-only deflate, compiled with numba),
and 16-bit grey images (depth: compressed by libdeflate).

The files are standard PNGs (PNG specification, 3rd edition): the signature, IHDR (no interlace), one IDAT
chunk holding a zlib stream (RFC 1950) and IEND, each chunk with its CRC-32.

- Colour (colour type 2 RGB or 6 RGBA, 8-bit): every scanline has the Paeth filter (type 4). The deflate
  stream (RFC 1951) holds dynamic-Huffman blocks of literals only, one block per ``ROWS_PER_BLOCK``
  scanlines with its own code, as zlib writes with its ``Z_HUFFMAN_ONLY`` strategy: the synthetic frames'
  sensor noise defeats string matching, so matches cost time and bits (ISA-L's deflate, which always
  matches, made these files 17-32 % larger; the Sub, Up and Average filters 17-33 % larger: see
  benchmarks/RESULTS.md, "Colour PNG writer"; libdeflate's level 1 14 % larger and no faster). The kernels
  are in ``_png_kernels``.
- Depth (colour type 0, 16-bit, big-endian samples): every scanline with the Sub filter (type 1), the zlib
  stream from libdeflate (the ``deflate`` package) at ``DEPTH_LEVEL``. Depth compresses well with string
  matching, which libdeflate does about twice as fast as zlib (OpenCV's) for a file no larger
  (benchmarks/RESULTS.md, "Compiled collision checks, libdeflate depth, one open3d thread"). 8-bit labels
  stay OpenCV's: its run-length deflate is faster on them than libdeflate at any level.

Where numba (the ``fast`` extra) or ``deflate`` is not installed, :func:`available` or
:func:`depth_available` is False and the caller keeps its OpenCV path (the same pixels).
"""

from __future__ import annotations

import struct
import zlib
from types import ModuleType

import numpy as np

from ycbvideo.compiled import kernels_module

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: scanlines per deflate block: 32 rows of a 640-wide RGBA frame are 82 kB, and each block's code follows
#: the image's local statistics: on 8 synth frames 340.3 kB with one block per image, 335.6 with 64 rows,
#: 335.3 with 32, 335.9 with 16, 337.2 with 8 (more blocks: more headers of ~200 bytes)
ROWS_PER_BLOCK = 32
#: libdeflate's level for depth with the Sub filter: 3.6 ms and 59.0 kB for a synthetic 640x480 frame
#: (OpenCV's zlib at its level 4: 8.5 ms, 63.7 kB; libdeflate at 3: 3.2 ms, 63.7 kB; at 6: 6.1 ms, 53.9 kB)
DEPTH_LEVEL = 4


def _kernels() -> ModuleType | None:
    """The compiled kernels module, or None where numba is not installed."""
    return kernels_module("ycbvideo.formats._png_kernels")


def available() -> bool:
    """True where the colour writer can run (numba is installed)."""
    return _kernels() is not None


def _deflate() -> ModuleType | None:
    """libdeflate's binding (the ``deflate`` package), or None where it is not installed."""
    return kernels_module("deflate")


def depth_available() -> bool:
    """True where the depth writer can run (the ``deflate`` package is installed)."""
    return _deflate() is not None


def _chunk(kind: bytes, parts: list) -> list:
    """A PNG chunk as pieces to write in order: length, type, the data ``parts`` (bytes-like), CRC-32 of the
    type and data (big-endian)."""
    crc = zlib.crc32(kind)
    for part in parts:
        crc = zlib.crc32(part, crc)
    size = sum(memoryview(part).nbytes for part in parts)
    return [struct.pack(">I", size) + kind, *parts, struct.pack(">I", crc)]


def _idat_stream(rgb: np.ndarray, background: np.ndarray, kernels: ModuleType) -> list:
    """The zlib stream (RFC 1950: 32 K window, "fastest" flag, Adler-32) of the Paeth-filtered scanlines of
    ``rgb`` (H x W x 3 uint8) with alpha from ``background`` (H x W uint8, or 0 x 0 for RGB), ROWS_PER_BLOCK
    scanlines to a literal-only deflate block, as pieces (bytes-like). The blocks are filtered in turn
    through small buffers: fresh memory costs page faults (about 4 us a page here)."""
    h, w = rgb.shape[:2]
    line = w * (4 if background.shape[0] else 3)
    rows = min(ROWS_PER_BLOCK, h)
    raw = np.zeros((rows + 1, line), np.uint8)
    out = np.empty(2 * h * (line + 1) + 256 * (h // rows + 1), np.uint8)  # deflate_block's bound
    state = np.zeros(3, np.uint64)
    adler = zlib.adler32(b"")
    for y0 in range(0, h, rows):
        block = kernels.paeth_block(rgb, background, y0, min(rows, h - y0), raw)
        adler = zlib.adler32(block, adler)
        kernels.deflate_block(block.reshape(-1), y0 + rows >= h, out, state)
    return [b"\x78\x01", out[: int(state[0])], struct.pack(">I", adler)]


def png_parts(rgb: np.ndarray, background: np.ndarray | None = None) -> list:
    """The PNG file of ``rgb`` (H x W x 3 uint8, RGB) as pieces (bytes-like) to write in order: RGB, or
    with ``background`` (H x W bool) RGBA with alpha 0 there and 255 elsewhere. ValueError where numba is
    not installed (see :func:`available`) or the arrays are not such."""
    kernels = _kernels()
    if kernels is None:
        raise ValueError("the fast PNG writer needs numba (the `fast` extra)")
    rgb = np.ascontiguousarray(rgb)
    if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3 or 0 in rgb.shape:
        raise ValueError(f"expected H x W x 3 uint8 with H, W > 0, got {rgb.dtype} {rgb.shape}")
    h, w = rgb.shape[:2]
    if background is None:
        alpha, colour_type = np.zeros((0, 0), np.uint8), 2  # RGB
    else:
        if np.shape(background) != (h, w):
            raise ValueError(f"the background mask is {np.shape(background)}, the image {h} x {w}")
        alpha, colour_type = np.ascontiguousarray(background, dtype=bool).view(np.uint8), 6  # RGBA
    ihdr = struct.pack(">IIBBBBB", w, h, 8, colour_type, 0, 0, 0)  # 8-bit, deflate, adaptive filters, no interlace
    return [PNG_SIGNATURE, *_chunk(b"IHDR", [ihdr]), *_chunk(b"IDAT", _idat_stream(rgb, alpha, kernels)),
            *_chunk(b"IEND", [])]


def encode_png(rgb: np.ndarray, background: np.ndarray | None = None) -> bytes:
    """The PNG file of :func:`png_parts` as one bytes object."""
    return b"".join(png_parts(rgb, background))


def depth_png_parts(img: np.ndarray) -> list:
    """The 16-bit grey PNG file of the H x W uint16 ``img`` as pieces (bytes-like) to write in order.
    ValueError where ``deflate`` is not installed (see :func:`depth_available`) or the array is not such."""
    deflate = _deflate()
    if deflate is None:
        raise ValueError("the depth PNG writer needs the deflate package (the `fast` extra)")
    img = np.asarray(img)
    if img.dtype != np.uint16 or img.ndim != 2 or 0 in img.shape:
        raise ValueError(f"expected H x W uint16 with H, W > 0, got {img.dtype} {img.shape}")
    h, w = img.shape
    samples = img.astype(">u2").view(np.uint8)  # big-endian, 2 bytes a pixel
    lines = np.empty((h, 1 + 2 * w), np.uint8)  # each scanline: its filter type, its bytes
    lines[:, 0] = 1  # Sub: each byte less the byte one pixel (2 bytes) to its left, modulo 256
    lines[:, 1:3] = samples[:, :2]
    np.subtract(samples[:, 2:], samples[:, :-2], out=lines[:, 3:])
    ihdr = struct.pack(">IIBBBBB", w, h, 16, 0, 0, 0, 0)  # 16-bit grey, deflate, adaptive filters, no interlace
    return [PNG_SIGNATURE, *_chunk(b"IHDR", [ihdr]), *_chunk(b"IDAT", [deflate.zlib_compress(lines, DEPTH_LEVEL)]),
            *_chunk(b"IEND", [])]


def encode_depth_png(img: np.ndarray) -> bytes:
    """The PNG file of :func:`depth_png_parts` as one bytes object."""
    return b"".join(depth_png_parts(img))
