"""``import_recording``: the steps of the package docstring in order (streams, scan, cameras, pairing, the
first pair decoded, then the frames written and ``import_recording.json``), and what was done as a
``RecordingImport``."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field, replace
from datetime import datetime, timezone
from pathlib import Path
from typing import Any


from ycbvideo.atomic import write_text_atomic
from ycbvideo.errors import BadInputError, check_output_dir
from ycbvideo.geometry.camera import Camera

from .calibration import color_camera, pairing_stamps, plan_alignment
from .config import RecordingConfig
from .frames import FrameWriter
from .reader import messages, messages_at, open_reader
from .rgbd_sync import pair_by_time
from .scan import scan_recording
from .streams import Streams, find_streams

RECORD_FILE = "import_recording.json"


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


def _write_frames(reader: Any, s: Streams, pairs: list[tuple[int, int]], out: Path, writer: FrameWriter,
                  progress: bool) -> tuple[int, int]:
    """Write frame n (1-based, ``pairs[n - 1]`` = (colour index, depth index)) as ``out/NNNNNN``, one
    pass over the two image topics, skipping frames an earlier run wrote; (frames written, depth pixels
    beyond the writer's range set to 0)."""
    from ycbvideo.progress import progress_bar

    frame_of = {"color": {i: n for n, (i, _) in enumerate(pairs, 1)}, "depth": {j: n for n, (_, j) in enumerate(pairs, 1)}}
    seen = {"color": 0, "depth": 0}
    pending: dict[int, dict[str, Any]] = {}
    written = beyond = 0
    bar = progress_bar(total=len(pairs), desc="import", unit="frame", disable=not progress)
    for topic, _, msg in messages(reader, [s.color, s.depth]):
        kind = "color" if topic == s.color else "depth"
        n = frame_of[kind].get(seen[kind])
        seen[kind] += 1
        if n is None:
            continue
        prefix = out / f"{n:06d}"
        if writer.is_written(prefix):
            bar.update(1 if kind == "color" else 0)  # written by an earlier run
            continue
        pending.setdefault(n, {})[kind] = msg
        if len(pending[n]) == 2:
            got = pending.pop(n)
            beyond += writer.write(prefix, got["color"], got["depth"])
            written += 1
            bar.update(1)
    bar.close()
    return written, beyond


def _notes(result: RecordingImport, limit_m: float, factor_depth: float) -> list[str]:
    """The lines that say what the import chose or could not keep: the transports chosen, the depth
    pixels beyond ``limit_m`` (16 bits at ``factor_depth``), a distortion stated but not undone."""
    notes = list(result.streams.chosen)
    if result.pixels_beyond_range:
        notes.append(f"{result.pixels_beyond_range} depth pixels beyond {limit_m:g} m (16 bits at factor_depth "
                     f"{factor_depth:g}) written as 0; --factor-depth 1000 keeps up to 65.5 m")
    if result.camera.has_distortion:
        notes.append("the colour camera states lens distortion: frames are written as recorded, not undistorted")
    return notes


def _record(path: Path, config: RecordingConfig, result: RecordingImport, frame_stamps_ns: dict[str, list[int]]) -> dict:
    """The content of ``import_recording.json``: the source, streams, config, pairing, alignment, camera,
    counts, notes, each frame's (colour, depth) time stamps in ns, the ycbv version and the time."""
    from ycbvideo import __version__

    s = result.streams
    return {"source": str(path.resolve()), "layout": s.layout, "streams": asdict(s), "config": asdict(config),
            "stamp_source": result.stamp_source, "alignment": result.alignment, "T_color_from_depth": result.T_color_from_depth,
            "camera": result.camera.to_json(), "color_messages": result.color_messages, "depth_messages": result.depth_messages,
            "frames": result.frames, "unpaired_color": result.unpaired_color, "unpaired_depth": result.unpaired_depth,
            "max_dt_ms": result.max_dt_ms, "pixels_beyond_range": result.pixels_beyond_range, "notes": result.notes,
            "frame_stamps_ns": frame_stamps_ns,
            "ycbv": __version__, "created": datetime.now(timezone.utc).isoformat(timespec="seconds")}


def import_recording(recording: str | Path, out: str | Path, config: RecordingConfig = RecordingConfig(),
                     progress: bool = True) -> RecordingImport:
    """Turn ``recording`` into the video folder ``out`` (see the package docstring); returns what was done.

    Errors: MissingFileError for a missing recording or file option; BadInputError naming the recording,
    the topic or the option for everything it cannot read or decide (no or several candidate topics,
    an unsupported encoding, no calibration, no extrinsic, no frame pairs, images whose size differs
    from their camera_info).
    """
    path, out = Path(recording), Path(out)
    where = str(path)
    reader = open_reader(path)
    try:
        s = find_streams(reader, config, where)
        scan = scan_recording(reader, s, where)
        color_cam = color_camera(config, scan, where)
        depth_cam, T, alignment = plan_alignment(config, scan, s, color_cam, where)
        c_ns, d_ns, stamp_source = pairing_stamps(config, scan)
        pairs = pair_by_time(c_ns, d_ns, int(round(config.tolerance_s * 1e9)))
        if not pairs:
            raise BadInputError(where, f"no colour frame ({len(c_ns)}) has a depth frame ({len(d_ns)}) within "
                                       f"{config.tolerance_s * 1000:g} ms ({stamp_source}); raise --tolerance-ms or try --stamp bag")
        camera = replace(color_cam, factor_depth=float(config.factor_depth))  # the factor written
        limit = 65535.0 / config.factor_depth
        writer = FrameWriter(camera, depth_cam, T, scan.depth_units_m, s, limit, where)
        # nothing is written before the first pair decodes into the colour camera (issue 16's rule)
        first = messages_at(reader, {s.color: pairs[0][0], s.depth: pairs[0][1]})
        writer.frame(first[s.color], first[s.depth])
        check_output_dir(out, "video folder")
        out.mkdir(parents=True, exist_ok=True)
        write_text_atomic(out / "camera.json", json.dumps(camera.to_json(), indent=1) + "\n")
        written, beyond = _write_frames(reader, s, pairs, out, writer, progress)
    finally:
        reader.close()
    result = RecordingImport(
        out=out, frames=len(pairs), written=written, color_messages=len(c_ns), depth_messages=len(d_ns),
        unpaired_color=len(c_ns) - len(pairs), unpaired_depth=len(d_ns) - len(pairs),
        max_dt_ms=max(abs(c_ns[i] - d_ns[j]) / 1e6 for i, j in pairs), alignment=alignment, camera=camera, streams=s,
        stamp_source=stamp_source, pixels_beyond_range=beyond, T_color_from_depth=None if T is None else T.tolist())
    result.notes.extend(_notes(result, limit, config.factor_depth))
    stamps = {f"{n:06d}": [c_ns[i], d_ns[j]] for n, (i, j) in enumerate(pairs, 1)}
    write_text_atomic(out / RECORD_FILE, json.dumps(_record(path, config, result, stamps), indent=1) + "\n")
    return result
