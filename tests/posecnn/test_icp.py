"""ICP refinement: ray casting against hand values; ADD lowered from poses 2 cm / 10 degrees off, on
ray-cast depth with noise and on the real sample frame's depth."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from posecnn.icp import ICPConfig, MeshRaycaster, alignment, refine_pose
from ycbvideo.errors import BadInputError
from ycbvideo.eval.metrics import add_distance, adds_distance
from ycbvideo.formats.index import DatasetIndex
from ycbvideo.geometry import axis_angle_to_matrix, make_pose

K = np.array([[200.0, 0, 79.5], [0, 200.0, 59.5], [0, 0, 1]])
H, W = 120, 160


def mug_like() -> trimesh.Trimesh:
    """A cylinder with a handle and a knob: no symmetry."""
    body = trimesh.creation.cylinder(radius=0.04, height=0.09, sections=48)
    handle = trimesh.creation.box(extents=(0.03, 0.012, 0.06))
    handle.apply_translation((0.052, 0.0, 0.0))
    knob = trimesh.creation.icosphere(2, 0.015)
    knob.apply_translation((-0.02, 0.03, 0.05))
    return trimesh.util.concatenate([body, handle, knob])


def all_pixels(h=H, w=W) -> np.ndarray:
    vv, uu = np.mgrid[0:h, 0:w]
    return np.stack([uu.ravel(), vv.ravel()], 1).astype(np.float64)


def off_by(T: np.ndarray, rng: np.random.Generator, metres: float = 0.02, degrees: float = 10.0) -> np.ndarray:
    """T moved by exactly ``metres`` and turned by exactly ``degrees`` (random directions)."""
    a, t = rng.normal(size=3), rng.normal(size=3)
    out = T.copy()
    out[:3, :3] = out[:3, :3] @ axis_angle_to_matrix(a / np.linalg.norm(a) * np.radians(degrees))
    out[:3, 3] += metres * t / np.linalg.norm(t)
    return out


def test_raycaster_hand_worked_box():
    rc = MeshRaycaster.from_trimesh(trimesh.creation.box(extents=(0.1, 0.1, 0.1)))
    T = make_pose(np.eye(3), [0.0, 0.0, 0.5])
    depth, normals = rc.cast(T, K, np.array([[79.5, 59.5], [99.5, 59.5], [0.0, 0.0]]))
    # the face at z = 0.45: the centre pixel and one 20 px right (x = 0.1 * 0.45 / 2 = 0.045 < 0.05)
    assert depth[:2] == pytest.approx([0.45, 0.45], abs=1e-6)
    assert np.allclose(normals[:2], [[0, 0, -1], [0, 0, -1]], atol=1e-6)  # facing the camera
    assert np.isinf(depth[2])  # the corner pixel sees nothing
    # turned 90 degrees about y, the face is another one of the box: still 0.45, still facing us
    depth2, normals2 = rc.cast(make_pose(axis_angle_to_matrix([0, np.pi / 2, 0]), [0, 0, 0.5]), K, np.array([[79.5, 59.5]]))
    assert depth2[0] == pytest.approx(0.45, abs=1e-6) and np.allclose(normals2[0], [0, 0, -1], atol=1e-6)
    closest = rc.closest(T, np.array([[0.0, 0.0, 0.3]]))  # the nearest surface point of a point in front
    assert np.allclose(closest, [[0.0, 0.0, 0.45]], atol=1e-6)


def test_closest_within_skips_only_points_beyond_reach():
    """closest_within answers closest's points bit for bit where they may be within reach, and skips (NaN,
    inf) only points farther than that from the model's box (model frame): a point 7 mm above the box's top
    face is queried for a reach of 10 mm and skipped for 5 mm."""
    rc = MeshRaycaster.from_trimesh(mug_like())
    T = make_pose(axis_angle_to_matrix([0.3, -0.5, 0.2]), [0.02, -0.01, 0.6])
    rng = np.random.default_rng(5)
    pts = T[:3, 3] + rng.normal(scale=0.06, size=(400, 3))
    near, dist = rc.closest_within(T, pts, 0.01)
    exact = rc.closest(T, pts)
    exact_dist = np.linalg.norm(exact - pts, axis=1)
    kept = np.isfinite(dist)
    assert 0 < kept.sum() < len(pts)  # some skipped, some answered
    assert np.array_equal(near[kept], exact[kept]) and np.array_equal(dist[kept], exact_dist[kept])
    assert np.all(exact_dist[~kept] > 0.01) and np.all(np.isnan(near[~kept]))
    assert np.all(kept[exact_dist < 0.01])  # nothing within reach is ever skipped
    lo, hi = rc.box  # the model frame's vertex box; a point 7 mm out along a face normal is in reach
    centre_face = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, hi[2] + 0.007])
    p = (T[:3, :3] @ centre_face + T[:3, 3])[None]
    assert np.isfinite(rc.closest_within(T, p, 0.01)[1][0]) and np.isinf(rc.closest_within(T, p, 0.005)[1][0])


@pytest.fixture(scope="module")
def noisy_scene():
    mesh = mug_like()
    rc = MeshRaycaster.from_trimesh(mesh)
    T_gt = make_pose(axis_angle_to_matrix([1.2, 0.3, -0.4]), [0.01, -0.005, 0.6])
    d, _ = rc.cast(T_gt, K, all_pixels())
    d = d.reshape(H, W)
    mask = np.isfinite(d)
    rng = np.random.default_rng(0)
    depth = np.where(mask, d + rng.normal(0, 0.002, d.shape), 0.0)  # 2 mm noise
    depth[rng.random(d.shape) < 0.1] = 0.0  # 10 % of the pixels without depth
    return rc, T_gt, depth.astype(np.float32), mask, mesh.sample(1000, seed=1)


def test_icp_lowers_add_from_2cm_10deg_on_noisy_raycast_depth(noisy_scene):
    rc, T_gt, depth, mask, pts = noisy_scene
    rng = np.random.default_rng(1)
    for trial in range(3):
        T0 = off_by(T_gt, rng)
        before = add_distance(T0, T_gt, pts)[0]
        res = refine_pose(depth, mask, K, rc, T0, ICPConfig(starts=4), rng=np.random.default_rng(trial))
        after = add_distance(res.T_cam_from_obj, T_gt, pts)[0]
        assert before > 0.015 and after < 0.002, (before, after)
        assert res.score > 0.9 and res.n_points == int((depth > 0).sum())
    # the alignment score separates the true pose from a wrong one
    assert alignment(rc, T_gt, K, *_obs(depth, mask), 0.005)[0] > 0.9
    assert alignment(rc, off_by(T_gt, rng), K, *_obs(depth, mask), 0.005)[0] < 0.5


def _obs(depth, mask):
    from ycbvideo.geometry import depth_to_points

    pts, vu = depth_to_points(K, depth, mask)
    return vu[:, ::-1].astype(np.float64), pts


def test_icp_on_the_real_frame_depth(sample_root, real_models):
    f = DatasetIndex(sample_root).read("0000/000001", vertmap=False)
    rng = np.random.default_rng(2)
    cfg = ICPConfig(starts=3, max_points=1500)
    for o in f.objects:
        model = real_models[o.name]
        rc = MeshRaycaster.from_trimesh(model.mesh)
        T0 = off_by(o.T_cam_from_obj, rng)
        res = refine_pose(f.depth, f.label == o.class_id, f.K, rc, T0, cfg, rng=np.random.default_rng(0))
        before = add_distance(T0, o.T_cam_from_obj, model.points)[0]
        after = add_distance(res.T_cam_from_obj, o.T_cam_from_obj, model.points)[0]
        after_s = adds_distance(res.T_cam_from_obj, o.T_cam_from_obj, model.points)[0]
        assert after < before, (o.name, before, after)
        # the boxes lock in; the mug's surface does (ADD-S), its turn about its axis less so (ADD)
        assert after_s < 0.005, (o.name, after_s)
        if o.name != "025_mug":
            assert after < 0.003, (o.name, after)


def test_empty_mask_and_bad_input(noisy_scene):
    rc, T_gt, depth, mask, _ = noisy_scene
    res = refine_pose(depth, np.zeros_like(mask), K, rc, T_gt)
    assert np.array_equal(res.T_cam_from_obj, T_gt) and res.n_points == 0 and res.start == 0
    with pytest.raises(BadInputError, match="mask"):
        refine_pose(depth, mask[:10], K, rc, T_gt)
