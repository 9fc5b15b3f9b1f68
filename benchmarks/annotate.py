"""Benchmark: the whole annotation pipeline (annotate.pipeline.run_annotate) on a simulated video, stage by
stage, side by side with open3d point-to-plane ICP tracking of the same video.

The video: ``synth.video.synth_video`` (what ``ycbv synth-video`` runs), the procedural proxies of
``ycbv models make-proxies``, 640 x 480, 4-6 objects at random (or ``--objects``), depth noise on; its
exact truth in ``ground_truth/0000.npz``. Rendering it is not timed.

- ours: ``run_annotate`` from the true first-frame poses perturbed by up to 2 cm and 10 degrees
  (``annotate.simulated_init``, as ``ycbv annotate --init-from-truth``), every stage of annotate.stages.TABLE
  timed through run_annotate's hook (1_init, with the models' loading and the units check, .. 7_support, the
  labelled video; then the report; scoring against the truth is timed apart), and the PNG depth reads inside
  each stage counted separately;
- baseline: open3d ``registration_icp`` point-to-plane tracking of the same depth frames
  (``benchmarks/annotate_tracking.icp_track``: depth every 4th pixel, 1.5 cm max correspondence distance,
  10 iterations, constant-velocity prediction) onto dense 2 mm surface samples of the objects at the same
  refined first-frame poses (stage 3_refine's) and a 60 cm patch of the same fitted support plane.

Printed: time per stage, frames/s and ADD / ADD-S (mean, p99, max over every frame and object) of ours
after tracking (4_track) and after global refinement (6_final) and of ICP, and the frames/s ratio ours / ICP.

Run: python benchmarks/annotate.py [--frames 1000] [--objects 025_mug,...] [--seed 0] [--keep DIR] [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path
from unittest import mock

# this file is named like the package it measures: keep its own folder off the import path until the
# package is imported, then add it back for the sibling benchmark's ICP baseline
_HERE = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _HERE]
sys.path.insert(0, str(_HERE.parent))

import numpy as np  # noqa: E402

import annotate.pipeline as pipeline  # noqa: E402
import annotate.truth  # noqa: E402
from annotate.simulated_init import write_perturbed_init  # noqa: E402
from annotate.tracking import TrackingConfig  # noqa: E402
from annotate.video import VideoInput, open_video  # noqa: E402
from ycbvideo.models.model_set import ModelSet  # noqa: E402

sys.path.append(str(_HERE))
from annotate_tracking import icp_target, icp_track  # noqa: E402

#: What is timed: the stages of annotate.stages.TABLE, then the report and the scoring (run_annotate's hook names).
LABELS = (*pipeline.STAGES, "8_report")


class StageTimer:
    """Wall time per labelled call, and the time of the depth reads made inside each."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}
        self.reads: dict[str, float] = {}
        self.current: str | None = None

    @contextmanager
    def stage(self, label: str):
        """run_annotate's hook: the time inside one stage (and the depth reads made there) under ``label``."""
        outer, self.current = self.current, label
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[label] = self.seconds.get(label, 0.0) + time.perf_counter() - t0
            self.current = outer

    def wrap_read(self, fn):
        def timed(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                key = self.current or "other"
                self.reads[key] = self.reads.get(key, 0.0) + time.perf_counter() - t0
        return timed


def make_video(root: Path, frames: int, objects: tuple[str, ...], seed: int) -> tuple[Path, Path, Path, float]:
    """(video folder, truth file, models folder, seconds) of the simulated video under ``root`` (data/0000,
    ground_truth/0000.npz, models/, as ``ycbv synth-video --out ROOT``; reused where already rendered:
    synth_video is resumable)."""
    from synth.video import VideoConfig, synth_video
    from ycbvideo.models.proxies import ensure_proxies

    models = ensure_proxies(root / "models")
    t0 = time.perf_counter()
    vdir = synth_video(ModelSet.load(models), VideoConfig(frames=frames, objects=objects, seed=seed), root, progress=False)
    return vdir, root / "ground_truth" / "0000.npz", models, time.perf_counter() - t0


def run_pipeline(cfg: pipeline.AnnotateConfig) -> tuple[pipeline.AnnotateResult, StageTimer, float]:
    """run_annotate with every stage (and the depth reads inside them) timed; (result, timer, total s)."""
    timer = StageTimer()
    with mock.patch.object(VideoInput, "depth", timer.wrap_read(VideoInput.depth)):
        t0 = time.perf_counter()
        result = pipeline.run_annotate(cfg, progress=False, hook=timer.stage)
        total = time.perf_counter() - t0
    return result, timer, total


def table_frame(plane: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """4x4 T_cam0_from_table: z along the plane's normal, origin at ``centre`` projected onto the plane."""
    n = plane[:3] / np.linalg.norm(plane[:3])
    d = plane[3] / np.linalg.norm(plane[:3])
    x = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, np.cross(n, x), n], axis=1)
    T[:3, 3] = centre - (n @ centre + d) * n
    return T


def run_icp(video: VideoInput, meshes, T_c0_from_obj, plane: np.ndarray, config: TrackingConfig) -> tuple[np.ndarray, float, float]:
    """(F x 4 x 4 T_world_from_cam, total s, s of it spent reading depth) of open3d ICP tracking."""
    target = icp_target(meshes, T_c0_from_obj, table_frame(plane, np.mean([T[:3, 3] for T in T_c0_from_obj], axis=0)),
                        half_size=0.3)
    size = (video.camera.height, video.camera.width)
    read = [0.0]

    def depths():
        for f in video.frame_ids:
            t0 = time.perf_counter()
            d = video.depth(f)
            read[0] += time.perf_counter() - t0
            yield d

    icp_track([video.depth(f) for f in video.frame_ids[:3]], target, config, K=video.camera.K, size=size)  # warm-up
    t0 = time.perf_counter()
    poses = icp_track(depths(), target, config, K=video.camera.K, size=size)
    return poses, time.perf_counter() - t0, read[0]


def error_cells(e: dict) -> str:
    return (f"{e['mean_add_mm']:8.2f} {e['p99_add_mm']:8.2f} {e['max_add_mm']:8.2f} "
            f"{e.get('mean_adds_mm', float('nan')):8.2f} {e.get('p99_adds_mm', float('nan')):8.2f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=None, help="video length (default 1000; 60 with --quick)")
    ap.add_argument("--objects", default="", help="comma-separated class names; default 4-6 at random")
    ap.add_argument("--seed", type=int, default=0, help="scene, camera path, noise and first-frame perturbation seed")
    ap.add_argument("--perturb-cm", type=float, default=2.0, help="largest first-frame translation error, cm")
    ap.add_argument("--perturb-deg", type=float, default=10.0, help="largest first-frame rotation error, degrees")
    ap.add_argument("--keep", type=Path, help="keep the video and the annotation here (the video is reused if there)")
    ap.add_argument("--quick", action="store_true", help="smoke run: 60 frames unless --frames")
    args = ap.parse_args()
    frames = args.frames or (60 if args.quick else 1000)
    objects = tuple(n.strip() for n in args.objects.split(",") if n.strip())
    root = args.keep or Path(tempfile.mkdtemp(prefix="ycbv_bench_annotate_"))
    root.mkdir(parents=True, exist_ok=True)
    try:
        report(root, frames, objects, args)
    finally:
        if args.keep is None:
            shutil.rmtree(root, ignore_errors=True)


def report(root: Path, frames: int, objects: tuple[str, ...], args) -> None:
    load0 = os.getloadavg()[0]
    vdir, truth, models, t_video = make_video(root, frames, objects, args.seed)
    out = root / "annotated"
    shutil.rmtree(out, ignore_errors=True)  # the pipeline resumes: start it from nothing to time it
    out.mkdir(parents=True)
    init = write_perturbed_init(out / "init_from_truth.json", truth, args.perturb_cm / 100, np.deg2rad(args.perturb_deg),
                                args.seed)
    cfg = pipeline.AnnotateConfig(video=str(vdir), models=str(models), out=str(out), init=str(init), truth=str(truth))
    res, timer, total = run_pipeline(cfg)
    refined = json.loads((out / "stages" / "3_refine" / "refine.json").read_text())
    T_c0_from_obj = [np.array(refined["objects"][n]["T_cam_from_obj"]) for n in res.names]
    video = open_video(vdir)
    model_set = ModelSet.load(models, names=res.names)
    icp_poses, t_icp, read_icp = run_icp(video, [model_set[n].mesh for n in res.names], T_c0_from_obj,
                                         np.array(refined["plane"]), cfg.tracking)
    icp_err = annotate.truth.ground_truth_errors(truth, res.names, model_set, {"icp": (icp_poses, np.stack(T_c0_from_obj))})["icp"]
    load1 = os.getloadavg()[0]

    n = len(video.frame_ids)
    H, W = video.camera.height, video.camera.width
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores; "
          f"load avg {load0:.1f} at the start, {load1:.1f} at the end")
    print(f"video: {n} frames at {W}x{H}, depth noise on, seed {args.seed}, {len(res.names)} objects: {', '.join(res.names)}; "
          f"rendered in {t_video:.0f} s (not timed below)")
    print(f"first-frame poses: truth perturbed by up to {args.perturb_cm:g} cm / {args.perturb_deg:g} deg")
    print()
    print(f"{'stage':10s} {'seconds':>9s} {'ms/frame':>9s} {'depth reads s':>14s}")
    per_frame = {"4_track", "6_final", "7_support"}
    for label in LABELS:
        s = timer.seconds.get(label, 0.0)
        ms = f"{1000 * s / n:9.1f}" if label in per_frame else " " * 9
        print(f"{label:10s} {s:9.1f} {ms} {timer.reads.get(label, 0.0):14.1f}")
    scoring = timer.seconds.get("scoring", 0.0)
    print(f"{'whole':10s} {total - scoring:9.1f} {1000 * (total - scoring) / n:9.1f}   "
          f"(run_annotate {total:.1f} s less {scoring:.1f} s scoring against the truth)")
    print()

    def fps(seconds: float) -> float:
        return n / seconds if seconds > 0 else float("nan")

    t4, r4 = timer.seconds["4_track"], timer.reads.get("4_track", 0.0)
    t456 = t4 + timer.seconds["5_global"] + timer.seconds["6_final"]
    r456 = r4 + timer.reads.get("5_global", 0.0) + timer.reads.get("6_final", 0.0)
    rows = [("ours: SDF tracking (4_track)", fps(t4), fps(t4 - r4), res.errors["tracking"]),
            ("ours: + global refinement (4-6)", fps(t456), fps(t456 - r456), res.errors["global"]),
            ("open3d p2plane ICP tracking", fps(t_icp), fps(t_icp - read_icp), icp_err)]
    print(f"{'':34s} {'frames/s':>9s} {'(no reads)':>10s} | {'ADD mean':>8s} {'p99':>8s} {'max':>8s} {'ADD-S':>8s} {'p99':>8s}  (mm)")
    for name, f_all, f_noread, e in rows:
        print(f"{name:34s} {f_all:9.1f} {f_noread:10.1f} | {error_cells(e)}")
    print(f"frames/s ratio ours / ICP: tracking {rows[0][1] / rows[2][1]:.2f}x ({rows[0][2] / rows[2][2]:.2f}x without the "
          f"depth reads); tracking + global + final {rows[1][1] / rows[2][1]:.2f}x")
    print()
    print("after each stage (mm): ADD, ADD-S, ADD(-S) mean / p99; per object mean ADD / ADD-S")
    for stage, e in {**res.errors, "ICP": icp_err}.items():
        objs = ", ".join(f"{k} {v['add_mm']:.1f}/{v.get('adds_mm', float('nan')):.1f}" for k, v in e.get("per_object", {}).items())
        cells = "  ".join(f"{e.get(f'mean_{m}_mm', float('nan')):6.2f} / {e.get(f'p99_{m}_mm', float('nan')):6.2f}"
                          for m in ("add", "adds", "addsym"))
        print(f"  {stage:9s} {cells}   {objs}")
    if args.keep:
        summary = {"frames": n, "objects": res.names, "seed": args.seed, "stage_seconds": timer.seconds,
                   "depth_read_seconds": timer.reads, "total_seconds": total, "icp_seconds": t_icp,
                   "icp_read_seconds": read_icp,
                   "errors": {k: {m: v for m, v in e.items() if m != "per_frame_mean_mm"}
                              for k, e in {**res.errors, "icp": icp_err}.items()}}
        (root / "bench_annotate.json").write_text(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
