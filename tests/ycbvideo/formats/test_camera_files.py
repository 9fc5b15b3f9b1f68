"""Camera files of every kind users have (ycbv/BOP JSON, JSON with K, ROS camera_info, OpenCV calibration,
the YCB-Video rig files) read into one Camera record, with the depth factor and distortion each states, and
errors that name the file and the field."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ycbvideo.errors import BadInputError, MissingFileError
from ycbvideo.formats.camera_files import load_camera
from ycbvideo.geometry.camera import YCBV_CAMERA_CMU, YCBV_CAMERA_UW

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


def test_camera_files_agree_with_constants(sample_root):
    assert load_camera(sample_root / "cameras" / "asus-uw.json").K.tolist() == YCBV_CAMERA_UW.K.tolist()
    assert load_camera(sample_root / "cameras" / "asus-cmu.json").K.tolist() == YCBV_CAMERA_CMU.K.tolist()
