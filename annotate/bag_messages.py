"""ROS messages of an RGB-D recording as arrays: images, camera_info, transforms.

Messages are the objects ``rosbags`` deserialises (ROS 1 and ROS 2 field names both: ``K`` / ``k``,
``D`` / ``d``). Conventions (docs/conventions.md): colour is H x W x 3 uint8 RGB; depth is H x W float32
metres, 0 where there is no measurement; poses are 4x4 ``T_a_from_b``; ROS optical frames are OpenCV
camera frames (x right, y down, z forward), so camera_info's K is used as it is.

Depth encodings (REP 118 and RealSense): ``16UC1`` millimetres, ``32FC1`` metres, ``mono16`` (a
RealSense Z16 stream) ``depth_units`` metres per unit (the message's field, or the recording's
"Depth Units" option, default 1 mm).
"""

from __future__ import annotations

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
    if not hasattr(msg, "encoding"):  # CompressedImage: format and data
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


def depth_image(msg: Any, where: str, depth_units_m: float | None = None) -> np.ndarray:
    """H x W float32 metres of a depth sensor_msgs/Image (DEPTH_ENCODINGS); 0, NaN, inf and negative
    values become 0 (no measurement). ``depth_units_m``: metres per unit of a ``mono16`` stream where
    the message has no ``depth_units`` field (RealSense's), default 1 mm."""
    enc = str(getattr(msg, "encoding", "")).lower()
    if enc not in DEPTH_ENCODINGS:
        raise BadInputError(where, f"depth encoding {getattr(msg, 'encoding', None)!r} is not supported "
                                   "(16UC1 in mm, 32FC1 in m, or RealSense's mono16)")
    dtype, units = DEPTH_ENCODINGS[enc]
    if units is None:
        field = float(getattr(msg, "depth_units", 0.0) or 0.0)
        units = field if field > 0 else (depth_units_m or DEFAULT_DEPTH_UNITS_M)
    d = _rows(msg, where, dtype, 1).astype(np.float64) * units
    d[~np.isfinite(d) | (d < 0)] = 0.0
    return d.astype(np.float32)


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
