"""ROS messages of an RGB-D recording as arrays: images, camera_info, transforms.

Messages are the objects ``rosbags`` deserialises (ROS 1 and ROS 2 field names both: ``K`` / ``k``,
``D`` / ``d``). Conventions (docs/conventions.md): colour is H x W x 3 uint8 RGB; depth is H x W float32
metres, 0 where there is no measurement; poses are 4x4 ``T_a_from_b``; ROS optical frames are OpenCV
camera frames (x right, y down, z forward), so camera_info's K is used as it is.

Depth encodings (REP 118 and RealSense): ``16UC1`` millimetres, ``32FC1`` metres, ``mono16`` (a
RealSense Z16 stream) ``depth_units`` metres per unit (the message's field, or the recording's
"Depth Units" option, default 1 mm).

Images come raw (sensor_msgs/Image) or through one of image_transport's compressed transports
(sensor_msgs/CompressedImage, told apart by the ``format`` field, e.g. ``rgb8; jpeg compressed bgr8``):

- ``compressed``: a JPEG or PNG colour image; for a 16-bit depth image (``16UC1; png compressed``) a
  16-bit PNG of the raw values;
- ``compressedDepth`` (``16UC1; compressedDepth png``, older ``16UC1; compressedDepth``, or ``... rvl``):
  a 12-byte header (int32 format, float32 depthParam[2], little-endian as the publisher's memory) and
  then a 16-bit PNG, or an RVL stream (uint32 width, uint32 height, then Wilson's RVL code). For
  ``16UC1`` the values are millimetres; for ``32FC1`` they are quantised inverse depth:
  depth = depthParam[0] / (value - depthParam[1]) metres, 0 meaning no reading.
"""

from __future__ import annotations

import struct
from typing import Any

import numpy as np

from ycbvideo.errors import BadInputError
from ycbvideo.geometry import make_pose, quat_to_matrix
from ycbvideo.geometry.camera import Camera

#: colour encodings: (channels, channel order); cv_bridge reads 8UC3 as bgr8 and 8UC1 as mono8
COLOR_ENCODINGS = {"rgb8": (3, "rgb"), "bgr8": (3, "bgr"), "rgba8": (4, "rgb"), "bgra8": (4, "bgr"),
                   "mono8": (1, "mono"), "8uc1": (1, "mono"), "8uc3": (3, "bgr"), "8uc4": (4, "bgr")}
#: depth encodings: (numpy dtype, metres per unit; None: the stream's depth units)
DEPTH_ENCODINGS = {"16uc1": (np.uint16, 0.001), "mono16": (np.uint16, None), "32fc1": (np.float32, 1.0)}
DEFAULT_DEPTH_UNITS_M = 0.001
#: compressedDepth's ConfigHeader: int32 compression format, float32 depthParam[2] (12 bytes)
COMPRESSED_DEPTH_HEADER = struct.Struct("<iff")
#: the largest image an RVL stream may claim (pixels), so a corrupt size cannot ask for gigabytes
RVL_MAX_PIXELS = 1 << 26
#: the longest variable-length value of an RVL stream, in nibbles (3 bits each: 33 bits)
RVL_MAX_NIBBLES = 11
#: image_transport's transports, ranked: where one stream is recorded in several, the first is read
TRANSPORT_RANK = ("raw", "compressedDepth", "compressed")


def stamp_ns(msg: Any) -> int:
    """A message's ``header.stamp`` in nanoseconds (0 where it has none)."""
    header = getattr(msg, "header", None)
    stamp = getattr(header, "stamp", None)
    if stamp is None:
        return 0
    return int(getattr(stamp, "sec", 0)) * 1_000_000_000 + int(getattr(stamp, "nanosec", 0))


def frame_id(msg: Any) -> str:
    """A message's ``header.frame_id`` ('' where it has none)."""
    return str(getattr(getattr(msg, "header", None), "frame_id", "") or "").lstrip("/")


def is_compressed(msg: Any) -> bool:
    """Whether ``msg`` is a sensor_msgs/CompressedImage (``format`` and ``data``, no ``encoding``)."""
    return not hasattr(msg, "encoding") and hasattr(msg, "format")


def _data(msg: Any) -> bytes:
    return np.asarray(msg.data, dtype=np.uint8).tobytes()


def compressed_format(msg: Any) -> tuple[str, str, str]:
    """(raw encoding, transport, codec) of a CompressedImage, all lower case but the transport.

    ``format`` is ``"<encoding>; <what>"`` as image_transport writes it (``rgb8; jpeg compressed bgr8``,
    ``16UC1; compressedDepth png``) or a bare ``jpeg`` / ``png``; the encoding is '' where it is not
    stated. transport: ``compressedDepth`` or ``compressed``; codec: ``jpeg``, ``png``, ``rvl``, or the
    unknown word (for a bare or empty format, the data's JPEG / PNG signature decides)."""
    fmt = str(getattr(msg, "format", "") or "").strip()
    enc, what = (fmt.split(";", 1) if ";" in fmt else ("", fmt))
    enc, words = enc.strip().lower(), what.strip().lower().replace("compresseddepth", " compresseddepth ").split()
    if "compresseddepth" in words:
        rest = [w for w in words if w != "compresseddepth"]
        return enc, "compressedDepth", (rest[0] if rest else "png")  # the older format names no codec: PNG
    for codec, names in (("jpeg", ("jpeg", "jpg")), ("png", ("png",))):
        if any(n in words for n in names):
            return enc, "compressed", codec
    head = _data(msg)[:8]
    sniffed = "jpeg" if head[:3] == b"\xff\xd8\xff" else "png" if head == b"\x89PNG\r\n\x1a\n" else (words[0] if words else "")
    return enc, "compressed", sniffed


def image_kind(msg: Any) -> tuple[str | None, str]:
    """("color", "depth" or None where it is neither or cannot be read, transport) of an image message:
    a raw Image by its encoding; a CompressedImage by its format (compressed_format): compressedDepth of
    a depth encoding, or a 16-bit PNG of one, is depth; a JPEG or PNG otherwise is colour."""
    if not is_compressed(msg):
        enc = str(getattr(msg, "encoding", "")).lower()
        return ("depth" if enc in DEPTH_ENCODINGS else "color" if enc in COLOR_ENCODINGS else None), "raw"
    enc, transport, codec = compressed_format(msg)
    if transport == "compressedDepth":
        return ("depth" if enc in DEPTH_ENCODINGS else None), transport
    if enc in DEPTH_ENCODINGS:
        return ("depth" if codec == "png" and enc != "32fc1" else None), transport
    return ("color" if codec in ("jpeg", "png") else None), transport


def _rows(msg: Any, where: str, dtype: np.dtype, channels: int) -> np.ndarray:
    """The pixels of a sensor_msgs/Image as H x W (x C) of ``dtype``, rows padded to ``step`` cropped,
    big-endian data swapped."""
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    itemsize = np.dtype(dtype).itemsize
    row_bytes = w * channels * itemsize
    data = np.frombuffer(np.asarray(msg.data, dtype=np.uint8).tobytes(), dtype=np.uint8)
    if h <= 0 or w <= 0 or step < row_bytes or data.size < step * h:
        raise BadInputError(where, f"image of {w}x{h} ({msg.encoding}) with step {step} holds {data.size} bytes")
    rows = data[: step * h].reshape(h, step)[:, :row_bytes]
    order = ">" if int(getattr(msg, "is_bigendian", 0)) else "<"
    arr = np.ascontiguousarray(rows).view(np.dtype(dtype).newbyteorder(order)).astype(dtype)
    return arr.reshape(h, w, channels) if channels > 1 else arr.reshape(h, w)


def color_image(msg: Any, where: str) -> np.ndarray:
    """H x W x 3 uint8 RGB of a sensor_msgs/Image (COLOR_ENCODINGS) or CompressedImage (JPEG / PNG)."""
    if is_compressed(msg):
        import cv2

        buf = np.asarray(msg.data, dtype=np.uint8)
        img = cv2.imdecode(buf, cv2.IMREAD_COLOR) if buf.size else None
        if img is None:
            raise BadInputError(where, f"cannot decode the compressed image (format {getattr(msg, 'format', '?')!r})")
        return np.ascontiguousarray(img[:, :, ::-1])
    enc = str(msg.encoding).lower()
    if enc not in COLOR_ENCODINGS:
        raise BadInputError(where, f"colour encoding {msg.encoding!r} is not supported "
                                   f"(one of {', '.join(sorted(COLOR_ENCODINGS))}, or a CompressedImage)")
    channels, order = COLOR_ENCODINGS[enc]
    img = _rows(msg, where, np.uint8, channels)
    if order == "mono":
        return np.repeat(img[:, :, None], 3, axis=2)
    img = img[:, :, :3]
    return np.ascontiguousarray(img[:, :, ::-1] if order == "bgr" else img)


def _metres(values: np.ndarray, units: float) -> np.ndarray:
    """``values`` x ``units`` as float32 metres, with 0 for NaN, inf and negative values (no reading)."""
    d = values.astype(np.float64) * units
    d[~np.isfinite(d) | (d < 0)] = 0.0
    return d.astype(np.float32)


def _units(enc: str, msg: Any, depth_units_m: float | None) -> float:
    """Metres per unit of a 16-bit depth encoding: DEPTH_ENCODINGS', or the stream's depth units."""
    units = DEPTH_ENCODINGS[enc][1]
    if units is None:
        field = float(getattr(msg, "depth_units", 0.0) or 0.0)
        units = field if field > 0 else (depth_units_m or DEFAULT_DEPTH_UNITS_M)
    return units


def depth_image(msg: Any, where: str, depth_units_m: float | None = None) -> np.ndarray:
    """H x W float32 metres of a depth sensor_msgs/Image (DEPTH_ENCODINGS) or CompressedImage
    (compressed_depth_image); 0, NaN, inf and negative values become 0 (no measurement).
    ``depth_units_m``: metres per unit of a ``mono16`` stream where the message has no ``depth_units``
    field (RealSense's), default 1 mm."""
    if is_compressed(msg):
        return compressed_depth_image(msg, where, depth_units_m)
    enc = str(getattr(msg, "encoding", "")).lower()
    if enc not in DEPTH_ENCODINGS:
        raise BadInputError(where, f"depth encoding {getattr(msg, 'encoding', None)!r} is not supported "
                                   "(16UC1 in mm, 32FC1 in m, or RealSense's mono16)")
    return _metres(_rows(msg, where, DEPTH_ENCODINGS[enc][0], 1), _units(enc, msg, depth_units_m))


def _png16(data: bytes, where: str) -> np.ndarray:
    """H x W uint16 of a single-channel 16-bit PNG."""
    import cv2

    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED) if data else None
    if img is None or img.ndim != 2 or img.dtype != np.uint16:
        got = "no PNG" if img is None else f"a {img.dtype} image of {img.shape[2] if img.ndim == 3 else 1} channels"
        raise BadInputError(where, f"the depth data is not a single-channel 16-bit PNG ({got})")
    return img


def compressed_depth_image(msg: Any, where: str, depth_units_m: float | None = None) -> np.ndarray:
    """H x W float32 metres of a depth CompressedImage: image_transport's compressedDepth (PNG or RVL;
    16UC1 / mono16 values, or 32FC1 as quantised inverse depth) or compressed (a 16-bit PNG of 16UC1).
    BadInputError naming ``where`` and the format for anything else."""
    fmt = str(getattr(msg, "format", ""))
    enc, transport, codec = compressed_format(msg)
    if enc not in DEPTH_ENCODINGS or (transport == "compressed" and (enc == "32fc1" or codec != "png")):
        raise BadInputError(where, f"compressed depth of format {fmt!r} is not supported (compressedDepth of 16UC1 or "
                                   "32FC1 with PNG or RVL, or a 16-bit PNG of 16UC1)")
    data = _data(msg)
    if transport == "compressed":
        return _metres(_png16(data, where), _units(enc, msg, depth_units_m))
    if len(data) < COMPRESSED_DEPTH_HEADER.size:
        raise BadInputError(where, f"compressedDepth message of {len(data)} bytes has no 12-byte header")
    _, quant_a, quant_b = COMPRESSED_DEPTH_HEADER.unpack_from(data)
    payload = data[COMPRESSED_DEPTH_HEADER.size:]
    if codec == "png":
        values = _png16(payload, where)
    elif codec == "rvl":
        values = decode_rvl(payload, where)
    else:
        raise BadInputError(where, f"compressedDepth codec {codec!r} (format {fmt!r}) is not supported (png, rvl)")
    if enc != "32fc1":
        return _metres(values, _units(enc, msg, depth_units_m))
    with np.errstate(divide="ignore", invalid="ignore"):
        inverse = np.where(values > 0, float(quant_a) / (values.astype(np.float64) - float(quant_b)), 0.0)
    return _metres(inverse, 1.0)


def _rvl_values(words: np.ndarray, where: str) -> np.ndarray:
    """The variable-length values of an RVL stream's 32-bit words (int64): each word holds 8 nibbles, the
    most significant first; a nibble carries 3 value bits (least significant group first) and, in its
    top bit, whether the value goes on."""
    shifts = np.arange(28, -4, -4, dtype=np.uint32)
    nibbles = ((words[:, None] >> shifts) & 0xF).astype(np.int64).ravel()
    ends = np.flatnonzero((nibbles & 8) == 0)
    starts = np.concatenate([[0], ends[:-1] + 1])
    lengths = ends - starts + 1
    if lengths.size and lengths.max() > RVL_MAX_NIBBLES:
        raise BadInputError(where, f"corrupt RVL depth: a value of {lengths.max()} nibbles")
    group = np.repeat(np.arange(ends.size), lengths)
    position = np.arange(group.size) - starts[group]
    return np.bincount(group, weights=(nibbles[: group.size] & 7) << (3 * position), minlength=ends.size).astype(np.int64)


def decode_rvl(payload: bytes, where: str) -> np.ndarray:
    """H x W uint16 of an RVL stream as compressedDepth writes it: uint32 width, uint32 height, then
    little-endian 32-bit words of Wilson's RVL code (Fast Lossless Depth Image Compression, 2017): runs of
    (number of zeros, number of non-zeros, each non-zero as the zig-zag coded difference to the
    previous non-zero value). BadInputError for a truncated or inconsistent stream."""
    if len(payload) < 8:
        raise BadInputError(where, f"RVL depth of {len(payload)} bytes has no image size")
    width, height = struct.unpack_from("<II", payload)
    n = width * height
    if n == 0 or n > RVL_MAX_PIXELS:
        raise BadInputError(where, f"RVL depth claims a {width}x{height} image")
    body = payload[8:]
    body += b"\0" * (-len(body) % 4)
    coded_values = _rvl_values(np.frombuffer(body, "<u4"), where)
    values = coded_values.tolist()
    pixel_runs, value_runs = [], []  # (first pixel, first value, count) of each non-zero run
    k = pixel = 0
    while pixel < n:
        if k + 2 > len(values):
            raise BadInputError(where, f"truncated RVL depth: {pixel} of {width}x{height} pixels")
        zeros, nonzeros = values[k], values[k + 1]
        k, pixel = k + 2, pixel + zeros
        if pixel + nonzeros > n or k + nonzeros > len(values):
            raise BadInputError(where, f"corrupt RVL depth: a run past the {width}x{height} pixels or the data")
        pixel_runs.append(pixel)
        value_runs.append((k, nonzeros))
        pixel, k = pixel + nonzeros, k + nonzeros
    out = np.zeros(n, np.uint16)
    counts = np.array([c for _, c in value_runs], dtype=np.int64)
    if counts.sum():
        offsets = np.repeat(np.cumsum(counts) - counts, counts)
        within = np.arange(int(counts.sum())) - offsets
        coded = coded_values[np.repeat([v for v, _ in value_runs], counts) + within]
        delta = (coded >> 1) ^ -(coded & 1)  # zig-zag
        out[np.repeat(pixel_runs, counts) + within] = np.cumsum(delta) & 0xFFFF
    return out.reshape(height, width)


def _field(msg: Any, *names: str) -> Any:
    for n in names:
        if hasattr(msg, n):
            return getattr(msg, n)
    raise AttributeError(names[0])


def camera_from_info(msg: Any, where: str) -> Camera:
    """The Camera (K, size, distortion) of a sensor_msgs/CameraInfo; BadInputError for a K of zeros
    (an uncalibrated camera) or a zero image size."""
    K = np.asarray(_field(msg, "k", "K"), dtype=np.float64).reshape(3, 3)
    if not (K[0, 0] > 0 and K[1, 1] > 0) or int(msg.width) <= 0 or int(msg.height) <= 0:
        raise BadInputError(where, f"camera_info has no calibration (K {K.ravel().tolist()}, "
                                   f"size {msg.width}x{msg.height})")
    cam = Camera.from_K(K, int(msg.width), int(msg.height), frame_id(msg) or where)
    d = tuple(float(v) for v in np.asarray(_field(msg, "d", "D"), dtype=np.float64).ravel())
    return Camera(cam.fx, cam.fy, cam.cx, cam.cy, cam.width, cam.height, cam.name, None, d)


def transform_matrix(transform: Any, where: str) -> np.ndarray:
    """4x4 pose of a geometry_msgs/Transform (translation, rotation as x, y, z, w)."""
    t, q = transform.translation, transform.rotation
    R = quat_to_matrix(np.array([q.w, q.x, q.y, q.z], dtype=np.float64), f"{where}: rotation")
    return make_pose(R, np.array([t.x, t.y, t.z], dtype=np.float64))


def tf_edges(msg: Any, where: str) -> list[tuple[str, str, np.ndarray]]:
    """(parent, child, T_parent_from_child) of each transform of a tf2_msgs/TFMessage."""
    return [(frame_id(ts), str(ts.child_frame_id).lstrip("/"), transform_matrix(ts.transform, where))
            for ts in msg.transforms]


def chain_transform(edges: list[tuple[str, str, np.ndarray]], target: str, source: str) -> np.ndarray | None:
    """``T_target_from_source`` through a tree of (parent, child, T_parent_from_child) edges (walked
    either way), or None where the two frames are not connected. The first edge between two frames wins."""
    if target == source:
        return np.eye(4)
    links: dict[str, list[tuple[str, np.ndarray]]] = {}
    for parent, child, T in edges:
        for a, b, M in ((parent, child, T), (child, parent, np.linalg.inv(T))):
            if all(n != b for n, _ in links.get(a, [])):
                links.setdefault(a, []).append((b, M))  # M = T_a_from_b
    # breadth-first from target: T_target_from_frame for each frame reached
    reached, queue = {target: np.eye(4)}, [target]
    while queue:
        a = queue.pop(0)
        for b, T_a_from_b in links.get(a, []):
            if b not in reached:
                reached[b] = reached[a] @ T_a_from_b
                queue.append(b)
    return reached.get(source)
