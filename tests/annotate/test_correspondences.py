"""Rigid fits to correspondences and the init.json format."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from annotate.correspondences import (
    Correspondences, InitObject, InitPoses, check_not_degenerate, init_from_dict, points_at_pixels,
    read_init_json, resolve_poses, rigid_fit, write_init_json,
)
from ycbvideo.errors import BadInputError, MissingFileError, UnknownObjectError
from ycbvideo.eval.metrics import add_distance
from ycbvideo.formats.native import read_frame
from ycbvideo.geometry import make_pose, matrix_to_quat, project, transform_points

K = np.array([[500.0, 0, 80], [0, 500.0, 60], [0, 0, 1]])


def random_pose(rng) -> np.ndarray:
    return make_pose(Rotation.random(random_state=rng.integers(1 << 31)).as_matrix(), rng.uniform(-0.3, 0.3, 3))


def test_rigid_fit_recovers_exact_pose():
    rng = np.random.default_rng(0)
    for n in (3, 4, 10):
        T = random_pose(rng)
        src = rng.uniform(-0.05, 0.05, size=(n, 3))
        T_fit, rms = rigid_fit(src, transform_points(T, src))
        np.testing.assert_allclose(T_fit, T, atol=1e-10)
        assert rms < 1e-10


def test_rigid_fit_noisy_matches_scipy_align_vectors():
    rng = np.random.default_rng(1)
    T = random_pose(rng)
    src = rng.uniform(-0.05, 0.05, size=(50, 3))
    dst = transform_points(T, src) + rng.normal(scale=0.001, size=(50, 3))
    w = rng.uniform(0.5, 2.0, size=50)
    T_fit, rms = rigid_fit(src, dst, weights=w)
    # independent reference: scipy's weighted Wahba solution on the weighted-centred points
    mu_s, mu_d = np.average(src, axis=0, weights=w), np.average(dst, axis=0, weights=w)
    R_ref, _ = Rotation.align_vectors(dst - mu_d, src - mu_s, weights=w)
    np.testing.assert_allclose(T_fit[:3, :3], R_ref.as_matrix(), atol=1e-9)
    np.testing.assert_allclose(T_fit[:3, 3], mu_d - R_ref.as_matrix() @ mu_s, atol=1e-9)
    assert 0.0012 < rms < 0.0022  # about sqrt(3) x 1 mm noise, less the fitted part


def test_rigid_fit_never_reflects():
    rng = np.random.default_rng(2)
    src = np.c_[rng.uniform(-0.05, 0.05, (6, 2)), np.zeros(6)]  # planar
    dst = src * [1, 1, -1] + rng.normal(scale=1e-4, size=(6, 3))
    dst[:, 2] += 0.5
    T, _ = rigid_fit(src, dst)
    assert np.linalg.det(T[:3, :3]) == pytest.approx(1.0)


def test_degenerate_configurations_are_rejected():
    line = np.outer(np.linspace(0, 0.1, 5), [1, 2, 3]) / np.sqrt(14)
    with pytest.raises(BadInputError, match="collinear"):
        rigid_fit(line, line + 0.1)
    with pytest.raises(BadInputError, match="at least 3"):
        check_not_degenerate(np.zeros((2, 3)), "pts")
    with pytest.raises(BadInputError, match="points_dst"):
        rigid_fit(np.eye(3) * 0.1, np.zeros((4, 3)))
    nearly = line + np.array([[0, 0, 0], [0, 0, 1e-4], [0, 0, 0], [0, 0, -1e-4], [0, 0, 0]])
    with pytest.raises(BadInputError, match="collinear"):
        check_not_degenerate(nearly, "pts")
    check_not_degenerate(line + np.array([[0, 0, 0], [0, 0.01, 0], [0, 0, 0], [0, 0, 0.01], [0, 0, 0]]), "pts")


def test_points_at_pixels_on_a_plane():
    depth = np.full((120, 160), 0.8, dtype=np.float32)
    depth[10:13, 10:13] = 0  # a hole; the neighbourhood median still finds depth
    uv = np.array([[11.0, 11.0], [100.0, 50.0]])
    pts = points_at_pixels(depth, K, uv)
    np.testing.assert_allclose(pts[:, 2], 0.8, rtol=1e-6)
    np.testing.assert_allclose(project(K, pts), uv, atol=1e-9)
    depth[:20, :20] = 0
    with pytest.raises(BadInputError, match=r"frame_pixels_uv\[0\].*no depth"):
        points_at_pixels(depth, K, uv)
    with pytest.raises(BadInputError, match="outside"):
        points_at_pixels(depth, K, [[200.0, 5.0]])


def test_pose_from_picked_pixels_on_real_frame(real_frame_prefix, real_models):
    """Six visible model points projected with the annotated pose, lifted with the real depth, give the
    pose back to a few millimetres."""
    frame = read_frame(real_frame_prefix, vertmap=False)
    rng = np.random.default_rng(3)
    for obj in frame.objects:
        pts = real_models[obj.name].points
        cam = transform_points(obj.T_cam_from_obj, pts)
        uv = project(frame.K, cam)
        ui, vi = np.rint(uv).astype(int).T
        z = frame.depth[vi, ui]
        visible = np.flatnonzero((z > 0) & (np.abs(z - cam[:, 2]) < 0.002))
        chosen = rng.choice(visible, size=6, replace=False)
        init = InitPoses([InitObject(obj.name, None, Correspondences(pts[chosen], frame_pixels=uv[chosen]))])
        T = resolve_poses(init, frame.depth, frame.K)[obj.name]
        assert add_distance(T, obj.T_cam_from_obj, pts)[0] < 0.006, obj.name


def test_init_json_round_trip(tmp_path):
    rng = np.random.default_rng(4)
    T1, T2 = random_pose(rng), random_pose(rng)
    src = rng.uniform(-0.05, 0.05, (4, 3))
    init = InitPoses([
        InitObject("025_mug", T1, Correspondences(src, frame_pixels=rng.uniform(0, 100, (4, 2)))),
        InitObject("061_foam_brick", None, Correspondences(src, frame_points=transform_points(T2, src))),
    ], frame="000001")
    path = write_init_json(tmp_path / "init.json", init)
    back = read_init_json(path)
    assert back.names == ["025_mug", "061_foam_brick"] and back.frame == "000001"
    np.testing.assert_allclose(back.objects[0].T_cam_from_obj, T1, atol=1e-12)
    np.testing.assert_array_equal(back.objects[0].correspondences.frame_pixels, init.objects[0].correspondences.frame_pixels)
    assert back.objects[1].T_cam_from_obj is None
    poses = resolve_poses(back)
    np.testing.assert_allclose(poses["061_foam_brick"], T2, atol=1e-10)
    with pytest.raises(BadInputError, match="depth"):
        resolve_poses(InitPoses([InitObject("025_mug", None, init.objects[0].correspondences)]))


def test_init_json_quaternion_and_3x4_forms():
    rng = np.random.default_rng(5)
    T = random_pose(rng)
    q = matrix_to_quat(T[:3, :3])
    base = {"format": "ycbv-init", "version": 1}
    a = init_from_dict({**base, "objects": [{"name": "025_mug", "quaternion_wxyz": list(-q), "translation_m": list(T[:3, 3])}]})
    b = init_from_dict({**base, "objects": [{"name": "025_mug", "T_cam_from_obj": np.round(T[:3], 6).tolist()}]})
    np.testing.assert_allclose(a.objects[0].T_cam_from_obj, T, atol=1e-12)
    np.testing.assert_allclose(b.objects[0].T_cam_from_obj, T, atol=2e-6)
    R = b.objects[0].T_cam_from_obj[:3, :3]
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)  # re-orthonormalised


@pytest.mark.parametrize("objects, where, error", [
    ([{"name": "999_thing", "T_cam_from_obj": np.eye(4).tolist()}], r"objects\[0\].name", UnknownObjectError),
    ([{"name": "025_mug"}], r"objects\[0\].*neither a pose", BadInputError),
    ([{"name": "025_mug", "T_cam_from_obj": np.eye(4).tolist()}] * 2, r"objects\[1\].name.*twice", BadInputError),
    ([{"name": "025_mug", "T_cam_from_obj": (2 * np.eye(4)).tolist()}], r"objects\[0\].T_cam_from_obj", BadInputError),
    ([{"name": "025_mug", "T_cam_from_obj": [[1, 0, 0], [0, 1, 0]]}], r"objects\[0\].T_cam_from_obj.*shape", BadInputError),
    ([{"name": "025_mug", "quaternion_wxyz": [1, 0, 0, 0]}], "translation_m", BadInputError),
    ([{"name": "025_mug", "quaternion_wxyz": [0, 0, 0, 0], "translation_m": [0, 0, 1]}], "zero quaternion", BadInputError),
    ([{"name": "025_mug", "correspondences": {"model_points_m": [[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0]],
                                              "frame_pixels_uv": [[1, 2], [3, 4]]}}], "frame_pixels_uv.*2 points", BadInputError),
    ([{"name": "025_mug", "correspondences": {"model_points_m": [[0, 0, 0], [0.1, 0, 0], [0.2, 0, 0]],
                                              "frame_pixels_uv": [[1, 2], [3, 4], [5, 6]]}}], "model_points_m.*collinear", BadInputError),
    ([{"name": "025_mug", "T_cam_from_obj": [["a"] * 4] * 4}], "list of numbers", BadInputError),
])
def test_init_json_errors_name_the_field(objects, where, error):
    from ycbvideo.models.objects import ObjectSet

    with pytest.raises(error, match=where):
        init_from_dict({"format": "ycbv-init", "version": 1, "objects": objects}, objects=ObjectSet.ycbv())


def test_init_json_instances_of_any_object_set(tmp_path):
    from ycbvideo.models.objects import ObjectSet

    objects = ObjectSet.from_names(["my_cup", "my_box"])
    T = np.eye(4)
    base = {"format": "ycbv-init", "version": 1, "frame": "000007"}
    init = init_from_dict({**base, "objects": [{"name": "my_cup", "T_cam_from_obj": T.tolist()},
                                               {"name": "my_cup#1", "T_cam_from_obj": T.tolist()},
                                               {"name": "my_cup", "instance": 2, "T_cam_from_obj": T.tolist()},
                                               {"name": "my_box", "T_cam_from_obj": T.tolist()}]}, objects=objects)
    assert init.keys == ["my_cup", "my_cup#1", "my_cup#2", "my_box"]
    assert init.names == ["my_cup", "my_cup", "my_cup", "my_box"] and init.frame == "000007"
    assert list(resolve_poses(init)) == init.keys
    write_init_json(tmp_path / "i.json", init)
    back = read_init_json(tmp_path / "i.json", objects)
    assert back.keys == init.keys and [o.instance for o in back.objects] == [0, 1, 2, 0]
    for bad, where in (([{"name": "my_cup", "T_cam_from_obj": T.tolist()}, {"name": "my_cup#0", "T_cam_from_obj": T.tolist()}],
                        r"objects\[1\].name.*my_cup appears twice"),
                       ([{"name": "my_cup#1", "instance": 2, "T_cam_from_obj": T.tolist()}], r"objects\[0\].instance"),
                       ([{"name": "my_cup", "instance": -1, "T_cam_from_obj": T.tolist()}], r"objects\[0\].instance"),
                       ([{"name": "my_cup#x", "T_cam_from_obj": T.tolist()}], r"objects\[0\].name")):
        with pytest.raises(BadInputError, match=where):
            init_from_dict({**base, "objects": bad}, objects=objects)
    with pytest.raises(UnknownObjectError, match=r"objects\[0\].name.*'025_mug' is not an object.*my_cup"):
        init_from_dict({**base, "objects": [{"name": "025_mug", "T_cam_from_obj": T.tolist()}]}, objects=objects)


def test_init_json_file_errors(tmp_path):
    with pytest.raises(MissingFileError):
        read_init_json(tmp_path / "none.json")
    p = tmp_path / "init.json"
    p.write_text("{not json")
    with pytest.raises(BadInputError, match="init.json.*not valid JSON"):
        read_init_json(p)
    p.write_text(json.dumps({"format": "other", "version": 1, "objects": []}))
    with pytest.raises(BadInputError, match="format"):
        read_init_json(p)
    p.write_text(json.dumps({"format": "ycbv-init", "version": 2, "objects": []}))
    with pytest.raises(BadInputError, match="version"):
        read_init_json(p)
