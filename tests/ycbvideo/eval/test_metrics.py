"""ADD, ADD-S, rotation/translation errors and the toolbox AUC against values worked out by hand
and against independent brute-force loops."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from ycbvideo.errors import BadInputError
from ycbvideo.eval import metrics as M
from ycbvideo.geometry import axis_angle_to_matrix, make_pose

CUBE = np.array(list(itertools.product([-0.05, 0.05], repeat=3)))  # 8 corners of a 10 cm cube


def box_points(a: float = 0.05, b: float = 0.03, c: float = 0.02, n: int = 5) -> np.ndarray:
    """Grid points on the surface of the box [-a, a] x [-b, b] x [-c, c]; the set is mapped onto itself by
    a 180-degree turn about any of its axes."""
    g = [np.linspace(-s, s, n) for s in (a, b, c)]
    pts = np.array(list(itertools.product(*g)))
    on_face = np.any(np.isclose(np.abs(pts), [a, b, c]), axis=1)
    return pts[on_face]


def random_poses(rng: np.random.Generator, n: int) -> np.ndarray:
    return np.stack([make_pose(axis_angle_to_matrix(rng.normal(size=3)), rng.normal(size=3) * 0.1 + [0, 0, 0.8])
                     for _ in range(n)])


def perturbed(rng: np.random.Generator, gt: np.ndarray, rot: float, trans: float) -> np.ndarray:
    return np.stack([make_pose(axis_angle_to_matrix(rng.normal(size=3) * rot) @ T[:3, :3],
                               T[:3, 3] + rng.normal(size=3) * trans) for T in gt])


# ----------------------------------------------------------------------------- brute force, plain loops


def brute_add(T_est, T_gt, pts):
    out = []
    for E, G in zip(T_est, T_gt):
        total = 0.0
        for x in pts:
            pe = E[:3, :3] @ x + E[:3, 3]
            pg = G[:3, :3] @ x + G[:3, 3]
            total += float(np.sqrt(np.sum((pe - pg) ** 2)))
        out.append(total / len(pts))
    return np.array(out)


def brute_adds(T_est, T_gt, pts):
    out = []
    for E, G in zip(T_est, T_gt):
        pe = pts @ E[:3, :3].T + E[:3, 3]
        pg = pts @ G[:3, :3].T + G[:3, 3]
        total = 0.0
        for p in pg:
            total += float(np.min(np.sqrt(np.sum((pe - p) ** 2, axis=1))))
        out.append(total / len(pts))
    return np.array(out)


def brute_vocap_auc(distances, max_distance=0.1):
    """The toolbox's plot_accuracy_keyframe + VOCap, line by line, with lists and loops."""
    D = [float("inf") if x > max_distance else float(x) for x in distances]
    d = sorted(D)
    n = len(d)
    accuracy = [(k + 1) / n for k in range(n)]
    rec = [d[k] for k in range(n) if d[k] != float("inf")]
    prec = [accuracy[k] for k in range(n) if d[k] != float("inf")]
    if not rec:
        return 0.0
    mrec = [0.0] + rec + [max_distance]
    mpre = [0.0] + prec + [prec[-1]]
    for i in range(1, len(mpre)):
        mpre[i] = max(mpre[i], mpre[i - 1])
    ap = 0.0
    for i in range(1, len(mrec)):
        if mrec[i] != mrec[i - 1]:
            ap += (mrec[i] - mrec[i - 1]) * mpre[i]
    return ap / max_distance * 100.0


# ----------------------------------------------------------------------------- hand-worked values


def test_identical_poses_give_zero_errors_and_auc_100():
    rng = np.random.default_rng(1)
    gt = random_poses(rng, 6)
    pts = box_points()
    assert np.allclose(M.add_distance(gt, gt, pts), 0.0, atol=1e-12)
    assert np.allclose(M.adds_distance(gt, gt, pts), 0.0, atol=1e-12)
    assert np.allclose(M.rotation_error_deg(gt, gt), 0.0, atol=1e-5)
    assert np.allclose(M.translation_error(gt, gt), 0.0)
    assert M.auc(M.add_distance(gt, gt, pts)) == pytest.approx(100.0)
    assert M.auc(np.zeros(3)) == pytest.approx(100.0)


def test_pure_1cm_translation_gives_add_and_adds_of_1cm_on_a_sparse_model():
    # corners 10 cm apart: a corner moved by 1 cm is still nearest to its own original.
    gt = make_pose(axis_angle_to_matrix([0.3, -0.2, 0.5]), [0.1, 0.0, 0.7])
    est = gt.copy()
    est[:3, 3] += [0.006, 0.0, 0.008]  # |(6, 0, 8) mm| = 10 mm
    assert M.add_distance(est, gt, CUBE)[0] == pytest.approx(0.01, abs=1e-12)
    assert M.adds_distance(est, gt, CUBE)[0] == pytest.approx(0.01, abs=1e-12)
    assert M.translation_error(est, gt)[0] == pytest.approx(0.01, abs=1e-12)
    assert M.rotation_error_deg(est, gt)[0] == pytest.approx(0.0, abs=1e-5)


def test_pure_translation_on_real_model_add_is_exact_adds_is_smaller(sample_root):
    pts = np.loadtxt(sample_root / "models" / "025_mug" / "points.xyz")
    gt = make_pose(np.eye(3), [0.0, 0.0, 0.6])
    est = gt.copy()
    est[:3, 3] += [0.0, 0.01, 0.0]
    assert M.add_distance(est, gt, pts)[0] == pytest.approx(0.01, abs=1e-12)
    adds = M.adds_distance(est, gt, pts)[0]
    assert 0.0 < adds < 0.01  # closest points on a dense surface are nearer than the shifted twin
    assert adds == pytest.approx(brute_adds(est[None], gt[None], pts)[0], abs=1e-9)


def test_180_degree_turn_of_symmetric_box_adds_zero_add_positive():
    a, b, c = 0.05, 0.03, 0.02
    pts = box_points(a, b, c)
    gt = make_pose(axis_angle_to_matrix([0.1, 0.2, 0.3]), [0.0, 0.1, 0.9])
    est = gt @ make_pose(axis_angle_to_matrix([0.0, 0.0, np.pi]), np.zeros(3))  # turn about the model z
    assert M.adds_distance(est, gt, pts)[0] == pytest.approx(0.0, abs=1e-12)
    # a point (x, y, z) moves to (-x, -y, z): by 2 sqrt(x^2 + y^2)
    expect = np.mean(2.0 * np.hypot(pts[:, 0], pts[:, 1]))
    assert M.add_distance(est, gt, pts)[0] == pytest.approx(expect, abs=1e-12)
    assert expect > 0.05
    assert M.rotation_error_deg(est, gt)[0] == pytest.approx(180.0, abs=1e-4)


def test_real_foam_brick_turned_is_near_zero_adds_and_add_or_adds_follows_convention(sample_root):
    brick = np.loadtxt(sample_root / "models" / "061_foam_brick" / "points.xyz")
    mug = np.loadtxt(sample_root / "models" / "025_mug" / "points.xyz")
    gt = make_pose(np.eye(3), [0.0, 0.0, 0.7])
    # the brick's symmetry axis: the turn about a model axis with the smallest ADD-S
    turns = [gt @ make_pose(axis_angle_to_matrix(np.pi * np.eye(3)[k]), np.zeros(3)) for k in range(3)]
    adds = M.adds_distance(np.stack(turns), np.stack([gt] * 3), brick)
    k = int(np.argmin(adds))
    assert adds[k] < 0.003
    assert M.add_distance(turns[k], gt, brick)[0] > 0.03
    ids = np.array([21, 14])  # 061_foam_brick, 025_mug
    est = np.stack([turns[k], turns[k]])
    models = {21: brick, 14: mug}
    e_ycbv = M.instance_errors(ids, est, np.stack([gt, gt]), models, "ycbv")
    e_bop = M.instance_errors(ids, est, np.stack([gt, gt]), models, "bop")
    assert e_ycbv.add_or_adds[0] == e_ycbv.adds[0] and e_ycbv.add_or_adds[1] == e_ycbv.add[1]
    assert e_bop.add_or_adds[1] == e_bop.adds[1]  # the mug is symmetric only in the BOP convention


def test_rotation_error_of_known_turn():
    gt = make_pose(axis_angle_to_matrix([0.4, 0.1, -0.3]), [0, 0, 1])
    est = make_pose(axis_angle_to_matrix(np.radians(30.0) * np.array([0.6, 0.0, 0.8])) @ gt[:3, :3], [0.03, 0.04, 1])
    assert M.rotation_error_deg(est, gt)[0] == pytest.approx(30.0, abs=1e-6)
    assert M.translation_error(est, gt)[0] == pytest.approx(0.05, abs=1e-12)


def test_auc_of_a_short_list_worked_by_hand():
    # sorted [0.01, 0.03, inf (0.2 > 0.1), inf (a miss)], accuracy k/4:
    # mrec = [0, .01, .03, .1], mpre = [0, .25, .5, .5]
    # area = .01 * .25 + .02 * .5 + .07 * .5 = .0475; / 0.1 * 100 = 47.5
    d = [0.03, np.inf, 0.01, 0.2]
    assert M.auc(d) == pytest.approx(47.5, abs=1e-12)
    # without the two failures: accuracy [.5, 1]: .01 * .5 + .02 * 1 + .07 * 1 = .095 -> 95
    assert M.auc([0.03, 0.01]) == pytest.approx(95.0, abs=1e-12)
    # repeated distances: mrec [0, .05, .05, .1], mpre [0, .5, 1, 1] -> .05 * .5 + .05 * 1 = .075 -> 75
    assert M.auc([0.05, 0.05]) == pytest.approx(75.0, abs=1e-12)
    assert M.accuracy_under(d, 0.02) == pytest.approx(25.0)
    assert M.accuracy_under([0.02, 0.019], 0.02) == pytest.approx(50.0)  # strictly below, as d < 0.02


def test_misses_lower_the_auc():
    d = np.array([0.001, 0.004, 0.02, 0.05])
    base = M.auc(d)
    one_miss = M.auc(np.append(d, np.inf))
    two_miss = M.auc(np.append(d, [np.inf, np.inf]))
    assert base > one_miss > two_miss > 0
    # a miss weighs as much as a distance beyond the threshold
    assert one_miss == pytest.approx(M.auc(np.append(d, 0.5)))
    assert M.auc([np.inf, np.inf]) == 0.0
    assert M.auc([]) == 0.0


def test_auc_matches_brute_force_toolbox_formula():
    rng = np.random.default_rng(7)
    for n in (1, 2, 5, 40, 300):
        d = np.abs(rng.normal(0.0, 0.06, size=n))
        d[rng.random(n) < 0.1] = np.inf
        d[rng.random(n) < 0.1] = 0.0
        for max_d in (0.1, 0.05):
            assert M.auc(d, max_d) == pytest.approx(brute_vocap_auc(d, max_d), abs=1e-6)


def test_fast_add_adds_match_brute_force_loops(monkeypatch):
    rng = np.random.default_rng(3)
    pts = rng.uniform(-0.06, 0.06, size=(150, 3))
    gt = random_poses(rng, 24)
    est = np.concatenate([perturbed(rng, gt[:12], 0.05, 0.005), random_poses(rng, 12)])  # good and bad
    add, adds = M.add_distance(est, gt, pts), M.adds_distance(est, gt, pts)
    assert np.allclose(add, brute_add(est, gt, pts), atol=1e-9)
    assert np.allclose(adds, brute_adds(est, gt, pts), atol=1e-9)
    add2, adds2 = M.add_and_adds(est, gt, pts)
    assert np.allclose(add2, add, atol=1e-12) and np.array_equal(adds2, adds)
    assert np.all(adds <= add + 1e-12)
    # chunk boundaries do not change anything
    monkeypatch.setattr(M, "_CHUNK_POINTS", 400)
    assert np.array_equal(M.add_distance(est, gt, pts), add)
    assert np.allclose(M.adds_distance(est, gt, pts, workers=1), adds, atol=1e-15)


def test_misses_are_infinite_and_counted():
    pts = CUBE
    gt = np.stack([make_pose(np.eye(3), [0, 0, 1])] * 3)
    est = gt.copy()
    est[1] = np.nan
    est[2, :3, 3] += [0.0, 0.0, 0.03]
    for f in (M.add_distance, M.adds_distance):
        d = f(est, gt, pts)
        assert d[0] == 0.0 and np.isinf(d[1]) and d[2] == pytest.approx(0.03)
    assert np.isinf(M.rotation_error_deg(est, gt)[1]) and np.isinf(M.translation_error(est, gt)[1])
    errors = M.instance_errors([1, 1, 1], est, gt, {1: pts})
    row = M.class_scores(errors, "x")
    assert row.misses == 1 and row.instances == 3
    # sorted [0, .03, inf], acc [1/3, 2/3, 1]: .03 * 2/3 + .07 * 2/3 = .0666.. -> 66.67
    assert row.auc_add == pytest.approx(200.0 / 3.0)
    assert row.adds_under == pytest.approx(100.0 / 3.0)


def test_score_table_per_class_then_all_pooled():
    rng = np.random.default_rng(5)
    pts = rng.uniform(-0.05, 0.05, size=(80, 3))
    ids = np.array([14, 2, 14, 2, 2, 21])
    gt = random_poses(rng, 6)
    est = perturbed(rng, gt, 0.1, 0.01)
    est[3] = np.nan
    errors = M.instance_errors(ids, est, gt, {2: pts, 14: pts, 21: pts})
    assert [r.name for r in M.score_table(errors)] == ["003_cracker_box", "025_mug", "061_foam_brick", "ALL"]
    table = M.score_table(errors, mean_row=True)
    assert [r.name for r in table] == ["003_cracker_box", "025_mug", "061_foam_brick", M.OBJECT_MEAN, "ALL"]
    assert [r.instances for r in table] == [3, 2, 1, 6, 6]
    assert table[-1].auc_add == pytest.approx(M.auc(errors.add))
    # the object mean weighs each class once: (AUC of 3 instances + of 2 + of 1) / 3
    assert table[3].auc_add == pytest.approx(np.mean([M.auc(errors.add[ids == c]) for c in (2, 14, 21)]))
    assert table[3].auc_add != pytest.approx(table[-1].auc_add)
    # the table's columns come from one list; rows carry the scores by name
    assert [c.column for c in M.score_columns(errors)] == ["ADD", "ADD-S", "ADD(-S)", "ADD-S<2cm", "ADD(-S)<2cm", "ADD(-S)<0.1d"]
    assert table[0].scores["auc_adds"] == table[0].auc_adds and table[0].to_json()["auc_adds"] == table[0].auc_adds
    assert table[0].auc_adds == pytest.approx(M.auc(errors.adds[ids == 2]))
    assert table[0].misses == 1 and table[-1].misses == 1
    # ycbv convention: only the foam brick uses ADD-S in ADD(-S)
    assert np.array_equal(errors.add_or_adds, np.where(ids == 21, errors.adds, errors.add))


def test_bad_inputs_are_named():
    with pytest.raises(BadInputError, match="T_est"):
        M.add_distance(np.eye(4)[None].repeat(2, 0), np.eye(4), CUBE)
    with pytest.raises(BadInputError, match="points"):
        M.adds_distance(np.eye(4), np.eye(4), np.zeros((5, 2)))
    with pytest.raises(BadInputError, match="distances"):
        M.auc([0.1, np.nan])
    with pytest.raises(BadInputError, match="model_points"):
        M.instance_errors([3], np.eye(4)[None], np.eye(4)[None], {1: CUBE})


def test_linemod_diameter_share_and_set_symmetries():
    """ADD(-S) < 10% of the diameter per object and ALL, with the ADD-S flags of a non-YCB object set."""
    from ycbvideo.eval.metrics import instance_errors, score_table
    from ycbvideo.models.objects import ObjectInfo, ObjectSet

    ring = np.stack([np.cos(t := np.linspace(0, 2 * np.pi, 200, endpoint=False)), np.sin(t), np.zeros_like(t)], 1) * 0.05
    objects = ObjectSet([ObjectInfo(3, "ring", symmetric=True, diameter=0.1), ObjectInfo(7, "stick")], "test")
    stick = np.stack([np.linspace(-0.1, 0.1, 50), np.zeros(50), np.zeros(50)], 1)
    gt = np.tile(np.eye(4), (4, 1, 1))
    gt[:, 2, 3] = 0.8
    est = gt.copy()
    spin = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])  # a quarter turn: ADD-S 0 for the ring
    est[0, :3, :3] = spin
    est[1, :3, 3] += [0, 0, 0.012]  # 12 mm off its plane: ADD-S 12 mm > 10% of the ring's diameter
    est[2, :3, 3] += [0.015, 0, 0]  # 15 mm < 20 mm = 10% of the stick's (from its points: 0.2 m)
    est[3] = np.nan  # a miss
    errors = instance_errors(np.array([3, 3, 7, 7]), est, gt, {3: ring, 7: stick}, objects)
    np.testing.assert_allclose(errors.add_or_adds[:3], [errors.adds[0], errors.adds[1], errors.add[2]])
    assert errors.adds[0] < 1e-3 < errors.add[0]
    np.testing.assert_allclose(errors.diameter, [0.1, 0.1, 0.2, 0.2])
    rows = {r.name: r for r in score_table(errors, objects=objects)}
    assert rows["ring"].add_or_adds_under_diameter == pytest.approx(50.0)
    assert rows["stick"].add_or_adds_under_diameter == pytest.approx(50.0)
    assert rows["ALL"].add_or_adds_under_diameter == pytest.approx(50.0)


def test_adds_of_many_poses_is_the_kd_tree_answer_to_the_bit():
    """Enough poses for the grid search (ycbvideo.geometry.nearest): ADD and ADD-S equal the per-class cKDTree
    computation on the same model-frame points (moved as nearest.moved_points documents) bit for bit, and
    the brute force to 1e-15 m."""
    from scipy.spatial import cKDTree

    from ycbvideo.geometry.nearest import moved_points

    rng = np.random.default_rng(11)
    pts = rng.uniform(-1, 1, size=(1500, 3)) * [0.04, 0.06, 0.02]
    n = 60
    gt = np.stack([make_pose(axis_angle_to_matrix(rng.normal(size=3)), [0, 0, 0.8]) for _ in range(n)])
    est = gt.copy()
    for i in range(n):
        est[i, :3, :3] = axis_angle_to_matrix(rng.normal(size=3) * (1.0 if i % 10 == 0 else 0.08)) @ gt[i, :3, :3]
        est[i, :3, 3] += rng.normal(size=3) * (0.1 if i % 10 == 0 else 0.01)
    add, adds = M.add_and_adds(est, gt, pts)
    R_est_T = np.transpose(est[:, :3, :3], (0, 2, 1))
    q = moved_points(R_est_T @ gt[:, :3, :3], np.einsum("nij,nj->ni", R_est_T, gt[:, :3, 3] - est[:, :3, 3]), pts)
    kd = cKDTree(pts).query(q.reshape(-1, 3))[0].reshape(n, -1).mean(axis=1)
    assert np.array_equal(adds, kd)
    assert np.array_equal(add, np.linalg.norm(q - pts[None], axis=-1).mean(axis=1))
    assert np.allclose(adds[:5], brute_adds(est[:5], gt[:5], pts), rtol=0, atol=1e-15)
    assert np.allclose(add, M.add_distance(est, gt, pts), rtol=0, atol=1e-15)
