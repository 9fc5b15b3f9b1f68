"""Hard simulated scenes for ``ycbv annotate`` (issue 12): every object must end below 3 mm ADD-S after the
global refinement, or be flagged; none may end wrong without a flag.

Each scene is a ``synth-video`` of six or seven procedural YCB-Video proxies on a table (Kinect-like depth
noise on) seen by a narrow camera (320 x 240, fx 380: objects at the border of the clutter are partly outside
the frame, and come and go as the camera moves), with thin objects (scissors, clamps, marker), a bowl and
cans (ADD-S; their spin unobservable) and the occlusion a dense clutter gives. Two starts per scene: the
truth moved by up to 2 cm / 10 degrees (a careful click), and by up to 5 cm / 25 degrees (a careless click,
or a network's pose: the capture range).

    .venv/bin/python benchmarks/annotate_hard.py --out /tmp/hard [--frames 20] [--scenes 5]

Prints a Markdown table per start (scene, object, ADD-S mm after global refinement, flagged and why) and
the shares: converged (< 3 mm), flagged, wrong without a flag (the goal is 0), over all objects and over those
visible in the first frame (at least 100 pixels at the true pose: the others cannot be captured there).
Starts: ``2cm10deg`` / ``5cm25deg`` (up to), ``exact5cm25deg`` / ``exact10cm45deg`` (exactly so far off).
Writes ``OUT/results.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

# benchmarks/annotate.py would shadow the annotate package: keep this folder off the import path
_HERE = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _HERE]
sys.path.insert(0, str(_HERE.parent))

SCENES = (
    ("003_cracker_box", "005_tomato_soup_can", "024_bowl", "037_scissors", "040_large_marker", "051_large_clamp"),
    ("004_sugar_box", "006_mustard_bottle", "019_pitcher_base", "024_bowl", "037_scissors", "052_extra_large_clamp"),
    ("002_master_chef_can", "007_tuna_fish_can", "011_banana", "025_mug", "040_large_marker", "051_large_clamp", "061_foam_brick"),
    ("008_pudding_box", "009_gelatin_box", "010_potted_meat_can", "021_bleach_cleanser", "035_power_drill", "037_scissors"),
    ("003_cracker_box", "024_bowl", "025_mug", "036_wood_block", "040_large_marker", "052_extra_large_clamp"),
)
GOOD_MM = 3.0
MIN_VISIBLE = 100  # first-frame pixels (at the true pose) for an object to count as visible there


def run_scene(models, names, out: Path, frames: int, seed: int, starts) -> list[dict]:
    from annotate.pipeline import AnnotateConfig, run_annotate
    from annotate.simulated_init import write_perturbed_init
    from synth.video import VideoConfig, synth_video

    cam = narrow_camera()
    sim = out / "sim"
    t0 = time.perf_counter()
    synth_video(models, VideoConfig(frames=frames, objects=names, camera=cam, seed=seed, video_id=0), sim, progress=False)
    t_sim = time.perf_counter() - t0
    truth = sim / "ground_truth" / "0000.npz"
    pixels = first_frame_pixels(models, truth, cam)
    rows = []
    for label, (cm, deg, exact) in starts.items():
        init = write_perturbed_init(out / f"init_{label}.json", truth, cm / 100, np.deg2rad(deg), seed=seed, exact=exact)
        t0 = time.perf_counter()
        res = run_annotate(AnnotateConfig(video=str(sim / "data" / "0000"), models=str(models.root), out=str(out / label),
                                          init=str(init), truth=str(truth)), progress=False)
        t_run = time.perf_counter() - t0
        report = json.loads((out / label / "report" / "report.json").read_text())
        refine = json.loads((out / label / "stages" / "3_refine" / "refine.json").read_text())["objects"]
        per = res.errors["global"]["per_object"]
        for k in res.names:
            fin = report["per_object"][k]["final"]
            rows.append({"start": label, "scene": out.name, "object": k, "adds_mm": per[k]["adds_mm"],
                         "max_adds_mm": per[k]["max_adds_mm"], "add_mm": per[k]["add_mm"], "symmetric": per[k]["symmetric"],
                         "init_adds_mm": res.errors["init"]["per_object"][k]["adds_mm"],
                         "flagged": k in res.flagged, "reasons": res.flagged.get(k, []),
                         "first_frame_pixels": pixels[k], "how": refine[k].get("how"),
                         "search_seconds": refine[k].get("search", {}).get("seconds"),
                         "supported_frames": fin["supported_frames"], "unsupported_frames": len(fin["unsupported_frames"]),
                         "out_of_view_frames": fin["out_of_view_frames"], "hidden_frames": fin["hidden_frames"],
                         "seconds": t_run, "synth_seconds": t_sim})
    return rows


def narrow_camera():
    """The scenes' camera: 320 x 240, fx 380 (a narrow view: objects at the clutter's border leave the frame)."""
    from ycbvideo.geometry.camera import Camera

    return Camera(380.0, 380.0, 159.5, 119.5, 320, 240, "narrow-320")


def first_frame_pixels(models, truth_path: Path, cam) -> dict[str, int]:
    """Per instance key: the pixels where the object is the nearest surface in the first frame at its true pose."""
    from annotate.truth import read_truth, truth_keys
    from ycbvideo.formats.frame import instance_model_name
    from ycbvideo.render import Renderer

    truth = read_truth(truth_path)
    keys = truth_keys(truth["names"])
    T_cw = truth["T_cam_from_world"][0]
    with Renderer(models, width=cam.width, height=cam.height) as renderer:
        res = renderer.render(cam, [(instance_model_name(k), T_cw @ T) for k, T in zip(keys, truth["T_world_from_obj"])],
                              visible_masks=True)
    return {k: int(m.sum()) for k, m in zip(keys, res.visible_masks)}


def shares(rows: list[dict]) -> dict:
    seen = [r for r in rows if r.get("first_frame_pixels", MIN_VISIBLE) >= MIN_VISIBLE]
    return {**_shares(rows), "visible_in_first_frame": _shares(seen)} if seen and len(seen) < len(rows) else _shares(rows)


def _shares(rows: list[dict]) -> dict:
    n = len(rows)
    good = sum(r["adds_mm"] < GOOD_MM for r in rows)
    flagged = sum(r["flagged"] for r in rows)
    wrong_unflagged = [f"{r['scene']}/{r['object']} ({r['adds_mm']:.1f} mm)" for r in rows if not r["flagged"] and r["adds_mm"] >= GOOD_MM]
    ok = sum(r["adds_mm"] < GOOD_MM or r["flagged"] for r in rows)
    return {"objects": n, "below_3mm": good, "flagged": flagged, "below_3mm_or_flagged": ok,
            "converged_share": good / n, "flagged_share": flagged / n, "wrong_unflagged_share": len(wrong_unflagged) / n,
            "wrong_unflagged": wrong_unflagged,
            "flagged_but_below_3mm": sum(r["flagged"] and r["adds_mm"] < GOOD_MM for r in rows)}


def table(rows: list[dict]) -> str:
    md = "| scene | object | first-frame px | ADD-S init mm | ADD-S global mm (max) | frames sup/unsup/hidden/out | flagged |\n|---|---|---|---|---|---|---|\n"
    for r in rows:
        why = ("yes: " + "; ".join(r["reasons"]))[:120] if r["flagged"] else "no"
        md += (f"| {r['scene']} | {r['object']}{' (sym)' if r['symmetric'] else ''} | {r.get('first_frame_pixels', '')} | "
               f"{r['init_adds_mm']:.1f} | "
               f"{r['adds_mm']:.2f} ({r['max_adds_mm']:.2f}) | {r['supported_frames']}/{r['unsupported_frames']}/"
               f"{r['hidden_frames']}/{r['out_of_view_frames']} | {why} |\n")
    return md


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--scenes", type=int, default=len(SCENES))
    ap.add_argument("--summarize", action="store_true",
                    help="only print the tables and shares of the run in --out again (first-frame pixels added)")
    ap.add_argument("--starts", default="exact5cm25deg,exact10cm45deg",
                    help="comma-separated: 2cm10deg, 5cm25deg (up to), exact5cm25deg, exact10cm45deg (exactly)")
    args = ap.parse_args()
    from ycbvideo.models.proxies import make_proxies

    out = Path(args.out)
    names = sorted({n for s in SCENES[: args.scenes] for n in s})
    if args.summarize:
        summarize(out)
        return
    models = make_proxies(out / "models", names=names)
    all_starts = {"2cm10deg": (2.0, 10.0, False), "5cm25deg": (5.0, 25.0, False),
                  "exact5cm25deg": (5.0, 25.0, True), "exact10cm45deg": (10.0, 45.0, True)}
    starts = {k: all_starts[k] for k in args.starts.split(",")}
    rows: list[dict] = []
    for i, scene in enumerate(SCENES[: args.scenes]):
        rows += run_scene(models, scene, out / f"scene{i}", args.frames, 100 + i, starts)
        (out / "results.json").write_text(json.dumps(rows, indent=1))
    report(out, rows, list(starts))
    print(f"mean annotate time per scene: {np.mean([r['seconds'] for r in rows]):.0f} s")


def report(out: Path, rows: list[dict], starts: list[str]) -> None:
    """Print the table and shares of each start and write them to OUT/results.json."""
    result = {}
    for label in starts:
        sel = [r for r in rows if r["start"] == label]
        result[label] = shares(sel)
        print(f"\n### start {label}\n")
        print(table(sel))
        print(json.dumps(result[label], indent=1))
        secs = [r["search_seconds"] for r in sel if r.get("search_seconds") is not None]
        if secs:
            print(f"global stage: {len(secs)} searches, {np.mean(secs):.1f} s mean, {np.max(secs):.1f} s max per object")
    (out / "results.json").write_text(json.dumps({"rows": rows, "shares": result}, indent=1))


def summarize(out: Path) -> None:
    """The tables of a finished run again, each row with its object's first-frame pixels at the true pose."""
    from ycbvideo.models.model_set import ModelSet

    data = json.loads((out / "results.json").read_text())
    rows = data["rows"] if isinstance(data, dict) else data
    models = ModelSet.load(out / "models")
    cam = narrow_camera()
    pixels = {scene: first_frame_pixels(models, out / scene / "sim" / "ground_truth" / "0000.npz", cam)
              for scene in sorted({r["scene"] for r in rows})}
    for r in rows:
        r["first_frame_pixels"] = pixels[r["scene"]][r["object"]]
    report(out, rows, list(dict.fromkeys(r["start"] for r in rows)))


if __name__ == "__main__":
    main()
