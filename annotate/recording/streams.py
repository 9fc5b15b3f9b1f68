"""Which topics of a recording are read: the colour and the depth image stream (given, or found by their
messages' type and encoding or format, not by their names), in which image_transport transport, and
each one's camera_info topic. Layouts: ROS (``X/image_raw``, its transports ``X/image_raw/<transport>``,
``X/camera_info``) and RealSense's own files (``/device_0/sensor_S/Color_0/image/data``,
``.../info/camera_info``)."""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

from ycbvideo.errors import BadInputError

from . import bag_messages as bm
from .config import RecordingConfig
from .reader import first_message, topic_types

IMAGE_TYPES = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage")
INFO_TYPE = "sensor_msgs/msg/CameraInfo"
REALSENSE_IMAGE = re.compile(r"^/device_(\d+)/sensor_(\d+)/(Color|Depth)_(\d+)/image/data$")
#: the names of the two kinds of image stream, in messages
KIND_NAMES = {"color": "colour", "depth": "depth"}


@dataclass(frozen=True)
class Streams:
    """The topics read: the two image topics, their camera_info topics (None: absent), the layout, each
    image topic's image_transport transport ("raw", "compressed", "compressedDepth"), and a line for
    each stream recorded in several transports saying which one was read."""

    color: str
    depth: str
    color_info: str | None
    depth_info: str | None
    layout: str  # "ros" or "realsense"
    color_transport: str = "raw"
    depth_transport: str = "raw"
    chosen: tuple[str, ...] = ()


def stream_base(topic: str, transport: str) -> str:
    """The raw image topic a transport's topic carries (``/cam/color/image_raw/compressed`` ->
    ``/cam/color/image_raw``, as image_transport names them); a raw topic is its own."""
    head, _, last = topic.rpartition("/")
    return head if transport != "raw" and head and last in bm.TRANSPORT_RANK else topic


def _info_topic(image_topic: str, transport: str, topics: dict[str, str]) -> str | None:
    """The camera_info topic beside an image topic (``/cam/color/image_raw`` and its transports
    ``/cam/color/image_raw/<transport>`` -> ``/cam/color/camera_info``; RealSense ``.../image/data`` ->
    ``.../info/camera_info``)."""
    if REALSENSE_IMAGE.match(image_topic):
        cands = [image_topic[: -len("/image/data")] + "/info/camera_info"]
    else:
        cands = [t.rsplit("/", 1)[0] + "/camera_info" for t in dict.fromkeys((stream_base(image_topic, transport), image_topic))]
    return next((c for c in cands if topics.get(c) == INFO_TYPE), None)


@dataclass(frozen=True)
class _Candidate:
    """An image topic of the recording: what its first message holds and how it was sent."""

    topic: str
    kind: str | None  # "color", "depth", None: neither (or unreadable)
    transport: str  # "raw", "compressed", "compressedDepth"
    detail: str  # the encoding or the format, for messages


def _candidates(reader: Any, topics: dict[str, str]) -> dict[str, _Candidate]:
    """Each image topic's candidate (by its first message's encoding or format, bag_messages.image_kind)."""
    found = {}
    for t, ty in topics.items():
        if ty not in IMAGE_TYPES:
            continue
        msg = first_message(reader, t)
        kind, transport = bm.image_kind(msg) if msg is not None else (None, "raw")
        detail = str(getattr(msg, "encoding", getattr(msg, "format", "")))
        found[t] = _Candidate(t, kind, transport, detail)
    return found


def _one_per_stream(cands: list[_Candidate], what: str, option: str) -> dict[str, tuple[_Candidate, str]]:
    """Topic -> (candidate, note) of one candidate per raw stream: the best transport of
    bm.TRANSPORT_RANK, its note saying what else the stream was recorded as ('' where nothing)."""
    streams: dict[str, list[_Candidate]] = {}
    for c in cands:
        streams.setdefault(stream_base(c.topic, c.transport), []).append(c)
    chosen = {}
    for same in streams.values():
        same.sort(key=lambda c: (bm.TRANSPORT_RANK.index(c.transport), c.topic))
        note = "" if len(same) == 1 else (
            f"{what}: {same[0].topic} ({same[0].transport}) read; the same stream's "
            f"{', '.join(f'{c.topic} ({c.transport})' for c in same[1:])} not "
            f"(transports ranked {', '.join(bm.TRANSPORT_RANK)}; name another with {option})")
        chosen[same[0].topic] = (same[0], note)
    return chosen


def _check_given(found: dict[str, _Candidate], given: str | None, kind: str, option: str, where: str) -> None:
    """BadInputError naming ``option`` where the topic it gives is no image topic of the recording, or
    holds images of the other kind than ``kind`` ("color" or "depth")."""
    if given is None:
        return
    if given not in found:
        raise BadInputError(option, f"{given!r} is not an image topic of {where} (image topics: {', '.join(found) or 'none'})")
    if found[given].kind not in (kind, None):
        raise BadInputError(option, f"{given!r} of {where} holds {KIND_NAMES[found[given].kind]} images "
                                    f"({found[given].detail}), not {KIND_NAMES[kind]}")


def find_streams(reader: Any, config: RecordingConfig, where: str) -> Streams:
    """The colour and depth topics: the given ones, else the one colour and one depth image stream of
    the recording in any transport (an image topic is known by its type and encoding or format, not by
    its name). Where one stream is recorded in several transports, raw is read (Streams.chosen says
    so); among several streams, a depth stream aligned to colour, by its name, is preferred, and colour
    streams named color/rgb are preferred over others such as infrared."""
    topics = topic_types(reader)
    found = _candidates(reader, topics)
    _check_given(found, config.color_topic, "color", "--color-topic", where)
    _check_given(found, config.depth_topic, "depth", "--depth-topic", where)
    chosen: list[str] = []

    def choose(given: str | None, kind: str, prefer: re.Pattern, what: str, option: str) -> _Candidate:
        if given is not None:
            return found[given]
        taken = (config.color_topic, config.depth_topic)
        per_stream = _one_per_stream([c for c in found.values() if c.kind == kind and c.topic not in taken], what, option)
        cands = sorted(per_stream)
        best = [t for t in cands if prefer.search(t)] if len(cands) > 1 else cands
        if len(best) != 1:
            raise BadInputError(where, f"{'no' if not cands else 'several'} {what} topics"
                                       f"{(': ' + ', '.join(cands)) if cands else ''}; name one with {option}")
        candidate, note = per_stream[best[0]]
        chosen.extend([note] if note else [])
        return candidate

    color = choose(config.color_topic, "color", re.compile(r"colou?r|rgb", re.I), "colour image", "--color-topic")
    depth = choose(config.depth_topic, "depth", re.compile(r"aligned|registered", re.I), "depth image", "--depth-topic")
    layout = "realsense" if REALSENSE_IMAGE.match(color.topic) and REALSENSE_IMAGE.match(depth.topic) else "ros"
    return Streams(color.topic, depth.topic, _info_topic(color.topic, color.transport, topics),
                   _info_topic(depth.topic, depth.transport, topics), layout, color.transport, depth.transport, tuple(chosen))
