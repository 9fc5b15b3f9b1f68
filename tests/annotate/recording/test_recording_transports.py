"""``ycbv import-recording`` of recordings as people record them: image_transport's compressed colour
(JPEG) and compressedDepth topics (PNG, RVL; 16UC1 millimetres, 32FC1 quantised inverse depth), named,
framed and stamped as the ROS 1 and ROS 2 RealSense wrappers publish them, in ROS 1 bags (bz2, lz4
chunks) and ROS 2 bags (SQLite, MCAP with zstd chunks)."""

from __future__ import annotations

import struct
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

pytest.importorskip("rosbags")

from annotate.recording import bag_messages as bm  # noqa: E402
from annotate.recording import RecordingConfig, import_recording  # noqa: E402
from cli.main import main  # noqa: E402
from tests.helpers.ros_bags import (Msgs, compressed_depth, encode_rvl, inverse_depth, jpeg, png16,  # noqa: E402
                                    write_bag)
from ycbvideo.errors import BadInputError  # noqa: E402
from ycbvideo.formats.native import read_color, read_depth  # noqa: E402
from ycbvideo.geometry import make_pose  # noqa: E402
from ycbvideo.geometry.camera import Camera  # noqa: E402

COLOR = Camera(80.0, 81.0, 39.5, 29.0, 80, 60, "color")
FRAMES = 5
PERIOD_NS = 33_333_333
T0_NS = 1_718_000_000_123_456_789
OPTICAL = "camera_color_optical_frame"  # both wrappers' frame of colour and of aligned_depth_to_color
JPEG_FORMAT = "rgb8; jpeg compressed bgr8"  # compressed_image_transport's format of an rgb8 image


def depth_mm(i: int) -> np.ndarray:
    """Frame ``i``'s aligned depth in millimetres: a ramp that differs per frame, with a few holes."""
    v, u = np.mgrid[0:COLOR.height, 0:COLOR.width]
    mm = (400 + 7 * u + 13 * v + 50 * i).astype(np.uint16)
    mm[i, : 3 + i] = 0
    return mm


def colour(i: int) -> np.ndarray:
    """Frame ``i``'s colour: flat red 40 i (JPEG keeps flat areas), green 90, blue 160."""
    rgb = np.zeros((COLOR.height, COLOR.width, 3), np.uint8)
    rgb[...] = (40 * i, 90, 160)
    return rgb


def realsense_messages(m: Msgs, prefix: str, color: tuple[str, ...] = ("compressed",),
                       depth: tuple[str, ...] = ("compressedDepth",), depth_format: str = "16UC1; compressedDepth png",
                       first_depth: bytes | None = None) -> list[tuple[str, int, object]]:
    """What the RealSense wrapper publishes and a person records, with ``prefix`` "/camera" (ROS 1) or
    "/camera/camera" (ROS 2): colour and aligned_depth_to_color in the given transports, each frame's
    camera_info beside the raw topic, tf_static, (ROS 2) the depth-to-colour extrinsics. Header stamps
    are the sensor's (depth 1.2 ms before colour), bag times a few ms later. ``first_depth``: the first
    compressedDepth message's data instead of the real one."""
    msgs = [("/tf_static", T0_NS - 10**9, m.tf_static(T0_NS - 10**9, [
        ("camera_link", "camera_color_frame", make_pose(np.eye(3), [0, 0.015, 0])),
        ("camera_color_frame", OPTICAL, make_pose(np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]], float), [0, 0, 0])),
        ("camera_link", "camera_depth_frame", np.eye(4))]))]
    if not m.ros1:
        msgs.append((f"{prefix}/extrinsics/depth_to_color", T0_NS - 10**9, m.extrinsics(make_pose(np.eye(3), [0.015, 0, 0]))))
    codec = "rvl" if depth_format.endswith("rvl") else "png"
    for i in range(FRAMES):
        tc = T0_NS + i * PERIOD_NS
        td = tc - 1_200_000
        c, d = f"{prefix}/color", f"{prefix}/aligned_depth_to_color"
        msgs += [(f"{c}/camera_info", tc + 2_000_000, m.info(COLOR, OPTICAL, tc)),
                 (f"{d}/camera_info", td + 4_000_000, m.info(COLOR, OPTICAL, td))]
        if "raw" in color:
            msgs.append((f"{c}/image_raw", tc + 2_100_000, m.image(tc, OPTICAL, colour(i), "rgb8")))
        if "compressed" in color:
            msgs.append((f"{c}/image_raw/compressed", tc + 2_500_000, m.compressed(tc, OPTICAL, JPEG_FORMAT, jpeg(colour(i)))))
        if "raw" in depth:
            msgs.append((f"{d}/image_raw", td + 4_100_000, m.image(td, OPTICAL, depth_mm(i), "16UC1")))
        if "compressedDepth" in depth:
            data = compressed_depth(depth_mm(i), codec) if first_depth is None or i else first_depth
            msgs.append((f"{d}/image_raw/compressedDepth", td + 4_500_000, m.compressed(td, OPTICAL, depth_format, data)))
        if "compressed" in depth:
            msgs.append((f"{d}/image_raw/compressed", td + 4_700_000, m.compressed(td, OPTICAL, "16UC1; png compressed ",
                                                                                 png16(depth_mm(i)))))
    return msgs


def assert_every_frame_imported(res, out: Path, prefix: str, depth_transport: str = "compressedDepth") -> None:
    """Every colour frame paired with its depth frame, depth exactly the recorded millimetres (x 10 at
    factor_depth 10000), colour the recorded image (JPEG: within 2 grey levels)."""
    assert (res.frames, res.written, res.unpaired_color, res.unpaired_depth) == (FRAMES, FRAMES, 0, 0)
    assert (res.streams.color, res.streams.color_transport) == (f"{prefix}/color/image_raw/compressed", "compressed")
    assert res.streams.depth_transport == depth_transport
    assert res.streams.color_info == f"{prefix}/color/camera_info"
    assert res.streams.depth_info == f"{prefix}/aligned_depth_to_color/camera_info"
    assert res.alignment == f"as recorded (already in the colour camera: both camera_info in the frame {OPTICAL})"
    assert res.stamp_source.startswith("header") and res.max_dt_ms == pytest.approx(1.2)
    for i in range(FRAMES):
        np.testing.assert_array_equal(read_depth(out / f"{i + 1:06d}-depth.png", 1.0), depth_mm(i).astype(np.float64) * 10)
        rgb, _ = read_color(out / f"{i + 1:06d}-color.png")
        assert np.abs(rgb.astype(int) - colour(i)).max() <= 2


@pytest.mark.parametrize("chunks, depth_format", [("bz2", "16UC1; compressedDepth"), ("lz4", "16UC1; compressedDepth png")])
def test_ros1_realsense_wrapper_compressed_topics(tmp_path, chunks, depth_format):
    """A ROS 1 bag of the compressed topics (the older and the newer compressedDepth format), no option."""
    bag = write_bag(tmp_path / "d435.bag", True, realsense_messages(Msgs.of(True), "/camera", depth_format=depth_format),
                    compression=chunks)
    res = import_recording(bag, tmp_path / "video", progress=False)
    assert res.streams.depth == "/camera/aligned_depth_to_color/image_raw/compressedDepth"
    assert_every_frame_imported(res, tmp_path / "video", "/camera")
    # the last try: both topics named and --depth-aligned
    named = RecordingConfig(color_topic="/camera/color/image_raw/compressed", depth_topic=res.streams.depth, depth_aligned=True)
    again = import_recording(bag, tmp_path / "named", named, progress=False)
    assert again.frames == FRAMES and again.alignment.startswith("as recorded (--depth-aligned")
    np.testing.assert_array_equal(read_depth(tmp_path / "named" / "000005-depth.png", 1.0), depth_mm(4).astype(np.float64) * 10)


@pytest.mark.parametrize("storage, chunks, codec", [("sqlite3", None, "png"), ("mcap", "zstd", "rvl"), ("mcap", None, "png")])
def test_ros2_realsense_wrapper_compressed_topics(tmp_path, storage, chunks, codec):
    """A ROS 2 bag (the wrapper's /camera/camera names) of the compressed topics, PNG or RVL depth."""
    msgs = realsense_messages(Msgs.of(False), "/camera/camera", depth_format=f"16UC1; compressedDepth {codec}")
    bag = write_bag(tmp_path / "rec", False, msgs, storage=storage, compression=chunks)
    res = import_recording(bag, tmp_path / "video", progress=False)
    assert_every_frame_imported(res, tmp_path / "video", "/camera/camera")


def test_a_raw_stream_wins_over_its_transports_and_the_choice_is_printed(tmp_path, capsys):
    p = "/camera/camera"
    bag = write_bag(tmp_path / "all", False, realsense_messages(Msgs.of(False), p, color=("raw", "compressed"),
                                                                  depth=("raw", "compressedDepth", "compressed")))
    main(["import-recording", str(bag), str(tmp_path / "v"), "--quiet"])
    out = capsys.readouterr().out
    assert f"  {p}/color/image_raw: 5 messages; {p}/aligned_depth_to_color/image_raw: 5 messages" in out
    assert (f"note: colour image: {p}/color/image_raw (raw) read; the same stream's {p}/color/image_raw/compressed "
            "(compressed) not (transports ranked raw, compressedDepth, compressed; name another with --color-topic)") in out
    assert (f"note: depth image: {p}/aligned_depth_to_color/image_raw (raw) read; the same stream's "
            f"{p}/aligned_depth_to_color/image_raw/compressedDepth (compressedDepth), "
            f"{p}/aligned_depth_to_color/image_raw/compressed (compressed) not") in out
    np.testing.assert_array_equal(read_color(tmp_path / "v" / "000003-color.png")[0], colour(2))  # raw: exact
    # without raw depth, compressedDepth wins over the 16-bit PNG of the compressed transport; named, that one reads too
    bag = write_bag(tmp_path / "cmp", False, realsense_messages(Msgs.of(False), p, depth=("compressedDepth", "compressed")))
    main(["import-recording", str(bag), str(tmp_path / "w"), "--quiet"])
    out = capsys.readouterr().out
    assert (f"  {p}/color/image_raw/compressed (compressed): 5 messages; "
            f"{p}/aligned_depth_to_color/image_raw/compressedDepth (compressedDepth): 5 messages") in out
    assert f"note: depth image: {p}/aligned_depth_to_color/image_raw/compressedDepth (compressedDepth) read" in out
    named = import_recording(bag, tmp_path / "x", RecordingConfig(depth_topic=f"{p}/aligned_depth_to_color/image_raw/compressed"),
                             progress=False)
    assert_every_frame_imported(named, tmp_path / "x", p, depth_transport="compressed")
    with pytest.raises(BadInputError, match=r"--color-topic: '/camera/camera/aligned_depth_to_color/image_raw/compressedDepth' "
                                            r"of .*cmp holds depth images \(16UC1; compressedDepth png\), not colour"):
        import_recording(bag, tmp_path / "y", RecordingConfig(color_topic=f"{p}/aligned_depth_to_color/image_raw/compressedDepth"),
                         progress=False)


def test_nothing_is_written_before_the_checks_pass(tmp_path, capsys):
    """A first depth message that does not decode, depth declared aligned that is not, an output path
    that is a file: one line naming the recording and topic (or the path), and OUT is not created."""
    p = "/camera/camera"
    broken = write_bag(tmp_path / "broken", False, realsense_messages(Msgs.of(False), p, first_depth=b"\0" * 12 + b"not a png"))
    argv = ["import-recording", str(broken), str(tmp_path / "out")]
    with pytest.raises(SystemExit) as e:
        main(argv)
    err = capsys.readouterr().err.strip()
    assert e.value.code == 2 and err.count("\n") == 0
    assert err.endswith(f"broken: {p}/aligned_depth_to_color/image_raw/compressedDepth: the depth data is not a "
                        "single-channel 16-bit PNG (no PNG)")
    assert not (tmp_path / "out").exists()
    unknown = write_bag(tmp_path / "zstd", False, realsense_messages(Msgs.of(False), p, depth_format="16UC1; compressedDepth zstd"))
    with pytest.raises(BadInputError, match="compressedDepth codec 'zstd' .* is not supported"):
        import_recording(unknown, tmp_path / "out", progress=False)
    # a 40 x 30 colour camera_info: the 80 x 60 depth is not aligned to it
    m = Msgs.of(False)
    small = Camera(40.0, 40.5, 19.5, 14.5, 40, 30)
    msgs = [(t, ns, m.info(small, OPTICAL, ns) if t.endswith("camera_info") else msg)
            for t, ns, msg in realsense_messages(m, p)]
    msgs = [(t, ns, m.compressed(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec, OPTICAL, JPEG_FORMAT,
                                 jpeg(colour(0)[:30, :40])) if t.endswith("color/image_raw/compressed") else msg)
            for t, ns, msg in msgs]
    mismatched = write_bag(tmp_path / "small", False, msgs)
    with pytest.raises(BadInputError, match="depth is 80x60 but colour is 40x30: it is not aligned to colour"):
        import_recording(mismatched, tmp_path / "out", RecordingConfig(depth_aligned=True), progress=False)
    assert not (tmp_path / "out").exists()
    (tmp_path / "file").write_text("x")
    good = write_bag(tmp_path / "good", False, realsense_messages(m, p))
    with pytest.raises(BadInputError, match="file: the video folder is an existing file"):
        import_recording(good, tmp_path / "file", progress=False)


# ----------------------------------------------------------------------------- the payloads themselves


def _msg(fmt: str, data: bytes) -> SimpleNamespace:
    return SimpleNamespace(format=fmt, data=np.frombuffer(data, np.uint8))


def test_image_kinds_by_type_and_format():
    rgb, mm = colour(1), depth_mm(1)
    kinds = {
        "rgb8; jpeg compressed bgr8": (jpeg(rgb), ("color", "compressed")),
        "jpeg": (jpeg(rgb), ("color", "compressed")),
        "": (jpeg(rgb), ("color", "compressed")),  # no format: the JPEG signature
        "bgr8; png compressed bgr8": (png16(mm), ("color", "compressed")),
        "16UC1; png compressed ": (png16(mm), ("depth", "compressed")),
        "16UC1; compressedDepth": (compressed_depth(mm), ("depth", "compressedDepth")),
        "16UC1; compressedDepth png": (compressed_depth(mm), ("depth", "compressedDepth")),
        "32FC1; compressedDepth rvl": (compressed_depth(mm, "rvl"), ("depth", "compressedDepth")),
        "rgb8; compressedDepth": (b"", (None, "compressedDepth")),  # compressedDepth of colour: not an image
        "32FC1; png compressed ": (png16(mm), (None, "compressed")),
        "theora": (b"\0\0", (None, "compressed")),
    }
    for fmt, (data, kind) in kinds.items():
        assert bm.image_kind(_msg(fmt, data)) == kind, fmt
    raw = SimpleNamespace(encoding="16UC1", height=1, width=1, step=2, data=np.zeros(2, np.uint8))
    assert bm.image_kind(raw) == ("depth", "raw")


def test_compressed_depth_payloads_decode_to_metres():
    mm = depth_mm(2)
    for fmt, data in (("16UC1; compressedDepth png", compressed_depth(mm)), ("16UC1; compressedDepth rvl", compressed_depth(mm, "rvl")),
                      ("16UC1; png compressed ", png16(mm))):
        np.testing.assert_array_equal(bm.depth_image(_msg(fmt, data), "d"), (mm / 1000.0).astype(np.float32))
    # 32FC1: quantised inverse depth, within its step (z^2 / A: 0.4 mm at 2 m); NaN and beyond depth_max are 0
    metres = mm / 1000.0
    metres[0, 0], metres[0, 1] = np.nan, 12.0
    inv, a, b = inverse_depth(metres)
    for codec in ("png", "rvl"):
        got = bm.depth_image(_msg(f"32FC1; compressedDepth {codec}", compressed_depth(inv, codec, (a, b))), "d")
        valid = mm > 0
        valid[0, :2] = False
        assert got[0, 0] == 0 and got[0, 1] == 0 and (got[~valid & (mm == 0)] == 0).all()
        err = np.abs(got - metres)[valid]
        assert err.max() < metres[valid].max() ** 2 / a + 1e-6 and err.max() > 0, err.max()


def test_rvl_round_trip_and_corrupt_streams():
    rng = np.random.default_rng(7)
    img = rng.integers(0, 65536, (37, 53)).astype(np.uint16)  # deltas of both signs up to 65535
    img[rng.random(img.shape) < 0.4] = 0
    img[-1, -5:] = 0  # ends in zeros
    for values in (img, np.zeros((4, 6), np.uint16), np.full((3, 3), 65535, np.uint16), np.array([[1]], np.uint16)):
        np.testing.assert_array_equal(bm.decode_rvl(encode_rvl(values), "d"), values)
    data = encode_rvl(img)
    with pytest.raises(BadInputError, match="d: truncated RVL depth"):
        bm.decode_rvl(data[:200], "d")
    with pytest.raises(BadInputError, match="d: RVL depth claims a 0x37 image"):
        bm.decode_rvl(b"\0\0\0\0" + data[4:], "d")
    with pytest.raises(BadInputError, match="d: corrupt RVL depth: a run past the 2x2 pixels"):
        bm.decode_rvl(struct.pack("<II", 2, 2) + data[8:], "d")
    with pytest.raises(BadInputError, match="d: corrupt RVL depth: a value of 17 nibbles"):
        bm.decode_rvl(data[:8] + b"\xff" * 8 + b"\0" * 4, "d")
    with pytest.raises(BadInputError, match="d: compressedDepth message of 5 bytes has no 12-byte header"):
        bm.depth_image(_msg("16UC1; compressedDepth", b"12345"), "d")
    with pytest.raises(BadInputError, match=r"d: compressed depth of format 'rgb8; jpeg compressed bgr8' is not supported"):
        bm.depth_image(_msg(JPEG_FORMAT, jpeg(colour(1))), "d")
