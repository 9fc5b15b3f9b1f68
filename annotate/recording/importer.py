"""A recorded RGB-D stream (ROS 1 bag, ROS 2 bag or MCAP file, RealSense .bag) -> a video folder that
``ycbv annotate`` reads (annotate/video.py): ``FFFFFF-color.png`` (RGB), ``FFFFFF-depth.png`` (uint16,
metres x factor_depth, in the colour camera), ``camera.json`` (the colour camera and factor_depth) and
``import_recording.json`` (what was read, paired, dropped and how depth was aligned).

The steps:

1. topics: the colour and depth image topics (given, or found: one colour and one depth image stream,
   each raw or through image_transport's ``compressed`` / ``compressedDepth`` transport, known by the
   message type and its encoding or format (bag_messages.image_kind), not by the name; where one stream
   is recorded in several transports the raw one is read and a note says so; RealSense's
   ``/device_0/sensor_S/Color_0/image/data`` layout is recognised), each with its ``camera_info``
   (``X/camera_info`` beside a ROS image topic ``X/image_raw`` and its transports
   ``X/image_raw/<transport>``, ``.../info/camera_info`` in a RealSense file);
2. pairing: each colour frame with the depth frame nearest in time, one to one, within a tolerance
   (``pair_by_time``); frames without a partner are dropped and counted;
3. alignment: where depth and colour come from different cameras, depth is reprojected into the colour
   camera (``register_depth``) with ``T_color_from_depth`` from the recording (``/tf_static`` / ``/tf``
   between the two camera_info frames; a RealSense file's per-stream extrinsics) or from ``--extrinsic``;
   without an extrinsic the depth must be declared already aligned (``--depth-aligned``). Lens
   distortion is not undone: the frames are taken as rectified, as the annotation does.

Nothing is written (camera.json included) before these steps pass and the first frame pair decodes
into the colour camera. Frames are numbered from 000001 in colour-time order and written atomically; a
rerun skips the frames already written. Reading uses ``rosbags`` (pure Python; ``pip install 'ycbv[recording]'``).
"""

from __future__ import annotations

import json
import re
from dataclasses import asdict, dataclass, field, replace
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from ycbvideo.atomic import write_text_atomic
from ycbvideo.errors import BadInputError, MissingFileError, check_output_dir
from ycbvideo.formats.camera_files import load_camera
from ycbvideo.formats.native import DEFAULT_FACTOR_DEPTH, frame_file, write_color, write_depth
from ycbvideo.geometry.camera import Camera

from . import bag_messages as bm
from .rgbd_sync import pair_by_time, read_extrinsic, register_depth

IMAGE_TYPES = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage")
INFO_TYPE = "sensor_msgs/msg/CameraInfo"
TF_TYPES = ("tf2_msgs/msg/TFMessage", "tf/msg/tfMessage")
REALSENSE_IMAGE = re.compile(r"^/device_(\d+)/sensor_(\d+)/(Color|Depth)_(\d+)/image/data$")
RECORD_FILE = "import_recording.json"


@dataclass(frozen=True)
class RecordingConfig:
    """How to read a recording.

    Attributes:
        color_topic, depth_topic: the image topics; None: found in the recording (an error lists the
            candidates where there is more than one).
        tolerance_s: the largest colour-depth time difference of a pair, seconds.
        stamp: "header" (the messages' header stamps, the sensor time; the bag's receive time where
            they are all 0) or "bag" (the time each message was recorded).
        factor_depth: depth PNG units per metre written (10000: YCB-Video's 0.1 mm; 1000: mm, which
            keeps depth beyond 6.55 m).
        camera: a camera file (any format ycbvideo.formats.camera_files.load_camera reads) for the colour camera,
            instead of the recording's camera_info.
        extrinsic: a JSON file with ``T_color_from_depth`` (4x4, metres), instead of the recording's.
        depth_aligned: the depth is already in the colour camera (same pixels): written as it is.
    """

    color_topic: str | None = None
    depth_topic: str | None = None
    tolerance_s: float = 0.015
    stamp: str = "header"
    factor_depth: float = DEFAULT_FACTOR_DEPTH
    camera: str | None = None
    extrinsic: str | None = None
    depth_aligned: bool = False

    def __post_init__(self) -> None:
        if self.stamp not in ("header", "bag"):
            raise BadInputError("--stamp", f"expected 'header' or 'bag', got {self.stamp!r}")
        if not (np.isfinite(self.tolerance_s) and self.tolerance_s >= 0):
            raise BadInputError("--tolerance-ms", f"must be >= 0, got {self.tolerance_s * 1000:g}")
        if not (np.isfinite(self.factor_depth) and self.factor_depth > 0):
            raise BadInputError("--factor-depth", f"must be positive, got {self.factor_depth}")
        if self.depth_aligned and self.extrinsic is not None:
            raise BadInputError("--depth-aligned", "give either --depth-aligned or --extrinsic, not both")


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


@dataclass
class RecordingImport:
    """What import_recording wrote and why (also in ``out/import_recording.json``)."""

    out: Path
    frames: int
    written: int
    color_messages: int
    depth_messages: int
    unpaired_color: int
    unpaired_depth: int
    max_dt_ms: float
    alignment: str
    camera: Camera
    streams: Streams
    stamp_source: str
    pixels_beyond_range: int = 0
    T_color_from_depth: list | None = None
    notes: list[str] = field(default_factory=list)


# ----------------------------------------------------------------------------- the recording


def _open_reader(path: Path) -> Any:
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ModuleNotFoundError as e:
        raise ModuleNotFoundError("rosbags is not installed: pip install 'ycbv[recording]'", name="rosbags") from e
    if not path.exists():
        raise MissingFileError(path, "recording does not exist")
    try:
        reader = AnyReader([path], default_typestore=get_typestore(Stores.LATEST))
        reader.open()
    except Exception as e:  # rosbags raises its own reader errors, struct and key errors for foreign files
        raise BadInputError(path, f"not a readable ROS 1 / ROS 2 bag or MCAP file ({type(e).__name__}: {e})") from None
    return reader


def _messages(reader: Any, topics: Iterable[str]) -> Iterable[tuple[str, int, Any]]:
    """(topic, bag time ns, message) of ``topics``, in bag-time order."""
    wanted = set(topics)
    conns = [c for c in reader.connections if c.topic in wanted]
    for con, t, raw in reader.messages(connections=conns):
        yield con.topic, int(t), reader.deserialize(raw, con.msgtype)


def _first(reader: Any, topic: str) -> Any:
    return next((m for _, _, m in _messages(reader, [topic])), None)


def _messages_at(reader: Any, s: Streams, color_index: int, depth_index: int) -> tuple[Any, Any]:
    """The colour message number ``color_index`` and the depth message number ``depth_index`` (0-based,
    in bag-time order, as the scan counted them)."""
    wanted, seen, got = {s.color: color_index, s.depth: depth_index}, {s.color: 0, s.depth: 0}, {}
    for topic, _, msg in _messages(reader, wanted):
        if seen[topic] == wanted[topic]:
            got[topic] = msg
            if len(got) == 2:
                break
        seen[topic] += 1
    return got[s.color], got[s.depth]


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
        msg = _first(reader, t)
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


def find_streams(reader: Any, config: RecordingConfig, where: str) -> Streams:
    """The colour and depth topics: the given ones, else the one colour and one depth image stream of
    the recording in any transport (an image topic is known by its type and encoding or format, not by
    its name). Where one stream is recorded in several transports, raw is read (Streams.chosen says
    so); among several streams, a depth stream aligned to colour, by its name, is preferred, and colour
    streams named color/rgb are preferred over others such as infrared."""
    topics = {c.topic: c.msgtype for c in reader.connections}
    found = _candidates(reader, topics)
    images = list(found)
    for given, what, kind in ((config.color_topic, "--color-topic", "color"), (config.depth_topic, "--depth-topic", "depth")):
        if given is not None and given not in found:
            raise BadInputError(what, f"{given!r} is not an image topic of {where} (image topics: {', '.join(images) or 'none'})")
        if given is not None and found[given].kind not in (kind, None):
            names = {"color": "colour", "depth": "depth"}
            raise BadInputError(what, f"{given!r} of {where} holds {names[found[given].kind]} images "
                                      f"({found[given].detail}), not {names[kind]}")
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


@dataclass
class _Scan:
    """Pass 1 over the recording: stamps of the image messages, cameras, transforms, depth units."""

    color_ns: list[int] = field(default_factory=list)
    depth_ns: list[int] = field(default_factory=list)
    color_bag_ns: list[int] = field(default_factory=list)
    depth_bag_ns: list[int] = field(default_factory=list)
    color_info: Any = None
    depth_info: Any = None
    color_frame: str = ""
    depth_frame: str = ""
    tf: list = field(default_factory=list)
    realsense_tf: dict = field(default_factory=dict)  # stream prefix -> (reference id, T_reference_from_stream)
    depth_units_m: float | None = None


def _scan(reader: Any, s: Streams, where: str) -> _Scan:
    topics = {c.topic: c.msgtype for c in reader.connections}
    tf_topics = [t for t, ty in topics.items() if ty in TF_TYPES]
    rs_tf = [t for t, ty in topics.items() if ty == "geometry_msgs/msg/Transform" and re.search(r"/tf/\d+$", t)]
    rs_units = [t for t in topics if t.endswith("/option/Depth Units/value")]
    wanted = [s.color, s.depth, *(t for t in (s.color_info, s.depth_info) if t), *tf_topics, *rs_tf, *rs_units]
    scan = _Scan()
    for topic, t, msg in _messages(reader, wanted):
        if topic == s.color:
            scan.color_ns.append(bm.stamp_ns(msg))
            scan.color_bag_ns.append(t)
            scan.color_frame = scan.color_frame or bm.frame_id(msg)
        elif topic == s.depth:
            scan.depth_ns.append(bm.stamp_ns(msg))
            scan.depth_bag_ns.append(t)
            scan.depth_frame = scan.depth_frame or bm.frame_id(msg)
        elif topic == s.color_info and scan.color_info is None:
            scan.color_info = msg
        elif topic == s.depth_info and scan.depth_info is None:
            scan.depth_info = msg
        elif topic in tf_topics:
            scan.tf.extend(bm.tf_edges(msg, f"{where}: {topic}"))
        elif topic in rs_tf:
            prefix, ref = topic.rsplit("/tf/", 1)
            scan.realsense_tf.setdefault(prefix, (int(ref), bm.transform_matrix(msg, f"{where}: {topic}")))
        elif topic in rs_units and scan.depth_units_m is None and f"/{s.depth.split('/')[2]}/" in topic:
            scan.depth_units_m = float(msg.data)
    return scan


def _extrinsic(config: RecordingConfig, scan: _Scan, s: Streams, where: str) -> tuple[np.ndarray | None, str]:
    """(T_color_from_depth or None, where it came from)."""
    if config.extrinsic is not None:
        return read_extrinsic(config.extrinsic), f"--extrinsic {config.extrinsic}"
    if s.layout == "realsense":
        c_pre, d_pre = s.color[: -len("/image/data")], s.depth[: -len("/image/data")]
        if c_pre in scan.realsense_tf and d_pre in scan.realsense_tf:
            (ref_c, T_ref_from_color), (ref_d, T_ref_from_depth) = scan.realsense_tf[c_pre], scan.realsense_tf[d_pre]
            if ref_c == ref_d:
                return np.linalg.inv(T_ref_from_color) @ T_ref_from_depth, f"{where}: the streams' tf/{ref_c} extrinsics"
    color_frame = bm.frame_id(scan.color_info) if scan.color_info is not None else scan.color_frame
    depth_frame = bm.frame_id(scan.depth_info) if scan.depth_info is not None else scan.depth_frame
    if color_frame and depth_frame:
        if color_frame == depth_frame:
            return np.eye(4), f"both camera_info in the frame {color_frame}"
        T = bm.chain_transform(scan.tf, color_frame, depth_frame)
        if T is not None:
            return T, f"{where}: tf ({depth_frame} -> {color_frame})"
    return None, ""


def _plan_alignment(config: RecordingConfig, scan: _Scan, s: Streams, color_cam: Camera, where: str
                    ) -> tuple[Camera | None, np.ndarray | None, str]:
    """(depth camera, T_color_from_depth, description); camera None: depth written as it is."""
    if config.depth_aligned:
        return None, None, "as recorded (--depth-aligned: already in the colour camera)"
    if scan.depth_info is None:
        raise BadInputError(where, f"the depth topic {s.depth} has no camera_info, so it cannot be aligned to colour: "
                                   "if it is already in the colour camera (e.g. aligned_depth_to_color), pass --depth-aligned")
    depth_cam = bm.camera_from_info(scan.depth_info, f"{where}: {s.depth_info}")
    T, source = _extrinsic(config, scan, s, where)
    same_camera = depth_cam.K.tolist() == color_cam.K.tolist() and (depth_cam.width, depth_cam.height) == (color_cam.width, color_cam.height)
    if T is None:
        raise BadInputError(where, f"no extrinsic between the depth camera ({depth_cam.name or s.depth}) and the colour camera "
                                   f"({color_cam.name or s.color}) in the recording (no tf between their frames): pass "
                                   "--extrinsic FILE (T_color_from_depth), or --depth-aligned if depth is already in the colour camera")
    if same_camera and np.allclose(T, np.eye(4), atol=1e-9):
        return None, T, f"as recorded (already in the colour camera: {source})"
    return depth_cam, T, f"reprojected into the colour camera (T_color_from_depth from {source})"


def _color_camera(config: RecordingConfig, scan: _Scan, s: Streams, where: str) -> Camera:
    if config.camera is not None:
        return load_camera(config.camera)
    if scan.color_info is None:
        raise BadInputError(where, f"the colour topic {s.color} has no camera_info: pass --camera FILE")
    return bm.camera_from_info(scan.color_info, f"{where}: {s.color_info}")


def _stamps(config: RecordingConfig, scan: _Scan) -> tuple[list[int], list[int], str]:
    if config.stamp == "bag":
        return scan.color_bag_ns, scan.depth_bag_ns, "bag (recording time)"
    if not any(scan.color_ns) or not any(scan.depth_ns):
        return scan.color_bag_ns, scan.depth_bag_ns, "bag (recording time: the header stamps are 0)"
    return scan.color_ns, scan.depth_ns, "header (sensor time)"


def import_recording(recording: str | Path, out: str | Path, config: RecordingConfig = RecordingConfig(),
                     progress: bool = True) -> RecordingImport:
    """Turn ``recording`` into the video folder ``out`` (see the module docstring); returns what was done.

    Errors: MissingFileError for a missing recording or file option; BadInputError naming the recording,
    the topic or the option for everything it cannot read or decide (no or several candidate topics,
    an unsupported encoding, no calibration, no extrinsic, no frame pairs, images whose size differs
    from their camera_info).
    """
    from ycbvideo import __version__
    from ycbvideo.progress import progress_bar

    path, out = Path(recording), Path(out)
    where = str(path)
    reader = _open_reader(path)
    try:
        s = find_streams(reader, config, where)
        scan = _scan(reader, s, where)
        color_cam = _color_camera(config, scan, s, where)
        depth_cam, T, alignment = _plan_alignment(config, scan, s, color_cam, where)
        c_ns, d_ns, stamp_source = _stamps(config, scan)
        pairs = pair_by_time(c_ns, d_ns, int(round(config.tolerance_s * 1e9)))
        if not pairs:
            raise BadInputError(where, f"no colour frame ({len(c_ns)}) has a depth frame ({len(d_ns)}) within "
                                       f"{config.tolerance_s * 1000:g} ms ({stamp_source}); raise --tolerance-ms or try --stamp bag")
        camera = replace(color_cam, factor_depth=float(config.factor_depth))  # the factor written
        limit = 65535.0 / config.factor_depth
        writer = _FrameWriter(camera, depth_cam, T, scan.depth_units_m, s, limit, where)
        # nothing is written before the first pair decodes into the colour camera (issue 16's rule)
        writer.frame(*_messages_at(reader, s, *pairs[0]))
        check_output_dir(out, "video folder")
        out.mkdir(parents=True, exist_ok=True)
        write_text_atomic(out / "camera.json", json.dumps(camera.to_json(), indent=1) + "\n")
        frame_of_color = {i: n for n, (i, _) in enumerate(pairs, 1)}
        frame_of_depth = {j: n for n, (_, j) in enumerate(pairs, 1)}
        pending: dict[int, dict[str, Any]] = {}
        counts = {"color": 0, "depth": 0, "written": 0, "beyond": 0}
        bar = progress_bar(total=len(pairs), desc="import", unit="frame", disable=not progress)
        for topic, _, msg in _messages(reader, [s.color, s.depth]):
            kind = "color" if topic == s.color else "depth"
            k = counts[kind]
            counts[kind] += 1
            n = (frame_of_color if kind == "color" else frame_of_depth).get(k)
            if n is None:
                continue
            prefix = out / f"{n:06d}"
            if frame_file(prefix, "color.png").is_file() and frame_file(prefix, "depth.png").is_file():
                bar.update(1 if kind == "color" else 0)  # written by an earlier run
                continue
            pending.setdefault(n, {})[kind] = msg
            if len(pending[n]) == 2:
                got = pending.pop(n)
                counts["beyond"] += writer.write(prefix, got["color"], got["depth"])
                counts["written"] += 1
                bar.update(1)
        bar.close()
    finally:
        reader.close()
    dts = [abs(c_ns[i] - d_ns[j]) / 1e6 for i, j in pairs]
    result = RecordingImport(
        out=out, frames=len(pairs), written=counts["written"], color_messages=len(c_ns), depth_messages=len(d_ns),
        unpaired_color=len(c_ns) - len(pairs), unpaired_depth=len(d_ns) - len(pairs), max_dt_ms=max(dts),
        alignment=alignment, camera=camera, streams=s, stamp_source=stamp_source,
        pixels_beyond_range=counts["beyond"], T_color_from_depth=None if T is None else T.tolist())
    result.notes.extend(s.chosen)
    if counts["beyond"]:
        result.notes.append(f"{counts['beyond']} depth pixels beyond {limit:g} m (16 bits at factor_depth "
                            f"{config.factor_depth:g}) written as 0; --factor-depth 1000 keeps up to 65.5 m")
    if camera.has_distortion:
        result.notes.append("the colour camera states lens distortion: frames are written as recorded, not undistorted")
    record = {"source": str(path.resolve()), "layout": s.layout, "streams": asdict(s), "config": asdict(config),
              "stamp_source": stamp_source, "alignment": alignment, "T_color_from_depth": result.T_color_from_depth,
              "camera": camera.to_json(), "color_messages": len(c_ns), "depth_messages": len(d_ns), "frames": len(pairs),
              "unpaired_color": result.unpaired_color, "unpaired_depth": result.unpaired_depth,
              "max_dt_ms": result.max_dt_ms, "pixels_beyond_range": counts["beyond"], "notes": result.notes,
              "frame_stamps_ns": {f"{n:06d}": [c_ns[i], d_ns[j]] for n, (i, j) in enumerate(pairs, 1)},
              "ycbv": __version__, "created": datetime.now(timezone.utc).isoformat(timespec="seconds")}
    write_text_atomic(out / RECORD_FILE, json.dumps(record, indent=1) + "\n")
    return result


@dataclass(frozen=True)
class _FrameWriter:
    """How each frame pair is written: into the colour camera (with the factor_depth written), depth
    reprojected from ``depth_cam`` by ``T_color_from_depth`` (None: written as it is), read in the
    recording's depth units, depth beyond ``limit_m`` set to 0; ``streams`` and ``where`` name the topics
    and the recording in errors."""

    camera: Camera
    depth_cam: Camera | None
    T_color_from_depth: np.ndarray | None
    depth_units_m: float | None
    streams: Streams
    limit_m: float
    where: str

    def frame(self, color_msg: Any, depth_msg: Any) -> tuple[np.ndarray, np.ndarray, int]:
        """One frame pair decoded and checked: (H x W x 3 uint8 RGB, H x W float32 depth in metres in
        the colour camera with the pixels beyond ``limit_m`` set to 0, how many those were);
        BadInputError naming the topic where a message cannot be decoded or has the wrong size."""
        camera, depth_cam, s, where = self.camera, self.depth_cam, self.streams, self.where
        rgb = bm.color_image(color_msg, f"{where}: {s.color}")
        depth = bm.depth_image(depth_msg, f"{where}: {s.depth}", self.depth_units_m)
        if rgb.shape[:2] != (camera.height, camera.width):
            raise BadInputError(f"{where}: {s.color}", f"image is {rgb.shape[1]}x{rgb.shape[0]} but the colour camera is "
                                                       f"{camera.width}x{camera.height}")
        if depth_cam is not None:
            if depth.shape != (depth_cam.height, depth_cam.width):
                raise BadInputError(f"{where}: {s.depth}", f"image is {depth.shape[1]}x{depth.shape[0]} but its camera_info "
                                                           f"says {depth_cam.width}x{depth_cam.height}")
            depth = register_depth(depth, depth_cam, camera, self.T_color_from_depth)
        elif depth.shape != rgb.shape[:2]:
            raise BadInputError(f"{where}: {s.depth}", f"depth is {depth.shape[1]}x{depth.shape[0]} but colour is "
                                                       f"{rgb.shape[1]}x{rgb.shape[0]}: it is not aligned to colour")
        beyond = depth > self.limit_m
        return rgb, np.where(beyond, 0.0, depth).astype(np.float32), int(beyond.sum())

    def write(self, prefix: Path, color_msg: Any, depth_msg: Any) -> int:
        """Write one frame pair (depth aligned to colour); returns the depth pixels beyond ``limit_m`` set to 0."""
        rgb, depth, beyond = self.frame(color_msg, depth_msg)
        write_color(frame_file(prefix, "color.png"), rgb)
        write_depth(frame_file(prefix, "depth.png"), depth, self.camera.factor_depth)
        return beyond
