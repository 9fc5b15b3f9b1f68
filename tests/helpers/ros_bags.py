"""ROS recordings for tests, written with rosbags the way recorders leave them: ROS 1 bags (chunks
uncompressed, bz2 or lz4), ROS 2 bags (SQLite or MCAP storage, MCAP chunks optionally zstd), raw images
and image_transport's compressed transports (``compressed``: JPEG / PNG; ``compressedDepth``: the 12-byte
header, then a 16-bit PNG or RVL; 32FC1 as quantised inverse depth), following the published
definitions of those formats (image_transport_plugins' compressed_depth_image_transport, Wilson's RVL).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from rosbags.typesys import Stores, get_typestore

from ycbvideo.geometry.camera import Camera

#: compressedDepth's default quantisation (depth_quantization, depth_max) for 32FC1
DEPTH_QUANTIZATION, DEPTH_MAX = 100.0, 10.0
#: realsense2_camera_msgs/msg/Extrinsics, which the ROS 2 RealSense wrapper records beside the images
EXTRINSICS_TYPE = "realsense2_camera_msgs/msg/Extrinsics"
EXTRINSICS_DEF = "float64[9] rotation\nfloat64[3] translation\n"


#: tf2_msgs/msg/TFMessage, which rosbags' ROS 1 Noetic store lacks
TF_TYPE, TF_DEF = "tf2_msgs/msg/TFMessage", "geometry_msgs/TransformStamped[] transforms\n"


def typestore(ros1: bool):
    """A typestore of ROS 1 Noetic or ROS 2 Humble, with the RealSense wrapper's Extrinsics message
    (and, for ROS 1, tf2_msgs/TFMessage)."""
    from rosbags.typesys import get_types_from_msg

    ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    ts.register(get_types_from_msg(EXTRINSICS_DEF, EXTRINSICS_TYPE))
    if TF_TYPE not in ts.types:
        ts.register(get_types_from_msg(TF_DEF, TF_TYPE))
    return ts


@dataclass
class Msgs:
    """Message builders for one typestore (ROS 1 or ROS 2 field names)."""

    ts: object
    ros1: bool

    @classmethod
    def of(cls, ros1: bool) -> "Msgs":
        return cls(typestore(ros1), ros1)

    def t(self, name):
        return self.ts.types[name]

    def header(self, ns: int, frame: str):
        Time, Header = self.t("builtin_interfaces/msg/Time"), self.t("std_msgs/msg/Header")
        stamp = Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
        return Header(seq=0, stamp=stamp, frame_id=frame) if self.ros1 else Header(stamp=stamp, frame_id=frame)

    def image(self, ns: int, frame: str, arr: np.ndarray, encoding: str):
        arr = np.ascontiguousarray(arr)
        h, w = arr.shape[:2]
        return self.t("sensor_msgs/msg/Image")(header=self.header(ns, frame), height=h, width=w, encoding=encoding,
                                               is_bigendian=0, step=arr.nbytes // h,
                                               data=np.frombuffer(arr.tobytes(), np.uint8).copy())

    def compressed(self, ns: int, frame: str, fmt: str, data: bytes):
        """A sensor_msgs/CompressedImage of ``format`` ``fmt`` holding ``data``."""
        return self.t("sensor_msgs/msg/CompressedImage")(header=self.header(ns, frame), format=fmt,
                                                         data=np.frombuffer(data, np.uint8).copy())

    def info(self, cam: Camera, frame: str, ns: int = 0):
        CameraInfo, Roi = self.t("sensor_msgs/msg/CameraInfo"), self.t("sensor_msgs/msg/RegionOfInterest")
        K = cam.K.ravel()
        P = np.hstack([cam.K, np.zeros((3, 1))]).ravel()
        fields = {"D" if self.ros1 else "d": np.zeros(5), "K" if self.ros1 else "k": K,
                  "R" if self.ros1 else "r": np.eye(3).ravel(), "P" if self.ros1 else "p": P}
        return CameraInfo(header=self.header(ns, frame), height=cam.height, width=cam.width, distortion_model="plumb_bob",
                          binning_x=0, binning_y=0, roi=Roi(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False),
                          **fields)

    def transform(self, T: np.ndarray):
        from scipy.spatial.transform import Rotation

        x, y, z, w = Rotation.from_matrix(T[:3, :3]).as_quat()
        return self.t("geometry_msgs/msg/Transform")(
            translation=self.t("geometry_msgs/msg/Vector3")(x=T[0, 3], y=T[1, 3], z=T[2, 3]),
            rotation=self.t("geometry_msgs/msg/Quaternion")(x=x, y=y, z=z, w=w))

    def tf_static(self, ns: int, edges: list[tuple[str, str, np.ndarray]]):
        """A tf2_msgs/TFMessage of (parent, child, T_parent_from_child) edges."""
        TS, TF = self.t("geometry_msgs/msg/TransformStamped"), self.t("tf2_msgs/msg/TFMessage")
        return TF(transforms=[TS(header=self.header(ns, parent), child_frame_id=child, transform=self.transform(T))
                              for parent, child, T in edges])

    def extrinsics(self, T: np.ndarray):
        """realsense2_camera_msgs/Extrinsics (rotation column-major as the SDK's rs2_extrinsics)."""
        return self.t(EXTRINSICS_TYPE)(rotation=np.asarray(T[:3, :3], float).ravel(order="F").copy(),
                                       translation=np.asarray(T[:3, 3], float).copy())

    def serialize(self, msg):
        return self.ts.serialize_ros1(msg, msg.__msgtype__) if self.ros1 else self.ts.serialize_cdr(msg, msg.__msgtype__)


def write_bag(path: Path, ros1: bool, messages: list[tuple[str, int, object]], storage: str = "mcap",
              compression: str | None = None) -> Path:
    """A ROS 1 bag (``compression`` None, "bz2" or "lz4" chunks) or a ROS 2 bag (``storage`` "mcap" or
    "sqlite3"; ``compression`` "zstd": MCAP chunks compressed) of (topic, bag time ns, message), in time
    order."""
    m = Msgs.of(ros1)
    if ros1:
        from rosbags.rosbag1 import Writer

        writer = Writer(path)
        if compression is not None:
            writer.set_compression({"bz2": Writer.CompressionFormat.BZ2, "lz4": Writer.CompressionFormat.LZ4}[compression])
    else:
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.rosbag2.enums import CompressionFormat, CompressionMode

        plugin = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}[storage]
        writer = Writer(path, version=9, storage_plugin=plugin)
        if compression is not None:
            assert compression == "zstd" and storage == "mcap", "ROS 2 chunk compression: zstd in MCAP"
            writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    with writer:
        conns = {}
        for topic, t, msg in sorted(messages, key=lambda x: x[1]):
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msg.__msgtype__, typestore=m.ts)
            writer.write(conns[topic], t, m.serialize(msg))
    return path


# ----------------------------------------------------------------------------- image_transport's payloads


def jpeg(rgb: np.ndarray, quality: int = 95) -> bytes:
    """A JPEG of an H x W x 3 RGB image (compressed_image_transport encodes bgr8)."""
    import cv2

    return cv2.imencode(".jpg", np.ascontiguousarray(rgb[..., ::-1]), [cv2.IMWRITE_JPEG_QUALITY, quality])[1].tobytes()


def png16(values: np.ndarray) -> bytes:
    """A 16-bit single-channel PNG of H x W uint16 values."""
    import cv2

    return cv2.imencode(".png", np.asarray(values, np.uint16))[1].tobytes()


def inverse_depth(depth_m: np.ndarray) -> tuple[np.ndarray, float, float]:
    """(uint16 quantised inverse depth, depthParam[0], depthParam[1]) of H x W float32 metres as
    compressedDepth quantises 32FC1: A = q (q + 1), B = 1 - A / depth_max, value = A / depth + B
    (truncated) below depth_max, else 0 (NaN too)."""
    a = DEPTH_QUANTIZATION * (DEPTH_QUANTIZATION + 1.0)
    b = 1.0 - a / DEPTH_MAX
    d = np.asarray(depth_m, np.float32)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = np.where(d < DEPTH_MAX, np.float32(a) / d + np.float32(b), 0.0)
    return np.nan_to_num(inv, nan=0.0, posinf=0.0).astype(np.uint16), a, b


def encode_rvl(values: np.ndarray) -> bytes:
    """uint32 width, uint32 height, then Wilson's RVL code of H x W uint16 ``values`` (row-major) in
    little-endian 32-bit words: for each run, the number of zeros, the number of non-zeros, and each
    non-zero as the zig-zag coded difference to the previous non-zero, all variable-length in nibbles
    (3 value bits, least significant first; the top bit set where more follow), 8 nibbles a word from the
    most significant; the last word padded with zero nibbles."""
    flat = np.asarray(values, np.uint16).ravel().tolist()
    nibbles: list[int] = []

    def vle(v: int) -> None:
        while True:
            nibbles.append((v & 7) | (8 if v >> 3 else 0))
            v >>= 3
            if not v:
                return

    i, previous, n = 0, 0, len(flat)
    while i < n:
        start = i
        while i < n and flat[i] == 0:
            i += 1
        vle(i - start)
        end = i
        while end < n and flat[end] != 0:
            end += 1
        vle(end - i)
        for current in flat[i:end]:
            delta = current - previous
            vle(((delta << 1) ^ (delta >> 31)) & 0xFFFFFFFF)
            previous = current
        i = end
    nibbles += [0] * (-len(nibbles) % 8)
    nib = np.asarray(nibbles, np.uint32).reshape(-1, 8)
    words = (nib << np.arange(28, -4, -4, dtype=np.uint32)).sum(axis=1, dtype=np.uint32)
    h, w = np.asarray(values).shape
    return struct.pack("<II", w, h) + words.astype("<u4").tobytes()


def compressed_depth(values: np.ndarray, codec: str = "png", params: tuple[float, float] = (0.0, 0.0)) -> bytes:
    """A compressedDepth payload: the 12-byte ConfigHeader (int32 format 0, float32 depthParam[2]) and
    the 16-bit ``values`` as PNG or RVL."""
    body = png16(values) if codec == "png" else encode_rvl(values)
    return struct.pack("<iff", 0, *params) + body
