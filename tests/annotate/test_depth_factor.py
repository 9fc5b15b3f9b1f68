"""The depth factor when annotate opens a video (--depth-scale words, its precedence over the camera files)
and the depth-unit check; the camera files themselves: tests/ycbvideo/formats/test_camera_files.py."""

from __future__ import annotations

import json

import numpy as np
import pytest

from annotate.units import DepthReading, check_depth_units, depth_ratio
from annotate.video import open_video, parse_depth_scale
from ycbvideo.errors import BadInputError
from ycbvideo.formats.native import write_color, write_depth
from ycbvideo.geometry import make_pose

K = np.array([[618.0, 0.0, 320.5], [0.0, 619.0, 240.25], [0.0, 0.0, 1.0]])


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
