"""Real depth (issue 22): the annotation's init-frame refinement (local fit, support checks, the global stage)
on the real YCB-Video frame in ../shared/data, from rough starts, against a plain SDF refinement and open3d
point-to-plane ICP from the same starts.

The frame: ycbv_sample/data/0000/000001 (Asus Xtion depth, fx 1066.8; 009_gelatin_box, 025_mug,
061_foam_brick), the meshes of ycb_meshes/ moved into the YCB-Video model frame. The starts: the dataset's
annotated poses moved by exactly ``--cm`` / ``--deg`` in random directions (a stand-in for a network's
unrefined poses, 1-10 cm off in the issue's real-data trial), ``--seeds`` draws.

- ours: ``annotate.pipeline.stage_refine`` (what ``ycbv annotate`` runs on the init frame);
- sdf: ``annotate.refine.refine_frame`` alone (the local SDF refinement, no support check, no search);
- icp: open3d ``registration_icp`` point-to-plane of 2 mm surface samples of each model onto the frame's points
  (support plane removed), correspondence distance 3 cm, 2 cm, 1 cm (30 iterations each).

Each method's poses are rendered together; per object: its depth residual over its visible pixels (the core RMS
of annotate.support: the best 90 % of them, mm) and its ADD-S against the dataset's pose (mm). Printed: a table per
seed, and how often ours fits the depth at least as well (within 0.5 mm) as the better of sdf and icp.

    .venv/bin/python benchmarks/annotate_real.py --out /tmp/real [--seeds 5] [--cm 5 --deg 25]
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

import numpy as np

_HERE = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _HERE]
sys.path.insert(0, str(_HERE.parent))
DATA = _HERE.parent.parent / "shared" / "data"


def load_models():
    from ycbvideo.models.model_set import ModelSet

    offsets = json.loads((DATA / "ycb_meshes" / "offsets_to_ycbv_frame.json").read_text())["offsets"]
    return ModelSet.load(DATA / "ycbv_sample" / "models", mesh_root=DATA / "ycb_meshes",
                         mesh_translations={k: np.array(v["t_google16k_to_ycbv_m"]) for k, v in offsets.items()})


def icp_poses(depth: np.ndarray, K: np.ndarray, plane: np.ndarray, models, init: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Point-to-plane ICP (open3d) of each model's surface samples onto the frame's points off the plane."""
    import open3d as o3d

    from annotate.plane import plane_distance
    from annotate.refine import frame_points

    pts = frame_points(depth, K, 2)
    pts = pts[plane_distance(plane, pts) > 0.006]
    target = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    target.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=0.01, max_nn=30))
    out = {}
    for k, T0 in init.items():
        mesh = models[k].mesh
        src = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(mesh.sample(6000, return_index=False))))
        T = T0.copy()
        for dist in (0.03, 0.02, 0.01):
            T = o3d.pipelines.registration.registration_icp(
                src, target, dist, T, o3d.pipelines.registration.TransformationEstimationPointToPlane(),
                o3d.pipelines.registration.ICPConvergenceCriteria(max_iteration=30)).transformation
        out[k] = np.asarray(T)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--cm", type=float, default=5.0)
    ap.add_argument("--deg", type=float, default=25.0)
    args = ap.parse_args()
    if not (DATA / "ycbv_sample").is_dir():
        sys.exit(f"the real sample data is not at {DATA}")
    from annotate.pipeline import AnnotateConfig, RunContext, stage_refine
    from annotate.refine import frame_plane, refine_frame
    from annotate.support import Observed, render_support
    from annotate.video import open_video
    from ycbvideo.eval.metrics import adds_distance
    from ycbvideo.formats.native import read_frame
    from ycbvideo.geometry import perturb_pose
    from ycbvideo.models.sdf import model_sdf
    from ycbvideo.render import Renderer

    out = Path(args.out)
    video_dir = DATA / "ycbv_sample" / "data" / "0000"
    frame = read_frame(video_dir / "000001", vertmap=False)
    models = load_models()
    video = open_video(str(video_dir))
    cam = video.camera
    depth = video.depth("000001")
    truth = {o.name: o.T_cam_from_obj for o in frame.objects}
    keys = list(truth)
    grids = {k: model_sdf(models[k], out / "sdf", voxel_size=0.002) for k in keys}
    plane = frame_plane(depth, cam.K)
    observed = Observed(depth, plane, video.rgb("000001"))
    rows, wins = [], 0
    with Renderer(models, width=cam.width, height=cam.height) as renderer:
        for seed in range(args.seeds):
            rng = np.random.default_rng(seed)
            init = {k: perturb_pose(truth[k], rng, args.cm / 100, np.deg2rad(args.deg), exact=True) for k in keys}
            run_out = out / f"seed{seed}"
            shutil.rmtree(run_out, ignore_errors=True)
            cfg = AnnotateConfig(video=str(video_dir), models=str(DATA / "ycbv_sample" / "models"), out=str(run_out), init="")
            run = RunContext(cfg, video, 0, tuple(keys), models, {k: models[k].is_symmetric("bop") for k in keys}, renderer,
                             False)
            ours, _, records = stage_refine(run, grids, init)
            sdf = {k: r.T_cam_from_obj for k, r in refine_frame(depth, cam.K, grids, init, plane_cam=plane).items()}
            icp = icp_poses(depth, cam.K, plane, models, init)
            methods = {"start": init, "ours": ours, "sdf": sdf, "icp": icp}
            fit = {}
            for m, poses in methods.items():
                sup, _ = render_support(renderer, cam, [(k, poses[k]) for k in keys], observed)
                fit[m] = {k: (s.core_rms_m * 1000, adds_distance(poses[k], truth[k], models[k].points)[0] * 1000)
                          for k, s in zip(keys, sup)}
            print(f"\nseed {seed}: depth RMS over the visible pixels (best 90 %), mm / ADD-S against the dataset, mm")
            print("| object | start | ours | how | sdf | icp |\n|---|---|---|---|---|---|")
            for k in keys:
                cells = [f"{fit[m][k][0]:.1f} / {fit[m][k][1]:.1f}" for m in ("start", "ours")]
                cells += [records[k]["how"]] + [f"{fit[m][k][0]:.1f} / {fit[m][k][1]:.1f}" for m in ("sdf", "icp")]
                print(f"| {k} | " + " | ".join(cells) + " |")
                best_other = min(v for v in (fit["sdf"][k][0], fit["icp"][k][0]) if np.isfinite(v))
                win = bool(np.isfinite(fit["ours"][k][0]) and fit["ours"][k][0] <= best_other + 0.5)
                wins += int(win)
                rows.append({"seed": seed, "object": k, "how": records[k]["how"], "at_least_as_good": win,
                             **{f"{m}_rms_mm": float(fit[m][k][0]) for m in methods},
                             **{f"{m}_adds_mm": float(fit[m][k][1]) for m in methods}})
    n = len(rows)
    summary = {"objects": n, "ours_at_least_as_good": wins,
               "median_rms_mm": {m: float(np.nanmedian([r[f"{m}_rms_mm"] for r in rows])) for m in ("start", "ours", "sdf", "icp")},
               "adds_below_3mm": {m: int(sum(r[f"{m}_adds_mm"] < 3 for r in rows)) for m in ("start", "ours", "sdf", "icp")}}
    print(json.dumps(summary, indent=1))
    (out / "real.json").write_text(json.dumps({"rows": rows, "summary": summary, "args": vars(args)}, indent=1))


if __name__ == "__main__":
    main()
