"""First-frame SDF refinement: synthetic proxies and the real YCB-Video frame."""

from __future__ import annotations

import numpy as np
import pytest

from annotate.plane import fit_support_plane, plane_distance
from annotate.refine import RefineConfig, refine_frame, refine_poses
from ycbvideo.errors import BadInputError
from ycbvideo.eval.metrics import add_distance, adds_distance
from ycbvideo.formats.native import read_frame
from ycbvideo.geometry import axis_angle_to_matrix, perturb_pose
from ycbvideo.models.sdf import model_sdf

from tests.helpers.annotate_scenes import K_SMALL, cam_poses, orbit, proxy_scene, render_depth


def offset_pose(T: np.ndarray, rng: np.random.Generator, translation: float, angle: float) -> np.ndarray:
    """T moved by exactly ``translation`` (m) in a random direction and rotated by exactly ``angle``."""
    d, a = rng.normal(size=3), rng.normal(size=3)
    out = np.array(T, dtype=np.float64)
    out[:3, :3] = out[:3, :3] @ axis_angle_to_matrix(a / np.linalg.norm(a) * angle)
    out[:3, 3] += d / np.linalg.norm(d) * translation
    return out


@pytest.fixture(scope="module")
def scene():
    return proxy_scene()


def test_support_plane_ransac():
    rng = np.random.default_rng(0)
    n = np.array([0.1, -0.8, -0.5])
    n /= np.linalg.norm(n)
    base = rng.uniform(-0.3, 0.3, size=(3000, 3))
    table = base - np.outer(base @ n + 0.6, n) + rng.normal(scale=0.001, size=(3000, 3))  # n.p + 0.6 = 0
    clutter = rng.uniform(-0.3, 0.3, size=(1000, 3)) + [0, 0, 0.8]
    plane, inl = fit_support_plane(np.vstack([table, clutter]), rng, threshold=0.004)
    np.testing.assert_allclose(plane, np.append(n, 0.6), atol=2e-3)  # oriented towards the origin
    assert inl[:3000].mean() > 0.95 and inl[3000:].mean() < 0.05
    assert plane_distance(plane, np.zeros((1, 3)))[0] > 0
    with pytest.raises(BadInputError):
        fit_support_plane(np.zeros((2, 3)), rng)


def test_refine_recovers_synthetic_poses(scene):
    """Boxes and a cylinder in ray-cast depth with 1 mm noise, started 1.5 cm and 8 degrees away."""
    T_wc = orbit(5)[1]
    depth = render_depth(scene, T_wc, noise=0.001, rng=np.random.default_rng(1))
    truth = cam_poses(scene, T_wc)
    names = ["036_wood_block", "003_cracker_box", "002_master_chef_can", "004_sugar_box"]  # labels only
    grids = dict(zip(names, scene.grids))
    pts = scene.sample_points(4000)  # dense enough for ADD-S on the cylinder
    rng = np.random.default_rng(2)
    init = {n: offset_pose(T, rng, 0.015, np.deg2rad(8)) for n, T in zip(names, truth)}
    res = refine_frame(depth, K_SMALL, grids, init, RefineConfig(pixel_stride=1), rng=np.random.default_rng(3))
    for i, n in enumerate(names):
        dist = adds_distance if n == "002_master_chef_can" else add_distance  # the cylinder spins freely
        before = add_distance(init[n], truth[i], pts[i])[0]
        after = dist(res[n].T_cam_from_obj, truth[i], pts[i])[0]
        assert before > 0.01 and after < 0.002, (n, before, after)
        assert res[n].rms < 0.002 and res[n].inliers > 100


def test_refine_bad_input(scene):
    with pytest.raises(BadInputError, match="no SDF grid"):
        refine_poses(np.zeros((10, 3)), {}, {"025_mug": np.eye(4)})
    with pytest.raises(BadInputError, match="poses"):
        refine_poses(np.zeros((10, 3)), {"025_mug": scene.grids[0]}, {"025_mug": np.eye(3)})


@pytest.fixture(scope="module")
def real_setup(real_frame_prefix, real_models, tmp_path_factory):
    frame = read_frame(real_frame_prefix, vertmap=False)
    cache = tmp_path_factory.mktemp("sdf")
    grids = {o.name: model_sdf(real_models[o.name], cache, voxel_size=0.002, margin=0.03) for o in frame.objects}
    return frame, grids


def _check_real(frame, grids, real_models, init):
    res = refine_frame(frame.depth, frame.K, grids, init, rng=np.random.default_rng(0))
    errors = {}
    for o in frame.objects:
        pts = real_models[o.name].points
        T = res[o.name].T_cam_from_obj
        errors[o.name] = (add_distance(T, o.T_cam_from_obj, pts)[0], adds_distance(T, o.T_cam_from_obj, pts)[0])
    # the gelatin box and the foam brick are pinned by the depth: ADD < 3 mm. The mug's handle is hidden
    # behind its body in this frame, so its rotation about its axis is not in the depth; its ADD-S (the
    # BOP convention for 025_mug) must be < 3 mm.
    assert errors["009_gelatin_box"][0] < 0.003, errors
    assert errors["061_foam_brick"][0] < 0.003, errors
    assert errors["025_mug"][1] < 0.003, errors
    return errors


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_real_frame_refinement_from_perturbed_poses(real_setup, real_models, seed):
    frame, grids = real_setup
    rng = np.random.default_rng(seed)
    init = {o.name: perturb_pose(o.T_cam_from_obj, rng, 0.015, np.deg2rad(8)) for o in frame.objects}
    _check_real(frame, grids, real_models, init)


@pytest.mark.parametrize("seed", [102, 109])  # two starts that a single-start refinement loses the mug from
def test_real_frame_refinement_at_full_offset(real_setup, real_models, seed):
    frame, grids = real_setup
    rng = np.random.default_rng(seed)
    init = {o.name: offset_pose(o.T_cam_from_obj, rng, 0.015, np.deg2rad(8)) for o in frame.objects}
    _check_real(frame, grids, real_models, init)
