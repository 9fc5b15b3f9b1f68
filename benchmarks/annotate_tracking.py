"""Benchmark: camera tracking at 640 x 480 (annotate.tracking) against open3d point-to-plane ICP tracking.

The same synthetic video for both: the test proxies (three boxes and a cylinder on a table, from
tests/helpers/annotate_scenes.py) ray-cast along a smooth orbit at 640 x 480 with 1 mm Gaussian depth
noise. Both trackers know the true object configuration (world = first camera frame) and start every
frame from the previous pose at constant velocity.

- ours: SDF tracking, depth sampled every 4th pixel (TrackingConfig defaults);
- baseline: open3d ``registration_icp`` point-to-plane, the same sampled points (source) against dense
  surface samples of the objects and the table patch under them (target, normals from the meshes), max
  correspondence distance 1.5 cm, 10 iterations.

Printed: frames/s of each (and the ratio), mean and max camera translation error, mean and max ADD of the
objects over all frames. Rendering the depth is not timed.

Run: python benchmarks/annotate_tracking.py [--frames 120]
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
# benchmarks/annotate.py is named like the package: keep this folder off the import path
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != REPO / "benchmarks"]
sys.path.insert(0, str(REPO))  # the test scenes (tests/helpers/annotate_scenes.py: proxies, ray-cast depth)

from tests.helpers.annotate_scenes import orbit, proxy_scene, render_depth  # noqa: E402

from annotate.tracking import SceneModel, TrackingConfig, predict_pose, track_sequence  # noqa: E402
from ycbvideo.eval.metrics import add_distance  # noqa: E402
from ycbvideo.geometry import DepthSampler, inverse  # noqa: E402

K = np.array([[600.0, 0.0, 319.5], [0.0, 600.0, 239.5], [0.0, 0.0, 1.0]])
SIZE = (480, 640)


def icp_track(depths, target, config: TrackingConfig, max_distance: float = 0.015, iterations: int = 10,
              K: np.ndarray = K, size: tuple[int, int] = SIZE) -> np.ndarray:
    """(F, 4, 4) T_world_from_cam by open3d point-to-plane ICP of each frame's points (depth sampled every
    ``config.pixel_stride`` pixels; ``size`` = (height, width)) onto ``target``, each frame from the
    previous pose at constant velocity, the first from the identity (world = first camera frame)."""
    import open3d as o3d

    reg = o3d.pipelines.registration
    sampler = DepthSampler.of(K, size[1], size[0], config.pixel_stride)
    criteria = reg.ICPConvergenceCriteria(max_iteration=iterations)
    poses: list[np.ndarray] = []
    for k, depth in enumerate(depths):
        start = np.eye(4) if k == 0 else predict_pose(poses)
        src = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(sampler.points(depth)))
        res = reg.registration_icp(src, target, max_distance, start, reg.TransformationEstimationPointToPlane(), criteria)
        poses.append(np.asarray(res.transformation))
    return np.stack(poses)


def icp_target(meshes, T_c0_from_obj, T_c0_from_table: np.ndarray, half_size: float = 0.2):
    """Dense surface samples (2 mm apart) of the objects (trimesh meshes, model frame, at the 4x4 poses
    ``T_c0_from_obj``) and a square table patch (z = 0 of ``T_c0_from_table``, ``half_size`` m either side
    of its origin), with normals, first-camera frame."""
    import open3d as o3d
    import trimesh

    pts, nrm = [], []
    for m, Tw in zip(meshes, T_c0_from_obj):
        p, face = trimesh.sample.sample_surface_even(m, int(m.area / 4e-6), seed=0)
        pts.append(p @ Tw[:3, :3].T + Tw[:3, 3])
        nrm.append(m.face_normals[face] @ Tw[:3, :3].T)
    g = np.arange(-half_size, half_size, 0.002)
    xy = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    table = np.c_[xy, np.zeros(len(xy))]
    pts.append(table @ T_c0_from_table[:3, :3].T + T_c0_from_table[:3, 3])
    nrm.append(np.tile(T_c0_from_table[:3, :3] @ [0.0, 0.0, 1.0], (len(xy), 1)))
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.vstack(pts)))
    pc.normals = o3d.utility.Vector3dVector(np.vstack(nrm))
    return pc


def errors(sc, cams, truth_cams, T_world_from_obj) -> tuple[float, float, float, float]:
    """(mean, max camera translation error; mean, max ADD over frames and objects), metres."""
    t = np.linalg.norm(cams[:, :3, 3] - truth_cams[:, :3, 3], axis=1)
    samples = sc.sample_points()
    adds = []
    for j, Tw in enumerate(T_world_from_obj):
        est = np.stack([inverse(T) @ Tw for T in cams])
        gt = np.stack([inverse(T) @ Tw for T in truth_cams])
        adds.append(add_distance(est, gt, samples[j]))
    a = np.concatenate(adds)
    return float(t.mean()), float(t.max()), float(a.mean()), float(a.max())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=120)
    args = ap.parse_args()
    sc = proxy_scene()
    cams = orbit(args.frames, sweep=1.2)
    rng = np.random.default_rng(0)
    depths = [render_depth(sc, c, K, SIZE, noise=0.001, rng=rng) for c in cams]
    T_c0_from_w = inverse(cams[0])
    n = T_c0_from_w[:3, :3] @ np.array([0.0, 0.0, 1.0])
    plane = np.append(n, -n @ T_c0_from_w[:3, 3])
    objs = [T_c0_from_w @ T for T in sc.T_world_from_obj]
    scene = SceneModel(sc.grids, objs, plane)
    truth = np.stack([T_c0_from_w @ c for c in cams])
    config = TrackingConfig()
    target = icp_target(sc.meshes, objs, T_c0_from_w)
    track_sequence(depths[:3], K, scene, config)  # warm-up (imports, caches)
    icp_track(depths[:3], target, config)

    t0 = time.perf_counter()
    ours = track_sequence(depths, K, scene, config).T_world_from_cam
    t_ours = time.perf_counter() - t0
    t0 = time.perf_counter()
    icp = icp_track(depths, target, config)
    t_icp = time.perf_counter() - t0

    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores; load avg {os.getloadavg()[0]:.1f}")
    print(f"{args.frames} frames at {SIZE[1]}x{SIZE[0]}, depth every {config.pixel_stride}th pixel, 4 objects + table")
    for name, poses, dt in (("sdf tracking (ours)", ours, t_ours), ("open3d p2plane ICP", icp, t_icp)):
        tm, tx, am, ax = errors(sc, poses, truth, objs)
        print(f"{name:22s} {args.frames / dt:6.1f} frames/s ({1000 * dt / args.frames:5.1f} ms/frame)  "
              f"camera error mean {tm * 1000:.2f} max {tx * 1000:.2f} mm  ADD mean {am * 1000:.2f} max {ax * 1000:.2f} mm")
    print(f"speed ratio ours / ICP: {t_icp / t_ours:.2f}x")


if __name__ == "__main__":
    main()
