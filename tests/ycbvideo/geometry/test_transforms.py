"""Pins the transform conventions: 4x4 T_a_from_b, quaternions (w, x, y, z)."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ycbvideo import geometry as g
from ycbvideo.errors import BadInputError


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


def test_perturb_pose_bounds():
    rng = np.random.default_rng(3)
    T = random_pose(rng)
    for _ in range(50):
        P = g.perturb_pose(T, rng, 0.02, np.deg2rad(10))
        assert np.linalg.norm(P[:3, 3] - T[:3, 3]) <= 0.02 + 1e-12
        assert g.rotation_angle(T[:3, :3].T @ P[:3, :3]) <= np.deg2rad(10) + 1e-9
        assert g.is_rotation(P[:3, :3])


def test_nearest_rotation_projects_rounded_matrices_and_refuses_the_rest():
    R = Rotation.from_rotvec([0.3, -0.2, 1.1]).as_matrix()
    rounded = np.round(R, 2)  # as a released file rounds it: |R R^T - I| ~ 1e-2
    nearest, correction = g.nearest_rotation(rounded, "scene_gt.json: gt 0")
    assert g.is_rotation(nearest, atol=1e-12)
    assert np.abs(nearest - R).max() < 0.01
    assert correction == pytest.approx(np.abs(nearest - rounded).max())
    same, zero = g.nearest_rotation(R)
    assert np.allclose(same, R, atol=1e-12) and zero < 1e-12
    stack, _ = g.nearest_rotation(np.stack([rounded, R]))
    assert stack.shape == (2, 3, 3)
    with pytest.raises(BadInputError, match="scene_gt.json: gt 0.*more than rounding"):
        g.nearest_rotation(R * 1.2, "scene_gt.json: gt 0")
    with pytest.raises(BadInputError, match="determinant"):
        g.nearest_rotation(R @ np.diag([1.0, 1.0, -1.0]))
