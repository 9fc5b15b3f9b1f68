"""Camera tracking against fixed object SDFs on a ray-cast synthetic orbit."""

from __future__ import annotations

import numpy as np
import pytest

from annotate.tracking import SceneModel, TrackingConfig, predict_pose, track_frame, track_sequence
from ycbvideo.errors import BadInputError
from ycbvideo.eval.metrics import add_distance
from ycbvideo.geometry import DepthSampler, axis_angle_to_matrix, depth_to_points, inverse, make_pose, rotation_angle

from tests.helpers.annotate_scenes import K_SMALL, SIZE_SMALL, orbit, proxy_scene, render_depth


@pytest.fixture(scope="module")
def sequence():
    """30 frames of a smooth orbit, 1 mm depth noise; the world is the first camera frame."""
    sc = proxy_scene()
    cams = orbit(30, sweep=0.8)
    rng = np.random.default_rng(0)
    depths = [render_depth(sc, c, noise=0.001, rng=rng) for c in cams]
    T_c0_from_w = inverse(cams[0])
    n = T_c0_from_w[:3, :3] @ np.array([0.0, 0.0, 1.0])  # the table z = 0 in the first camera frame
    plane = np.append(n, -n @ T_c0_from_w[:3, 3])
    scene = SceneModel(sc.grids, [T_c0_from_w @ T for T in sc.T_world_from_obj], plane)
    truth = np.stack([T_c0_from_w @ c for c in cams])
    return sc, scene, depths, truth


def pose_errors(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Translation (m) and rotation (deg) differences of two pose stacks."""
    t = np.linalg.norm(A[:, :3, 3] - B[:, :3, 3], axis=1)
    r = np.degrees([rotation_angle(a[:3, :3].T @ b[:3, :3]) for a, b in zip(A, B)])
    return t, r


@pytest.mark.parametrize("plane_weight", [0.3, 0.0])
def test_tracking_follows_the_orbit(sequence, plane_weight):
    sc, scene, depths, truth = sequence
    res = track_sequence(depths, K_SMALL, scene, TrackingConfig(pixel_stride=2, plane_weight=plane_weight))
    t, r = pose_errors(res.T_world_from_cam, truth)
    assert np.linalg.norm(truth[-1, :3, 3]) > 0.3  # the camera really travels
    assert t.max() < 0.001 and r.max() < 0.1, (t.max(), r.max())
    assert not res.lost.any() and res.inliers.min() > 300
    assert np.all(res.rms < 0.0015)  # about the 1 mm noise
    pts = sc.sample_points()
    for j in range(len(sc.meshes)):  # per-frame object poses in the camera
        T_est = np.stack([inverse(T) @ scene.T_world_from_obj[j] for T in res.T_world_from_cam])
        T_gt = np.stack([inverse(T) @ scene.T_world_from_obj[j] for T in truth])
        assert add_distance(T_est, T_gt, pts[j]).max() < 0.0015


def test_constant_velocity_prediction():
    step = make_pose(axis_angle_to_matrix([0.01, -0.02, 0.015]), [0.004, 0.001, -0.002])
    poses = [np.eye(4)]
    for _ in range(3):
        poses.append(poses[-1] @ step)
    np.testing.assert_allclose(predict_pose(poses[:3]), poses[3], atol=1e-12)
    np.testing.assert_allclose(predict_pose(poses[:3], constant_velocity=False), poses[2])
    np.testing.assert_allclose(predict_pose(poses[:1]), poses[0])


def test_tracking_recovers_from_a_poor_prediction(sequence):
    """A single frame started 1 cm and 2 degrees off converges back."""
    _, scene, depths, truth = sequence
    pts = DepthSampler.of(K_SMALL, SIZE_SMALL[1], SIZE_SMALL[0], 1).points(depths[12])
    np.testing.assert_allclose(np.sort(pts[:, 2]), np.sort(depth_to_points(K_SMALL, depths[12])[0][:, 2]))
    start = truth[12] @ make_pose(axis_angle_to_matrix([0.0, np.deg2rad(2), 0.0]), [0.01, 0.0, 0.0])
    fit = track_frame(pts, scene, start, TrackingConfig(rounds=5, iterations=4))
    t, r = pose_errors(fit.T_world_from_cam[None], truth[12][None])
    assert t[0] < 0.001 and r[0] < 0.1 and not fit.lost


def test_lost_frame_keeps_prediction(sequence):
    _, scene, depths, truth = sequence
    blank = np.zeros(SIZE_SMALL, dtype=np.float32)
    res = track_sequence([depths[0], depths[1], blank], K_SMALL, scene, TrackingConfig(pixel_stride=2))
    assert list(res.lost) == [False, False, True]
    np.testing.assert_allclose(res.T_world_from_cam[2], predict_pose(list(res.T_world_from_cam[:2])), atol=1e-12)


def test_bad_input(sequence):
    _, scene, _, _ = sequence
    with pytest.raises(BadInputError, match="grids"):
        SceneModel(scene.grids, scene.T_world_from_obj[:1])
    with pytest.raises(BadInputError, match="depth frame 0"):
        track_sequence([np.zeros(5)], K_SMALL, scene)
    with pytest.raises(BadInputError, match="no frames"):
        track_sequence([], K_SMALL, scene)
