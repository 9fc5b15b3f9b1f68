"""ycbvideo.formats.png_writer: the numba PNG writer of write_color (Paeth + literal-only deflate) and the
libdeflate writer of depth PNGs give files that cv2 (libpng) and PIL decode to the same pixels, with
valid chunks; without numba or deflate the writers keep OpenCV's; a full disk is exit 5 naming the file,
with nothing left behind."""

from __future__ import annotations

import errno
import io
import zlib
from pathlib import Path

import cv2
import numpy as np
import pytest

from ycbvideo.errors import BadInputError, ResourceError, format_bytes
from ycbvideo.formats import native, png_writer

needs_numba = pytest.mark.skipif(not png_writer.available(), reason="numba (the `fast` extra) is not installed")
needs_deflate = pytest.mark.skipif(not png_writer.depth_available(), reason="deflate (the `fast` extra) is not installed")


def frame_like(h: int, w: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(H x W x 3 uint8 RGB, H x W bool background mask) like a synthetic frame: a smooth gradient with
    sensor noise, a flat block, a saturated block, pure noise in one corner; the background a disc's outside."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:h, 0:w]
    base = np.stack([x * 200 / max(w, 1), y * 180 / max(h, 1), (x + y) % 256], axis=-1)
    rgb = np.clip(base + rng.normal(0, 3, (h, w, 3)), 0, 255).astype(np.uint8)
    rgb[h // 4: h // 2, w // 4: w // 2] = (90, 140, 30)
    rgb[h // 2:, w // 2:] = 255
    rgb[: h // 5, : w // 5] = rng.integers(0, 256, (h // 5, w // 5, 3), dtype=np.uint8)
    mask = (y - h / 2) ** 2 + (x - w / 2) ** 2 > (min(h, w) / 3) ** 2
    return rgb, mask


def decode_pil(data: bytes) -> np.ndarray | None:
    """The pixels PIL decodes from PNG ``data`` (H x W x C, PNG order); None where PIL is not installed."""
    try:
        from PIL import Image
    except ImportError:
        return None
    with Image.open(io.BytesIO(data)) as im:
        return np.asarray(im)


def decode_by_hand(data: bytes) -> np.ndarray:
    """A third decoder, after the PNG specification: the chunks (CRCs checked), IHDR, the inflated IDAT and
    the Paeth filter undone byte by byte (the only filter the writer uses). H x W x C uint8, PNG order."""
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    chunks, at = {}, 8
    while at < len(data):
        n = int.from_bytes(data[at:at + 4], "big")
        kind, body = data[at + 4:at + 8], data[at + 8:at + 8 + n]
        assert int.from_bytes(data[at + 8 + n:at + 12 + n], "big") == zlib.crc32(kind + body)
        chunks.setdefault(kind, b"")
        chunks[kind] += body
        at += 12 + n
    w, h = int.from_bytes(chunks[b"IHDR"][:4], "big"), int.from_bytes(chunks[b"IHDR"][4:8], "big")
    assert chunks[b"IHDR"][8:] in (bytes([8, 2, 0, 0, 0]), bytes([8, 6, 0, 0, 0])) and chunks[b"IEND"] == b""
    c = 3 if chunks[b"IHDR"][9] == 2 else 4
    raw = zlib.decompress(chunks[b"IDAT"])
    assert len(raw) == h * (1 + w * c)
    out = [[0] * (w * c) for _ in range(h + 1)]  # row 0: zeros above the image
    for y in range(h):
        line = raw[y * (1 + w * c):(y + 1) * (1 + w * c)]
        assert line[0] == 4
        for x in range(w * c):
            a = out[y + 1][x - c] if x >= c else 0
            b, cc = out[y][x], (out[y][x - c] if x >= c else 0)
            p = a + b - cc
            pred = a if abs(p - a) <= abs(p - b) and abs(p - a) <= abs(p - cc) else b if abs(p - b) <= abs(p - cc) else cc
            out[y + 1][x] = (line[1 + x] + pred) & 255
    return np.array(out[1:], np.uint8).reshape(h, w, c)


@needs_numba
@pytest.mark.parametrize("h, w", [(1, 1), (3, 5), (5, 3), (479, 641)])
@pytest.mark.parametrize("alpha", [False, True])
def test_write_color_round_trips_through_libpng_and_pil(tmp_path, h, w, alpha):
    rgb, mask = frame_like(h, w, seed=h * w)
    path = tmp_path / "000000-color.png"
    native.write_color(path, rgb, mask if alpha else None)
    data = path.read_bytes()
    assert data.startswith(png_writer.PNG_SIGNATURE) and native.png_problem(data, inflate=True) is None
    back = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    assert back.shape == (h, w, 4 if alpha else 3)
    np.testing.assert_array_equal(back[:, :, 2::-1], rgb)
    read_rgb, read_mask = native.read_color(path)
    np.testing.assert_array_equal(read_rgb, rgb)
    if alpha:
        np.testing.assert_array_equal(back[:, :, 3], np.where(mask, 0, 255))
        np.testing.assert_array_equal(read_mask, mask)
    else:
        assert read_mask is None
    expected = np.dstack([rgb, np.where(mask, 0, 255).astype(np.uint8)]) if alpha else rgb
    pil = decode_pil(data)  # a second decoder where installed (cv2 and read_color above are both libpng)
    if pil is not None:
        np.testing.assert_array_equal(pil, expected)
    if h * w < 100:
        np.testing.assert_array_equal(decode_by_hand(data), expected)


@needs_numba
def test_the_stream_is_paeth_rows_in_literal_blocks_no_larger_than_libpngs():
    rgb, mask = frame_like(96, 128, seed=3)
    rgba = np.dstack([rgb, np.where(mask, 0, 255).astype(np.uint8)])
    data = png_writer.encode_png(rgb, mask)
    assert data[12:16] == b"IHDR" and data[16:29] == bytes.fromhex("00000080 00000060 08 06 000000".replace(" ", ""))
    idat_len = int.from_bytes(data[33:37], "big")
    assert data[37:41] == b"IDAT" and data.endswith(b"\x00\x00\x00\x00IEND\xaeB`\x82")
    raw = np.frombuffer(zlib.decompress(data[41:41 + idat_len]), np.uint8).reshape(96, 1 + 128 * 4)
    assert (raw[:, 0] == 4).all()  # every row Paeth-filtered
    np.testing.assert_array_equal(decode_by_hand(data), rgba)
    # more rows than one block: several blocks, each final bit 0 but the last (zlib inflated it all above)
    assert 96 > png_writer.ROWS_PER_BLOCK
    ok, libpng = cv2.imencode(".png", cv2.cvtColor(rgba, cv2.COLOR_RGBA2BGRA), [
        cv2.IMWRITE_PNG_COMPRESSION, 1, cv2.IMWRITE_PNG_STRATEGY, cv2.IMWRITE_PNG_STRATEGY_HUFFMAN_ONLY,
        cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_PAETH])
    assert ok and len(data) <= 1.05 * len(libpng)


@needs_numba
def test_huffman_codes_against_rfc1951():
    k = png_writer._kernels()
    lengths = np.array([3, 3, 3, 3, 3, 2, 4, 4])  # RFC 1951 3.2.2's example: A-H
    expected = ["010", "011", "100", "101", "110", "00", "1110", "1111"]
    codes = k.canonical_codes(lengths)
    assert [format(int(c), f"0{n}b")[::-1] for c, n in zip(codes, lengths)] == expected
    np.testing.assert_array_equal(k.huffman_lengths(np.array([1, 1, 2, 4, 0]), 15), [3, 3, 2, 1, 0])
    np.testing.assert_array_equal(k.huffman_lengths(np.array([0, 0, 7, 0]), 15), [1, 0, 1, 0])  # a lone symbol
    fib = np.array([1, 1, 2, 3, 5, 8, 13, 21, 34, 55, 89, 144, 233, 377, 610, 987, 1597, 2584, 4181])
    unlimited = k.huffman_lengths(fib, 64)
    limited = k.huffman_lengths(fib, 7)
    assert unlimited.max() == 18 and limited.max() <= 7
    assert (2.0 ** -limited.astype(float)).sum() == 1.0  # complete, as inflaters expect


def test_without_numba_write_color_keeps_opencvs_writer(tmp_path, monkeypatch):
    rgb, mask = frame_like(7, 9, seed=1)
    monkeypatch.setattr(png_writer, "_kernels", lambda: None)
    assert not png_writer.available()
    with pytest.raises(ValueError, match="numba"):
        png_writer.encode_png(rgb)
    for m in (None, mask):
        native.write_color(tmp_path / "c.png", rgb, m)
        back, back_mask = native.read_color(tmp_path / "c.png")
        np.testing.assert_array_equal(back, rgb)
        assert (back_mask is None) if m is None else np.array_equal(back_mask, m)


@pytest.mark.parametrize("fast", [True, False])
def test_a_full_disk_is_exit_5_naming_the_file_and_leaves_nothing(tmp_path, monkeypatch, fast):
    if fast and not png_writer.available():
        pytest.skip("numba (the `fast` extra) is not installed")
    if not fast:
        monkeypatch.setattr(png_writer, "_kernels", lambda: None)
        monkeypatch.setattr(native, "free_bytes", lambda p: 1000)  # OpenCV only says False: the free space decides
    path = tmp_path / "000000-color.png"
    path.write_bytes(b"the frame before")  # a rerun over an old file must not truncate it

    class FullDisk(io.FileIO):
        def write(self, data):  # as a write on a full disk: part of the data, then ENOSPC
            super().write(memoryview(data)[: len(memoryview(data)) // 2])
            raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(native, "open", FullDisk, raising=False)  # the name write_color's writer opens with
    monkeypatch.setattr(cv2, "imwrite", lambda *a: False)
    rgb, mask = frame_like(20, 30, seed=2)
    with pytest.raises(ResourceError, match="000000-color.png: no space left") as e:
        native.write_color(path, rgb, mask)
    assert e.value.exit_code == 5
    if fast:  # the file's size is known before writing
        assert f"about {format_bytes(len(png_writer.encode_png(rgb, mask)))} needed" in str(e.value)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["000000-color.png"]
    assert path.read_bytes() == b"the frame before"


@pytest.mark.parametrize("fast", [True, False])
def test_a_wrong_mask_or_an_empty_image_is_refused_on_either_writer(tmp_path, monkeypatch, fast):
    """Both writers check the same things first: a background mask of another shape than the image, and an
    image without pixels, are BadInputErrors naming the file; nothing is written."""
    if fast and not png_writer.available():
        pytest.skip("numba (the `fast` extra) is not installed")
    if not fast:
        monkeypatch.setattr(png_writer, "_kernels", lambda: None)
    rgb = np.zeros((4, 6, 3), np.uint8)
    with pytest.raises(BadInputError, match=r"a-color.png \(background mask\).*shape \(6, 4\)"):
        native.write_color(tmp_path / "a-color.png", rgb, np.zeros((6, 4), bool))
    with pytest.raises(BadInputError, match=r"a-color.png \(colour\).*H, W > 0"):
        native.write_color(tmp_path / "a-color.png", np.zeros((0, 6, 3), np.uint8))
    assert not list(tmp_path.iterdir())


def depth_like(h: int, w: int, seed: int) -> np.ndarray:
    """H x W uint16 like a depth PNG's values (mm x 10): a tilted plane with noise, holes (0), a near block,
    the extremes 1 and 65535 (every byte value in both bytes)."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:h, 0:w]
    d = 8000 + 20 * y + 3 * x + rng.normal(0, 15, (h, w))
    d[rng.random((h, w)) < 0.05] = 0
    d[h // 3: h // 2, w // 3: w // 2] = 4123
    out = np.clip(d, 0, 65535).astype(np.uint16)
    out.flat[:2] = (1, 65535)
    return out


def inflated_rows(data: bytes) -> tuple[bytes, np.ndarray]:
    """(IHDR's data, the inflated scanlines (H, 1 + row bytes)) of a one-IDAT PNG, every CRC checked."""
    chunks, at = {}, 8
    while at < len(data):
        n = int.from_bytes(data[at:at + 4], "big")
        kind, body = data[at + 4:at + 8], data[at + 8:at + 8 + n]
        assert int.from_bytes(data[at + 8 + n:at + 12 + n], "big") == zlib.crc32(kind + body)
        chunks[kind] = body
        at += 12 + n
    ihdr = chunks[b"IHDR"]
    w, h, bits = int.from_bytes(ihdr[:4], "big"), int.from_bytes(ihdr[4:8], "big"), ihdr[8]
    raw = np.frombuffer(zlib.decompress(chunks[b"IDAT"]), np.uint8)
    return ihdr, raw.reshape(h, 1 + w * bits // 8)


@pytest.mark.parametrize("h, w", [(1, 1), (2, 3), (480, 640), (7, 1)])
def test_depth_and_labels_round_trip_through_libpng_and_pil(tmp_path, h, w):
    """Depth (libdeflate's writer where installed) and labels (OpenCV's, the Up filter) as _write_png writes
    them: libpng and PIL decode the same values."""
    depth = depth_like(h, w, seed=h + w)
    label = (np.arange(h * w).reshape(h, w) % 7 * (np.arange(w) > w // 2)).astype(np.uint8)
    for name, img in (("depth", depth), ("label", label)):
        path = tmp_path / f"000000-{name}.png"
        native._write_png(path, img)
        data = path.read_bytes()
        assert native.png_problem(data, inflate=True) is None
        back = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        assert back.dtype == img.dtype
        np.testing.assert_array_equal(back, img)
        pil = decode_pil(data)
        if pil is not None:
            np.testing.assert_array_equal(pil.astype(img.dtype), img)
    native.write_depth(tmp_path / "d.png", depth / 10000.0)  # through the public writers too
    np.testing.assert_allclose(native.read_depth(tmp_path / "d.png"), depth / 10000.0, atol=1e-9)


@needs_deflate
def test_the_depth_stream_is_sub_filtered_big_endian_samples():
    """By hand, after the PNG specification: 16-bit big-endian samples with the Sub filter (each byte less
    the byte 2 to its left, modulo 256); no larger than OpenCV's file."""
    depth = depth_like(60, 90, seed=5)
    ihdr, rows = inflated_rows(png_writer.encode_depth_png(depth))
    assert ihdr == (90).to_bytes(4, "big") + (60).to_bytes(4, "big") + bytes([16, 0, 0, 0, 0])
    assert (rows[:, 0] == 1).all()
    undone = rows[:, 1:].astype(np.int64)
    for x in range(2, undone.shape[1]):
        undone[:, x] = (undone[:, x] + undone[:, x - 2]) % 256
    np.testing.assert_array_equal((undone[:, 0::2] << 8) | undone[:, 1::2], depth)
    ok, libpng = cv2.imencode(".png", depth, [cv2.IMWRITE_PNG_COMPRESSION, 4, cv2.IMWRITE_PNG_FILTER,
                                              cv2.IMWRITE_PNG_FILTER_SUB])
    assert ok and len(png_writer.encode_depth_png(depth)) <= 1.05 * len(libpng)
    for bad in (np.zeros((3, 4), np.int16), np.zeros((3, 4), np.uint8), np.zeros((3, 4, 1), np.uint16),
                np.zeros((0, 4), np.uint16)):
        with pytest.raises(ValueError, match="expected H x W uint16"):
            png_writer.depth_png_parts(bad)


def test_without_deflate_depth_keeps_opencvs_writer(tmp_path, monkeypatch):
    monkeypatch.setattr(png_writer, "_deflate", lambda: None)
    assert not png_writer.depth_available()
    depth = depth_like(9, 11, seed=3)
    with pytest.raises(ValueError, match="deflate"):
        png_writer.depth_png_parts(depth)
    calls = []
    real = cv2.imwrite
    monkeypatch.setattr(cv2, "imwrite", lambda *a: calls.append(a[0]) or real(*a))
    native._write_png(tmp_path / "d.png", depth)
    assert len(calls) == 1
    np.testing.assert_array_equal(cv2.imread(str(tmp_path / "d.png"), cv2.IMREAD_UNCHANGED), depth)


@needs_deflate
def test_a_full_disk_writing_depth_is_exit_5_and_keeps_the_old_file(tmp_path, monkeypatch):
    path = tmp_path / "000000-depth.png"
    path.write_bytes(b"the frame before")

    class FullDisk(io.FileIO):
        def write(self, data):
            super().write(memoryview(data)[: len(memoryview(data)) // 2])
            raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(native, "open", FullDisk, raising=False)
    with pytest.raises(ResourceError, match="000000-depth.png: no space left") as e:
        native.write_depth(path, depth_like(20, 30, seed=1) / 10000.0)
    assert e.value.exit_code == 5
    assert sorted(p.name for p in tmp_path.iterdir()) == ["000000-depth.png"]
    assert path.read_bytes() == b"the frame before"
