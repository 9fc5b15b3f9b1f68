"""Camera files of every kind users have (ycbv/BOP JSON, JSON with K, ROS camera_info, OpenCV calibration),
the depth factor each states, its precedence when annotate opens a video, and the depth-unit check."""

from __future__ import annotations

import json

import numpy as np
import pytest

from annotate.units import DepthReading, check_depth_units, depth_ratio
from annotate.video import open_video, parse_depth_scale
from ycbvideo.errors import BadInputError, MissingFileError
from ycbvideo.formats.native import write_color, write_depth
from ycbvideo.geometry import make_pose
from ycbvideo.geometry.camera import load_camera

K = np.array([[618.0, 0.0, 320.5], [0.0, 619.0, 240.25], [0.0, 0.0, 1.0]])
DIST = [0.1, -0.2, 0.001, 0.002, 0.05]


def _check(cam, factor=None, dist=(), size=(640, 480)):
    np.testing.assert_array_equal(cam.K, K)
    assert (cam.width, cam.height) == size
    assert cam.factor_depth == factor
    assert cam.distortion == tuple(dist)


def test_json_forms(tmp_path):
    p = tmp_path / "cam.json"
    p.write_text(json.dumps({"fx": 618.0, "fy": 619.0, "cx": 320.5, "cy": 240.25, "width": 640, "height": 480,
                             "factor_depth": 1000}))
    _check(load_camera(p), 1000.0)
    # BOP camera.json: depth_scale is millimetres per unit
    p.write_text(json.dumps({"cx": 320.5, "cy": 240.25, "depth_scale": 0.1, "fx": 618.0, "fy": 619.0,
                             "height": 480, "width": 640}))
    _check(load_camera(p), 10000.0)
    p.write_text(json.dumps({"K": K.tolist(), "width": 640, "height": 480, "depth_scale": 1.0,
                             "distortion_coefficients": DIST}))
    _check(load_camera(p), 1000.0, DIST)
    p.write_text(json.dumps({"cam_K": K.ravel().tolist(), "width": 640, "height": 480}))
    _check(load_camera(p))
    back = tmp_path / "back.json"
    back.write_text(json.dumps(load_camera(tmp_path / "cam.json").to_json()))
    assert load_camera(back) == load_camera(tmp_path / "cam.json")


def test_ros_camera_info_yaml(tmp_path):
    p = tmp_path / "camera_info.yaml"
    p.write_text("image_width: 640\nimage_height: 480\ncamera_name: rgb\ncamera_matrix:\n  rows: 3\n  cols: 3\n"
                 f"  data: {K.ravel().tolist()}\ndistortion_model: plumb_bob\ndistortion_coefficients:\n  rows: 1\n"
                 f"  cols: 5\n  data: {DIST}\n")
    cam = load_camera(p)
    _check(cam, None, DIST)
    assert cam.name == "rgb" and cam.has_distortion
    p2 = tmp_path / "ros2.yml"
    p2.write_text(f"height: 480\nwidth: 640\ndistortion_model: plumb_bob\nd: {DIST}\nk: {K.ravel().tolist()}\n")
    _check(load_camera(p2), None, DIST)


@pytest.mark.parametrize("suffix", [".yaml", ".xml"])
def test_opencv_calibration_file(tmp_path, suffix):
    import cv2

    p = tmp_path / f"calib{suffix}"
    fs = cv2.FileStorage(str(p), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", 640)
    fs.write("image_height", 480)
    fs.write("camera_matrix", K)
    fs.write("distortion_coefficients", np.array(DIST).reshape(1, 5))
    fs.release()
    _check(load_camera(p), None, DIST)


def test_camera_file_errors_name_the_file_and_field(tmp_path):
    with pytest.raises(MissingFileError, match="none.json"):
        load_camera(tmp_path / "none.json")
    p = tmp_path / "c.json"
    for data, match in (({"fx": 1, "fy": 1}, "no cx, cy"), ({"K": [[1, 0], [0, 1]]}, "c.json: K.*3x3"),
                        ({"K": K.tolist(), "factor_depth": -3}, "factor_depth.*positive"),
                        ({"K": K.tolist(), "factor_depth": 1000, "depth_scale": 0.1}, "disagree"),
                        ({"K": [[600, 5, 320], [0, 600, 240], [0, 0, 1]]}, "zero-skew")):
        p.write_text(json.dumps(data))
        with pytest.raises(BadInputError, match=match):
            load_camera(p)
    p = tmp_path / "bad.yaml"
    p.write_text("camera_matrix: [1, 2\n")
    with pytest.raises(BadInputError, match="bad.yaml"):
        load_camera(p)


def test_depth_scale_words():
    assert parse_depth_scale("mm") == 1000 and parse_depth_scale("0.1mm") == 10000 and parse_depth_scale("4000") == 4000
    for bad in ("-1", "feet", "0"):
        with pytest.raises(BadInputError, match="--depth-scale"):
            parse_depth_scale(bad)


def _video(folder, factor, camera_json=None):
    folder.mkdir(parents=True)
    write_color(folder / "000001-color.png", np.zeros((480, 640, 3), np.uint8))
    write_depth(folder / "000001-depth.png", np.full((480, 640), 0.8, np.float32), factor)
    if camera_json is not None:
        (folder / "camera.json").write_text(json.dumps(camera_json))
    return folder


def test_factor_precedence_when_opening_a_video(tmp_path):
    cam = {"fx": 618.0, "fy": 619.0, "cx": 320.5, "cy": 240.25, "width": 640, "height": 480}
    v = _video(tmp_path / "v", 1000, cam)  # folder camera.json without a factor: the default 10000 reads 10x near
    assert open_video(v).factor_depth == 10000 and "default" in open_video(v).factor_source
    np.testing.assert_allclose(open_video(v).depth("000001").mean(), 0.08, atol=1e-6)
    ext = tmp_path / "cam_mm.json"
    ext.write_text(json.dumps({**cam, "factor_depth": 1000}))
    opened = open_video(v, camera=ext)  # the --camera file's factor is honoured
    assert opened.factor_depth == 1000 and "cam_mm.json" in opened.factor_source
    assert opened.camera.factor_depth == 1000 and opened.camera.name == "cam_mm"  # one record: intrinsics and factor
    np.testing.assert_allclose(opened.depth("000001").mean(), 0.8, atol=1e-6)
    assert open_video(v, camera=ext, factor_depth=10000).factor_depth == 10000  # --depth-scale wins
    v2 = _video(tmp_path / "v2", 1000, {**cam, "depth_scale": 1.0})  # BOP-style folder camera.json
    assert open_video(v2).factor_depth == 1000
    ros = tmp_path / "ros.yaml"
    ros.write_text(f"image_width: 640\nimage_height: 480\ncamera_matrix:\n  data: {K.ravel().tolist()}\n")
    assert open_video(v2, camera=ros).factor_depth == 1000  # no factor in the ROS file: the folder's
    (v2 / "camera.json").write_text("{")  # not read where the --camera file and --depth-scale say everything
    assert open_video(v2, camera=ros, factor_depth=4000).camera.factor_depth == 4000


def test_depth_units_check_names_the_factor():
    cube = np.stack(np.meshgrid(*[np.linspace(-0.03, 0.03, 7)] * 3), -1).reshape(-1, 3)
    poses = {"a": make_pose(np.eye(3), [0.0, 0.0, 0.7]), "b#1": make_pose(np.eye(3), [0.1, 0.05, 0.75])}
    points = {"a": cube, "b#1": cube}
    depth = np.full((480, 640), 0.72, np.float32)
    assert abs(depth_ratio(depth, K, poses["a"], cube) - 0.72 / 0.7) < 1e-6
    assert check_depth_units(DepthReading(depth, 10000, "x", "d.png"), K, poses, points)["ratio"] == pytest.approx(0.72 / 0.7, rel=0.05)
    with pytest.raises(BadInputError, match=r"d.png.*is 0\.\d+x.*factor_depth 10000.*from cam.json.*--depth-scale 1000"):
        check_depth_units(DepthReading(depth / 10, 10000, "cam.json", "d.png"), K, poses, points)  # millimetres read as 0.1 mm
    with pytest.raises(BadInputError, match=r"is 99\dx.*factor_depth 1 units.*millimetres.*--depth-scale 1000"):
        check_depth_units(DepthReading(depth * 1000, 1, "x", "d.png"), K, poses, points)
    # objects out of the image or without depth: nothing to check, no error
    assert check_depth_units(DepthReading(np.zeros_like(depth), 10000, "x", "d.png"), K, poses, points)["ratio"] is None
