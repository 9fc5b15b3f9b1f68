"""``ycbv demo OUT``: the whole story on the procedural proxies, nothing downloaded (or on any models
folder: ``--models DIR``, e.g. one ``ycbv models import`` wrote).

1. the 21 proxy models (``OUT/models``), or the given models folder;
2. a simulated RGB-D video of a clutter of the demo objects (``OUT/sim``, truth in ``OUT/sim/ground_truth``);
3. its annotation without a person: first-frame poses = truth moved by up to 2 cm / 10 degrees, then SDF
   refinement, tracking, global refinement, labels (``OUT/annotation``), the ADD error after each stage;
4. synthetic training and held-out test frames of the demo objects (``OUT/train_set``, ``OUT/test_set``);
5. the CPU PoseCNN trained for a few minutes (``OUT/training``);
6. predictions on the held-out frames with and without ICP (``OUT/predictions``);
7. the evaluation table (ADD and ADD-S AUC), the accuracy-threshold curves and prediction overlays
   (``OUT/eval/{network,icp}``).
Each step resumes where a rerun finds its output. This module sits in cli/ because it is the one layer
that may use annotate, synth and posecnn together.
"""

from __future__ import annotations

import json
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

DEMO_OBJECTS = ("003_cracker_box", "004_sugar_box", "005_tomato_soup_can", "006_mustard_bottle", "025_mug")


@dataclass(frozen=True)
class DemoConfig:
    """Sizes of the demo (the defaults take about 10 minutes on an idle 2-core machine; budget 20).

    Attributes:
        out: output folder.
        objects: the objects of the video and of the training scenes; empty: the five demo classes of the
            proxies, or the first six objects of ``models``.
        models: a models folder of one's own objects; None: the procedural proxies of the YCB-Video classes.
        video_frames: frames of the simulated video (640 x 480, 30 fps).
        train_frames, test_frames: synthetic frames (320 x 240) to train on / to evaluate on.
        train_steps: optimisation steps of the CPU network.
        workers: synthesis worker processes.
        seed: of everything random.
        keep_checkpoints: the training's checkpoints kept (posecnn.train.TrainConfig): -1 ``latest.pt`` and
            ``best.pt`` (the default, 2 of about 20 MB), 0 every ``step_NNNNNNN.pt`` as well (11 more).
    """

    out: str
    objects: tuple[str, ...] = ()
    models: str | None = None
    video_frames: int = 90
    train_frames: int = 300
    test_frames: int = 24
    train_steps: int = 1000
    workers: int = 2
    seed: int = 0
    keep_checkpoints: int = -1


@dataclass
class DemoResult:
    """Paths and figures of a demo run: ``seconds`` step name -> wall seconds of that step in this call (a
    step a rerun finds done takes about 0)."""

    out: Path
    annotation_errors: dict
    tables: dict[str, list[dict]]
    markdown: dict[str, str]
    pictures: list[Path] = field(default_factory=list)
    seconds: dict[str, float] = field(default_factory=dict)


def _subset_models(models_dir: Path, names: tuple[str, ...], out: Path) -> Path:
    """A models folder holding only ``names`` (copies), with the whole set's objects.json / models_info.json so
    that every object keeps its id."""
    from ycbvideo.models.objects import MODELS_INFO_FILE, OBJECTS_FILE

    for n in names:
        if not (out / n / "points.xyz").is_file():
            shutil.copytree(models_dir / n, out / n, dirs_exist_ok=True)
    for record in (OBJECTS_FILE, MODELS_INFO_FILE):
        if (models_dir / record).is_file():
            shutil.copy2(models_dir / record, out / record)
    return out


def _small_camera():
    from ycbvideo.geometry.camera import YCBV_CAMERA_UW, Camera

    c = YCBV_CAMERA_UW
    return Camera(c.fx / 2, c.fy / 2, (c.cx + 0.5) / 2 - 0.5, (c.cy + 0.5) / 2 - 0.5, 320, 240, "asus-uw-half")


def _write_overlays(dataset: Path, predictions: Path, keys: list[str], out: Path, models_dir: Path) -> list[Path]:
    """Predicted poses drawn (outlines in class colours) over the test images; ``models_dir`` must hold every
    class the network can predict."""
    import cv2

    from ycbvideo.vis.overlay import frame_overlay
    from ycbvideo.eval.predictions import read_predictions
    from ycbvideo.formats.frame import ObjectAnnotation
    from ycbvideo.formats.index import DatasetIndex
    from ycbvideo.models.model_set import ModelSet
    from ycbvideo.render import Renderer

    index = DatasetIndex(dataset)
    preds = read_predictions(predictions, objects=index.objects)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    with Renderer(ModelSet.load(models_dir), width=320, height=240) as r:
        for key in keys:
            frame = index.read(key, vertmap=False)
            frame.objects = [ObjectAnnotation.from_class_id(p.class_id, p.T_cam_from_obj, r.objects) for p in preds.get(key, [])]
            img = frame_overlay(frame, r, "edges")
            path = out / f"{key.replace('/', '_')}.png"
            cv2.imwrite(str(path), img[:, :, ::-1])
            written.append(path)
    return written


def run_demo(cfg: DemoConfig, say: Callable[[str], None] = print, progress: bool = True) -> DemoResult:
    """Run (or resume) every step of the demo; ``say`` gets one line per step."""
    from annotate.pipeline import AnnotateConfig, run_annotate
    from annotate.simulated_init import write_perturbed_init
    from posecnn.predict import PredictConfig, run_predict
    from posecnn.train import TrainConfig, train
    from synth.compose import FrameConfig
    from synth.run import SynthConfig, run_synth
    from synth.scene import SceneConfig
    from synth.video import VideoConfig, synth_video
    from ycbvideo.eval.evaluate import EvalConfig, run_evaluation
    from ycbvideo.formats.image_sets import write_frame_list
    from ycbvideo.models.model_set import ModelSet
    from ycbvideo.atomic import write_text_atomic
    from ycbvideo.models.proxies import ensure_proxies

    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    seconds: dict[str, float] = {}
    t0 = time.perf_counter()

    def step(name: str) -> None:
        nonlocal t0
        now = time.perf_counter()
        seconds[name] = now - t0
        t0 = now
        say(f"      ({name}: {seconds[name]:.0f} s)")

    if cfg.models is None:
        say("[1/7] procedural proxy models")
        all_models = ensure_proxies(out / "models")
        objects = cfg.objects or DEMO_OBJECTS
    else:
        all_models = Path(cfg.models)
        objects = cfg.objects or tuple(ModelSet.load(all_models).names[:6])
        say(f"[1/7] models of {all_models}: {', '.join(objects)}")
    demo_models = _subset_models(all_models, objects, out / "models_demo")
    step("models")

    say(f"[2/7] simulated RGB-D video, {cfg.video_frames} frames of {len(objects)} objects")
    video = synth_video(ModelSet.load(demo_models), VideoConfig(frames=cfg.video_frames, objects=objects, seed=cfg.seed),
                        out / "sim", progress=progress)
    truth = out / "sim" / "ground_truth" / "0000.npz"
    step("video")

    say("[3/7] annotation from first-frame poses 2 cm / 10 degrees off")
    init = out / "annotation_init.json"
    if not init.is_file():
        write_perturbed_init(init, truth, 0.02, np.deg2rad(10.0), cfg.seed)
    ann = run_annotate(AnnotateConfig(video=str(video), models=str(demo_models), out=str(out / "annotation"),
                                      init=str(init), truth=str(truth)), progress=progress)
    for stage, e in ann.errors.items():
        say(f"      ADD after {stage:<9} mean {e['mean_add_mm']:6.2f} mm   p99 {e['p99_add_mm']:6.2f} mm")
    step("annotate")

    say(f"[4/7] synthetic frames: {cfg.train_frames} to train on, {cfg.test_frames} held out")
    n_obj = len(objects)
    frame_cfg = FrameConfig(_small_camera(), SceneConfig(min_objects=min(3, n_obj), max_objects=n_obj, max_distractors=2))
    run_synth(SynthConfig(n=cfg.train_frames, out=str(out / "train_set"), frame=frame_cfg, models=str(demo_models),
                          seed=cfg.seed, workers=cfg.workers), progress=progress)
    run_synth(SynthConfig(n=cfg.test_frames, out=str(out / "test_set"), frame=frame_cfg, models=str(demo_models),
                          seed=cfg.seed + 1000, workers=cfg.workers), progress=progress)
    test_keys = [f"data_syn/{i:06d}" for i in range(cfg.test_frames)]
    keyframes = out / "test_set" / "image_sets" / "keyframe.txt"
    write_frame_list(keyframes, test_keys)
    for d in ("train_set", "test_set"):
        if not (out / d / "models").exists():
            shutil.copytree(demo_models, out / d / "models")
    step("synth")

    say(f"[5/7] training the CPU PoseCNN for {cfg.train_steps} steps")
    run_dir = out / "training"
    latest = run_dir / "checkpoints" / "latest.pt"
    tcfg = TrainConfig(data=str(out / "train_set"), out=str(run_dir), network="cpu", steps=cfg.train_steps, batch_size=2,
                       lr=0.01, warmup_steps=50, checkpoint_every=100, val_every=0, val_frames=10,
                       synthetic_ratio=1.0, seed=cfg.seed, keep_checkpoints=cfg.keep_checkpoints)
    result = train(tcfg, resume=latest.is_file(), progress=progress)
    losses = [r["total"] for r in result.losses]
    if losses:
        say(f"      loss {np.mean(losses[:20]):.3f} -> {np.mean(losses[-20:]):.3f}")
    step("train")

    say("[6/7] predictions on the held-out frames, without and with ICP")
    preds = {}
    for refine in ("none", "icp"):
        name = "network" if refine == "none" else "icp"
        path = out / "predictions" / f"{name}.jsonl"
        if not path.is_file():
            run_predict(latest, out / "test_set", path, keys=test_keys, config=PredictConfig(refine=refine), progress=progress)
        preds[name] = path
    step("predict")

    say("[7/7] evaluation")
    tables, markdown, pictures = {}, {}, []
    for name, path in preds.items():
        ecfg = EvalConfig(dataset=str(out / "test_set"), predictions=str(path), keyframes=str(keyframes),
                          out=str(out / "eval" / name))
        res = run_evaluation(ecfg)
        tables[name] = [r.to_json() for r in res.table]
        markdown[name] = res.table_markdown(ecfg)
        pictures += [Path(p) for p in (res.files or {}).values() if str(p).endswith(".png")]
        pictures += _write_overlays(out / "test_set", path, test_keys[:4], out / "eval" / name / "overlays", all_models)
    pictures += sorted((out / "annotation" / "report").glob("*.png")) + sorted((out / "annotation" / "report" / "overlays").glob("*.png"))
    step("eval")
    summary = {"annotation_errors": {k: {m: v for m, v in e.items() if m != "per_frame_mean_mm"} for k, e in ann.errors.items()},
               "tables": tables, "seconds": seconds,
               "pictures": [str(Path(p).resolve().relative_to(out.resolve())) for p in pictures]}  # relative to OUT
    write_text_atomic(out / "demo_summary.json", json.dumps(summary, indent=1, default=float))
    return DemoResult(out, ann.errors, tables, markdown, pictures, seconds)
