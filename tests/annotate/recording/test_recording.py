"""``ycbv import-recording``: bags written here with rosbags (tests/helpers/ros_bags.py: ROS 2 MCAP, ROS 1,
a RealSense-layout ROS 1 file) become video folders that annotate's reader takes as they are. The scene is analytic (a tilted
table plane and a box face nearer the camera), so the depth reprojected from a second camera is checked
against the depth the colour camera itself would measure."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rosbags")

from annotate.recording import RecordingConfig, import_recording  # noqa: E402
from annotate.recording.rgbd_sync import pair_by_time, register_depth  # noqa: E402
from annotate.video import open_video  # noqa: E402
from cli.main import main  # noqa: E402
from tests.helpers.ros_bags import Msgs, write_bag  # noqa: E402
from ycbvideo.errors import BadInputError, MissingFileError  # noqa: E402
from ycbvideo.formats.native import read_color, read_depth  # noqa: E402
from ycbvideo.geometry import axis_angle_to_matrix, inverse, make_pose  # noqa: E402
from ycbvideo.geometry.camera import Camera  # noqa: E402

COLOR = Camera(80.0, 81.0, 39.5, 29.0, 80, 60, "color")
DEPTH = Camera(50.0, 50.5, 31.0, 24.5, 64, 48, "depth")  # wider field of view, coarser pixels
#: the depth camera 2.5 cm left of the colour camera, turned 1 degree
T_COLOR_FROM_DEPTH = make_pose(axis_angle_to_matrix(np.deg2rad(1.0) * np.array([0.3, 1.0, 0.0]) / np.hypot(0.3, 1.0)),
                               [-0.025, 0.001, 0.002])
PLANE_N, PLANE_D = np.array([0.0, -0.5, 1.0]) / np.hypot(0.5, 1.0), 0.75  # n . X = d in the colour frame
BOX_Z, BOX_X, BOX_Y = 0.55, (-0.08, 0.05), (-0.06, 0.04)  # a face at z = 0.55 m in the colour frame
PERIOD_NS = 33_333_333
T0_NS = 1_700_000_000_000_000_000


def scene_depth(cam: Camera, T_color_from_cam: np.ndarray) -> np.ndarray:
    """The depth (z in ``cam``'s frame, metres) ``cam`` measures of the analytic scene."""
    v, u = np.mgrid[0:cam.height, 0:cam.width].astype(np.float64)
    rays = np.stack([(u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy, np.ones_like(u)], axis=-1)  # z = 1
    R, t = T_color_from_cam[:3, :3], T_color_from_cam[:3, 3]
    dirs = rays @ R.T  # in the colour frame, per unit of cam z
    z_plane = (PLANE_D - PLANE_N @ t) / (dirs @ PLANE_N)
    z_box = (BOX_Z - t[2]) / dirs[..., 2]
    hit = dirs * z_box[..., None] + t
    on_box = (hit[..., 0] >= BOX_X[0]) & (hit[..., 0] <= BOX_X[1]) & (hit[..., 1] >= BOX_Y[0]) & (hit[..., 1] <= BOX_Y[1])
    return np.where(on_box & (z_box > 0), np.minimum(z_box, z_plane), z_plane).astype(np.float32)


def colour_frame(i: int) -> np.ndarray:
    """A colour image that says which message it was: the red channel is 10 i, green a ramp, blue 7."""
    rgb = np.zeros((COLOR.height, COLOR.width, 3), np.uint8)
    rgb[..., 0] = 10 * i
    rgb[..., 1] = np.arange(COLOR.width, dtype=np.uint8)[None, :]
    rgb[..., 2] = 7
    return rgb


# ----------------------------------------------------------------------------- writing bags


def ros2_bag(path: Path, with_tf: bool = True, second_depth: bool = False) -> Path:
    """6 colour frames at 30 fps; depth (16UC1, mm) 3 ms after each, except: none for frame 3, and
    frame 5's 25 ms late. tf_static: camera_link -> both optical frames. An infrared topic as a decoy."""
    m = Msgs.of(False)
    depth_mm = np.rint(scene_depth(DEPTH, T_COLOR_FROM_DEPTH) * 1000).astype(np.uint16)
    depth_mm[0, :5] = 0  # a hole
    msgs = [("/camera/color/camera_info", T0_NS, m.info(COLOR, "camera_color_optical_frame")),
            ("/camera/depth/camera_info", T0_NS, m.info(DEPTH, "camera_depth_optical_frame"))]
    if with_tf:
        T_link_from_color = make_pose(axis_angle_to_matrix([-np.pi / 2, 0, 0]) @ axis_angle_to_matrix([0, 0, -np.pi / 2]), [0, 0.015, 0])
        T_link_from_depth = T_link_from_color @ T_COLOR_FROM_DEPTH
        TS, TF = m.t("geometry_msgs/msg/TransformStamped"), m.t("tf2_msgs/msg/TFMessage")
        msgs.append(("/tf_static", T0_NS, TF(transforms=[
            TS(header=m.header(T0_NS, "camera_link"), child_frame_id="camera_color_optical_frame", transform=m.transform(T_link_from_color)),
            TS(header=m.header(T0_NS, "camera_link"), child_frame_id="camera_depth_optical_frame", transform=m.transform(T_link_from_depth))])))
    for i in range(6):
        t = T0_NS + i * PERIOD_NS
        msgs.append(("/camera/color/image_raw", t + 1000, m.image(t, "camera_color_optical_frame", colour_frame(i), "rgb8")))
        msgs.append(("/camera/infra1/image_rect_raw", t + 2000, m.image(t, "ir", np.zeros((4, 4), np.uint8), "mono8")))
        if i != 3:
            td = t + (25_000_000 if i == 5 else 3_000_000)
            msgs.append(("/camera/depth/image_rect_raw", td + 1000, m.image(td, "camera_depth_optical_frame", depth_mm, "16UC1")))
            if second_depth:
                msgs.append(("/camera/other/depth", td + 1000, m.image(td, "x", depth_mm, "16UC1")))
    return write_bag(path, False, msgs)


# ----------------------------------------------------------------------------- pure functions


def test_pairing_is_nearest_one_to_one_within_the_tolerance():
    ms = 1_000_000
    color = [0, 33 * ms, 66 * ms, 100 * ms, 133 * ms]
    depth = [2 * ms, 31 * ms, 36 * ms, 90 * ms, 140 * ms, 500 * ms]
    # 0-0 (2 ms); 33 ms: 31 ms (2) beats 36 ms (3); 66 ms: nothing within 10 ms; 100 ms: 90 ms (10, the bound);
    # 133 ms: 140 ms (7); the 36 ms and 500 ms depth frames stay alone
    assert pair_by_time(color, depth, 10 * ms) == [(0, 0), (1, 1), (3, 3), (4, 4)]
    # two colour frames wanting one depth frame: the nearer keeps it
    assert pair_by_time([0, 10 * ms], [6 * ms], 10 * ms) == [(1, 0)]
    assert pair_by_time([10 * ms, 0], [5 * ms], 10 * ms) == [(1, 0)]  # equal distance: the earlier; any input order
    assert pair_by_time([], depth, ms) == [] and pair_by_time(color, [], ms) == []


def test_register_depth_matches_what_the_colour_camera_would_measure():
    """At a real camera's resolution (640 x 480 colour, a 424 x 320 depth camera with a wider view):
    the depth reprojected into the colour camera is what the colour camera would measure, to a
    fraction of a millimetre on the tilted plane, and covers the whole image but the box's shadow."""
    from scipy import ndimage

    color = Camera(600.0, 601.0, 319.5, 239.5, 640, 480)
    depth = Camera(300.0, 300.5, 211.5, 159.5, 424, 320)
    seen = register_depth(scene_depth(depth, T_COLOR_FROM_DEPTH), depth, color, T_COLOR_FROM_DEPTH)
    truth = scene_depth(color, np.eye(4))
    assert seen.shape == (480, 640) and seen.dtype == np.float32
    box = np.abs(truth - BOX_Z) < 1e-6
    # the box's outline, and the strip beside it that the depth camera, 2.5 cm to the left, cannot see
    # (600 px x 0.025 m x (1 / 0.55 - 1 / 0.8) m^-1 = 8.5 px wide)
    edge = ndimage.binary_dilation(box, iterations=12) & ~ndimage.binary_erosion(box, iterations=4)
    err = np.abs(seen - truth)[(seen > 0) & ~edge]
    assert (seen > 0).mean() > 0.98 and (seen[~edge] > 0).all()
    assert np.median(err) < 0.0004 and np.percentile(err, 99) < 0.0012, (np.median(err), np.percentile(err, 99))
    # the wrong way round (T_depth_from_color): 20 times the error (7 mm)
    wrong = register_depth(scene_depth(depth, T_COLOR_FROM_DEPTH), depth, color, inverse(T_COLOR_FROM_DEPTH))
    assert np.median(np.abs(wrong - truth)[(wrong > 0) & ~edge]) > 0.005
    # a finer depth camera (2x the colour's pixels) leaves no holes either, and identity is a copy
    fine = Camera(1200.0, 1202.0, 639.5, 479.5, 1280, 960)
    again = register_depth(scene_depth(fine, np.eye(4)), fine, color, np.eye(4))
    assert (again > 0).all() and np.percentile(np.abs(again - truth)[~edge], 99) < 0.0006
    np.testing.assert_array_equal(register_depth(truth, color, color, np.eye(4)), truth)


def test_image_decoding_padding_byte_order_and_compressed_colour():
    """Rows padded to ``step``, big-endian 16-bit depth, mono8 and PNG-compressed colour, unknown encodings."""
    from types import SimpleNamespace

    import cv2

    from annotate.recording import bag_messages as bm

    mm = np.array([[1000, 0, 65535], [1, 2, 3]], dtype=np.uint16)
    raw = np.zeros((2, 8), np.uint8)  # 3 pixels x 2 bytes + 2 bytes of padding per row
    raw[:, :6] = mm.astype(">u2").view(np.uint8).reshape(2, 6)
    msg = SimpleNamespace(height=2, width=3, step=8, encoding="16UC1", is_bigendian=1, data=raw.reshape(-1))
    np.testing.assert_allclose(bm.depth_image(msg, "d"), mm / 1000.0, rtol=1e-6)
    z16 = SimpleNamespace(**{**vars(msg), "encoding": "mono16"})
    np.testing.assert_allclose(bm.depth_image(z16, "d", 0.0001), mm / 10000.0, rtol=1e-6)  # the stream's depth units
    z16.depth_units = 0.00025  # RealSense's own field wins
    np.testing.assert_allclose(bm.depth_image(z16, "d", 0.0001), mm * 0.00025, rtol=1e-6)
    gray = SimpleNamespace(height=1, width=2, step=2, encoding="mono8", is_bigendian=0, data=np.array([5, 9], np.uint8))
    np.testing.assert_array_equal(bm.color_image(gray, "c"), [[[5, 5, 5], [9, 9, 9]]])
    rgb = colour_frame(3)
    png = SimpleNamespace(format="png", data=np.frombuffer(cv2.imencode(".png", rgb[..., ::-1])[1].tobytes(), np.uint8))
    np.testing.assert_array_equal(bm.color_image(png, "c"), rgb)
    with pytest.raises(BadInputError, match="c: cannot decode the compressed image"):
        bm.color_image(SimpleNamespace(format="jpeg", data=np.zeros(10, np.uint8)), "c")
    with pytest.raises(BadInputError, match="d: depth encoding 'rgb8' is not supported"):
        bm.depth_image(SimpleNamespace(**{**vars(msg), "encoding": "rgb8"}), "d")
    with pytest.raises(BadInputError, match="holds 16 bytes"):
        bm.depth_image(SimpleNamespace(**{**vars(msg), "step": 9}), "d")


# ----------------------------------------------------------------------------- whole recordings


def test_ros2_mcap_bag_pairs_by_time_and_reprojects_depth_with_tf(tmp_path):
    bag = ros2_bag(tmp_path / "rec")
    res = import_recording(bag, tmp_path / "video", RecordingConfig(), progress=False)
    assert (res.frames, res.color_messages, res.depth_messages, res.unpaired_color, res.unpaired_depth) == (4, 6, 5, 2, 1)
    assert res.streams.color == "/camera/color/image_raw" and res.streams.depth == "/camera/depth/image_rect_raw"
    assert res.stamp_source.startswith("header") and res.max_dt_ms == pytest.approx(3.0)
    assert res.alignment.startswith("reprojected") and "tf (camera_depth_optical_frame -> camera_color_optical_frame)" in res.alignment
    np.testing.assert_allclose(res.T_color_from_depth, T_COLOR_FROM_DEPTH, atol=1e-9)
    video = open_video(tmp_path / "video")  # what `ycbv annotate VIDEO` opens
    assert video.frame_ids == ("000001", "000002", "000003", "000004")
    np.testing.assert_allclose(video.camera.K, COLOR.K)
    assert (video.camera.width, video.camera.height) == (80, 60) and video.factor_depth == 10000
    assert video.factor_source.endswith("camera.json: factor_depth/depth_scale")
    # frames 1..4 are colour messages 0, 1, 2, 4 (3 had no depth, 5's depth was 25 ms late)
    assert [int(video.rgb(f)[0, 0, 0]) for f in video.frame_ids] == [0, 10, 20, 40]
    np.testing.assert_array_equal(video.rgb("000002"), colour_frame(1))
    frame = video.frame("000003")
    truth = scene_depth(COLOR, np.eye(4))
    seen = frame.depth
    assert seen.shape == (60, 80) and (seen > 0).mean() > 0.97
    # 1 cm pixels on a plane rising 5 mm per pixel: a few mm (a wrong extrinsic gives centimetres)
    assert np.median(np.abs(seen - truth)[seen > 0]) < 0.003
    record = json.loads((tmp_path / "video" / "import_recording.json").read_text())
    assert record["frames"] == 4 and record["unpaired_color"] == 2 and record["layout"] == "ros"
    assert record["frame_stamps_ns"]["000004"] == [T0_NS + 4 * PERIOD_NS, T0_NS + 4 * PERIOD_NS + 3_000_000]
    # a rerun finds every frame written and writes none
    before = (tmp_path / "video" / "000004-depth.png").stat().st_mtime_ns
    again = import_recording(bag, tmp_path / "video", RecordingConfig(), progress=False)
    assert again.frames == 4 and again.written == 0
    assert (tmp_path / "video" / "000004-depth.png").stat().st_mtime_ns == before
    # a looser tolerance takes frame 5 too (its depth is 25 ms off)
    loose = import_recording(bag, tmp_path / "loose", RecordingConfig(tolerance_s=0.03), progress=False)
    assert loose.frames == 5 and loose.unpaired_depth == 0 and loose.max_dt_ms == pytest.approx(25.0)


def test_without_an_extrinsic_the_user_must_give_one_or_declare_depth_aligned(tmp_path):
    bag = ros2_bag(tmp_path / "rec", with_tf=False)
    with pytest.raises(BadInputError, match="no extrinsic between the depth camera .* pass --extrinsic FILE"):
        import_recording(bag, tmp_path / "v", progress=False)
    ext = tmp_path / "ext.json"
    ext.write_text(json.dumps({"T_color_from_depth": T_COLOR_FROM_DEPTH.tolist()}))
    res = import_recording(bag, tmp_path / "v", RecordingConfig(extrinsic=str(ext)), progress=False)
    assert res.frames == 4 and f"--extrinsic {ext}" in res.alignment
    seen = read_depth(tmp_path / "v" / "000001-depth.png", 10000)
    assert np.median(np.abs(seen - scene_depth(COLOR, np.eye(4)))[seen > 0]) < 0.003
    with pytest.raises(BadInputError, match="not aligned to colour"):  # declared aligned, but 64x48 against 80x60
        import_recording(bag, tmp_path / "w", RecordingConfig(depth_aligned=True), progress=False)
    (tmp_path / "bad.json").write_text(json.dumps({"T_color_from_depth": (2 * np.eye(4)).tolist()}))
    with pytest.raises(BadInputError, match="bad.json: T_color_from_depth"):
        import_recording(bag, tmp_path / "w", RecordingConfig(extrinsic=str(tmp_path / "bad.json")), progress=False)


def test_ros1_bag_with_metric_float_depth_already_aligned(tmp_path):
    """bgr8 colour and 32FC1 depth (metres, NaN holes, one far pixel) sharing the colour camera_info."""
    m = Msgs.of(True)
    depth = scene_depth(COLOR, np.eye(4))
    depth[5, 5], depth[6, 6], depth[7, 7] = np.nan, 7.2, -1.0
    msgs = [("/kinect/rgb/camera_info", T0_NS, m.info(COLOR, "rgb_optical")),
            ("/kinect/depth_registered/camera_info", T0_NS, m.info(COLOR, "rgb_optical"))]
    for i in range(3):
        t = T0_NS + i * PERIOD_NS
        msgs.append(("/kinect/rgb/image_color", t, m.image(t, "rgb_optical", colour_frame(i)[..., ::-1], "bgr8")))
        msgs.append(("/kinect/depth_registered/image", t + 500, m.image(t + 1_000_000, "rgb_optical", depth, "32FC1")))
    bag = write_bag(tmp_path / "kinect.bag", True, msgs)
    res = import_recording(bag, tmp_path / "video", progress=False)
    assert res.frames == 3 and res.unpaired_color == res.unpaired_depth == 0
    assert res.alignment == "as recorded (already in the colour camera: both camera_info in the frame rgb_optical)"
    assert res.pixels_beyond_range == 3 and "beyond 6.5535 m" in res.notes[0]
    rgb, _ = read_color(tmp_path / "video" / "000003-color.png")
    np.testing.assert_array_equal(rgb, colour_frame(2))  # bgr8 written as RGB
    png = read_depth(tmp_path / "video" / "000002-depth.png", 1.0)  # raw PNG units
    expected = np.rint(np.nan_to_num(depth, nan=0.0).clip(0) * 10000)
    expected[6, 6] = 0  # 7.2 m does not fit 16 bits at 10000 per metre
    np.testing.assert_array_equal(png, expected)
    # paired by the time the messages were recorded instead (0.5 us apart here, 1 ms by the headers)
    assert res.max_dt_ms == pytest.approx(1.0)
    by_bag = import_recording(bag, tmp_path / "bag_time", RecordingConfig(stamp="bag"), progress=False)
    assert by_bag.frames == 3 and by_bag.stamp_source.startswith("bag") and by_bag.max_dt_ms == pytest.approx(0.0005)
    # --factor-depth 1000 keeps the far pixel
    res = import_recording(bag, tmp_path / "mm", RecordingConfig(factor_depth=1000), progress=False)
    assert res.pixels_beyond_range == 0
    assert read_depth(tmp_path / "mm" / "000001-depth.png", 1.0)[6, 6] == 7200
    assert open_video(tmp_path / "mm").factor_depth == 1000


def test_realsense_bag_layout(tmp_path):
    """A file in RealSense's layout: /device_0/sensor_S/<Stream>_0/image/data, info/camera_info, tf/0
    (the stream's extrinsics to the depth stream, the reference), Z16 depth ('mono16') in the sensor's
    "Depth Units" (here 0.1 mm)."""
    m = Msgs.of(True)
    Float32 = m.t("std_msgs/msg/Float32")
    units = 0.0001
    z16 = np.rint(scene_depth(DEPTH, T_COLOR_FROM_DEPTH) / units).astype(np.uint16)
    d, c = "/device_0/sensor_0/Depth_0", "/device_0/sensor_1/Color_0"
    msgs = [(f"{d}/info/camera_info", T0_NS, m.info(DEPTH, "")), (f"{c}/info/camera_info", T0_NS, m.info(COLOR, "")),
            (f"{d}/tf/0", T0_NS, m.transform(np.eye(4))), (f"{c}/tf/0", T0_NS, m.transform(inverse(T_COLOR_FROM_DEPTH))),
            ("/device_0/sensor_0/option/Depth Units/value", T0_NS, Float32(data=units)),
            ("/device_0/sensor_1/Infrared_1/image/data", T0_NS + 10, m.image(T0_NS, "", np.zeros((4, 4), np.uint8), "mono8"))]
    for i in range(2):
        t = T0_NS + i * PERIOD_NS
        msgs.append((f"{c}/image/data", t + 100, m.image(t + 200_000, "", colour_frame(i), "rgb8")))
        msgs.append((f"{d}/image/data", t + 200, m.image(t, "", z16, "mono16")))
    bag = write_bag(tmp_path / "d435.bag", True, msgs)
    res = import_recording(bag, tmp_path / "video", progress=False)
    assert res.streams.layout == "realsense" and res.streams.color == f"{c}/image/data" and res.frames == 2
    assert "tf/0 extrinsics" in res.alignment
    np.testing.assert_allclose(res.T_color_from_depth, T_COLOR_FROM_DEPTH, atol=1e-6)
    seen = open_video(tmp_path / "video").frame("000002").depth
    truth = scene_depth(COLOR, np.eye(4))
    assert (seen > 0).mean() > 0.97 and np.median(np.abs(seen - truth)[seen > 0]) < 0.003


def test_errors_name_the_recording_the_topic_or_the_option(tmp_path, capsys):
    with pytest.raises(MissingFileError):
        import_recording(tmp_path / "none.bag", tmp_path / "v", progress=False)
    (tmp_path / "text.bag").write_text("not a bag\n")
    with pytest.raises(BadInputError, match="text.bag: not a readable ROS 1 / ROS 2 bag or MCAP file"):
        import_recording(tmp_path / "text.bag", tmp_path / "v", progress=False)
    bag = ros2_bag(tmp_path / "rec", second_depth=True)
    with pytest.raises(BadInputError, match="several depth image topics: /camera/depth/image_rect_raw, /camera/other/depth; "
                                            "name one with --depth-topic"):
        import_recording(bag, tmp_path / "v", progress=False)
    with pytest.raises(BadInputError, match="--color-topic: '/nope' is not an image topic"):
        import_recording(bag, tmp_path / "v", RecordingConfig(color_topic="/nope"), progress=False)
    with pytest.raises(BadInputError, match="no colour frame .* within 0 ms"):
        import_recording(bag, tmp_path / "v", RecordingConfig(depth_topic="/camera/depth/image_rect_raw", tolerance_s=0.0),
                         progress=False)
    # the command: one line and exit 2 for bad input, the summary on success
    argv = ["import-recording", str(bag), str(tmp_path / "cli")]
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2 and "name one with --depth-topic" in capsys.readouterr().err
    main([*argv, "--depth-topic", "/camera/depth/image_rect_raw", "--tolerance-ms", "30", "--quiet"])
    out = capsys.readouterr().out
    assert "imported 5 frames (5 written now)" in out and "1 colour frame without a depth frame within 30 ms" in out
    assert "reprojected into the colour camera" in out and str(tmp_path / "cli") in out
