"""BOP'19 errors, matching and recalls against answers worked out from BOP's definitions (bop_toolkit's
pose_error, misc.get_symmetry_transformations, pose_matching, score), and on the real sample frame."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from ycbvideo.errors import BadInputError
from ycbvideo.eval import bop as B
from ycbvideo.eval import metrics as M
from ycbvideo.geometry import axis_angle_to_matrix, make_pose
from ycbvideo.models.objects import ContinuousSymmetry, Symmetry

DATA = Path(__file__).resolve().parents[3] / ".." / "shared" / "data"
TURN_Z = make_pose(axis_angle_to_matrix([0.0, 0.0, np.pi]), np.zeros(3))
BOX = np.array([[x, y, z] for x in (-0.05, 0.05) for y in (-0.03, 0.03) for z in (-0.02, 0.02)])


def test_symmetry_transformations_as_bop_discretises_them():
    assert B.symmetry_transformations(Symmetry()).shape == (1, 4, 4)
    disc = B.symmetry_transformations(Symmetry(discrete=(tuple(TURN_Z.reshape(-1)),)))
    np.testing.assert_allclose(disc, [np.eye(4), TURN_Z], atol=1e-12)
    # a continuous axis: ceil(pi / 0.01) = 315 rotations by multiples of 2 pi / 315, through the offset
    cyl = Symmetry(continuous=(ContinuousSymmetry((0.0, 0.0, 1.0), (0.01, 0.02, 0.0)),))
    S = B.symmetry_transformations(cyl)
    assert S.shape == (315, 4, 4)
    angles = np.arctan2(S[:, 1, 0], S[:, 0, 0]) % (2 * np.pi)
    np.testing.assert_allclose(np.sort(angles), np.arange(315) * 2 * np.pi / 315, atol=1e-12)
    on_axis = np.array([0.01, 0.02, 0.3, 1.0])
    np.testing.assert_allclose(S @ on_axis, np.tile(on_axis, (315, 1)), atol=1e-12)  # the axis stays put
    both = Symmetry(discrete=(tuple(TURN_Z.reshape(-1)),), continuous=cyl.continuous)
    assert B.symmetry_transformations(both).shape == (630, 4, 4)
    assert B.symmetry_transformations(cyl, max_sym_disc_step=0.1).shape == (32, 4, 4)
    with pytest.raises(BadInputError, match="max_sym_disc_step"):
        B.symmetry_transformations(cyl, 0.0)


def test_mssd_and_mspd_known_answers():
    ident = B.symmetry_transformations(Symmetry())
    T_gt = make_pose(np.eye(3), [0.0, 0.0, 1.0])
    shifted = make_pose(np.eye(3), [0.003, -0.004, 1.0])
    assert B.mssd(shifted, T_gt, BOX, ident) == pytest.approx(0.005)
    # a turn by 30 degrees about z: the farthest point (radius |(0.05, 0.03)|) moves 2 r sin(15 deg)
    turned = T_gt @ make_pose(axis_angle_to_matrix([0, 0, np.pi / 6]), np.zeros(3))
    assert B.mssd(turned, T_gt, BOX, ident) == pytest.approx(2 * np.hypot(0.05, 0.03) * np.sin(np.pi / 12))
    # the box's 180-degree symmetry about z makes the turned pose exact
    flip = B.symmetry_transformations(Symmetry(discrete=(tuple(TURN_Z.reshape(-1)),)))
    assert B.mssd(T_gt @ TURN_Z, T_gt, BOX, ident) == pytest.approx(2 * np.hypot(0.05, 0.03))
    assert B.mssd(T_gt @ TURN_Z, T_gt, BOX, flip) == pytest.approx(0.0, abs=1e-12)
    # a ring about z: any turn is within one discretisation step, 2 r sin(pi / 315 / 2)
    ring = np.array([[0.04 * np.cos(a), 0.04 * np.sin(a), 0.0] for a in np.linspace(0, 2 * np.pi, 720, endpoint=False)])
    cyl = B.symmetry_transformations(Symmetry(continuous=(ContinuousSymmetry((0.0, 0.0, 1.0)),)))
    for a in (0.123, 1.0, 2.5):
        e = B.mssd(T_gt @ make_pose(axis_angle_to_matrix([0, 0, a]), np.zeros(3)), T_gt, ring, cyl)
        assert e <= 2 * 0.04 * np.sin(np.pi / 630) + 1e-12
    # MSPD: a plane z = 0 at depth 1 m shifted 2 mm sideways moves every projection by f * 0.002 px
    K = np.array([[600.0, 0, 320], [0, 600.0, 240], [0, 0, 1]])
    flat = BOX * [1, 1, 0]
    assert B.mspd(make_pose(np.eye(3), [0.002, 0, 1.0]), T_gt, K, flat, ident) == pytest.approx(1.2)
    assert B.mspd(T_gt @ TURN_Z, T_gt, K, BOX, flip) == pytest.approx(0.0, abs=1e-9)
    with pytest.raises(BadInputError, match="T_est"):
        B.mssd(np.full((4, 4), np.nan), T_gt, BOX, ident)


def test_vsd_by_hand():
    """1 x 3 images at the principal point's row: U, I and the step cost counted by hand (diameter 0.1 m)."""
    K = np.array([[1000.0, 0, 1.0], [0, 1000.0, 0.0], [0, 0, 1]])
    none = np.zeros((1, 3))
    gt = np.array([[1.0, 1.0, 0.0]])
    est = np.array([[0.0, 1.003, 1.0]])
    # no measurement: both visible where rendered; U = 3 pixels, I = the middle one, off by 0.03 d
    np.testing.assert_allclose(B.vsd(none, est, gt, K, 0.1, taus=[0.02, 0.05]), [1.0, 2 / 3])
    # an occluder at 0.5 m in front of pixel 0 hides the true pose there: U = 2, I = 1 (correct at 0.05)
    occl = np.array([[0.5, 0.0, 0.0]])
    np.testing.assert_allclose(B.vsd(occl, est, gt, K, 0.1, taus=[0.05]), [0.5])
    # the estimate behind the measured surface counts as visible where the true pose is (BOP's visib_est)
    surf = np.array([[0.0, 1.0, 0.0]])
    behind = np.array([[0.0, 1.2, 0.0]])
    np.testing.assert_allclose(B.vsd(surf, behind, gt, K, 0.1, taus=[0.5]), [1.0])  # |0.2| / d = 2 >= tau
    np.testing.assert_allclose(B.vsd(none, gt, gt, K, 0.1), np.zeros(10))
    np.testing.assert_allclose(B.vsd(none, none, none, K, 0.1), np.ones(10))  # nothing rendered: 1
    with pytest.raises(BadInputError, match="depth_est"):
        B.vsd(none, np.zeros((2, 3)), gt, K, 0.1)


def test_greedy_matching_per_threshold():
    """Estimates in decreasing score take the instance with the lowest error below the threshold."""
    errors = np.array([[1.0, 2.0], [0.5, 3.0]])
    got = B.greedy_correct([0.9, 0.8], errors, [0.8, 1.0, 2.5, 4.0])
    # 0.8: only estimate 1 is below (0.5, on instance 0); 1.0: strict, estimate 0 misses, estimate 1 takes 0;
    # 2.5: estimate 0 takes instance 0 first, estimate 1 has nothing left below; 4.0: both matched
    np.testing.assert_array_equal(got, [[True, True, True, True], [False, False, False, True]])
    np.testing.assert_array_equal(B.greedy_correct([0.8, 0.9], errors, [2.5]), [[True], [True]])
    np.testing.assert_array_equal(B.top_estimates([0.1, 0.9, 0.5, 0.9], 2), [1, 3])


def test_average_recall_is_the_mean_recall_over_thresholds():
    correct = np.array([[True, True, False], [True, False, False], [False, False, False], [True, True, True]])
    # recalls at the three thresholds: 3/4, 2/4, 1/4 -> mean 0.5
    assert M.average_recall(correct) == pytest.approx(50.0)
    assert np.isnan(M.average_recall(None)) and np.isnan(M.average_recall(np.zeros((0, 3), bool)))


def _sample_frame():
    from ycbvideo.formats.open import open_dataset

    root = DATA / "ycbv_sample"
    if not (root / "data" / "0000" / "000001-depth.png").is_file() or not (DATA / "ycb_meshes").is_dir():
        pytest.skip("real sample data not present")
    return open_dataset(root).read("0000/000001", vertmap=False)


def test_vsd_visibility_on_the_real_frame():
    """With the true poses and the frame's real depth, BOP'19 visibility (ray-cast model depth, delta 15 mm)
    finds the object's visible pixels: it agrees with the dataset's label.png (IoU > 0.9); the true pose
    scores VSD 0, a 2 cm slide along the optical axis scores 1 at the smallest tau and less at larger ones."""
    import trimesh

    from ycbvideo.formats.bop.info import depth_to_distance, visible_mask

    frame = _sample_frame()
    offsets = json.loads((DATA / "ycb_meshes" / "offsets_to_ycbv_frame.json").read_text())
    o = frame.object("025_mug")
    mesh = trimesh.load(DATA / "ycb_meshes" / "025_mug" / "textured.obj", force="mesh", process=False)
    verts = np.asarray(mesh.vertices) + np.asarray(offsets["offsets"]["025_mug"]["t_google16k_to_ycbv_m"])
    caster = B.DepthCaster(verts, np.asarray(mesh.faces), verts)
    d_gt = caster.depth(o.T_cam_from_obj, frame.K, frame.width, frame.height)
    visib = visible_mask(depth_to_distance(frame.depth.astype(np.float64), frame.K),
                         depth_to_distance(d_gt.astype(np.float64), frame.K), B.VSD_DELTA)
    label = frame.label == o.class_id
    assert (visib & label).sum() / (visib | label).sum() > 0.9
    diameter = float(np.linalg.norm(verts.max(0) - verts.min(0)))
    np.testing.assert_allclose(B.vsd(frame.depth, d_gt, d_gt, frame.K, diameter), 0.0)
    slid = o.T_cam_from_obj.copy()
    slid[2, 3] += 0.02
    e = B.vsd(frame.depth, caster.depth(slid, frame.K, frame.width, frame.height), d_gt, frame.K, diameter)
    assert e[0] > 0.9 and np.all(np.diff(e) <= 1e-12) and e[-1] < 0.5
