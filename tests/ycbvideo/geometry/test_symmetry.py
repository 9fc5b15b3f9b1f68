"""Symmetry helpers: holding a continuous symmetry's spin."""

import numpy as np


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
