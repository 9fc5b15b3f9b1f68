"""The free-space and support constraints (annotate.free_space) and the surface ADD-S of annotate.truth."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from annotate.free_space import (DepthView, Silhouette, free_space_terms, resting_above, silhouette_of, silhouette_terms,
                                 support_terms, surface_samples, violations)
from annotate.gauss_newton import increment_pose
from annotate.truth import surface_distances, surface_scene
from ycbvideo.eval.metrics import add_distance as add_errors
from ycbvideo.geometry import axis_angle_to_matrix, inverse, make_pose
from ycbvideo.models.sdf import compute_sdf_grid

K = np.array([[500.0, 0.0, 159.5], [0.0, 500.0, 119.5], [0.0, 0.0, 1.0]])
PLANE = np.array([0.0, 0.0, 1.0, 0.0])  # z = 0 in frame x, normal up


@pytest.fixture(scope="module")
def box():
    """A 9 x 6 x 12 cm box, its SDF grid and surface samples 3 mm apart."""
    mesh = trimesh.creation.box(extents=[0.09, 0.06, 0.12])
    grid = compute_sdf_grid(mesh.vertices, mesh.faces, 0.003, margin=0.02)
    return mesh, surface_samples(grid, 0.003)


def test_surface_samples_lie_on_the_box_with_outward_normals(box):
    mesh, S = box
    assert len(S.points) > 500
    half = np.array([0.045, 0.03, 0.06])
    # every sample on the surface: its largest normalised coordinate is 1 (within a voxel)
    assert np.abs(np.max(np.abs(S.points) / half, axis=1) - 1).max() < 0.06
    assert np.all(np.einsum("ij,ij->i", S.normals, S.points) > 0)


def test_support_rows_match_finite_differences_and_lift_a_sunk_box(box):
    _, S = box
    T_x_from_obj = make_pose(axis_angle_to_matrix([0.1, -0.2, 0.7]), [0.02, -0.01, 0.05])  # 1 cm sunk at most
    T = inverse(T_x_from_obj)  # T_obj_from_x, the unknown
    J, r = support_terms(S, T, PLANE, margin=0.002)
    heights = (S.points @ T_x_from_obj[:3, :3].T + T_x_from_obj[:3, 3])[:, 2]
    below = heights < -0.002
    assert len(r) == below.sum() > 10
    np.testing.assert_allclose(np.sort(r), np.sort(heights[below] + 0.002), atol=1e-12)
    assert np.all(r < 0)
    # the rows are the derivative of height + margin under T <- exp(xi) T
    eps = 1e-6
    p = S.points[below]
    for k in range(6):
        xi = np.zeros(6)
        xi[k] = eps
        Tk = increment_pose(xi) @ T
        hk = (inverse(Tk) @ np.c_[p, np.ones(len(p))].T)[2]
        np.testing.assert_allclose((hk - heights[below]) / eps, J[:, k], atol=1e-4)
    # a few Gauss-Newton steps on the support term alone bring the box out of the table
    for _ in range(5):
        J, r = support_terms(S, T, PLANE, margin=0.002)
        if len(r) == 0:
            break
        T = increment_pose(np.linalg.lstsq(J, -r, rcond=None)[0]) @ T
    lowest = (S.points @ inverse(T)[:3, :3].T + inverse(T)[:3, 3])[:, 2].min()
    assert lowest > -0.0025


def test_resting_above(box):
    _, S = box
    assert resting_above(S, inverse(make_pose(np.eye(3), [0, 0, 0.055])), PLANE)
    assert not resting_above(S, inverse(make_pose(np.eye(3), [0, 0, -0.01])), PLANE)


def test_free_space_violations_where_the_camera_sees_through_the_model(box):
    _, S = box
    T_cam_from_obj = make_pose(np.eye(3), [0.0, 0.0, 0.5])  # front face at z = 0.44 m
    depth_behind = np.full((240, 320), 0.8, np.float32)
    idx, r = violations(S, T_cam_from_obj, DepthView(depth_behind, K), margin=0.01)
    front = S.points[idx]
    assert len(idx) > 100 and np.all(S.normals[idx] @ [0, 0, -1] > 0)  # only camera-facing samples
    np.testing.assert_allclose(r, front[:, 2] + 0.5 + 0.01 - 0.8, atol=1e-6)
    # the observed surface is the model's own front: nothing is violated; no depth says nothing
    assert len(violations(S, T_cam_from_obj, DepthView(np.full((240, 320), 0.44, np.float32), K), 0.01)[0]) == 0
    assert len(violations(S, T_cam_from_obj, DepthView(np.zeros((240, 320), np.float32), K), 0.01)[0]) == 0
    # the rows push the object back along the view direction: the step has a positive camera-z motion
    J, r = free_space_terms(S, inverse(T_cam_from_obj), DepthView(depth_behind, K), 0.01)
    step = np.linalg.lstsq(J, -r, rcond=None)[0]
    moved = inverse(increment_pose(step) @ inverse(T_cam_from_obj))
    assert moved[2, 3] - 0.5 == pytest.approx(0.8 - 0.44 - 0.01, abs=0.01)


def test_surface_adds_is_zero_for_a_spin_of_a_cylinder_that_add_penalises():
    mesh = trimesh.creation.cylinder(radius=0.035, height=0.1, sections=96)
    points = np.asarray(trimesh.sample.sample_surface(mesh, 2000, seed=1)[0])
    T_gt = make_pose(np.eye(3), [0.0, 0.0, 0.6])[None]
    spin = T_gt @ make_pose(axis_angle_to_matrix([0, 0, np.radians(10)]), [0, 0, 0])
    shifted = T_gt @ make_pose(np.eye(3), [0.003, 0, 0])
    assert add_errors(spin, T_gt, points)[0] > 0.003
    scene = surface_scene(mesh)
    assert surface_distances(spin, T_gt, points, scene)[0] < 2e-4
    d = surface_distances(shifted, T_gt, points, scene)[0]
    assert 0.0005 < d < 0.003  # a 3 mm slide: the side points move off the surface, the caps stay on


def test_silhouette_rows_match_finite_differences_and_measure_the_foreground(box):
    """A smooth distance field (pixels from a point) stands in for the foreground's distance: the rows are the
    derivative of its value at each outline sample's projection, in metres at the sample's depth."""
    _, S = box
    h, w = 240, 320
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    field = np.hypot(u - 100.0, v - 80.0).astype(np.float32)  # off the object everywhere but one pixel
    gv, gu = np.gradient(field)
    sil = Silhouette(field, np.stack([gu, gv]).astype(np.float32), K)
    T_cam = make_pose(axis_angle_to_matrix([0.4, -0.3, 0.2]), [0.01, 0.02, 0.6])
    T = inverse(T_cam)  # T_obj_from_cam, the unknown
    J, r = silhouette_terms(S, T, sil)
    assert len(r) > 20 and np.all(r > 0)

    def residuals(T_obj: np.ndarray) -> np.ndarray:
        q = (S.points - T_obj[:3, 3]) @ T_obj[:3, :3]
        n = S.normals @ T_obj[:3, :3]
        keep = np.abs(np.einsum("ij,ij->i", n, q)) < 0.3 * np.linalg.norm(q, axis=1)
        qk = q[keep]
        uu, vv = K[0, 0] * qk[:, 0] / qk[:, 2] + K[0, 2], K[1, 1] * qk[:, 1] / qk[:, 2] + K[1, 2]
        return np.hypot(uu - 100.0, vv - 80.0) * qk[:, 2] / K[0, 0], keep

    r0, keep = residuals(T)
    np.testing.assert_allclose(np.sort(r), np.sort(r0), atol=2.5 * 0.6 / K[0, 0])  # rounded to pixels
    eps = 1e-6
    for k in range(6):  # the same samples (the outline set does not change for so small a step)
        xi = np.zeros(6)
        xi[k] = eps
        rk = residuals(increment_pose(xi) @ T)[0]
        numeric = (rk - r0) / eps
        np.testing.assert_allclose(np.sort(J[:, k]), np.sort(numeric), atol=0.02 * np.abs(numeric).max() + 1e-4)  # gradients at whole pixels
    # the foreground of a depth image: a box standing 25 cm in front of a wall (the plane)
    depth = np.zeros((h, w), dtype=np.float32)
    depth[60:180, 120:200] = 0.55  # the box's front, 5 cm above a table far behind: all foreground
    plane = np.array([0.0, 0.0, -1.0, 0.8])  # a wall 0.8 m away facing the camera stands in for the table
    sil = silhouette_of(DepthView(depth, K), plane, 0.004)
    assert sil.distance[100, 150] == 0 and sil.distance[100, 100] == pytest.approx(20, abs=1)
