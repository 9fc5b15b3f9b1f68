"""The YCB-Video native frame format, read and written exactly.

A frame is a group of files sharing a prefix, e.g. ``data/0000/000001``:

- ``-color.png``: 8-bit RGB (data_syn: RGBA, alpha 0 marks the background);
- ``-depth.png``: 16-bit, metres x ``factor_depth`` (10000, i.e. 0.1 mm);
- ``-label.png``: 8-bit class id per pixel (0 background, ids of the object set: 1..21 in classes.txt
  order for YCB-Video);
- ``-instance.png`` (ycbv's addition, where a frame has it): 8-bit, 0 background, i + 1 for the i-th
  object of the meta, so that two instances of one class are told apart;
- ``-box.txt``: ``name x1 y1 x2 y2`` per object;
- ``-meta.mat``: ``poses`` 3x4xN object-to-camera (3x4 when N = 1), ``cls_indexes`` (real videos N x 1
  uint8; data_syn 1 x N float32), ``center`` N x 2, ``factor_depth``, ``intrinsic_matrix`` 3x3,
  ``rotation_translation_matrix`` 3x4 (world -> camera; absent in data_syn), ``vertmap`` H x W x 3.

The reader accepts both the real-video and the data_syn forms; the writer writes the real videos' form
(uint8 N x 1 ``cls_indexes``, float64 ``poses``/``center``, uint16 ``factor_depth``, compressed MAT v5).
Depth is converted to float32 metres here and only here.
"""

from __future__ import annotations

import os
from io import BytesIO
from pathlib import Path
from typing import Any

import numpy as np

from ycbvideo.atomic import atomic_path, write_text_atomic
from ycbvideo.errors import BadInputError, UnknownObjectError, disk_full_error, free_bytes
from ycbvideo.validate import existing_file
from ycbvideo.formats.frame import Frame, ObjectAnnotation, projected_centers
from ycbvideo.geometry.camera import check_intrinsics
from ycbvideo.models.classes import default_objects
from ycbvideo.models.objects import MAX_OBJECT_ID, ObjectSet

SUFFIXES = ("color.png", "depth.png", "label.png", "box.txt", "meta.mat")
INSTANCE_SUFFIX = "instance.png"
DEFAULT_FACTOR_DEPTH = 10000.0


def frame_file(prefix: str | Path, suffix: str) -> Path:
    """Path of one of a frame's files: ``frame_file("data/0000/000001", "meta.mat")``."""
    prefix = Path(prefix)
    return prefix.with_name(f"{prefix.name}-{suffix}")


# ----------------------------------------------------------------------------- images


#: Channels of each PNG colour type (grey, RGB, palette, grey + alpha, RGBA).
PNG_CHANNELS = {0: 1, 2: 3, 3: 1, 4: 2, 6: 4}
#: Adam7's passes: (first column, first row, column step, row step).
_ADAM7 = ((0, 0, 8, 8), (4, 0, 8, 8), (0, 4, 4, 8), (2, 0, 4, 4), (0, 2, 2, 4), (1, 0, 2, 2), (0, 1, 1, 2))
#: Bytes inflated at a time by png_problem: the image itself is never held.
_INFLATE_BLOCK = 1 << 16


def png_image_bytes(width: int, height: int, channels: int, bits: int, interlaced: bool) -> int:
    """Bytes of a PNG's inflated image data: per row (of each Adam7 pass where ``interlaced``) one filter
    byte and ceil(width x channels x bits / 8) bytes of pixels."""
    passes = _ADAM7 if interlaced else ((0, 0, 1, 1),)
    total = 0
    for x0, y0, dx, dy in passes:
        w, h = -(-(width - x0) // dx), -(-(height - y0) // dy)
        if w > 0 and h > 0:
            total += h * (1 + (w * channels * bits + 7) // 8)
    return total


def _png_chunks(data: bytes) -> tuple[str | None, bytes, list[memoryview]]:
    """(problem or None, the IHDR chunk's 13 bytes, the IDAT chunks' data in order) of a PNG file's bytes:
    the signature, each chunk's length and CRC-32, IHDR first and IEND last."""
    import zlib

    if len(data) < 8 or data[:8] != b"\x89PNG\r\n\x1a\n":
        return "not a PNG file", b"", []
    view, pos, n, idat, ihdr = memoryview(data), 8, len(data), [], None
    while pos + 12 <= n:
        length = int.from_bytes(data[pos:pos + 4], "big")
        kind = data[pos + 4:pos + 8]
        end = pos + 8 + length
        if end + 4 > n:  # a chunk runs past the end
            return "truncated PNG (no IEND chunk at the end)", b"", []
        if zlib.crc32(view[pos + 4:end]) != int.from_bytes(data[end:end + 4], "big"):
            return f"corrupt PNG ({kind.decode('latin-1')} chunk at byte {pos} fails its CRC)", b"", []
        if pos == 8:
            if kind != b"IHDR" or length != 13:
                return "not a PNG file (no IHDR chunk first)", b"", []
            ihdr = data[pos + 8:end]
        if kind == b"IDAT":
            idat.append(view[pos + 8:end])
        pos = end + 4
        if kind == b"IEND":
            break
    if ihdr is None or data[pos - 8:pos - 4] != b"IEND":
        return "truncated PNG (no IEND chunk at the end)", b"", []
    return None, ihdr, idat


def _inflated_size(idat: list[memoryview], limit: int) -> tuple[str | None, int]:
    """(problem or None, bytes) of the zlib stream of ``idat`` inflated block by block (never more than
    ``_INFLATE_BLOCK`` bytes held, and no further than ``limit`` + 1 bytes)."""
    import zlib

    stream, size = zlib.decompressobj(), 0
    try:
        for chunk in idat:
            pending = chunk
            while pending and not stream.eof:
                size += len(stream.decompress(pending, _INFLATE_BLOCK))
                pending = stream.unconsumed_tail
                if size > limit:
                    return None, size
        while not stream.eof and size <= limit:  # what the last input still holds
            out = stream.decompress(b"", _INFLATE_BLOCK)
            if not out:
                break
            size += len(out)
    except zlib.error as e:
        return f"corrupt PNG (image data: {e})", size
    if not stream.eof:
        return "corrupt PNG (the image data's zlib stream ends early)", size
    return None, size


def png_problem(data: bytes, inflate: bool = False) -> str | None:
    """What is wrong with a PNG file's bytes, or None: the signature, each chunk's length and CRC-32 (the
    PNG specification's integrity check: a corrupt IDAT with its header and IEND intact fails it), IHDR first
    and IEND last; with ``inflate``, also the image data's zlib stream: inflated block by block (the image
    is never held), complete, adler-checked and of the size IHDR implies (:func:`png_image_bytes`; a CRC
    recomputed over a broken stream passes the chunk checks). libpng is not involved, so it prints nothing."""
    problem, ihdr, idat = _png_chunks(data)
    if problem or not inflate:
        return problem
    width, height = int.from_bytes(ihdr[0:4], "big"), int.from_bytes(ihdr[4:8], "big")
    bits, colour, interlaced = ihdr[8], ihdr[9], ihdr[12]
    if colour not in PNG_CHANNELS or bits not in (1, 2, 4, 8, 16) or interlaced not in (0, 1):
        return f"corrupt PNG (IHDR: colour type {colour}, bit depth {bits}, interlace {interlaced})"
    need = png_image_bytes(width, height, PNG_CHANNELS[colour], bits, bool(interlaced))
    problem, size = _inflated_size(idat, need)
    if problem:
        return problem
    if size > need:
        return f"corrupt PNG (image data longer than the {need} bytes {width} x {height} needs)"
    if size < need:
        return f"corrupt PNG (image data of {size} bytes, {width} x {height} needs {need})"
    return None


def _imdecode_quietly(data: np.ndarray) -> tuple[np.ndarray | None, str]:
    """``cv2.imdecode`` (every channel and bit depth as stored) with file descriptor 2 sent into a pipe for
    the call: libpng prints its errors there itself ("libpng error: ..."), beside our one line. Returns
    (the image or None, what was printed); where the image decodes, what was printed (a libpng warning, or
    another thread's output in that moment) is passed on to descriptor 2. Only the main thread swaps the
    descriptor (it is the whole process's); other threads decode as cv2 does. The pipe's ends do not block:
    text beyond its buffer (64 kB) is lost rather than stopping the decode."""
    import sys
    import threading

    import cv2

    if threading.current_thread() is not threading.main_thread():
        # descriptor 2 is the process's: two threads swapping it at once could leave it on the pipe
        return cv2.imdecode(data, cv2.IMREAD_UNCHANGED), ""
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError, AttributeError):  # no descriptor 2 (a daemon) or no sys.stderr: nothing to guard
        return cv2.imdecode(data, cv2.IMREAD_UNCHANGED), ""
    read_end, write_end = os.pipe()
    os.set_blocking(read_end, False)
    os.set_blocking(write_end, False)
    try:
        os.dup2(write_end, 2)
        try:
            img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            os.close(write_end)
        printed = _drain(read_end)
    finally:
        os.close(read_end)
    if img is not None and printed:
        os.write(2, printed)
    return img, "; ".join(printed.decode(errors="replace").split("\n")).strip("; ")


def _drain(fd: int) -> bytes:
    """Everything waiting in the non-blocking pipe end ``fd`` (its write end closed)."""
    parts = []
    while True:
        try:
            block = os.read(fd, 1 << 16)
        except BlockingIOError:
            break
        if not block:
            break
        parts.append(block)
    return b"".join(parts)


def _read_png(path: Path) -> np.ndarray:
    """Decode a PNG with every channel and bit depth as stored; clear errors for missing/corrupt files.

    The chunks' CRCs are checked first (:func:`png_problem`, a twentieth of a decode); a file that still
    fails to decode (a broken zlib stream under recomputed CRCs) is then inflated by :func:`png_problem`
    for the error, and libpng's own line is not shown. Inflating every file before decoding would add about
    two thirds of a decode (11 ms beside cv2.imread's 17 ms for a 640 x 480 colour frame, measured)."""
    existing_file(path)
    data = np.fromfile(path, dtype=np.uint8)
    if data.size < 8 or data[:8].tobytes() != b"\x89PNG\r\n\x1a\n":
        raise BadInputError(path, "not a PNG file")
    problem = png_problem(data.tobytes())  # before libpng, which would print its own line
    if problem:
        raise BadInputError(path, problem)
    img, printed = _imdecode_quietly(data)
    if img is None:
        raise BadInputError(path, png_problem(data.tobytes(), inflate=True)
                            or f"corrupt PNG (cannot be decoded: {printed or 'no image'})")
    return img


def read_color(path: str | Path) -> tuple[np.ndarray, np.ndarray | None]:
    """Read a colour PNG: (H x W x 3 uint8 RGB, background mask H x W bool or None).

    An RGBA file (data_syn) gives the mask ``alpha == 0``; RGB files give None.
    """
    path = Path(path)
    img = _read_png(path)
    if img.dtype != np.uint8:
        raise BadInputError(path, f"colour must be 8-bit, got {img.dtype}")
    if img.ndim == 2:
        raise BadInputError(path, "colour image has one channel; expected RGB or RGBA")
    if img.shape[2] == 4:
        return np.ascontiguousarray(img[:, :, 2::-1]), img[:, :, 3] == 0
    if img.shape[2] != 3:
        raise BadInputError(path, f"colour image has {img.shape[2]} channels; expected 3 or 4")
    return np.ascontiguousarray(img[:, :, ::-1]), None


def read_depth(path: str | Path, factor_depth: float = DEFAULT_FACTOR_DEPTH) -> np.ndarray:
    """Read a 16-bit depth PNG as H x W float32 metres (0 = no measurement)."""
    path = Path(path)
    img = _read_png(path)
    if img.ndim != 2:
        raise BadInputError(path, f"depth must have one channel, got shape {img.shape}")
    if img.dtype != np.uint16:
        raise BadInputError(path, f"depth must be a 16-bit PNG (metres x factor_depth), got {img.dtype}")
    if not factor_depth > 0:
        raise BadInputError(path, f"factor_depth must be positive, got {factor_depth}")
    return (img.astype(np.float64) / factor_depth).astype(np.float32)


def _read_mask_png(path: Path, what: str) -> np.ndarray:
    """A one-channel 8-bit PNG (a label or instance mask) as H x W uint8; BadInputError naming ``path`` and
    ``what`` it is otherwise."""
    img = _read_png(path)
    if img.ndim != 2 or img.dtype != np.uint8:
        raise BadInputError(path, f"{what} must be a one-channel 8-bit PNG, got {img.dtype} shape {img.shape}")
    return img


def read_label(path: str | Path, objects: ObjectSet | None = None) -> np.ndarray:
    """Read a label PNG: H x W uint8 class ids, 0 or ids of ``objects`` (default: YCB-Video, 0..21)."""
    path = Path(path)
    img = _read_mask_png(path, "label")
    _check_ids_in_set(img, objects or default_objects(), str(path))
    return img


def read_instance_label(path: str | Path, n_objects: int) -> np.ndarray:
    """Read an ``-instance.png``: H x W uint8, 0 background, i + 1 for the meta's i-th object."""
    path = Path(path)
    img = _read_mask_png(path, "instance mask")
    if int(img.max(initial=0)) > n_objects:
        raise BadInputError(path, f"instance index {int(img.max())} but the meta has {n_objects} objects")
    return img


def _check_ids_in_set(label: np.ndarray, objects: ObjectSet, where: str) -> None:
    """BadInputError naming ``where`` when ``label`` holds a value that is neither 0 nor an id of ``objects``."""
    label = np.asarray(label)
    # the values present: one bincount for 8-bit images (the PNGs), np.unique for anything else
    present = np.flatnonzero(np.bincount(label.ravel())) if label.dtype == np.uint8 else np.unique(label)
    bad = [int(v) for v in present if v != 0 and v not in objects]
    if bad:
        raise BadInputError(where, f"label holds class id {bad[0]}, which is not "
                                   f"0 or an id of the object set ({len(objects)} objects, ids {objects.ids[0]}..{objects.max_id})")


def _write_png(path: Path, img: np.ndarray, colour: bool = False) -> None:
    import cv2

    from ycbvideo.formats import png_writer

    if not colour and img.ndim == 2 and img.dtype == np.uint16 and 0 not in img.shape \
            and png_writer.depth_available():  # libdeflate: half of OpenCV's CPU for depth, the same pixels
        _write_parts(path, png_writer.depth_png_parts(img))
        return
    params = [cv2.IMWRITE_PNG_COMPRESSION, 1]  # zlib level 1: about twice as fast as the default, files ~7% larger
    if img.dtype == np.uint8 and img.ndim == 2 and hasattr(cv2, "IMWRITE_PNG_FILTER"):  # labels, instance masks:
        # no filter and run-length deflate: synthetic 640x480 labels 2.5 -> 0.6 ms, 5.6 -> 3.1 kB (2026-12-23);
        # 0.89 ms a label against 1.18 with the Up filter and 1.0-2.8 with libdeflate at its levels 1-9 (2026-12-24)
        params += [cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_NONE, cv2.IMWRITE_PNG_STRATEGY, cv2.IMWRITE_PNG_STRATEGY_RLE]
    if img.dtype == np.uint16 and hasattr(cv2, "IMWRITE_PNG_FILTER"):  # depth: the Sub filter at level 4 is as fast
        # as level 1 and smaller: noisy simulated 640x480 depth 225 -> 169 kB, synthetic 320x240 19 -> 16 kB,
        # real YCB-Video 87 -> 74 kB (2026-12-23, OpenCV 4.14)
        params = [cv2.IMWRITE_PNG_COMPRESSION, 4, cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_SUB]
    if colour:  # Paeth filter + Huffman-only deflate: 20-35% faster than level 1 and 26% smaller on synthetic
        # colour (its noise defeats deflate's string matching); depth and label compress better with matching
        params += [cv2.IMWRITE_PNG_STRATEGY, cv2.IMWRITE_PNG_STRATEGY_HUFFMAN_ONLY]
        if hasattr(cv2, "IMWRITE_PNG_FILTER"):  # OpenCV >= 4.11
            params += [cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_PAETH]
    with atomic_path(path) as tmp:
        if not cv2.imwrite(str(tmp), img, params):
            # OpenCV says only False: a disk without room for the uncompressed image is a full disk (exit 5)
            free = free_bytes(tmp)
            if free is not None and free < img.nbytes + (1 << 20):
                raise disk_full_error(path, img.nbytes)
            raise BadInputError(path, "could not write PNG")


def write_color(path: str | Path, rgb: np.ndarray, background_mask: np.ndarray | None = None) -> None:
    """Write H x W x 3 uint8 RGB as PNG; with ``background_mask``, as RGBA with alpha 0 there (data_syn)."""
    rgb = np.asarray(rgb)
    if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3 or 0 in rgb.shape:
        raise BadInputError(f"{path} (colour)", f"expected H x W x 3 uint8 with H, W > 0, got {rgb.dtype} {rgb.shape}")
    if background_mask is not None and np.shape(background_mask) != rgb.shape[:2]:
        raise BadInputError(f"{path} (background mask)", f"shape {np.shape(background_mask)}, the image {rgb.shape[:2]}")
    import cv2

    from ycbvideo.formats import png_writer

    if png_writer.available():  # numba's Paeth + literal-only deflate: the same pixels, a third of cv2's CPU
        _write_parts(Path(path), png_writer.png_parts(rgb, background_mask))
        return
    if background_mask is None:
        bgr = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR)
    else:
        bgr = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGRA)  # alpha 255
        np.copyto(bgr[..., 3], 0, where=np.asarray(background_mask, dtype=bool))
    _write_png(Path(path), bgr, colour=True)


def _write_parts(path: Path, parts: list) -> None:
    """Write the bytes-like ``parts`` in order to ``path`` atomically; a full disk is the ResourceError of
    disk_full_error (exit 5) naming ``path``, with nothing left under either name."""
    import errno

    try:
        with atomic_path(path) as tmp, open(tmp, "wb") as f:
            f.writelines(parts)
    except OSError as e:
        if e.errno in (errno.ENOSPC, errno.EDQUOT):
            raise disk_full_error(path, sum(memoryview(p).nbytes for p in parts)) from e
        raise


def depth_to_png_values(depth_m: np.ndarray, factor_depth: float, where: str = "depth") -> np.ndarray:
    """H x W float metres -> uint16 PNG values ``round(depth * factor)``; errors out of range."""
    d = np.asarray(depth_m)
    if d.ndim != 2:
        raise BadInputError(where, f"depth must be H x W, got shape {d.shape}")
    if d.dtype not in (np.float32, np.float64):
        d = d.astype(np.float64)
    lo, hi = (float(d.min()), float(d.max())) if d.size else (0.0, 0.0)
    if not (np.isfinite(lo) and np.isfinite(hi)):  # NaN or inf somewhere (min and max show both): 0 there
        d = np.where(np.isfinite(d), d, 0.0)
        lo, hi = (float(d.min()), float(d.max())) if d.size else (0.0, 0.0)
    if min(lo, 0.0) < 0:
        raise BadInputError(where, "negative depth")
    if max(np.rint(hi * float(factor_depth)), 0.0) > 65535:  # rint(d * factor) grows with d: its largest
        raise BadInputError(
            where, f"depth up to {hi:.2f} m does not fit 16 bits at factor {factor_depth:g} (max {65535 / factor_depth:.4f} m)"
        )
    # rint(float64(d) * factor) straight into uint16: the values of rint(...).astype(uint16), one pass fewer
    v = np.multiply(d, float(factor_depth), dtype=np.float64)
    return np.rint(v, out=np.empty(d.shape, np.uint16), casting="unsafe")


def write_depth(path: str | Path, depth_m: np.ndarray, factor_depth: float = DEFAULT_FACTOR_DEPTH) -> None:
    """Write H x W float metres as a 16-bit PNG of ``round(depth * factor_depth)``."""
    _write_png(Path(path), depth_to_png_values(depth_m, factor_depth, f"{path} (depth)"))


def write_label(path: str | Path, label: np.ndarray, objects: ObjectSet | None = None) -> None:
    """Write an H x W label image (0 or class ids of ``objects``, default YCB-Video) as an 8-bit PNG."""
    _write_png(Path(path), _check_label(label, path, objects).astype(np.uint8))


def write_instance_label(path: str | Path, instance: np.ndarray, n_objects: int) -> None:
    """Write an ``-instance.png``: H x W, 0 background, i + 1 for the meta's i-th object (of ``n_objects``)."""
    inst = np.asarray(instance)
    if inst.ndim != 2 or (inst.size and (inst.min() < 0 or inst.max() > min(n_objects, 255))):
        raise BadInputError(path, f"instance mask must be H x W with values 0..{n_objects}, got shape {inst.shape}")
    _write_png(Path(path), inst.astype(np.uint8))


def _check_label(label: np.ndarray, path: str | Path, objects: ObjectSet | None = None) -> np.ndarray:
    label = np.asarray(label)
    if label.ndim != 2:
        raise BadInputError(f"{path} (label)", f"expected H x W, got shape {label.shape}")
    if label.size and (label.min() < 0 or label.max() > MAX_OBJECT_ID):
        raise BadInputError(f"{path} (label)", f"class ids must be in 0..{MAX_OBJECT_ID}, got {label.min()}..{label.max()}")
    if objects is not None:
        _check_ids_in_set(label, objects, f"{path} (label)")
    return label


# ----------------------------------------------------------------------------- box.txt


def read_boxes(path: str | Path, objects: ObjectSet | None = None) -> list[tuple[str, tuple[float, float, float, float]]]:
    """Read ``-box.txt``: [(class name, (x1, y1, x2, y2))] in file order; names must be in ``objects``
    (default: YCB-Video). A name appears once per instance."""
    path = existing_file(path)
    out = []
    for lineno, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip():
            continue
        parts = line.split()
        if len(parts) != 5:
            raise BadInputError(f"{path}:{lineno}", f"expected 'name x1 y1 x2 y2', got {line!r}")
        try:
            box = tuple(float(x) for x in parts[1:])
        except ValueError:
            raise BadInputError(f"{path}:{lineno}", f"box coordinates are not numbers: {line!r}") from None
        (objects or default_objects()).info(parts[0])
        out.append((parts[0], box))  # type: ignore[arg-type]
    return out


def write_boxes(path: str | Path, objects: list[ObjectAnnotation]) -> None:
    """Write ``-box.txt`` (two decimals, as the dataset) for the objects that have a box."""
    lines = [f"{o.name} {o.box[0]:.2f} {o.box[1]:.2f} {o.box[2]:.2f} {o.box[3]:.2f}\n" for o in objects if o.box is not None]
    write_text_atomic(path, "".join(lines))


# ----------------------------------------------------------------------------- meta.mat


def _numeric(path: Path, m: dict, key: str) -> np.ndarray:
    """Field ``key`` of a loaded MAT file as a float64 array; BadInputError naming the file and field where
    it is not numbers (text, a struct, a cell array)."""
    try:
        return np.asarray(m[key], dtype=np.float64)
    except (TypeError, ValueError):
        raise BadInputError(f"{path}: {key}", f"must be numbers, got {np.asarray(m[key]).dtype} values") from None


def _finite(path: Path, key: str, values: np.ndarray) -> np.ndarray:
    """``values`` after checking that every one is finite: BadInputError naming the file, the field and the
    first NaN or infinite entry (its index in the field as stored)."""
    bad = np.argwhere(~np.isfinite(values))
    if bad.size:
        raise BadInputError(f"{path}: {key}", f"contains NaN or infinite values ({len(bad)}; the first at index "
                                              f"{tuple(int(i) for i in bad[0])}: {values[tuple(bad[0])]})")
    return values


#: the meta.mat variables read_meta reads (the files hold no others but a pose's "center" and the vertmap)
META_VARIABLES = ("poses", "cls_indexes", "center", "factor_depth", "intrinsic_matrix",
                  "rotation_translation_matrix", "vertmap")


def read_meta(path: str | Path, vertmap: bool = True, objects: ObjectSet | None = None) -> dict[str, Any]:
    """Read ``-meta.mat`` into normalised fields.

    Returns a dict with ``poses`` (N x 4 x 4 float64, T_cam_from_obj), ``cls_indexes`` (N,) int64,
    ``center`` (N x 2 float64 or None), ``factor_depth`` float, ``intrinsic_matrix`` 3x3 float64,
    ``rotation_translation_matrix`` (4x4 T_cam_from_world or None), ``vertmap`` (H x W x 3 float32 or
    None; skipped when ``vertmap`` is False, which reads faster). Class ids must be ids of ``objects``
    (default: the YCB-Video set); an id outside it is an UnknownObjectError naming the file.
    """
    path = existing_file(path)
    m = read_mat_variables(path, set(META_VARIABLES) if vertmap else set(META_VARIABLES) - {"vertmap"})
    out: dict[str, Any] = _objects_of_meta(path, m, objects)
    n = len(out["cls_indexes"])
    center = m.get("center")
    if center is not None:
        center = _finite(path, "center", _numeric(path, m, "center"))
        if center.size != 2 * n:
            raise BadInputError(f"{path}: center", f"expected {n} x 2, got {m['center'].shape}")
        center = center.reshape(-1, 2)
        if center.shape[0] != n:
            raise BadInputError(f"{path}: center", f"expected {n} x 2, got {m['center'].shape}")
    out["center"] = center
    factor = _numeric(path, m, "factor_depth").reshape(-1) if "factor_depth" in m else np.array([DEFAULT_FACTOR_DEPTH])
    if factor.size != 1:
        raise BadInputError(f"{path}: factor_depth", f"expected one number, got {factor.size}")
    if not (np.isfinite(factor[0]) and factor[0] > 0):
        raise BadInputError(f"{path}: factor_depth", f"must be a positive number (depth units per metre), got {factor[0]}")
    out["factor_depth"] = float(factor[0])
    if "intrinsic_matrix" not in m:
        raise BadInputError(path, "meta.mat has no 'intrinsic_matrix' field")
    K = _finite(path, "intrinsic_matrix", _numeric(path, m, "intrinsic_matrix"))
    if K.shape != (3, 3):
        raise BadInputError(f"{path}: intrinsic_matrix", f"expected 3x3, got {K.shape}")
    check_intrinsics(f"{path}: intrinsic_matrix", K)
    out["intrinsic_matrix"] = K
    rt = m.get("rotation_translation_matrix")
    if rt is not None:
        rt = _finite(path, "rotation_translation_matrix", _numeric(path, m, "rotation_translation_matrix"))
        if rt.shape != (3, 4):
            raise BadInputError(f"{path}: rotation_translation_matrix", f"expected 3x4, got {rt.shape}")
        rt = np.vstack([rt, [0.0, 0.0, 0.0, 1.0]])
    out["rotation_translation_matrix"] = rt
    vm = m.get("vertmap") if vertmap else None
    if vm is not None:
        raw = _numeric(path, m, "vertmap")
        with np.errstate(invalid="ignore"):
            if raw.dtype.kind == "f" and raw.dtype.itemsize > 4 and np.any(np.abs(raw) > np.finfo(np.float32).max):
                raise BadInputError(f"{path}: vertmap", "values beyond float32's range (model coordinates in metres)")
        vm = raw.astype(np.float32)
        if vm.ndim != 3 or vm.shape[2] != 3:
            raise BadInputError(f"{path}: vertmap", f"expected H x W x 3, got {vm.shape}")
    out["vertmap"] = vm
    return out


def read_meta_objects(path: str | Path, objects: ObjectSet | None = None) -> dict[str, np.ndarray]:
    """Only ``poses`` (N x 4 x 4 float64, T_cam_from_obj) and ``cls_indexes`` (N,) int64 of ``-meta.mat``,
    as read_meta returns them, checked as read_meta checks them (the same errors, naming the file and
    field); the file's other variables are neither read nor checked (what an evaluation needs: 0.23 against
    0.47 ms a file for read_meta(vertmap=False) on the benchmark's 600 kB metas)."""
    path = Path(path)
    return _objects_of_meta(path, read_mat_variables(path, {"poses", "cls_indexes"}), objects)


def read_mat_variables(path: str | Path, names: set[str]) -> dict[str, Any]:
    """The variables ``names`` of the MAT file ``path`` (those it holds), as
    ``scipy.io.loadmat(path, variable_names=...)`` returns them; BadInputError naming the file where it is not
    a readable MAT file.

    The MAT v5 elements are found by _mat_kept (the others skipped unread) and a plain numeric array is taken
    from its bytes (_plain_matrix); anything else (text, cells, structs, sparse or complex arrays, MAT v4 or
    v7.3 files) goes to scipy.
    """
    path = existing_file(path)
    kept = _mat_kept(path, names)
    if kept is None:  # not a plain MAT v5 stream: scipy reads it or says why not
        return _load_mat(path, path, sorted(names))
    header, endian, elements = kept
    try:
        arrays = [_plain_matrix(e, endian) for e in elements]
    except ValueError as e:
        raise BadInputError(path, f"corrupt MAT file: a numeric variable's {e}") from None
    if all(a is not None for a in arrays):
        return dict(a for a in arrays if a is not None)
    return _load_mat(path, BytesIO(header + b"".join(elements)))


def _load_mat(path: Path, source: "Path | BytesIO", names: list[str] | None = None) -> dict[str, Any]:
    """scipy's loadmat of ``source`` (the file ``path`` or a filtered copy of it; only the variables
    ``names`` where given); BadInputError naming ``path`` where it is not a readable MAT file."""
    import scipy.io

    try:
        return scipy.io.loadmat(source, variable_names=names)
    except BadInputError:
        raise
    except Exception as e:  # scipy raises ValueError, TypeError, zlib errors ... for corrupt files
        raise BadInputError(path, f"cannot read MAT file ({type(e).__name__}: {e})") from None


def _objects_of_meta(path: Path, m: dict, objects: ObjectSet | None) -> dict[str, np.ndarray]:
    """``poses`` (N x 4 x 4 float64) and ``cls_indexes`` (N,) int64 of a loaded meta.mat ``m``, checked:
    both present, class ids integers of ``objects`` (default: the YCB-Video set), poses finite 3x4xN."""
    for required in ("poses", "cls_indexes"):
        if required not in m:
            raise BadInputError(path, f"meta.mat has no '{required}' field")
    cls = _numeric(path, m, "cls_indexes").reshape(-1)
    if cls.size and (not np.all(np.isfinite(cls)) or not np.all(cls == np.round(cls))):
        raise BadInputError(f"{path}: cls_indexes", "class indexes must be integers")
    cls = cls.astype(np.int64)
    objects = objects or default_objects()
    for c in cls:
        if int(c) not in objects:
            raise UnknownObjectError(f"{path}: cls_indexes", f"class id {c} is not an id of the object set "
                                                            f"({len(objects)} objects, ids {objects.ids[0]}..{objects.max_id})")
    n = cls.size
    poses = _finite(path, "poses", _numeric(path, m, "poses"))
    if poses.ndim == 2:
        poses = poses[:, :, None]
    if poses.shape[:2] != (3, 4) or poses.shape[2] != n:
        raise BadInputError(f"{path}: poses", f"expected 3x4x{n} for {n} objects, got {'x'.join(map(str, m['poses'].shape))}")
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :] = np.moveaxis(poses, 2, 0)
    return {"poses": T, "cls_indexes": cls}


def _mat_kept(path: Path, keep: set[str]) -> tuple[bytes, str, list[bytes]] | None:
    """The variables of the MAT v5 file ``path`` named in ``keep``: (the 128-byte header, the byte order "<"
    or ">", each kept variable's miMATRIX element, tag included, inflated where it was compressed). The
    others are skipped by seeking past them (a meta.mat's compressed vertmap is most of its 600 kB); only
    the first bytes of each are read, to learn its name.

    None where the file is not a plain MAT v5 element stream (or a variable's head does not inflate), for
    scipy to read or reject whole; a variable cut short (a truncated file) is a BadInputError naming the
    file, not a variable silently left out.
    """
    import struct
    import zlib

    with open(path, "rb") as f:
        size = os.fstat(f.fileno()).st_size
        header = f.read(128)
        if len(header) < 128 or header[126:128] not in (b"IM", b"MI"):
            return None
        endian = "<" if header[126:128] == b"IM" else ">"
        kept, pos = [], 128
        while pos < size:
            tag = f.read(8)
            if len(tag) < 8:
                raise BadInputError(path, f"truncated MAT file: {size - pos} stray bytes at the end (byte {pos})")
            mtype, nbytes = struct.unpack(endian + "II", tag)
            if mtype in (14, 15) and pos + 8 + nbytes > size:
                raise BadInputError(path, f"truncated MAT file: the variable at byte {pos} needs {nbytes} bytes, "
                                          f"{size - pos - 8} are left ({size} bytes in all)")
            length = nbytes + ((8 - nbytes % 8) % 8 if mtype != 15 else 0)
            head = f.read(min(length, 512))
            try:
                element = zlib.decompressobj().decompress(head, 256) if mtype == 15 else tag + head
            except zlib.error:
                return None
            if mtype in (14, 15) and _matrix_name(element, endian) in keep:
                rest = f.read(length - len(head))
                try:
                    kept.append(zlib.decompress(head + rest) if mtype == 15 else tag + head + rest)
                except zlib.error:
                    return None
            else:
                f.seek(pos + 8 + length)
            pos += 8 + length
    return header, endian, kept


#: MAT v5 data types of numeric arrays -> numpy's type codes (the byte order is the file's).
_MAT_NUMBERS = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 9: "f8", 12: "i8", 13: "u8"}


def _plain_matrix(element: bytes, endian: str) -> tuple[str, np.ndarray] | None:
    """(name, array) of an inflated MAT v5 miMATRIX ``element`` (tag included) holding a real, full numeric
    array (MATLAB's double, single and integer classes, no complex, global or logical flag), as
    scipy.io.loadmat returns it by default (the stored number type, the dimensions in Fortran order);
    None for any other element (scipy reads those). ValueError where the element is of a numeric class (with
    those flags or not) but its parts do not fit it (a corrupt file: scipy's reader can crash on those, e.g.
    on a complex flag set on a real array)."""
    import math
    import struct

    try:
        mtype, _ = struct.unpack(endian + "II", element[:8])
        ftype, fbytes, flags = struct.unpack(endian + "III", element[8:20])
    except struct.error:
        return None
    if mtype != 14 or ftype != 6 or fbytes != 8 or not 6 <= flags & 0xFF <= 15:
        return None
    try:
        dtype, dims_at, dims_bytes, pos = _mat_sub_element(element, 24, endian)
        name_type, name_at, name_bytes, pos = _mat_sub_element(element, pos, endian)
        parts = [_mat_sub_element(element, pos, endian)]  # the real part, then the imaginary one if complex
        if flags & 0x0800:
            parts.append(_mat_sub_element(element, parts[0][3], endian))
    except struct.error:
        raise ValueError("the array's parts end past the variable") from None
    if dtype != 5 or dims_bytes < 8 or dims_bytes % 4:
        raise ValueError(f"its dimensions are not 2 or more int32 (type {dtype}, {dims_bytes} bytes)")
    if name_type != 1:
        raise ValueError(f"its name is not int8 text (type {name_type})")
    if parts[-1][3] < len(element):
        raise ValueError(f"{len(element) - parts[-1][3]} bytes follow its values")
    dims = tuple(int(d) for d in np.frombuffer(element, endian + "i4", dims_bytes // 4, dims_at))
    count = math.prod(dims)
    for data_type, _, data_bytes, _ in parts:
        if data_type not in _MAT_NUMBERS:
            raise ValueError(f"its values are of no numeric MAT type (type {data_type})")
        if min(dims) < 0 or count * np.dtype(_MAT_NUMBERS[data_type]).itemsize != data_bytes:
            raise ValueError(f"dimensions {'x'.join(map(str, dims))} do not fit its {data_bytes} bytes of "
                             f"{np.dtype(_MAT_NUMBERS[data_type]).name} values")
    try:
        name = element[name_at : name_at + name_bytes].decode("ascii")
    except UnicodeDecodeError:
        raise ValueError("its name is not ASCII") from None
    if flags & 0x0E00:  # complex, global or logical: scipy reads it, its parts checked here
        return None
    return name, np.frombuffer(element, np.dtype(endian + _MAT_NUMBERS[parts[0][0]]), count, parts[0][1]).reshape(
        dims, order="F")


def _mat_sub_element(element: bytes, pos: int, endian: str) -> tuple[int, int, int, int]:
    """(data type, where its data starts, its byte count, where the next sub-element starts) of the MAT v5
    sub-element at byte ``pos`` of ``element`` (a tag and data padded to 8 bytes, or the small format:
    type and count in one word, up to 4 bytes of data beside them)."""
    import struct

    word, count = struct.unpack(endian + "II", element[pos : pos + 8])
    if word >> 16:
        if pos + 8 > len(element):
            raise ValueError("sub-element past the element's end")
        return word & 0xFFFF, pos + 4, word >> 16, pos + 8
    end = pos + 8 + count + (8 - count % 8) % 8
    if pos + 8 + count > len(element):
        raise ValueError("sub-element past the element's end")
    return word, pos + 8, count, end


def _matrix_name(element: bytes, endian: str) -> str | None:
    """The array name of a (decompressed) miMATRIX element's first bytes, or None where unreadable."""
    import struct

    try:
        mtype, _ = struct.unpack(endian + "II", element[:8])
        if mtype != 14:
            return None
        pos = 8 + 16 + 8  # array flags subelement (8 + 8), then the dimensions tag
        _, dims_bytes = struct.unpack(endian + "II", element[24:32])
        pos = 32 + dims_bytes + (8 - dims_bytes % 8) % 8
        ntype_small = struct.unpack(endian + "I", element[pos : pos + 4])[0]
        if ntype_small >> 16:  # small data element: size in the upper 2 bytes
            n = ntype_small >> 16
            return element[pos + 4 : pos + 4 + n].decode("ascii", "replace")
        n = struct.unpack(endian + "I", element[pos + 4 : pos + 8])[0]
        return element[pos + 8 : pos + 8 + n].decode("ascii", "replace")
    except struct.error:
        return None


def meta_dict(frame: Frame) -> dict[str, np.ndarray]:
    """The meta.mat fields of ``frame`` in the real videos' form (dtypes and shapes as the dataset)."""
    n = len(frame.objects)
    poses = np.zeros((3, 4, n), dtype=np.float64)
    for i, o in enumerate(frame.objects):
        poses[:, :, i] = o.T_cam_from_obj[:3, :]
    centers = projected_centers(frame.K, [o.T_cam_from_obj for o in frame.objects])
    for i, o in enumerate(frame.objects):
        if o.center is not None:
            centers[i] = o.center
    meta: dict[str, np.ndarray] = {
        "poses": poses[:, :, 0] if n == 1 else poses,
        "cls_indexes": np.array([[o.class_id] for o in frame.objects], dtype=np.uint8).reshape(n, 1),
        "center": centers.astype(np.float64).reshape(n, 2),
        "factor_depth": np.array([[frame.factor_depth]], dtype=np.uint16),
        "intrinsic_matrix": np.asarray(frame.K, dtype=np.float64),
    }
    if frame.T_cam_from_world is not None:
        meta["rotation_translation_matrix"] = np.asarray(frame.T_cam_from_world, dtype=np.float64)[:3, :]
    if frame.vertmap is not None:
        meta["vertmap"] = np.asarray(frame.vertmap, dtype=np.float32)
    return meta


#: zlib level of meta.mat's compressed variables: 1 deflates a 640x480 vertex map in 36 ms instead of the
#: 63 ms of scipy's level (6), 4 % larger (1.11 against 1.06 MB; a synthetic frame, 2026-12-23)
META_ZLIB_LEVEL = 1


def _compressed_mat(plain: bytes, level: int = META_ZLIB_LEVEL) -> bytes:
    """A MAT v5 file of uncompressed top-level variables (scipy.io.savemat, do_compression False) with
    each variable deflated at zlib ``level`` into a miCOMPRESSED element, as savemat's do_compression
    writes them (it deflates the same element bytes at level 6): the file reads back the same fields."""
    import struct
    import zlib

    endian = "<" if plain[126:128] == b"IM" else ">"
    out, pos = [plain[:128]], 128
    while pos < len(plain):
        mtype, nbytes = struct.unpack(endian + "II", plain[pos : pos + 8])
        if mtype != 14:  # savemat writes only miMATRIX elements at the top
            raise ValueError(f"unexpected MAT element type {mtype} at byte {pos}")
        packed = zlib.compress(plain[pos : pos + 8 + nbytes], level)
        out += [struct.pack(endian + "II", 15, len(packed)), packed]
        pos += 8 + nbytes
    return b"".join(out)


def write_meta(path: str | Path, frame: Frame) -> None:
    """Write ``-meta.mat`` (compressed MAT v5, as the dataset's files; :data:`META_ZLIB_LEVEL`) atomically."""
    import scipy.io

    plain = BytesIO()
    scipy.io.savemat(plain, meta_dict(frame), do_compression=False, oned_as="column")
    data = _compressed_mat(plain.getvalue())
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


# ----------------------------------------------------------------------------- frames


def read_frame(prefix: str | Path, vertmap: bool = True, key: str = "", objects: ObjectSet | None = None) -> Frame:
    """Read the frame at ``prefix`` (e.g. ``root/data/0000/000001``), its ids those of ``objects``
    (default: the YCB-Video set).

    Colour and meta are required; depth, label, instance mask and box.txt are read where present. Boxes
    come from box.txt where it exists, matched by class name (the k-th line of a name to its k-th instance).
    """
    prefix = Path(prefix)
    objects = objects or default_objects()
    meta = read_meta(frame_file(prefix, "meta.mat"), vertmap=vertmap, objects=objects)
    rgb, bg = read_color(frame_file(prefix, "color.png"))
    depth_path, label_path, box_path = (frame_file(prefix, s) for s in ("depth.png", "label.png", "box.txt"))
    depth = read_depth(depth_path, meta["factor_depth"]) if depth_path.is_file() else None
    label = read_label(label_path, objects) if label_path.is_file() else None
    instance_path = frame_file(prefix, INSTANCE_SUFFIX)
    instance = read_instance_label(instance_path, len(meta["cls_indexes"])) if instance_path.is_file() else None
    for name, img in (("depth", depth), ("label", label), ("instance", instance), ("vertmap", meta["vertmap"])):
        if img is not None and img.shape[:2] != rgb.shape[:2]:
            raise BadInputError(frame_file(prefix, "meta.mat" if name == "vertmap" else f"{name}.png"),
                                f"{name} is {img.shape[1]}x{img.shape[0]} but colour is {rgb.shape[1]}x{rgb.shape[0]}")
    boxes: dict[str, list] = {}
    for name, box in (read_boxes(box_path, objects) if box_path.is_file() else []):
        boxes.setdefault(name, []).append(box)
    annotations = []
    for i, cid in enumerate(meta["cls_indexes"]):
        name = objects.name_of(int(cid))
        center = None if meta["center"] is None else (float(meta["center"][i, 0]), float(meta["center"][i, 1]))
        queue = boxes.get(name, [])
        annotations.append(ObjectAnnotation(name, meta["poses"][i], box=queue.pop(0) if queue else None, center=center,
                                            class_id=int(cid)))
    return Frame(rgb=rgb, depth=depth, label=label, K=meta["intrinsic_matrix"], objects=annotations,
                 T_cam_from_world=meta["rotation_translation_matrix"], vertmap=meta["vertmap"],
                 background_mask=bg, factor_depth=meta["factor_depth"], key=key, instance_label=instance)


def write_frame(prefix: str | Path, frame: Frame) -> None:
    """Write ``frame`` at ``prefix`` in the real videos' form: colour, depth, label, box.txt, meta.mat.

    Depth and label are written where the frame has them; colour is RGBA when the frame has a
    background mask (data_syn style). Each file is written to a temporary name and renamed, and the
    meta last, so a frame whose meta.mat exists is complete.
    """
    prefix = Path(prefix)
    # validate and convert everything first, so that bad input writes nothing
    depth_png = None if frame.depth is None else depth_to_png_values(
        frame.depth, frame.factor_depth, f"{frame_file(prefix, 'depth.png')} (depth)")
    if frame.label is not None:
        _check_label(frame.label, frame_file(prefix, "label.png"))
    if frame.instance_label is not None and int(np.max(frame.instance_label, initial=0)) > len(frame.objects):
        raise BadInputError(frame_file(prefix, INSTANCE_SUFFIX), f"instance index above the {len(frame.objects)} objects")
    prefix.parent.mkdir(parents=True, exist_ok=True)
    write_color(frame_file(prefix, "color.png"), frame.rgb, frame.background_mask)
    if depth_png is not None:
        _write_png(frame_file(prefix, "depth.png"), depth_png)
    if frame.label is not None:
        write_label(frame_file(prefix, "label.png"), frame.label)
    if frame.instance_label is not None:
        _write_png(frame_file(prefix, INSTANCE_SUFFIX), np.asarray(frame.instance_label, dtype=np.uint8))
    write_boxes(frame_file(prefix, "box.txt"), frame.objects)
    write_meta(frame_file(prefix, "meta.mat"), frame)
