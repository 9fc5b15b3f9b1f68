"""Benchmark: every metric (ADD, ADD-S, rotation, translation) for 13,000 poses on 2,620-point models.

The fast path (ycbvideo.eval.metrics.instance_errors: one KD-tree per class, batched queries) against two
per-pose loops measured on a subset and extrapolated linearly to the full count (said in the output):

- brute force: per pose, all pairwise distances between the two posed point sets (numpy, one pose at
  a time), the closest per ground-truth point;
- per-pose KD-tree: a new cKDTree over each pose's estimated points, as the YCB-Video toolbox's ``adi``
  (KDTreeSearcher + knnsearch per pose).

Also times reading the ground truth (poses and classes only) of 2,949 meta.mat files, using the real
sample frame's meta (same file each time, so from the page cache).

Run: python benchmarks/eval.py [--n 13000] [--subset 200]
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from ycbvideo.eval.metrics import instance_errors
from ycbvideo.geometry import axis_angle_to_matrix, make_pose

REPO = Path(__file__).resolve().parents[1]
SAMPLE = REPO.parent / "shared" / "data" / "ycbv_sample"


def model_points(n_points: int, rng: np.random.Generator) -> dict[int, np.ndarray]:
    """The sample's real points.xyz (2,620 points) where present, else random surface points of boxes."""
    from ycbvideo.models.classes import class_id

    models = {}
    if (SAMPLE / "models").is_dir():
        for folder in sorted((SAMPLE / "models").iterdir()):
            if (folder / "points.xyz").is_file():
                models[class_id(folder.name)] = np.loadtxt(folder / "points.xyz")[:n_points]
    if not models:
        for c in (8, 14, 21):
            p = rng.uniform(-1, 1, size=(n_points, 3))
            p /= np.abs(p).max(axis=1, keepdims=True)
            models[c] = p * rng.uniform(0.03, 0.1, size=3)
    return models


def make_poses(n: int, classes: list[int], rng: np.random.Generator):
    """Ground truth in front of the camera; estimates mostly within ~1-3 cm / ~5 deg, 10% far off."""
    ids = rng.choice(classes, size=n)
    gt = np.stack([make_pose(axis_angle_to_matrix(rng.normal(size=3)), [0, 0, 0.8] + rng.normal(size=3) * 0.1)
                   for _ in range(n)])
    est = gt.copy()
    for i in range(n):
        bad = rng.random() < 0.1
        est[i, :3, :3] = axis_angle_to_matrix(rng.normal(size=3) * (1.0 if bad else 0.08)) @ gt[i, :3, :3]
        est[i, :3, 3] += rng.normal(size=3) * (0.1 if bad else 0.01)
    return ids, est, gt


def per_pose_loop(ids, est, gt, models, nearest):
    """(n, 2) ADD and ADD-S, one pose at a time; ``nearest(pe, pg)`` gives each pg point's closest-pe distance."""
    out = np.empty((len(ids), 2))
    for i in range(len(ids)):
        pts = models[int(ids[i])]
        pe = pts @ est[i, :3, :3].T + est[i, :3, 3]
        pg = pts @ gt[i, :3, :3].T + gt[i, :3, 3]
        out[i] = np.linalg.norm(pe - pg, axis=1).mean(), nearest(pe, pg).mean()
    return out


def brute_nearest(pe, pg):
    """All pairwise distances, the minimum per ground-truth point."""
    d2 = (pg * pg).sum(1)[:, None] + (pe * pe).sum(1)[None, :] - 2.0 * pg @ pe.T
    return np.sqrt(np.maximum(d2.min(axis=1), 0.0))


def kdtree_nearest(pe, pg):
    """A new KD-tree over the estimated points (the toolbox's KDTreeSearcher + knnsearch)."""
    return cKDTree(pe).query(pg, k=1)[0]


def timed(f, *args):
    t = time.perf_counter()
    r = f(*args)
    return r, time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=13000)
    ap.add_argument("--subset", type=int, default=200)
    ap.add_argument("--points", type=int, default=2620)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    models = model_points(args.points, rng)
    ids, est, gt = make_poses(args.n, sorted(models), rng)
    print(f"{args.n} poses, classes {sorted(models)}, {min(len(p) for p in models.values())} points per model; "
          f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")

    errors, t_fast = timed(instance_errors, ids, est, gt, models)
    print(f"fast (instance_errors: ADD, ADD-S, rot, trans): {t_fast:.2f} s  ({t_fast / args.n * 1e3:.3f} ms/pose)")

    sub = slice(0, args.subset)
    brute, t_brute = timed(per_pose_loop, ids[sub], est[sub], gt[sub], models, brute_nearest)
    kd, t_kd = timed(per_pose_loop, ids[sub], est[sub], gt[sub], models, kdtree_nearest)
    scale = args.n / args.subset
    diff_b = max(np.abs(brute[:, 0] - errors.add[sub]).max(), np.abs(brute[:, 1] - errors.adds[sub]).max())
    diff_k = max(np.abs(kd[:, 0] - errors.add[sub]).max(), np.abs(kd[:, 1] - errors.adds[sub]).max())
    print(f"brute-force loop: {t_brute:.2f} s on {args.subset} poses -> {t_brute * scale:.1f} s extrapolated to "
          f"{args.n}; ratio {t_brute * scale / t_fast:.1f}x; max |diff| {diff_b:.2e} m")
    print(f"per-pose KD-tree loop (toolbox style): {t_kd:.2f} s on {args.subset} -> {t_kd * scale:.1f} s "
          f"extrapolated; ratio {t_kd * scale / t_fast:.1f}x; max |diff| {diff_k:.2e} m")

    if (SAMPLE / "data" / "0000" / "000001-meta.mat").is_file():
        end_to_end(rng)


def end_to_end(rng: np.random.Generator) -> None:
    """``run_evaluation`` on the real keyframe.txt (2,949 keys), each key's meta a link to the real sample
    meta (3 objects), predictions = ground truth + noise as JSON lines; with the full report written."""
    import tempfile

    from ycbvideo.eval.evaluate import EvalConfig, run_evaluation
    from ycbvideo.eval.predictions import PredictedObject, write_predictions
    from ycbvideo.formats.image_sets import read_frame_list
    from ycbvideo.formats.native import read_meta

    meta_path = SAMPLE / "data" / "0000" / "000001-meta.mat"
    meta = read_meta(meta_path, vertmap=False)
    keys = read_frame_list(SAMPLE / "image_sets" / "keyframe.txt")
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "root"
        for k in keys:
            (root / "data" / k).parent.mkdir(parents=True, exist_ok=True)
            (root / "data" / f"{k}-meta.mat").symlink_to(meta_path)
        (root / "models").symlink_to(SAMPLE / "models")
        (root / "image_sets").symlink_to(SAMPLE / "image_sets")
        preds = {}
        for k in keys:
            objs = []
            for c, T in zip(meta["cls_indexes"], meta["poses"]):
                E = T.copy()
                E[:3, :3] = axis_angle_to_matrix(rng.normal(size=3) * 0.05) @ T[:3, :3]
                E[:3, 3] += rng.normal(size=3) * 0.01
                objs.append(PredictedObject(int(c), 1.0, E))
            preds[k] = objs
        write_predictions(Path(tmp) / "p.jsonl", preds)
        config = EvalConfig(dataset=str(root), predictions=str(Path(tmp) / "p.jsonl"), out=str(Path(tmp) / "report"))
        result, t_all = timed(run_evaluation, config)
        print(f"end to end (ycbv eval): {len(keys)} keyframes, {len(result.errors)} objects, report written: "
              f"{t_all:.2f} s; ALL ADD-S AUC {result.table[-1].auc_adds:.1f}")


if __name__ == "__main__":
    main()
