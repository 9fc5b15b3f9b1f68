"""Pass 1 over a recording: each image stream's time stamps, frame and camera_info, the transforms
(``/tf_static``, ``/tf``, a RealSense file's per-stream extrinsics) and a RealSense file's depth units.
No image is decoded here."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Any

from ycbvideo.errors import BadInputError
from ycbvideo.geometry.camera import Camera

from . import bag_messages as bm
from .reader import messages, topic_types
from .streams import Streams

TF_TYPES = ("tf2_msgs/msg/TFMessage", "tf/msg/tfMessage")


@dataclass
class StreamScan:
    """One image stream as pass 1 saw it: its image and camera_info topics (None: no camera_info), each
    image message's header stamp and bag time (ns, in bag-time order), the first image's frame_id, the
    first camera_info message (None: none recorded)."""

    topic: str
    info_topic: str | None
    stamps_ns: list[int] = field(default_factory=list)
    bag_ns: list[int] = field(default_factory=list)
    frame: str = ""
    info: Any = None

    def take(self, topic: str, bag_ns: int, msg: Any, infos: bool) -> bool:
        """Record ``msg`` if it is one of this stream's: an image (its stamps, the first frame_id) or, with
        ``infos``, the first camera_info; whether it was."""
        if not infos and topic == self.topic:
            self.stamps_ns.append(bm.stamp_ns(msg))
            self.bag_ns.append(bag_ns)
            self.frame = self.frame or bm.frame_id(msg)
            return True
        if infos and topic == self.info_topic and self.info is None:
            self.info = msg
            return True
        return False

    def camera_frame(self) -> str:
        """The frame of the stream's camera: its camera_info's frame_id, else its first image's ('': none)."""
        return bm.frame_id(self.info) if self.info is not None else self.frame

    def camera(self, what: str, where: str, remedy: str) -> Camera:
        """The stream's camera from its camera_info; BadInputError naming the recording ``where`` and
        the ``what`` ("colour", "depth") topic, ending in ``remedy``, where it has none."""
        if self.info is None:
            raise BadInputError(where, f"the {what} topic {self.topic} has no camera_info{remedy}")
        return bm.camera_from_info(self.info, f"{where}: {self.info_topic}")


@dataclass
class Scan:
    """What pass 1 found: the colour and depth streams, tf's (parent, child, T_parent_from_child)
    edges, RealSense's stream prefix -> (reference id, T_reference_from_stream), the depth units
    (metres per unit; None: not stated)."""

    color: StreamScan
    depth: StreamScan
    tf: list = field(default_factory=list)
    realsense_tf: dict = field(default_factory=dict)
    depth_units_m: float | None = None


def scan_recording(reader: Any, s: Streams, where: str) -> Scan:
    """One pass over the streams' topics and the transforms and depth units of the recording (bag-time
    order); ``where`` names the recording in errors about a transform."""
    topics = topic_types(reader)
    tf_topics = [t for t, ty in topics.items() if ty in TF_TYPES]
    rs_tf = [t for t, ty in topics.items() if ty == "geometry_msgs/msg/Transform" and re.search(r"/tf/\d+$", t)]
    rs_units = [t for t in topics if t.endswith("/option/Depth Units/value")]
    wanted = [s.color, s.depth, *(t for t in (s.color_info, s.depth_info) if t), *tf_topics, *rs_tf, *rs_units]
    scan = Scan(StreamScan(s.color, s.color_info), StreamScan(s.depth, s.depth_info))
    for topic, t, msg in messages(reader, wanted):
        # images first, then camera_info (the colour stream before the depth stream in each)
        if any(st.take(topic, t, msg, infos) for infos in (False, True) for st in (scan.color, scan.depth)):
            continue
        if topic in tf_topics:
            scan.tf.extend(bm.tf_edges(msg, f"{where}: {topic}"))
        elif topic in rs_tf:
            prefix, ref = topic.rsplit("/tf/", 1)
            scan.realsense_tf.setdefault(prefix, (int(ref), bm.transform_matrix(msg, f"{where}: {topic}")))
        elif topic in rs_units and scan.depth_units_m is None and f"/{s.depth.split('/')[2]}/" in topic:
            scan.depth_units_m = float(msg.data)
    return scan
