"""Benchmark: ``ycbv eval`` end to end on a test-set-shaped root, against a baseline revision in the same run,
and (``--metrics``) every metric for 13,000 poses against per-pose loops.

End to end (the default): build_fixture makes a root shaped as the YCB-Video test set (2,949 keyframes, 14,038
objects, 13,863 predictions as our CSV and as a toolbox MAT folder); each case runs in a fresh interpreter, this
working tree's ``ycbvideo`` and, with ``--baseline REV``, that revision's (extracted by ``git archive``, the
working tree untouched), alternating; CPU seconds of all threads, the stages (reading the predictions, the
ground truth, the metrics) and a digest of table.csv + errors.csv (equal digests: the same report to the byte).

``--metrics``: the fast path (ycbvideo.eval.metrics.instance_errors: one KD-tree per class, batched queries)
against two per-pose loops measured on a subset and extrapolated linearly to the full count (said in the output):

- brute force: per pose, all pairwise distances between the two posed point sets (numpy, one pose at
  a time), the closest per ground-truth point;
- per-pose KD-tree: a new cKDTree over each pose's estimated points, as the YCB-Video toolbox's ``adi``
  (KDTreeSearcher + knnsearch per pose).

Run: python benchmarks/eval.py [--baseline REV] [--repeats 3] [--metrics [--n 13000] [--subset 200]] [--no-end-to-end]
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


def metric_loops(args: argparse.Namespace) -> None:
    """instance_errors against the two per-pose loops (subset timed, extrapolated linearly)."""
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



def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=13000)
    ap.add_argument("--subset", type=int, default=200)
    ap.add_argument("--points", type=int, default=2620)
    ap.add_argument("--baseline", default=None, help="git revision whose ycbvideo/ the end-to-end runs compare against")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--metrics", action="store_true", help="also the metric micro-benchmark (fast vs per-pose loops)")
    ap.add_argument("--no-end-to-end", action="store_true")
    args = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    if args.metrics:
        metric_loops(args)
    if (SAMPLE / "data" / "0000" / "000001-meta.mat").is_file() and not args.no_end_to_end:
        end_to_end(args.baseline, args.repeats)


#: The issue's figures for the YCB-Video test set: 2,949 keyframes, 14,025 objects, 13,861 predictions.
OBJECTS_PER_TEMPLATE = (5,) * 19 + (4,) * 6  # 25 meta templates, 4.76 objects per frame on average
PREDICTED_SHARE = 13861 / 14025


def build_fixture(folder: Path, seed: int = 0) -> dict[str, int]:
    """A YCB-Video root shaped like the test set, in ``folder``: ``root/`` with the real keyframe.txt (2,949
    keys), 21 model folders (each class's points.xyz a link to one of the sample's three real 2,620-point
    files), each key's meta.mat a link to one of 25 meta files (4 or 5 distinct classes at random poses, the
    sample's vertmap inside, as real metas carry one: 14,035 objects); ``predictions.csv`` (our CSV: ground
    truth + ~1 cm / ~3 deg noise for 98.8 % of the objects, scores random) and ``results/`` (the same as a
    toolbox result folder, one %06d.mat per keyframe with poses N x 7 and rois N x 7). Returns the counts."""
    import scipy.io

    from ycbvideo.eval.predictions import PredictedObject, write_predictions
    from ycbvideo.formats.image_sets import read_frame_list
    from ycbvideo.models.classes import default_objects

    rng = np.random.default_rng(seed)
    objects = default_objects()
    root = folder / "root"
    (root / "image_sets").mkdir(parents=True)
    for name in ("classes.txt", "keyframe.txt"):
        (root / "image_sets" / name).symlink_to(SAMPLE / "image_sets" / name)
    real = sorted((SAMPLE / "models").iterdir())
    for c in objects.ids:
        (root / "models" / objects.name_of(c)).mkdir(parents=True)
        (root / "models" / objects.name_of(c) / "points.xyz").symlink_to(real[c % len(real)] / "points.xyz")
    sample = scipy.io.loadmat(SAMPLE / "data" / "0000" / "000001-meta.mat")
    templates = []
    for t, n in enumerate(OBJECTS_PER_TEMPLATE):
        cls = rng.choice(objects.ids, size=n, replace=False)
        gt = np.stack([make_pose(axis_angle_to_matrix(rng.normal(size=3)), [0, 0, 0.8] + rng.normal(size=3) * 0.1)
                       for _ in range(n)])
        meta = {k: v for k, v in sample.items() if not k.startswith("__")}
        meta.update(cls_indexes=cls.reshape(-1, 1).astype(np.uint8), poses=np.moveaxis(gt[:, :3, :], 0, 2),
                    center=rng.uniform(0, 480, size=(n, 2)))
        path = folder / "metas" / f"{t:02d}-meta.mat"
        path.parent.mkdir(exist_ok=True)
        scipy.io.savemat(path, meta, do_compression=True)
        templates.append((path, cls, gt))
    keys = read_frame_list(SAMPLE / "image_sets" / "keyframe.txt")
    preds: dict[str, list[PredictedObject]] = {}
    (folder / "results").mkdir()
    n_objects = 0
    for i, k in enumerate(keys):
        path, cls, gt = templates[i % len(templates)]
        (root / "data" / k).parent.mkdir(parents=True, exist_ok=True)
        (root / "data" / f"{k}-meta.mat").symlink_to(path)
        n_objects += len(cls)
        objs = []
        for c, T in zip(cls, gt):
            if rng.random() > PREDICTED_SHARE:
                continue
            E = T.copy()
            E[:3, :3] = axis_angle_to_matrix(rng.normal(size=3) * 0.05) @ T[:3, :3]
            E[:3, 3] += rng.normal(size=3) * 0.01
            objs.append(PredictedObject(int(c), float(rng.random()), E, tuple(rng.uniform(0, 400, 4))))
        preds[k] = objs
        pose7 = np.stack([o.pose7() for o in objs]) if objs else np.zeros((0, 7))
        rois = np.array([[0, o.class_id, *o.box, o.score] for o in objs]) if objs else np.zeros((0, 7))
        scipy.io.savemat(folder / "results" / f"{i:06d}.mat", {"poses": pose7, "rois": rois})
    write_predictions(folder / "predictions.csv", preds)
    return {"frames": len(keys), "objects": n_objects, "predictions": sum(len(v) for v in preds.values())}


def run_case(folder: Path, case: str) -> dict[str, float]:
    """Time one ``ycbv eval`` as the CLI runs it (report written) on the fixture: ``case`` "csv" or "mat"
    (the toolbox result folder). CPU seconds (all threads), wall seconds, and the stages: reading the
    predictions, reading the ground truth, the metrics (numba's import and its cached kernels' loading
    included), the report (errors.csv, curves.png with matplotlib's import, ...). Returns the figures and a digest of the report's
    table.csv and errors.csv (equal digests: the same tables to the last digit)."""
    import hashlib

    from ycbvideo.eval import evaluate as ev
    from ycbvideo.eval import predictions as pr
    from ycbvideo.eval.evaluate import EvalConfig, run_evaluation

    stages: dict[str, float] = {"read_predictions": 0.0, "load_ground_truth": 0.0, "instance_errors": 0.0, "write_report": 0.0}

    def timed_stage(name, f):
        def wrapper(*a, **kw):
            t = time.process_time()
            try:
                return f(*a, **kw)
            finally:
                stages[name] += time.process_time() - t
        return wrapper

    for name in stages:
        setattr(ev, name, timed_stage(name, getattr(ev, name)))
    source = folder / ("predictions.csv" if case == "csv" else "results")
    out = folder / f"report-{case}-{os.getpid()}"
    config = EvalConfig(dataset=str(folder / "root"), predictions=str(source), out=str(out))
    t_cpu, t_wall = time.process_time(), time.perf_counter()
    result = run_evaluation(config)
    figures = {"cpu_s": time.process_time() - t_cpu, "wall_s": time.perf_counter() - t_wall, **stages,
               "objects": len(result.errors), "predictions": result.counts["predicted_objects"],
               "all_adds_auc": result.table[-1].auc_adds}
    digest = hashlib.sha256((out / "table.csv").read_bytes() + (out / "errors.csv").read_bytes()).hexdigest()[:16]
    del pr
    return {**figures, "digest": digest}


def baseline_package(rev: str, into: Path) -> Path:
    """The ``ycbvideo`` package as committed at ``rev``, extracted into ``into`` (git archive; the working
    tree is not touched). Returns the folder to put on PYTHONPATH."""
    import subprocess

    into.mkdir(parents=True, exist_ok=True)
    archive = subprocess.run(["git", "-C", str(REPO), "archive", rev, "ycbvideo"], check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive, check=True)
    return into


def run_in_subprocess(folder: Path, case: str, pythonpath: Path | None) -> dict[str, float]:
    """``run_case`` in a fresh interpreter (imports and caches cold, as a user's ``ycbv eval``), with
    ``pythonpath`` first on the path (the baseline's package) or the working tree's package."""
    import json
    import subprocess
    import sys

    env = dict(os.environ)
    if pythonpath is not None:
        env["PYTHONPATH"] = f"{pythonpath}{os.pathsep}{env.get('PYTHONPATH', '')}"
    code = (f"import json, sys; sys.path.insert(1, {str(REPO / 'benchmarks')!r}); import eval as b, ycbvideo; "
            f"from pathlib import Path; r = b.run_case(Path({str(folder)!r}), {case!r}); "
            "r['package'] = ycbvideo.__file__; print(json.dumps(r))")
    res = subprocess.run([sys.executable, "-c", code], env=env, check=True, capture_output=True, text=True,
                         cwd=folder)  # not the repository root, whose ycbvideo/ would come first on the path
    return json.loads(res.stdout.strip().splitlines()[-1])


def end_to_end(baseline: str | None, repeats: int) -> None:
    """``ycbv eval`` on a test-set-shaped fixture (build_fixture), our CSV and the toolbox MAT folder,
    this working tree against ``baseline`` (a git revision) in the same run, alternating, ``repeats`` each."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        counts = build_fixture(folder)
        print(f"end to end (ycbv eval, report written): {counts['frames']} keyframes, {counts['objects']} objects, "
              f"{counts['predictions']} predictions; CPU seconds of all threads, medians of {repeats}")
        old = baseline_package(baseline, folder / "baseline") if baseline else None
        for case in ("csv", "mat"):
            runs: dict[str, list[dict]] = {"now": [], "baseline": []}
            for _ in range(repeats):
                runs["now"].append(run_in_subprocess(folder, case, None))
                if old is not None:
                    runs["baseline"].append(run_in_subprocess(folder, case, old))
            for label, rs in runs.items():
                if not rs:
                    continue
                med = {k: float(np.median([r[k] for r in rs])) for k in ("cpu_s", "wall_s", "read_predictions",
                                                                           "load_ground_truth", "instance_errors", "write_report")}
                name = "this tree" if label == "now" else f"baseline {baseline}"
                each = ", ".join(f"{r['cpu_s']:.2f}" for r in rs)
                print(f"  {case:3s} {name:18s}: CPU {med['cpu_s']:6.2f} s (runs {each}), "
                      f"wall {med['wall_s']:6.2f} s; read predictions {med['read_predictions']:5.2f} s, ground truth "
                      f"{med['load_ground_truth']:5.2f} s, metrics {med['instance_errors']:5.2f} s, report "
                      f"{med['write_report']:5.2f} s; {rs[0]['objects']} objects, ALL ADD-S AUC "
                      f"{rs[0]['all_adds_auc']:.4f}; report digest {rs[0]['digest']}; package {rs[0]['package']}")
            if runs["baseline"]:
                same = {r["digest"] for r in runs["now"] + runs["baseline"]}
                print(f"  {case}: table.csv + errors.csv {'identical' if len(same) == 1 else 'DIFFERENT'} to the byte "
                      f"({len(same)} digest(s))")


if __name__ == "__main__":
    main()
