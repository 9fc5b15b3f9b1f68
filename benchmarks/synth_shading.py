"""Does the network learn as well from one-pass ("phong") frames as from two-pass ("pbr") ones?

  python benchmarks/synth_shading.py [--out DIR] [--train-frames 300] [--test-frames 40] [--steps 1000]

The demo's setting (`ycbv demo`: five proxy objects, 320 x 240 synthetic frames, the CPU PoseCNN, batch 2):
1. a training set and a held-out set in each shading, from the same seeds (so the same scenes, poses,
   backgrounds and lights: only the shading differs), with the synthesis rate of each;
2. the CPU PoseCNN trained for --steps steps on each training set (same seed, same configuration);
3. each network validated on both held-out sets (the same frames in the two shadings): segmentation IoU,
   ADD-S AUC and ADD(-S) AUC (percent, max 0.1 m), as posecnn.train.validate computes them.
Prints a markdown table. Every step resumes from what --out already holds.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

SHADINGS = ("phong", "pbr")


def make_sets(out: Path, models: Path, n_train: int, n_test: int, workers: int) -> dict[str, float]:
    """Training and held-out sets in each shading; returns the training sets' synthesis frames/s."""
    from cli.demo import _small_camera
    from synth.compose import FrameConfig
    from synth.run import SynthConfig, run_synth
    from synth.scene import SceneConfig
    from ycbvideo.formats.image_sets import write_frame_list

    rates = {}
    for shading in SHADINGS:
        frame = FrameConfig(_small_camera(), SceneConfig(min_objects=3, max_objects=5, max_distractors=2), shading=shading)
        t0 = time.perf_counter()
        made = run_synth(SynthConfig(n=n_train, out=str(out / f"train_{shading}"), frame=frame, models=str(models),
                                     seed=0, workers=workers), progress=False)
        if made:
            rates[shading] = len(made) / (time.perf_counter() - t0)
        test = out / f"test_{shading}"
        run_synth(SynthConfig(n=n_test, out=str(test), frame=frame, models=str(models), seed=1000, workers=workers),
                  progress=False)
        write_frame_list(test / "image_sets" / "keyframe.txt", [f"data_syn/{i:06d}" for i in range(n_test)])
    return rates


def train_one(out: Path, shading: str, steps: int) -> tuple[Path, float]:
    """The demo's training run on one shading's set; (latest checkpoint, seconds)."""
    from posecnn.train import TrainConfig, train

    run = out / f"training_{shading}"
    latest = run / "checkpoints" / "latest.pt"
    t0 = time.perf_counter()
    cfg = TrainConfig(data=str(out / f"train_{shading}"), out=str(run), network="cpu", steps=steps, batch_size=2,
                      lr=0.01, warmup_steps=50, checkpoint_every=100, val_every=0, val_frames=0, synthetic_ratio=1.0, seed=0)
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


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default="out/synth_shading")
    ap.add_argument("--train-frames", type=int, default=300)
    ap.add_argument("--test-frames", type=int, default=40)
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    from cli.demo import DEMO_OBJECTS, _subset_models
    from ycbvideo.models.proxies import ensure_proxies

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    models = _subset_models(ensure_proxies(out / "models_all"), DEMO_OBJECTS, out / "models")
    print(f"load average at start {os.getloadavg()[0]:.1f}; {args.train_frames} training frames, {args.test_frames} held out, "
          f"{args.steps} steps", flush=True)
    rates = make_sets(out, models, args.train_frames, args.test_frames, args.workers)
    for d in out.glob("t*_*"):
        if not (d / "models").exists():
            shutil.copytree(models, d / "models")
    for shading, r in rates.items():
        print(f"synthesis of the {shading} training set: {r:.1f} frames/s (320 x 240, {args.workers} workers)", flush=True)
    rows = []
    for trained in SHADINGS:
        ckpt, secs = train_one(out, trained, args.steps)
        print(f"trained on {trained}: {secs:.0f} s", flush=True)
        for tested in SHADINGS:
            res = validate_on(ckpt, out / f"test_{tested}")
            rows.append({"trained on": trained, "held out": tested, **res})
            print(json.dumps(rows[-1]), flush=True)
    (out / "results.json").write_text(json.dumps(rows, indent=1))
    print("\n| trained on | held-out frames | seg. IoU | ADD-S AUC | ADD(-S) AUC | instances | detected |")
    print("|---|---|---:|---:|---:|---:|---:|")
    for r in rows:
        print(f"| {r['trained on']} | {r['held out']} | {r['seg_iou']:.1f} | {r.get('adds_auc', float('nan')):.1f} | "
              f"{r.get('add_or_adds_auc', float('nan')):.1f} | {r['instances']} | {r.get('detected', 0)} |")
    print(f"load average at the end {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
