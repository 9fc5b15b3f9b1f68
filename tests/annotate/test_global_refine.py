"""Global refinement: drift injected into tracked camera poses and errors in the object configuration
are removed by refining cameras and objects together."""

from __future__ import annotations

import numpy as np
import pytest

from annotate.gauss_newton import increment_pose
from annotate.global_refine import GlobalConfig, _NormalBlocks, _solve_schur, global_refine
from annotate.tracking import SceneModel, TrackingConfig, track_sequence
from ycbvideo.errors import BadInputError
from ycbvideo.eval.metrics import add_distance
from ycbvideo.geometry import DepthSampler, inverse, perturb_pose

from tests.helpers.annotate_scenes import K_SMALL, SIZE_SMALL, orbit, proxy_scene, render_depth

N_FRAMES = 24


@pytest.fixture(scope="module")
def video():
    sc = proxy_scene()
    cams = orbit(N_FRAMES, sweep=1.2)
    rng = np.random.default_rng(0)
    depths = [render_depth(sc, c, noise=0.001, rng=rng) for c in cams]
    T_c0_from_w = inverse(cams[0])
    n = T_c0_from_w[:3, :3] @ np.array([0.0, 0.0, 1.0])
    plane = np.append(n, -n @ T_c0_from_w[:3, 3])
    truth_cams = np.stack([T_c0_from_w @ c for c in cams])
    truth_objs = [T_c0_from_w @ T for T in sc.T_world_from_obj]
    sampler = DepthSampler.of(K_SMALL, SIZE_SMALL[1], SIZE_SMALL[0], 2)
    pts = [sampler.points(d) for d in depths]
    return sc, depths, pts, plane, truth_cams, truth_objs


def add_errors(sc, cams, objs, truth_cams, truth_objs) -> np.ndarray:
    """ADD (m) of every object in every frame, poses T_cam_from_obj = T_world_from_cam^-1 T_world_from_obj."""
    samples = sc.sample_points()
    out = []
    for j in range(len(objs)):
        est = np.stack([inverse(T) @ objs[j] for T in cams])
        gt = np.stack([inverse(T) @ truth_objs[j] for T in truth_cams])
        out.append(add_distance(est, gt, samples[j]))
    return np.concatenate(out)


def test_global_refinement_removes_injected_drift(video):
    sc, _, pts, plane, truth_cams, truth_objs = video
    rng = np.random.default_rng(1)
    objs = [perturb_pose(T, rng, 0.005, np.deg2rad(3)) for T in truth_objs]
    drift = np.array([0.006, -0.004, 0.003, 0.01, -0.015, 0.01])  # grows linearly to 8 mm and 1 degree
    cams = np.stack([T @ increment_pose(drift * k / (N_FRAMES - 1)) for k, T in enumerate(truth_cams)])
    before = add_errors(sc, cams, objs, truth_cams, truth_objs)
    res = global_refine(pts, SceneModel(sc.grids, objs, plane), cams)
    after = add_errors(sc, res.T_world_from_cam, list(res.T_world_from_obj), truth_cams, truth_objs)
    assert before.mean() > 0.004
    assert after.mean() < 0.0005 and after.max() < 0.0012, (before.mean(), after.mean(), after.max())
    np.testing.assert_array_equal(res.T_world_from_cam[0], cams[0])  # the gauge frame is held
    assert res.cost[-1] < 0.1 * res.cost[0] and all(np.diff(res.cost[:2]) <= 0)
    assert np.all(res.rms < 0.0015) and res.inliers.min() > 300


def test_global_refinement_after_tracking(video):
    """Tracking from a wrong object configuration, then global refinement."""
    sc, depths, pts, plane, truth_cams, truth_objs = video
    rng = np.random.default_rng(2)
    objs = [perturb_pose(T, rng, 0.004, np.deg2rad(2)) for T in truth_objs]
    scene = SceneModel(sc.grids, objs, plane)
    tracked = track_sequence(depths, K_SMALL, scene, TrackingConfig(pixel_stride=2))
    before = add_errors(sc, tracked.T_world_from_cam, objs, truth_cams, truth_objs)
    res = global_refine(pts, scene, tracked.T_world_from_cam, GlobalConfig(outer_iterations=3))
    after = add_errors(sc, res.T_world_from_cam, list(res.T_world_from_obj), truth_cams, truth_objs)
    assert after.mean() < 0.4 * before.mean() and after.mean() < 0.0006, (before.mean(), after.mean())


def test_schur_solve_matches_dense_solve():
    """The camera-eliminated solve equals solving the whole normal equations densely."""
    rng = np.random.default_rng(3)
    F, J = 4, 3
    rows = []
    for k in range(F):
        for j in range(J):
            Jc, Jo = rng.normal(size=(20, 6)), rng.normal(size=(20, 6))
            rows.append((k, j, Jc, Jo, rng.normal(size=20)))
    Hcc, Hoo, Hco = np.zeros((F, 6, 6)), np.zeros((J, 6, 6)), np.zeros((F, J, 6, 6))
    bc, bo = np.zeros((F, 6)), np.zeros((J, 6))
    n = 6 * (F + J)
    H, b = np.zeros((n, n)), np.zeros(n)
    for k, j, Jc, Jo, r in rows:
        Hcc[k] += Jc.T @ Jc
        Hoo[j] += Jo.T @ Jo
        Hco[k, j] += Jc.T @ Jo
        bc[k] += Jc.T @ r
        bo[j] += Jo.T @ r
        full = np.zeros((20, n))
        full[:, 6 * k: 6 * k + 6] = Jc
        full[:, 6 * (F + j): 6 * (F + j) + 6] = Jo
        H += full.T @ full
        b += full.T @ r
    d_cam, d_obj = _solve_schur(_NormalBlocks(Hcc, Hoo, Hco, bc, bo), 0.0, fixed=0)
    keep = np.r_[6:n]  # camera 0 held
    dense = -np.linalg.solve(H[np.ix_(keep, keep)], b[keep])
    np.testing.assert_allclose(np.concatenate([d_cam[1:].ravel(), d_obj.ravel()]), dense, rtol=1e-8, atol=1e-10)
    assert np.all(d_cam[0] == 0)


def test_bad_input(video):
    sc, _, pts, plane, truth_cams, truth_objs = video
    scene = SceneModel(sc.grids, truth_objs, plane)
    with pytest.raises(BadInputError, match="point sets"):
        global_refine(pts[:3], scene, truth_cams)
    with pytest.raises(BadInputError, match="fixed_frame"):
        global_refine(pts, scene, truth_cams, GlobalConfig(fixed_frame=99))


def test_progress_bar_names_the_stage_and_leaves_the_result_alone(video, capsys):
    """With progress on, one named line per re-association round (off a terminal) and the same poses."""
    sc, _, pts, plane, truth_cams, truth_objs = video
    cfg = GlobalConfig(outer_iterations=2, inner_iterations=1)
    scene = SceneModel(sc.grids, list(truth_objs), plane)
    quiet = global_refine(pts[:6], scene, truth_cams[:6], cfg)
    capsys.readouterr()
    shown = global_refine(pts[:6], scene, truth_cams[:6], cfg, progress=True)
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("global refinement")]
    assert lines[-1].startswith("global refinement: 100% 2/2") and "cost=" in lines[-1], lines
    np.testing.assert_array_equal(shown.T_world_from_cam, quiet.T_world_from_cam)
