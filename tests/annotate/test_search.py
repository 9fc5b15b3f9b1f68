"""The global stage's search (annotate.search): its rotation grids, the render-and-compare score, and the
search from a rough pose and from a click on ray-cast scenes of boxes, a cylinder and a thin flat bar."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from annotate.free_space import surface_samples
from annotate.search import (SearchConfig, even_samples, rotations_around, rotations_to, score_poses, search_around,
                             search_at_click, search_frame, super_fibonacci_quats, whole_group)
from ycbvideo.errors import BadInputError
from ycbvideo.eval.metrics import adds_distance
from ycbvideo.geometry import axis_angle_to_matrix, make_pose, perturb_pose, project, quat_to_matrix, rotation_angle
from ycbvideo.geometry.camera import Camera
from ycbvideo.models.objects import ContinuousSymmetry, Symmetry
from ycbvideo.models.sdf import compute_sdf_grid

from tests.helpers.annotate_scenes import K_SMALL, SIZE_SMALL, Scene, cam_poses, look_at, proxy_scene, render_depth

CAMERA = Camera(K_SMALL[0, 0], K_SMALL[1, 1], K_SMALL[0, 2], K_SMALL[1, 2], SIZE_SMALL[1], SIZE_SMALL[0], "small")
TABLE = np.array([0.0, 0.0, 1.0, 0.0])  # z = 0 in the world, n up


def _angles_to(R: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """Angle (rad) from R to each rotation of grid (N x 3 x 3)."""
    return np.array([rotation_angle(R.T @ G) for G in grid])


def test_rotation_grid_around_a_start_is_a_ball_starting_at_the_start():
    R0 = Rotation.from_rotvec([0.3, -1.0, 0.4]).as_matrix()
    grid = rotations_around(R0, np.deg2rad(45), np.deg2rad(15))
    np.testing.assert_allclose(grid[0], R0, atol=1e-12)
    angles = np.rad2deg(_angles_to(R0, grid))
    assert len(grid) == 123 and angles.max() <= 45 + 1e-6  # lattice points of radius <= 3 steps
    rng = np.random.default_rng(0)  # every rotation within 40 deg of R0 is within 13 deg of one (12.1 measured)
    for _ in range(60):
        axis = rng.normal(size=3)
        R = R0 @ axis_angle_to_matrix(axis / np.linalg.norm(axis) * np.deg2rad(rng.uniform(0, 40)))
        assert np.rad2deg(_angles_to(R, grid).min()) < 13.0


def test_super_fibonacci_rotations_cover_the_group_evenly():
    q = super_fibonacci_quats(3000)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    grid = quat_to_matrix(q)
    rng = np.random.default_rng(1)
    worst = max(np.rad2deg(_angles_to(Rotation.random(random_state=rng.integers(1 << 30)).as_matrix(), grid).min())
                for _ in range(60))
    assert worst < 14.0  # 3000 rotations: mean spacing about 11 degrees


def test_symmetry_reduces_the_whole_group():
    axis = np.array([0.0, 0.0, 1.0])
    can = whole_group(1000, Symmetry(continuous=(ContinuousSymmetry(tuple(axis), (0.0, 0.0, 0.0)),)))
    assert len(can) == 100  # 1000 ** (2/3) axis directions
    d = np.einsum("nij,j->ni", can, axis)
    assert np.abs(np.linalg.norm(d, axis=1) - 1).max() < 1e-9 and d[:, 2].min() < -0.98 and d[:, 2].max() > 0.98
    half_turn = make_pose(axis_angle_to_matrix([0, 0, np.pi]), [0, 0, 0])
    assert len(whole_group(1000, Symmetry(discrete=(tuple(half_turn.reshape(-1)),)))) == 500
    np.testing.assert_allclose(rotations_to(-axis[None], axis)[0] @ axis, -axis, atol=1e-12)


def _bar_scene() -> Scene:
    """A thin flat bar (12 x 2 x 0.8 cm, scissors-like) lying on the table beside a box."""
    bar = trimesh.creation.box(extents=[0.12, 0.02, 0.008])
    box = trimesh.creation.box(extents=[0.06, 0.05, 0.09])
    poses = [make_pose(axis_angle_to_matrix([0, 0, 0.4]), [0.02, -0.03, 0.004]),
             make_pose(axis_angle_to_matrix([0, 0, -0.2]), [-0.07, 0.06, 0.045])]
    return Scene([bar, box], poses, [compute_sdf_grid(m.vertices, m.faces, 0.002, margin=0.03) for m in (bar, box)])


def _plane_in_camera(T_world_from_cam: np.ndarray) -> np.ndarray:
    R, t = T_world_from_cam[:3, :3], T_world_from_cam[:3, 3]
    n = R.T @ TABLE[:3]
    return np.append(n, TABLE[3] + TABLE[:3] @ t)


@pytest.fixture(scope="module")
def boxes():
    scene = proxy_scene(voxel_size=0.002)
    T_wc = look_at(np.array([0.40, 0.10, 0.38]), np.array([0.0, 0.0, 0.04]))
    depth = render_depth(scene, T_wc, noise=0.001, rng=np.random.default_rng(2))
    return scene, depth, cam_poses(scene, T_wc), _plane_in_camera(T_wc)


def _owned(scene: Scene, truth: list[np.ndarray], depth: np.ndarray, skip: int) -> np.ndarray:
    """Pixels explained by every object but ``skip``, from a depth render without it."""
    others = Scene([m for i, m in enumerate(scene.meshes) if i != skip],
                   [T for i, T in enumerate(scene.T_world_from_obj) if i != skip], table_half=0.0)
    T_wc = np.linalg.inv(truth[0] @ np.linalg.inv(scene.T_world_from_obj[0]))
    d = render_depth(others, T_wc)
    return (d > 0) & (depth > 0) & (np.abs(depth - d) < 0.01)


def _diameter(mesh) -> float:
    v = np.asarray(mesh.vertices)
    return float(np.linalg.norm(v[:, None] - v[None], axis=-1).max())


def test_score_prefers_the_truth_to_slid_lifted_and_sunk_poses(boxes):
    scene, depth, truth, plane = boxes
    frame = search_frame(depth, CAMERA, plane_cam=plane)
    for j, grid in enumerate(scene.grids):
        samples = even_samples(surface_samples(grid, 0.002), 250, np.random.default_rng(0))
        T = truth[j]
        moved = []
        for dt in ([0.03, 0, 0], [0, 0.03, 0], [0, 0, -0.03], [0, 0, 0.03]):  # slid in the image, towards, away
            M = T.copy()
            M[:3, 3] += dt
            moved.append(M)
        s_true, *s_moved = score_poses(samples, np.stack([T] + moved), frame)
        assert s_true > 0.2, j
        assert all(s < s_true - 0.1 for s in s_moved), (j, s_true, s_moved)
        # the object's own pixels owned by another object: nothing left to agree with
        own = np.zeros(depth.shape, dtype=bool)
        own[depth > 0] = True
        assert score_poses(samples, T, search_frame(depth, CAMERA, own, plane))[0] <= 0.0


@pytest.mark.parametrize("seed", [0, 1])
def test_search_around_a_start_5cm_25deg_off_finds_each_object(boxes, seed):
    scene, depth, truth, plane = boxes
    rng = np.random.default_rng(seed)
    for j, (mesh, grid) in enumerate(zip(scene.meshes, scene.grids)):
        frame = search_frame(depth, CAMERA, _owned(scene, truth, depth, j), plane)
        samples = even_samples(surface_samples(grid, 0.002), 250, np.random.default_rng(0))
        start = perturb_pose(truth[j], rng, 0.05, np.deg2rad(25), exact=True)
        found = search_around(samples, _diameter(mesh), frame, start)
        assert found.hypotheses > 1000 and found.candidates and found.candidates[0].score > found.start_score
        points = np.asarray(mesh.vertices if len(mesh.vertices) > 100 else trimesh.sample.sample_surface(mesh, 500, seed=1)[0])
        err = adds_distance(found.candidates[0].T_cam_from_obj[None], truth[j][None], points)[0]
        assert err < 0.008, (j, seed, err)  # within the local refinement's reach (it then ends < 1 mm)


def test_thin_bar_lying_on_the_table_is_found_by_its_outline():
    scene = _bar_scene()
    T_wc = look_at(np.array([0.30, -0.10, 0.40]), np.array([0.0, 0.0, 0.01]))
    depth = render_depth(scene, T_wc, noise=0.001, rng=np.random.default_rng(3))
    truth, plane = cam_poses(scene, T_wc), _plane_in_camera(T_wc)
    frame = search_frame(depth, CAMERA, _owned(scene, truth, depth, 0), plane)
    samples = even_samples(surface_samples(scene.grids[0], 0.002), 250, np.random.default_rng(0))
    points = np.asarray(trimesh.sample.sample_surface(scene.meshes[0], 500, seed=1)[0])
    for seed in (0, 1, 2):
        start = perturb_pose(truth[0], np.random.default_rng(seed), 0.05, np.deg2rad(25), exact=True)
        best = search_around(samples, 0.1223, frame, start).candidates[0]
        assert adds_distance(best.T_cam_from_obj[None], truth[0][None], points)[0] < 0.006, seed
    # the plane as silhouette: a pose slid off the bar onto the table (the bar is thinner than the depth
    # tolerance, so the table half agrees with it) stands raised over plane pixels
    flat = search_frame(depth, CAMERA, _owned(scene, truth, depth, 0), None)
    slid = _slid(truth[0], 0.03)
    gap = score_poses(samples, truth[0], frame)[0] - score_poses(samples, slid, frame)[0]
    gap_without = score_poses(samples, truth[0], flat)[0] - score_poses(samples, slid, flat)[0]
    assert gap > 0.8 and gap > gap_without + 0.3, (gap, gap_without)


def _slid(T: np.ndarray, dx: float) -> np.ndarray:
    M = T.copy()
    M[:3, 3] += M[:3, 0] * dx  # along the bar's own length: off its outline, still on the table
    M[:3, 3] += M[:3, 1] * dx
    return M


def test_search_at_a_click_finds_the_clicked_object(boxes):
    scene, depth, truth, plane = boxes
    for j in (0, 2):  # a box and the cylinder (its spin unobservable: the axis only)
        mesh = scene.meshes[j]
        owned = _owned(scene, truth, depth, j)
        frame = search_frame(depth, CAMERA, owned, plane)
        centre = project(K_SMALL, truth[j][:3, 3])
        symmetry = Symmetry(continuous=(ContinuousSymmetry((0.0, 0.0, 1.0), (0.0, 0.0, 0.0)),)) if j == 2 else Symmetry()
        samples = even_samples(surface_samples(scene.grids[j], 0.002), 250, np.random.default_rng(0))
        found = search_at_click(samples, _diameter(mesh), frame, tuple(centre), symmetry)
        points = np.asarray(trimesh.sample.sample_surface(mesh, 500, seed=1)[0])
        errs = [adds_distance(c.T_cam_from_obj[None], truth[j][None], points)[0] for c in found.candidates[:2]]
        assert min(errs) < 0.008, (j, errs)
    with pytest.raises(BadInputError, match="outside the 160 x 120 image"):
        search_at_click(samples, 0.1, frame, (170.0, 10.0), Symmetry())
    hole = depth.copy()
    hole[:20, :20] = 0
    with pytest.raises(BadInputError, match="no measured depth"):
        search_at_click(samples, 0.1, search_frame(hole, CAMERA), (5.0, 5.0), Symmetry())


def test_search_frame_checks_its_inputs():
    with pytest.raises(BadInputError, match="depth"):
        search_frame(np.zeros((10, 10)), CAMERA)
    with pytest.raises(BadInputError, match="T_start"):
        search_around(even_samples(surface_samples(proxy_scene(n_objects=1).grids[0]), 50, np.random.default_rng(0)), 0.1,
                      search_frame(np.zeros(SIZE_SMALL), CAMERA), make_pose(np.eye(3), [0, 0, -0.5]), SearchConfig())
