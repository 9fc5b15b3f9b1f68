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
from typing import TYPE_CHECKING, Callable

import numpy as np

if TYPE_CHECKING:
    from annotate.pipeline import AnnotateResult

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
        vertmaps: write the vertex map into every meta.mat of the video (``OUT/sim``) and of its annotation
            (about 1 MB a 640 x 480 frame each, 190 MB at the defaults); by default left out: nothing in
            the demo reads them (the annotation reads colour, depth and camera.json).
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
    vertmaps: bool = False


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


def subset_models(models_dir: Path, names: tuple[str, ...], out: Path) -> Path:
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
    """The YCB-Video camera (videos 0000-0059) at half size, 320 x 240."""
    from dataclasses import replace

    from ycbvideo.geometry.camera import YCBV_CAMERA_UW

    return replace(YCBV_CAMERA_UW.scaled(0.5, 0.5), name="asus-uw-half")


def write_overlays(dataset: Path, predictions: Path, keys: list[str], out: Path, models_dir: Path) -> list[Path]:
    """The test images with their ground truth (outlines) and each object's matched prediction coloured by its
    error, at a size a person can read (:func:`ycbvideo.vis.eval_overlay.write_prediction_overlays`);
    ``models_dir`` must hold every class the frames show."""
    from ycbvideo.vis.eval_overlay import write_prediction_overlays

    return write_prediction_overlays(dataset, predictions, keys, out, models_dir)


class StepTimer:
    """Wall seconds of each demo step: ``done(name)`` records the time since the previous step ended (or since
    the timer was made) and says it."""

    def __init__(self, say: Callable[[str], None]):
        self.say = say
        self.seconds: dict[str, float] = {}
        self._t0 = time.perf_counter()

    def done(self, name: str) -> None:
        """Record step ``name`` as ended now and say its seconds."""
        now = time.perf_counter()
        self.seconds[name] = now - self._t0
        self._t0 = now
        self.say(f"      ({name}: {self.seconds[name]:.0f} s)")


@dataclass(frozen=True)
class DemoModels:
    """Step 1's result: ``all_models`` (the proxies or the given folder), ``demo`` (the folder of ``objects``
    only, ``OUT/models_demo``) and the demo's object names."""

    all_models: Path
    demo: Path
    objects: tuple[str, ...]


def prepare_models(cfg: DemoConfig, out: Path, say: Callable[[str], None]) -> DemoModels:
    """Step 1: the procedural proxies (``OUT/models``) or ``cfg.models``, and the demo objects' subset."""
    from ycbvideo.models.model_set import ModelSet
    from ycbvideo.models.proxies import ensure_proxies

    if cfg.models is None:
        say("[1/7] procedural proxy models")
        all_models = ensure_proxies(out / "models")
        objects = cfg.objects or DEMO_OBJECTS
    else:
        all_models = Path(cfg.models)
        objects = cfg.objects or tuple(ModelSet.load(all_models).names[:6])
        say(f"[1/7] models of {all_models}: {', '.join(objects)}")
    return DemoModels(all_models, subset_models(all_models, objects, out / "models_demo"), objects)


def simulate_video(cfg: DemoConfig, out: Path, models: DemoModels, say: Callable[[str], None],
                   progress: bool) -> tuple[Path, Path]:
    """Step 2: the simulated RGB-D video (``OUT/sim``); returns (video folder, first frame's truth .npz)."""
    from synth.video import VideoConfig, synth_video
    from ycbvideo.models.model_set import ModelSet

    say(f"[2/7] simulated RGB-D video, {cfg.video_frames} frames of {len(models.objects)} objects")
    video = synth_video(ModelSet.load(models.demo),
                        VideoConfig(frames=cfg.video_frames, objects=models.objects, seed=cfg.seed, vertmap=cfg.vertmaps),
                        out / "sim", progress=progress)
    return video, out / "sim" / "ground_truth" / "0000.npz"


def annotate_video(cfg: DemoConfig, out: Path, models: DemoModels, video: Path, truth: Path,
                   say: Callable[[str], None], progress: bool) -> "AnnotateResult":
    """Step 3: the annotation (``OUT/annotation``) from first-frame poses 2 cm / 10 degrees off the truth;
    says the ADD error after each stage; returns run_annotate's result."""
    from annotate.pipeline import AnnotateConfig, run_annotate
    from annotate.simulated_init import write_perturbed_init

    say("[3/7] annotation from first-frame poses 2 cm / 10 degrees off")
    init = out / "annotation_init.json"
    if not init.is_file():
        write_perturbed_init(init, truth, 0.02, np.deg2rad(10.0), cfg.seed)
    ann = run_annotate(AnnotateConfig(video=str(video), models=str(models.demo), out=str(out / "annotation"),
                                      init=str(init), truth=str(truth), vertmap=cfg.vertmaps), progress=progress)
    for stage, e in ann.errors.items():
        say(f"      ADD after {stage:<9} mean {e['mean_add_mm']:6.2f} mm   p99 {e['p99_add_mm']:6.2f} mm")
    return ann


def synthesize_frames(cfg: DemoConfig, out: Path, models: DemoModels, say: Callable[[str], None],
                      progress: bool) -> tuple[list[str], Path]:
    """Step 4: the synthetic training and held-out frames (``OUT/train_set``, ``OUT/test_set``, each with a
    copy of the demo models); returns (held-out frame keys, their keyframe list file)."""
    from synth.compose import FrameConfig
    from synth.run import SynthConfig, run_synth
    from synth.scene import SceneConfig
    from ycbvideo.atomic import link_or_copy_atomic
    from ycbvideo.formats.image_sets import write_frame_list

    say(f"[4/7] synthetic frames: {cfg.train_frames} to train on, {cfg.test_frames} held out")
    n_obj = len(models.objects)
    frame_cfg = FrameConfig(_small_camera(), SceneConfig(min_objects=min(3, n_obj), max_objects=n_obj, max_distractors=2))
    for name, n, seed in (("train_set", cfg.train_frames, cfg.seed), ("test_set", cfg.test_frames, cfg.seed + 1000)):
        run_synth(SynthConfig(n=n, out=str(out / name), frame=frame_cfg, models=str(models.demo), seed=seed,
                              workers=cfg.workers), progress=progress)
    test_keys = [f"data_syn/{i:06d}" for i in range(cfg.test_frames)]
    keyframes = out / "test_set" / "image_sets" / "keyframe.txt"
    write_frame_list(keyframes, test_keys)
    for d in ("train_set", "test_set"):  # the demo models' files, hard-linked where the disk allows
        if not (out / d / "models").exists():
            shutil.copytree(models.demo, out / d / "models", copy_function=link_or_copy_atomic)
    return test_keys, keyframes


def train_network(cfg: DemoConfig, out: Path, say: Callable[[str], None], progress: bool) -> Path:
    """Step 5: the CPU PoseCNN trained (or resumed) on ``OUT/train_set`` into ``OUT/training``; says the loss
    before and after; returns the latest checkpoint's path."""
    from posecnn.train import TrainConfig, train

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
    return latest


def predict_test_set(out: Path, checkpoint: Path, test_keys: list[str], say: Callable[[str], None],
                     progress: bool) -> dict[str, Path]:
    """Step 6: predictions on the held-out frames without (``network``) and with ICP (``icp``), each a
    ``OUT/predictions/<name>.jsonl`` (kept where a rerun finds it); returns name -> file."""
    from posecnn.predict import PredictConfig, run_predict

    say("[6/7] predictions on the held-out frames, without and with ICP")
    preds = {}
    for refine in ("none", "icp"):
        name = "network" if refine == "none" else "icp"
        path = out / "predictions" / f"{name}.jsonl"
        if not path.is_file():
            run_predict(checkpoint, out / "test_set", path, keys=test_keys, config=PredictConfig(refine=refine), progress=progress)
        preds[name] = path
    return preds


def evaluate_predictions(out: Path, preds: dict[str, Path], keyframes: Path, test_keys: list[str], models: DemoModels,
                         say: Callable[[str], None]) -> tuple[dict[str, list[dict]], dict[str, str], list[Path]]:
    """Step 7: each prediction file's evaluation (``OUT/eval/<name>``) and overlays of its first 4 frames;
    returns (name -> table rows as JSON, name -> markdown table, every picture: the evaluation's and the
    annotation report's)."""
    from ycbvideo.eval.evaluate import EvalConfig, run_evaluation

    say("[7/7] evaluation")
    tables, markdown, pictures = {}, {}, []
    for name, path in preds.items():
        ecfg = EvalConfig(dataset=str(out / "test_set"), predictions=str(path), keyframes=str(keyframes),
                          out=str(out / "eval" / name))
        res = run_evaluation(ecfg)
        tables[name] = [r.to_json() for r in res.table]
        markdown[name] = res.table_markdown(ecfg)
        pictures += [Path(p) for p in (res.files or {}).values() if str(p).endswith(".png")]
        pictures += write_overlays(out / "test_set", path, test_keys[:4], out / "eval" / name / "overlays", models.all_models)
    pictures += sorted((out / "annotation" / "report").glob("*.png")) + sorted((out / "annotation" / "report" / "overlays").glob("*.png"))
    return tables, markdown, pictures


def write_summary(out: Path, annotation_errors: dict, tables: dict[str, list[dict]], seconds: dict[str, float],
                  pictures: list[Path]) -> None:
    """``OUT/demo_summary.json``: the annotation errors (without the per-frame lists), the evaluation tables, the
    steps' seconds and the pictures' paths relative to OUT."""
    from ycbvideo.atomic import write_text_atomic

    summary = {"annotation_errors": {k: {m: v for m, v in e.items() if m != "per_frame_mean_mm"} for k, e in annotation_errors.items()},
               "tables": tables, "seconds": seconds,
               "pictures": [str(Path(p).resolve().relative_to(out.resolve())) for p in pictures]}  # relative to OUT
    write_text_atomic(out / "demo_summary.json", json.dumps(summary, indent=1, default=float))


def run_demo(cfg: DemoConfig, say: Callable[[str], None] = print, progress: bool = True) -> DemoResult:
    """Run (or resume) every step of the demo; ``say`` gets one line per step."""
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    timer = StepTimer(say)
    models = prepare_models(cfg, out, say)
    timer.done("models")
    video, truth = simulate_video(cfg, out, models, say, progress)
    timer.done("video")
    ann = annotate_video(cfg, out, models, video, truth, say, progress)
    timer.done("annotate")
    test_keys, keyframes = synthesize_frames(cfg, out, models, say, progress)
    timer.done("synth")
    checkpoint = train_network(cfg, out, say, progress)
    timer.done("train")
    preds = predict_test_set(out, checkpoint, test_keys, say, progress)
    timer.done("predict")
    tables, markdown, pictures = evaluate_predictions(out, preds, keyframes, test_keys, models, say)
    timer.done("eval")
    write_summary(out, ann.errors, tables, timer.seconds, pictures)
    return DemoResult(out, ann.errors, tables, markdown, pictures, timer.seconds)
