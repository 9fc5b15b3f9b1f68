"""Does the network learn as well from one-pass ("phong") frames as from two-pass ("pbr") ones?

  python benchmarks/synth_shading.py [--out DIR] [--train-frames 300] [--test-frames 40] [--steps 1000]
                                     [--variants phong pbr [phong-aa3 ...]] [--seeds 0 [1 2 ...]]
                                     [--held-out phong pbr [phong-spec0.2 ...]]

The demo's setting (`ycbv demo`: five proxy objects, 320 x 240 synthetic frames, the CPU PoseCNN, batch 2):
1. a training set in each shading variant of --variants (phong: the default look; pbr; phong-aa3: phong
   with 3 x 3 supersampled colour; phong-spec0.2 and phong-spec0.2-aa3: with the specular range the default
   had until 2026-12-22, (0, 0.2)) and a held-out set in each of --held-out, from the same seeds (so the
   same scenes, poses, backgrounds and lights: only the shading differs), with the synthesis rate of each;
2. the CPU PoseCNN trained for --steps steps on each training set, once per training seed in --seeds
   (the seed of the network's initial weights, the frame order, augmentation and dropout; the frames stay);
3. each network validated on every held-out set (the same frames in each shading): segmentation IoU,
   ADD-S AUC and ADD(-S) AUC (percent, max 0.1 m), as posecnn.train.validate computes them.
Prints each run's figures as it ends, then a markdown table per run and the mean and range over the seeds.
Every step resumes from what --out already holds, and results.json is rewritten after each training run.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

# name -> FrameConfig options; "phong" is the default look (since 2026-12-22 pyrender's matte BRDF in one pass, no
# extra highlight). The extra Blinn-Phong highlight: (0, 0.2) was the default range before, with another shader
# (the frames of the runs archived in out/synth_shading/archive_2026-12-22_blinn-phong).
VARIANTS = {"phong": {}, "pbr": {"shading": "pbr"}, "phong-aa3": {"antialias": 3},
            "phong-spec0.2": {"specular": (0.0, 0.2)}, "phong-spec0.2-aa3": {"specular": (0.0, 0.2), "antialias": 3}}


def make_sets(out: Path, models: Path, variants: list[str], held_out: list[str], n_train: int, n_test: int,
              workers: int) -> dict[str, float]:
    """Training sets of each variant and the held-out sets; returns the training sets' synthesis frames/s."""
    from cli.demo import _small_camera
    from synth.compose import FrameConfig
    from synth.run import SynthConfig, run_synth
    from synth.scene import SceneConfig
    from ycbvideo.formats.image_sets import write_frame_list

    def frame(variant: str) -> FrameConfig:
        return FrameConfig(_small_camera(), SceneConfig(min_objects=3, max_objects=5, max_distractors=2),
                           **VARIANTS[variant])

    rates = {}
    for variant in variants:
        t0 = time.perf_counter()
        made = run_synth(SynthConfig(n=n_train, out=str(out / f"train_{variant}"), frame=frame(variant),
                                     models=str(models), seed=0, workers=workers), progress=False)
        if made:
            rates[variant] = len(made) / (time.perf_counter() - t0)
    for variant in held_out:
        test = out / f"test_{variant}"
        run_synth(SynthConfig(n=n_test, out=str(test), frame=frame(variant), models=str(models), seed=1000,
                              workers=workers), progress=False)
        write_frame_list(test / "image_sets" / "keyframe.txt", [f"data_syn/{i:06d}" for i in range(n_test)])
    return rates


def train_one(out: Path, variant: str, seed: int, steps: int) -> tuple[Path, float]:
    """The demo's training run on one variant's set with one training seed; (latest checkpoint, seconds)."""
    from posecnn.predict import read_checkpoint_state
    from posecnn.train import TrainConfig, train

    run = out / f"training_{variant}_seed{seed}"
    latest = run / "checkpoints" / "latest.pt"
    t0 = time.perf_counter()
    cfg = TrainConfig(data=str(out / f"train_{variant}"), out=str(run), network="cpu", steps=steps, batch_size=2,
                      lr=0.01, warmup_steps=50, checkpoint_every=100, val_every=0, val_frames=0, synthetic_ratio=1.0,
                      seed=seed)
    if not (latest.is_file() and int(read_checkpoint_state(latest)["step"]) >= steps):
        train(cfg, resume=latest.is_file(), progress=False)
    return latest, time.perf_counter() - t0


def validate_on(checkpoint: Path, test_root: Path) -> dict:
    from posecnn.predict import load_model
    from posecnn.train import TrainConfig, validate
    from ycbvideo.formats.open import open_dataset
    from ycbvideo.models.model_set import ModelSet

    index = open_dataset(str(test_root))
    model = load_model(checkpoint)
    cfg = TrainConfig(data=str(test_root), out=str(checkpoint.parent), batch_size=2)
    return validate(model, index, index.syn_frames(), ModelSet.load(index.models_dir), cfg)


def _earlier_rows(path: Path) -> list[dict]:
    """The rows of earlier invocations on the same --out (runs of other variants or seeds are kept)."""
    if not path.is_file():
        return []
    return [r for r in json.loads(path.read_text()) if "seed" in r]


def _rank(variant: str) -> int:
    """A variant's place in VARIANTS (the order of the tables)."""
    return list(VARIANTS).index(variant)


def summary(rows: list[dict]) -> str:
    """Markdown: one line per run, then the mean and the range over the seeds per (trained on, held out);
    in the order of VARIANTS, then seeds."""
    rows = sorted(rows, key=lambda r: (_rank(r["trained on"]), r["seed"], _rank(r["held out"])))
    lines = ["| trained on | seed | held-out frames | seg. IoU | ADD-S AUC | ADD(-S) AUC | detected / instances |",
             "|---|---:|---|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {r['trained on']} | {r['seed']} | {r['held out']} | {r['seg_iou']:.1f} | "
                     f"{r.get('adds_auc', float('nan')):.1f} | {r.get('add_or_adds_auc', float('nan')):.1f} | "
                     f"{r.get('detected', 0)} / {r['instances']} |")
    lines += ["", "| trained on | held-out frames | seeds | seg. IoU mean (min-max) | ADD-S AUC mean (min-max) |"
              " ADD(-S) AUC mean (min-max) |", "|---|---|---:|---:|---:|---:|"]
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in rows:
        groups.setdefault((r["trained on"], r["held out"]), []).append(r)
    for (trained, tested), rs in groups.items():
        cells = []
        for key in ("seg_iou", "adds_auc", "add_or_adds_auc"):
            v = [r.get(key, float("nan")) for r in rs]
            cells.append(f"{sum(v) / len(v):.1f} ({min(v):.1f}-{max(v):.1f})")
        lines.append(f"| {trained} | {tested} | {len(rs)} | " + " | ".join(cells) + " |")
    return "\n".join(lines + ["", paired_against(rows, "pbr")])


def paired_against(rows: list[dict], reference: str) -> str:
    """Markdown: each variant minus ``reference`` on the same held-out set, paired by training seed (the
    seed fixes the initial weights and the frame order, so a pair differs only in the frames' look): the
    mean difference, its standard deviation over the seeds, how many seeds the variant scored lower in, and
    the two-sided p of a paired t-test (None below 3 pairs)."""
    from scipy.stats import ttest_rel

    by_key = {(r["trained on"], r["held out"], r["seed"]): r for r in rows}
    lines = [f"| trained on, minus {reference} | held-out frames | seeds | seg. IoU diff mean (sd) | lower in |"
             " p | ADD-S AUC diff mean (sd) | lower in | p |", "|---|---|---:|---:|---:|---:|---:|---:|---:|"]
    pairs: dict[tuple[str, str], list[tuple[dict, dict]]] = {}
    for (trained, tested, seed), r in by_key.items():
        ref = by_key.get((reference, tested, seed))
        if trained != reference and ref is not None:
            pairs.setdefault((trained, tested), []).append((r, ref))
    for (trained, tested), ps in sorted(pairs.items(), key=lambda kv: (_rank(kv[0][0]), _rank(kv[0][1]))):
        cells = []
        for key in ("seg_iou", "adds_auc"):
            a = np.array([r[key] for r, _ in ps])
            b = np.array([ref[key] for _, ref in ps])
            d = a - b
            p = f"{ttest_rel(a, b).pvalue:.3f}" if len(d) >= 3 else "None"
            sd = f"{d.std(ddof=1):.1f}" if len(d) >= 2 else "-"
            cells += [f"{d.mean():+.1f} ({sd})", f"{int((d < 0).sum())} / {len(d)}", p]
        lines.append(f"| {trained} | {tested} | {len(ps)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default="out/synth_shading")
    ap.add_argument("--train-frames", type=int, default=300)
    ap.add_argument("--test-frames", type=int, default=40)
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--variants", nargs="+", default=["phong", "pbr"], choices=sorted(VARIANTS))
    ap.add_argument("--held-out", nargs="+", default=["phong", "pbr"], choices=sorted(VARIANTS))
    ap.add_argument("--seeds", nargs="+", type=int, default=[0], help="training seeds, each a run per variant")
    args = ap.parse_args()
    from cli.demo import DEMO_OBJECTS, subset_models
    from ycbvideo.models.proxies import ensure_proxies

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    models = subset_models(ensure_proxies(out / "models_all"), DEMO_OBJECTS, out / "models")
    print(f"load average at start {os.getloadavg()[0]:.1f}; {args.train_frames} training frames, {args.test_frames} held out, "
          f"{args.steps} steps, variants {' '.join(args.variants)}, training seeds {' '.join(map(str, args.seeds))}",
          flush=True)
    rates = make_sets(out, models, args.variants, args.held_out, args.train_frames, args.test_frames, args.workers)
    for d in [*out.glob("train_*"), *out.glob("test_*")]:
        if not (d / "models").exists():
            shutil.copytree(models, d / "models")
    for shading, r in rates.items():
        print(f"synthesis of the {shading} training set: {r:.1f} frames/s (320 x 240, {args.workers} workers)", flush=True)
    rows = _earlier_rows(out / "results.json")
    for seed in args.seeds:
        for trained in args.variants:
            ckpt, secs = train_one(out, trained, seed, args.steps)
            print(f"trained on {trained}, seed {seed}: {secs:.0f} s (load {os.getloadavg()[0]:.1f})", flush=True)
            for tested in args.held_out:
                res = validate_on(ckpt, out / f"test_{tested}")
                rows = [r for r in rows if (r["trained on"], r["seed"], r["held out"]) != (trained, seed, tested)]
                rows.append({"trained on": trained, "seed": seed, "held out": tested, **res})
                print(json.dumps(rows[-1]), flush=True)
            (out / "results.json").write_text(json.dumps(rows, indent=1))
    print("\n" + summary(rows))
    print(f"load average at the end {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
