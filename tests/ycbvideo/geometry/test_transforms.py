"""Pins the geometry conventions: 4x4 T_a_from_b, quaternions (w, x, y, z), OpenCV pinhole projection."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ycbvideo import geometry as g
from ycbvideo.geometry.camera import YCBV_CAMERA_CMU, YCBV_CAMERA_UW, Camera, load_camera, ycbv_camera_for_video


def random_pose(rng):
    return g.make_pose(Rotation.random(random_state=rng.integers(1 << 31)).as_matrix(), rng.normal(size=3))


def test_quaternion_order_is_w_first():
    # 90 degrees about z: (cos 45, 0, 0, sin 45) in (w, x, y, z)
    q = np.array([np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)])
    R = g.quat_to_matrix(q)
    np.testing.assert_allclose(R @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(g.quat_to_matrix([1, 0, 0, 0]), np.eye(3))


def test_quaternion_round_trip_modulo_sign():
    rng = np.random.default_rng(0)
    for _ in range(200):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        q2 = g.matrix_to_quat(g.quat_to_matrix(q))
        assert g.quats_equal(q, q2, atol=1e-12)
        assert q2[0] >= 0
        assert g.quats_equal(-q, q2, atol=1e-12)
        assert g.quat_angle_between(q, -q) == pytest.approx(0.0, abs=1e-7)


def test_bad_quaternions_and_matrices_are_bad_input_naming_the_field():
    from ycbvideo.errors import BadInputError

    cases = [
        (lambda: g.quat_to_matrix([0.0, 0.0, 0.0, 0.0], "obj 3.quaternion_wxyz"), "obj 3.quaternion_wxyz: zero quaternion"),
        (lambda: g.quat_to_matrix([[1.0, 0.0, 0.0, 0.0], [0.0] * 4]), "quaternion (w, x, y, z): zero quaternion"),
        (lambda: g.quat_to_matrix([1.0, 0.0, 0.0], "q"), "q: a quaternion (w, x, y, z) has 4 components, got shape (3,)"),
        (lambda: g.quat_to_matrix(1.0, "q"), "q: a quaternion (w, x, y, z) has 4 components, got shape scalar"),
        (lambda: g.quat_to_matrix([1.0, np.nan, 0.0, 0.0], "q"), "q: contains NaN"),
        (lambda: g.quat_to_matrix(["a", "b", "c", "d"], "q"), "q: unexpected dtype"),
        (lambda: g.matrix_to_quat(np.eye(4), "poses[0]"), "poses[0]: a rotation matrix is 3x3 (or ...x3x3), got shape (4, 4)"),
        (lambda: g.matrix_to_quat(np.diag([1.0, 1.0, -1.0]), "poses[1]"), "poses[1]: not a rotation: determinant -1"),
        (lambda: g.matrix_to_quat(np.zeros((2, 3, 3))), "rotation matrix: not a rotation: determinant 0"),
        (lambda: g.matrix_to_quat(np.full((3, 3), np.inf), "R"), "R: contains NaN or infinite"),
    ]
    for call, message in cases:
        with pytest.raises(BadInputError) as e:
            call()
        assert str(e.value).startswith(message), (message, str(e.value))
    # a slightly non-orthonormal rotation (rounded file values) is still accepted, vectorised too
    R = np.round(g.quat_to_matrix([0.9, 0.1, -0.3, 0.2]), 4)
    assert g.quats_equal(g.matrix_to_quat(np.stack([R, R]))[1], g.matrix_to_quat(g.quat_to_matrix([0.9, 0.1, -0.3, 0.2])), atol=1e-3)


def test_canonical_quat_vectorised_and_sign():
    q = np.array([[-0.5, 0.5, 0.5, 0.5], [0.0, -1.0, 0.0, 0.0], [0.5, -0.5, 0.5, -0.5]])
    c = g.canonical_quat(q)
    np.testing.assert_allclose(c, [[0.5, -0.5, -0.5, -0.5], [0.0, 1.0, 0.0, 0.0], [0.5, -0.5, 0.5, -0.5]])


def test_inverse_and_compose_frames():
    rng = np.random.default_rng(1)
    T_a_b, T_b_c = random_pose(rng), random_pose(rng)
    p_c = rng.normal(size=(5, 3))
    p_a = g.transform_points(g.compose(T_a_b, T_b_c), p_c)
    np.testing.assert_allclose(p_a, g.transform_points(T_a_b, g.transform_points(T_b_c, p_c)), atol=1e-12)
    np.testing.assert_allclose(g.compose(T_a_b, g.inverse(T_a_b)), np.eye(4), atol=1e-12)
    stack = np.stack([T_a_b, T_b_c])
    np.testing.assert_allclose(g.inverse(stack)[1], np.linalg.inv(T_b_c), atol=1e-12)


def test_projection_opencv_convention():
    K = YCBV_CAMERA_UW.K
    # the optical axis lands on the principal point; +x right -> larger u, +y down -> larger v
    uv = g.project(K, np.array([[0.0, 0.0, 1.0], [0.1, 0.0, 1.0], [0.0, 0.1, 2.0]]))
    np.testing.assert_allclose(uv[0], [K[0, 2], K[1, 2]])
    np.testing.assert_allclose(uv[1], [K[0, 2] + 0.1 * K[0, 0], K[1, 2]])
    np.testing.assert_allclose(uv[2], [K[0, 2], K[1, 2] + 0.05 * K[1, 1]])


def test_backproject_inverts_project():
    rng = np.random.default_rng(2)
    K = YCBV_CAMERA_CMU.K
    p = rng.uniform([-0.3, -0.3, 0.4], [0.3, 0.3, 1.5], size=(100, 3))
    np.testing.assert_allclose(g.backproject(K, g.project(K, p), p[:, 2]), p, atol=1e-12)


def test_depth_image_point_cloud_round_trip():
    K = Camera(500.0, 500.0, 31.5, 23.5, 64, 48).K
    depth = np.zeros((48, 64), np.float32)
    depth[10:30, 5:50] = np.linspace(0.5, 1.2, 45, dtype=np.float32)[None, :]
    pts, pix = g.depth_to_points(K, depth)
    assert pts.shape == (20 * 45, 3)
    # pixel (row 10, col 5) back-projects on the ray through its centre
    i = np.flatnonzero((pix[:, 0] == 10) & (pix[:, 1] == 5))[0]
    np.testing.assert_allclose(pts[i], [(5 - 31.5) / 500 * 0.5, (10 - 23.5) / 500 * 0.5, 0.5], atol=1e-7)
    np.testing.assert_allclose(g.points_to_depth(K, pts, 48, 64), depth, atol=1e-7)


def test_ycbv_cameras():
    assert ycbv_camera_for_video(59) is YCBV_CAMERA_UW
    assert ycbv_camera_for_video(60) is YCBV_CAMERA_CMU
    assert (YCBV_CAMERA_UW.fx, YCBV_CAMERA_UW.cy) == (1066.778, 241.3109)
    assert (YCBV_CAMERA_CMU.fy, YCBV_CAMERA_CMU.cx) == (1078.189, 323.7872)


def test_camera_files_agree_with_constants(sample_root):
    assert load_camera(sample_root / "cameras" / "asus-uw.json").K.tolist() == YCBV_CAMERA_UW.K.tolist()
    assert load_camera(sample_root / "cameras" / "asus-cmu.json").K.tolist() == YCBV_CAMERA_CMU.K.tolist()


def test_perturb_pose_bounds():
    rng = np.random.default_rng(3)
    T = random_pose(rng)
    for _ in range(50):
        P = g.perturb_pose(T, rng, 0.02, np.deg2rad(10))
        assert np.linalg.norm(P[:3, 3] - T[:3, 3]) <= 0.02 + 1e-12
        assert g.rotation_angle(T[:3, :3].T @ P[:3, :3]) <= np.deg2rad(10) + 1e-9
        assert g.is_rotation(P[:3, :3])


def test_pixel_rays_of_any_shape_project_back_with_skew():
    """One back-projection for every package: grid-shaped rays (tracking, the noise model) and point lists
    (ICP) of a skewed camera project back onto their pixels."""
    from ycbvideo.geometry import backproject, pixel_rays, project

    K = np.array([[600.0, 3.0, 320.5], [0.0, 610.0, 240.25], [0.0, 0.0, 1.0]])
    v, u = np.mgrid[0:4, 0:5].astype(float) * 37.0
    grid = np.stack([u, v], axis=-1)
    rays = pixel_rays(K, grid)
    assert rays.shape == (4, 5, 3) and np.all(rays[..., 2] == 1.0)
    pts = rays.reshape(-1, 3) * 0.8
    np.testing.assert_allclose(project(K, pts), grid.reshape(-1, 2), atol=1e-9)
    np.testing.assert_allclose(backproject(K, grid.reshape(-1, 2), np.full(20, 0.8)), pts, atol=1e-12)


def test_hold_spin_keeps_the_surface_and_takes_the_reference_spin():
    """A can's unobservable spin about its axis is set to the reference's; the surface does not move."""
    from scipy.spatial import cKDTree

    from ycbvideo.geometry import axis_angle_to_matrix, make_pose
    from ycbvideo.geometry.symmetry import hold_spin

    t = np.linspace(0, 2 * np.pi, 720, endpoint=False)
    h = np.linspace(-0.05, 0.07, 13)
    can = np.stack([np.repeat(0.03 * np.cos(t)[None], 13, 0).ravel() + 0.01, np.repeat(0.03 * np.sin(t)[None], 13, 0).ravel(),
                    np.repeat(h[:, None], 720, 1).ravel()], axis=1)  # axis z through (0.01, 0, *)
    offset = np.array([0.01, 0.0, 0.0])
    T_ref = make_pose(axis_angle_to_matrix(np.array([0.3, -0.2, 0.5])), [0.1, 0.0, 0.8])
    spin = make_pose(axis_angle_to_matrix(np.array([0.0, 0.0, 0.7])), offset - axis_angle_to_matrix(np.array([0.0, 0.0, 0.7])) @ offset)
    swing = make_pose(axis_angle_to_matrix(np.array([0.02, 0.01, 0.0])), [0.001, 0.0, 0.0])
    T = T_ref @ swing @ spin  # the fit moved the pose a little and spun it 40 degrees
    held = hold_spin(T, T_ref, np.array([0.0, 0.0, 1.0]), offset)
    moved = can @ held[:3, :3].T + held[:3, 3]
    fitted = can @ T[:3, :3].T + T[:3, 3]
    assert cKDTree(fitted).query(moved)[0].max() < 3e-4  # the same surface (to the sampling)
    R = T_ref[:3, :3].T @ held[:3, :3]
    assert abs(np.arctan2(R[1, 0] - R[0, 1], R[0, 0] + R[1, 1])) < 0.02  # no spin left about z
    assert np.linalg.norm((held[:3, :3] @ offset + held[:3, 3]) - (T[:3, :3] @ offset + T[:3, 3])) < 1e-12
