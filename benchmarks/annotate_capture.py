"""The global stage alone (issue 22): objects captured in the first frame of the hard simulated scenes from one
click each, and from a rough pose exactly so far off, against the plain local refinement from the same start.

The scenes are benchmarks/annotate_hard.py's (procedural YCB-Video proxies, Kinect-like noise, 320 x 240, fx
380; thin, symmetric and partly hidden objects) and, with ``--meshes DIR``, scenes of your own meshes (a models
folder made by ``ycbv models import``). For every object whose true pose shows at least ``--min-pixels`` pixels
in the first frame:

- click: the pixel of its true visible mask nearest the mask's centroid, as a person would click; the objects
  are clicked one after the other, the largest first, and each capture owns the pixels of those captured
  before (as the pose tool does);
- start: the true pose moved by exactly ``--cm`` / ``--deg`` in random directions; the local refinement
  alone (annotate.refine, what the pipeline did before the global stage), and the capture from that start.

Printed: per object the ADD-S against the surface (mm) after each, whether the capture found a supported
pose, and its time; then the shares below 3 mm and the mean / max seconds per capture. Writes
``OUT/capture.json``.

    .venv/bin/python benchmarks/annotate_capture.py --out /tmp/capture [--scenes 5] [--cm 5 --deg 25]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

_HERE = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _HERE]
sys.path.insert(0, str(_HERE.parent))

GOOD_MM = 3.0


def click_pixel(mask: np.ndarray) -> tuple[float, float]:
    """(u, v) of the mask pixel nearest the mask's centroid."""
    v, u = np.nonzero(mask)
    c = np.array([u.mean(), v.mean()])
    i = int(np.argmin((u - c[0]) ** 2 + (v - c[1]) ** 2))
    return float(u[i]), float(v[i])


def scene_objects(truth_path: Path) -> tuple[list[str], dict[str, np.ndarray]]:
    from annotate.truth import read_truth, truth_keys

    truth = read_truth(truth_path)
    keys = truth_keys(truth["names"])
    T_cw = truth["T_cam_from_world"][0]
    return keys, {k: T_cw @ T for k, T in zip(keys, truth["T_world_from_obj"])}


def run_scene(models, names, root: Path, seed: int, args) -> list[dict]:
    from annotate.capture import CaptureScene, capture
    from annotate.refine import RefineConfig, frame_plane, refine_frame
    from annotate.support import Observed
    from annotate.truth import surface_distances, surface_scene
    from annotate.video import open_video
    from synth.video import VideoConfig, synth_video
    from ycbvideo.geometry import perturb_pose
    from ycbvideo.formats.frame import instance_model_name
    from ycbvideo.geometry.camera import Camera
    from ycbvideo.models.sdf import model_sdf
    from ycbvideo.render import Renderer

    cam = Camera(380.0, 380.0, 159.5, 119.5, 320, 240, "narrow-320")
    synth_video(models, VideoConfig(frames=2, objects=names, camera=cam, seed=seed, video_id=0), root, progress=False)
    keys, truth = scene_objects(root / "ground_truth" / "0000.npz")
    video = open_video(str(root / "data" / "0000"))
    f0 = video.frame_ids[0]
    depth = video.depth(f0)
    plane = frame_plane(depth, cam.K)
    observed = Observed(depth, plane, video.rgb(f0))
    grids = {n: model_sdf(models[n], root / "sdf", voxel_size=0.002) for n in set(map(instance_model_name, keys))}
    rng = np.random.default_rng(seed)
    starts = {k: perturb_pose(truth[k], rng, args.cm / 100, np.deg2rad(args.deg), exact=True) for k in keys}
    local = refine_frame(depth, cam.K, {k: grids[instance_model_name(k)] for k in keys}, starts, RefineConfig(), plane_cam=plane)
    rows = []
    with Renderer(models, width=cam.width, height=cam.height) as renderer:
        seen = renderer.render(cam, [(instance_model_name(k), truth[k]) for k in keys], label=False, visible_masks=True)
        pixels = {k: int(seen.visible_masks[j].sum()) for j, k in enumerate(keys)}
        order = sorted((k for k in keys if pixels[k] >= args.min_pixels), key=lambda k: -pixels[k])
        placed: list[tuple[str, np.ndarray]] = []
        for k in order:
            name, m = instance_model_name(k), models[instance_model_name(k)]
            scene = surface_scene(m.mesh)

            def adds(T: np.ndarray) -> float:
                return float(surface_distances(T[None], truth[k][None], m.points, scene)[0] * 1000)

            sym = m.info.symmetry
            clicked = capture(CaptureScene(observed, cam, renderer, tuple(placed)), name, grids[name], m.diameter,
                              click=click_pixel(seen.visible_masks[keys.index(k)]), symmetry=sym)
            if clicked.best is not None:
                placed.append((name, clicked.best.T_cam_from_obj))
            others = tuple((instance_model_name(o), truth[o]) for o in order if o != k)
            started = capture(CaptureScene(observed, cam, renderer, others), name, grids[name], m.diameter,
                              start=starts[k], symmetry=sym)
            rows.append({"scene": root.name, "object": k, "visible_pixels": pixels[k],
                         "click_mm": adds(clicked.best.T_cam_from_obj) if clicked.best else None,
                         "click_found": clicked.best is not None, "click_seconds": clicked.seconds,
                         "start_mm": adds(starts[k]), "local_mm": adds(local[k].T_cam_from_obj),
                         "capture_mm": adds(started.best.T_cam_from_obj) if started.best else None,
                         "capture_found": started.best is not None, "capture_seconds": started.seconds})
            r = rows[-1]
            print(f"{root.name} {k:28s} px {pixels[k]:5d} | click {_mm(r['click_mm'])} ({r['click_seconds']:.1f} s) | "
                  f"start {r['start_mm']:6.1f} local {r['local_mm']:6.1f} capture {_mm(r['capture_mm'])} "
                  f"({r['capture_seconds']:.1f} s)", flush=True)
    return rows


def _mm(v: float | None) -> str:
    return "  none" if v is None else f"{v:6.1f}"


def summary(rows: list[dict]) -> dict:
    n = len(rows)

    def below(key: str) -> int:
        return sum(r[key] is not None and r[key] < GOOD_MM for r in rows)

    wrong_found = sum(r["click_found"] and r["click_mm"] >= GOOD_MM for r in rows)
    secs = [r["click_seconds"] for r in rows] + [r["capture_seconds"] for r in rows]
    return {"objects": n, "click_below_3mm": below("click_mm"), "click_found_but_wrong": wrong_found,
            "local_below_3mm": below("local_mm"), "capture_below_3mm": below("capture_mm"),
            "capture_found_but_wrong": sum(r["capture_found"] and r["capture_mm"] >= GOOD_MM for r in rows),
            "mean_seconds": float(np.mean(secs)), "max_seconds": float(np.max(secs))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--scenes", type=int, default=5)
    ap.add_argument("--cm", type=float, default=5.0)
    ap.add_argument("--deg", type=float, default=25.0)
    ap.add_argument("--min-pixels", type=int, default=100)
    ap.add_argument("--meshes", help="a models folder of your own meshes: scenes of 6 of them at random")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    from ycbvideo.models.model_set import ModelSet
    from ycbvideo.models.proxies import make_proxies

    hard = _hard_scenes()
    out = Path(args.out)
    if args.meshes:
        models = ModelSet.load(args.meshes)
        rng = np.random.default_rng(args.seed)
        scenes = [tuple(rng.choice(models.names, size=min(6, len(models.names)), replace=False)) for _ in range(args.scenes)]
    else:
        scenes = hard[: args.scenes]
        models = make_proxies(out / "models", names=sorted({n for s in scenes for n in s}))
    t0 = time.perf_counter()
    rows: list[dict] = []
    for i, scene in enumerate(scenes):
        rows += run_scene(models, scene, out / f"scene{i}", 100 + i + args.seed, args)
    result = summary(rows)
    print(json.dumps(result, indent=1))
    print(f"wall {time.perf_counter() - t0:.0f} s")
    (out / "capture.json").write_text(json.dumps({"rows": rows, "summary": result, "args": vars(args)}, indent=1))


def _hard_scenes():
    import importlib.util

    spec = importlib.util.spec_from_file_location("annotate_hard", _HERE / "annotate_hard.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.SCENES


if __name__ == "__main__":
    main()
