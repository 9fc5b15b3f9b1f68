"""Simulated RGB-D videos annotated end to end, for the annotate tests: object models ->
``synth.video.synth_video`` -> the truth's init-frame poses perturbed (``annotate.simulated_init``) ->
``AnnotateConfig`` -> ``run_annotate``.

Layout under a scene's ``root``: ``sim/`` (synth-video's output: ``data/0000/``, ``ground_truth/0000.npz``),
``init.json`` and, by default, the annotation in ``out/``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from annotate.pipeline import AnnotateConfig, AnnotateResult, run_annotate
from annotate.simulated_init import write_perturbed_init
from ycbvideo.geometry.camera import Camera
from ycbvideo.models.model_set import ModelSet


@dataclass(frozen=True)
class SimulatedVideo:
    """A simulated video and the perturbed init poses of its objects.

    Attributes:
        root: the scene's folder.
        models: the models folder.
        video: the frames (``root/sim/data/0000``).
        truth: the ground truth (``root/sim/ground_truth/0000.npz``).
        init: init.json (``root/init.json``).
    """

    root: Path
    models: Path
    video: Path
    truth: Path
    init: Path


def simulated_video(root: Path, models: ModelSet, objects: Sequence[str], camera: Camera, frames: int, seed: int,
                    offsets: tuple[float, float] = (0.02, 10.0), init_seed: int = 1) -> SimulatedVideo:
    """Render ``frames`` frames of ``objects`` (model names of ``models``, a name repeated for copies) seen by
    ``camera`` (scene, camera path and noise from ``seed``) into ``root/sim``, and write ``root/init.json``:
    the truth's first-frame poses moved by up to ``offsets`` (metres, degrees), drawn with ``init_seed``."""
    from synth.video import VideoConfig, synth_video

    root = Path(root)
    synth_video(models, VideoConfig(frames=frames, objects=tuple(objects), camera=camera, seed=seed), root / "sim",
                progress=False)
    truth = root / "sim" / "ground_truth" / "0000.npz"
    init = write_perturbed_init(root / "init.json", truth, offsets[0], np.deg2rad(offsets[1]), seed=init_seed)
    return SimulatedVideo(root, Path(models.root), root / "sim" / "data" / "0000", truth, init)


def annotate_simulated(sim: SimulatedVideo, out: Path | None = None, truth: bool = True,
                       **fields) -> tuple[AnnotateConfig, AnnotateResult]:
    """(the config, the result) of ``run_annotate`` on ``sim`` from its init.json into ``out`` (default
    ``sim.root/out``), scored against its truth where ``truth``; ``fields``: further AnnotateConfig fields."""
    cfg = AnnotateConfig(video=str(sim.video), models=str(sim.models), out=str(out or sim.root / "out"),
                         init=str(sim.init), truth=str(sim.truth) if truth else None, **fields)
    return cfg, run_annotate(cfg, progress=False)
