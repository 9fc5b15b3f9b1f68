"""``ycbv annotate VIDEO``: the whole annotation of one recorded RGB-D video, stage by stage, resumable.

Stages, each with its own folder under ``OUT/stages/``:

1. ``1_init``: the init frame's manual poses (init.json, correspondences fitted) -> ``init.json``; the
   init frame is init.json's ``frame`` (default: the first), and the depth units are checked against
   the models there (:mod:`annotate.units`);
2. ``2_sdf``: the objects' signed distance grids (cached, one per model: instances share it);
3. ``3_refine``: SDF refinement of each pose in the init frame's depth, and the support plane ->
   ``refine.json``; a refinement without support (too few inliers, a rendered silhouette that the depth
   does not show, or a large jump without strong support: :mod:`annotate.support`) does not move the
   object; such objects, and those only weakly supported, are searched around their start (the global
   stage, :mod:`annotate.capture`), and take the best supported capture; otherwise they keep the manual pose;
4. ``4_track``: the camera tracked through the depth video with the objects fixed, forward from the
   init frame to the last and backward from it to the first -> one JSON per frame;
5. ``5_global``: camera poses of the key frames (every k-th, the last and the init frame) and the
   objects' poses refined together -> ``global.npz``; a large move of an object that the key frames do
   not strongly support is refused (``global.json``);
6. ``6_final``: every frame's camera re-fitted to the refined objects, starting from the key frames ->
   one JSON per frame;
7. the annotated video ``OUT/data/NNNN/`` (label, instance, box, meta, colour, depth for every frame) and
   each frame's support per object (``stages/7_support/FFFFFF.json``);
8. ``OUT/report/``: per-frame residual and inlier plots, overlays, the frames with a poor fit, the support
   of every object per stage, the flagged objects (those whose final poses the frames do not support:
   :func:`annotate.report.flag_objects`) and, for a simulated video with its ground truth, the errors
   after each stage.

Objects are instances, keyed "name" / "name#k" (:func:`ycbvideo.formats.frame.instance_key`), of the models
folder's object set (any names; the YCB-Video classes are one set among others). World frame: the init
frame's camera. A rerun skips finished stages and frames; a killed run loses at most the frame in flight,
and its temporary files are removed at the next start. ``stages/.ycbv-inputs.json`` records what the kept
stages were made from (:func:`stage_inputs`: the frames, the camera, the init file's content, the models'
files, each stage's settings); a rerun with other inputs is refused naming them, or with ``force`` redoes
the stages from the first one they affect (:data:`FIRST_STAGE`). One run per OUT at a time (``OUT/.ycbv.lock``).
"""

from __future__ import annotations

from contextlib import ExitStack
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ycbvideo.errors import BadInputError, MissingFileError, check_output_dir
from ycbvideo.formats.frame import instance_model_name
from ycbvideo.models.objects import ObjectSet, load_models_folder_set

from .capture import CaptureConfig
from .correspondences import check_init_in_view, read_init_json
from .global_refine import GlobalConfig
from .refine import RefineConfig
from .stages import (FIRST_STAGE, STAGES, TABLE, Hook, RunContext, StageState, init_frame_index, key_frames,  # noqa: F401
                     run_stages, spin_of_manual_pose, stage_dir, stage_final, stage_global, stage_init,
                     stage_refine, stage_sdf, stage_track, timed, track_order)
from .support import SupportConfig
from .tracking import TrackingConfig
from .video import VideoInput, check_frames, open_video

@dataclass(frozen=True)
class AnnotateConfig:
    """One annotation run.

    Attributes:
        video: folder of FFFFFF-color.png / -depth.png frames.
        models: the object models folder (its object set: objects.json, models_info.json or the folders).
        out: output root (stages/, data/NNNN/, report/).
        init: init.json with the init frame's poses.
        camera: camera file (any format ycbvideo.formats.camera_files.load_camera reads); default camera.json beside
            the frames or the first meta.mat. Its factor_depth / depth_scale is honoured.
        depth_scale: depth PNG units per metre, overriding every file (None: from the files).
        sdf_voxel: SDF grid spacing (m).
        key_every: every k-th frame is a key frame of the global refinement (the last and the init frame too).
        poor_fit_rms: frames whose final RMS distance (m) exceeds this are named in the report.
        vertmap: write the vertex map into every meta.mat.
        truth: ground truth of a simulated video (synth-video's ground_truth/NNNN.npz) to score each
            stage against; None for a real recording.
        data_dir: where the annotated frames go; default ``out/data/<video id>``.
        check_units: stop when the depth units disagree with the models (annotate.units).
        refine, tracking, global_refine, support: the stages' settings.
        capture: the global search of the refinement stage (:mod:`annotate.capture`) for the objects whose
            local fit the init frame does not support.
    """

    video: str
    models: str
    out: str
    init: str
    camera: str | None = None
    depth_scale: float | None = None
    sdf_voxel: float = 0.002
    key_every: int = 3
    poor_fit_rms: float = 0.004
    vertmap: bool = True
    truth: str | None = None
    data_dir: str | None = None
    check_units: bool = True
    refine: RefineConfig = field(default_factory=RefineConfig)
    tracking: TrackingConfig = field(default_factory=TrackingConfig)
    global_refine: GlobalConfig = field(default_factory=GlobalConfig)
    support: SupportConfig = field(default_factory=SupportConfig)
    capture: CaptureConfig = field(default_factory=CaptureConfig)


@dataclass
class AnnotateResult:
    """What a run produced.

    Attributes:
        video_dir: the annotated frames.
        names: the objects' instance keys ("name", "name#1"), in meta order.
        T_world_from_obj: (J, 4, 4) final object poses (world: the init frame's camera).
        T_world_from_cam: (F, 4, 4) final camera poses.
        rms, inliers: (F,) final depth fit per frame.
        errors: per stage errors against the truth ({} without one).
        poor_frames: frame ids with a poor depth fit.
        flagged: instance key -> reasons, for every object whose pose lacks support (empty: none).
        init_frame: the init frame's id.
    """

    video_dir: Path
    names: list[str]
    T_world_from_obj: np.ndarray
    T_world_from_cam: np.ndarray
    rms: np.ndarray
    inliers: np.ndarray
    errors: dict[str, dict[str, float]]
    poor_frames: list[str]
    flagged: dict[str, list[str]] = field(default_factory=dict)
    init_frame: str = ""


def check_inputs(cfg: AnnotateConfig) -> tuple[VideoInput, ObjectSet]:
    """(the video, the models folder's object set) after checking, before anything is written, every input a
    run reads: every frame's colour and depth PNG complete and of the camera's size (:func:`check_frames`),
    init.json's objects in the set, its frame in the video and its poses in front of the camera and near the
    image (:func:`check_init_in_view`), ``key_every`` >= 1, and the output folders writable or creatable."""
    video = open_video(cfg.video, cfg.camera, cfg.depth_scale)
    check_frames(video)
    if not Path(cfg.init).is_file():
        raise MissingFileError(cfg.init, "init.json with the init frame's poses does not exist")
    objects = load_models_folder_set(cfg.models)
    init = read_init_json(cfg.init, objects)
    init_frame_index(video, init, cfg.init)
    check_init_in_view(init, video.camera, cfg.init)
    if cfg.key_every < 1:
        raise BadInputError("key_every", f"must be at least 1, got {cfg.key_every}")
    check_output_dir(cfg.out)
    if cfg.data_dir:
        check_output_dir(cfg.data_dir, "annotated video folder")
    return video, objects


# ----------------------------------------------------------------------------- what the stages are made from

def stage_inputs(cfg: AnnotateConfig, video: VideoInput, objects: ObjectSet) -> dict[str, str]:
    """What the stages are made from, as ycbvideo.resume digests (keys: the inputs of :data:`annotate.stages.TABLE`): the video's
    colour and depth files (size, mtime), the camera and depth factor, the init file's content, the files of
    the models it names (and the set's records), and each stage's settings."""
    from ycbvideo.models.objects import MODELS_INFO_FILE, OBJECTS_FILE
    from ycbvideo.resume import content_digest, digest, folder_stamps, tree_stamp

    wanted = {f"{f}-{kind}.png" for f in video.frame_ids for kind in ("color", "depth")}
    frames = {n: st for n, st in folder_stamps(video.folder).items() if n in wanted}
    names = sorted({instance_model_name(o.key) for o in read_init_json(cfg.init, objects).objects})
    models = Path(cfg.models)
    return {
        "frames": digest(frames),
        "camera": digest({"camera": replace(video.camera, factor_depth=None).to_json(), "factor_depth": video.factor_depth}),
        "init": str(content_digest(cfg.init)),
        "models": tree_stamp([models / n for n in names] + [models / OBJECTS_FILE, models / MODELS_INFO_FILE]),
        "sdf": digest(cfg.sdf_voxel),
        "refine": digest({"refine": cfg.refine, "support": cfg.support, "capture": cfg.capture}),
        "tracking": digest(cfg.tracking),
        "global": digest({"global": cfg.global_refine, "key_every": cfg.key_every, "support": cfg.support}),
        "labels": digest({"vertmap": cfg.vertmap, "support": cfg.support,
                          "data_dir": str(Path(cfg.data_dir).resolve()) if cfg.data_dir else None}),
    }


def prepare_stages(cfg: AnnotateConfig, video: VideoInput, objects: ObjectSet, force: bool) -> list[str]:
    """Check the kept stages against their inputs (the lock of OUT held); returns the stage folders removed
    to be redone. Changed inputs without ``force`` are a BadInputError naming them and ``--force``;
    ``force`` redoes every stage from the first one the changed inputs affect (all stages where none changed)."""
    import shutil

    from ycbvideo.resume import changed_inputs, record_inputs, refuse_changed

    stages = Path(cfg.out) / "stages"
    digests = stage_inputs(cfg, video, objects)
    changed = changed_inputs(stages, digests)
    first = min((STAGES.index(FIRST_STAGE[c]) for c in changed if c in FIRST_STAGE), default=0)
    if changed and not force:
        raise refuse_changed(stages, changed, f"the stages from {STAGES[first]} on")
    removed = []
    if changed or force:
        for name in STAGES[first:]:
            if (stages / name).is_dir():
                shutil.rmtree(stages / name)
                removed.append(name)
    stages.mkdir(parents=True, exist_ok=True)
    record_inputs(stages, digests)
    return removed


# ----------------------------------------------------------------------------- the run


def run_annotate(cfg: AnnotateConfig, progress: bool = True, force: bool = False, hook: Hook | None = None) -> AnnotateResult:
    """Run (or resume) every stage; returns the final poses, the flagged objects and, with ``cfg.truth``, the errors.

    ``force``: redo the stages whose inputs changed since they were kept (see :func:`prepare_stages`);
    without it such a rerun is refused. A second run on the same OUT stops at once (ResourceError naming
    the first's PID). ``hook``: ``hook(name)`` gives a context manager entered around each stage of
    :data:`annotate.stages.TABLE`, the report ("8_report") and the scoring against the truth ("scoring"),
    as a benchmark's timer.
    """
    from ycbvideo.resume import output_lock

    video, objects = check_inputs(cfg)  # everything checked before the first write (the lock file)
    with output_lock(cfg.out, "ycbv annotate"):
        return _run_locked(cfg, video, objects, progress, force, hook)


def _run_locked(cfg: AnnotateConfig, video: VideoInput, objects: ObjectSet, progress: bool, force: bool,
                hook: Hook | None) -> AnnotateResult:
    """run_annotate's stages, with OUT locked: leftovers of a killed run removed, the kept stages checked
    against their inputs, then every stage run or resumed, the report written."""
    from ycbvideo.resume import remove_temporaries

    out = Path(cfg.out)
    remove_temporaries(out)
    if cfg.data_dir:
        remove_temporaries(cfg.data_dir)
    prepare_stages(cfg, video, objects, force)
    with ExitStack() as resources:
        s = run_stages(StageState(cfg, video, objects, progress, resources), hook)
    return _finish(s, hook)


def _finish(s: StageState, hook: Hook | None) -> AnnotateResult:
    """The annotated video's root files, the errors against the truth (with ``cfg.truth``) and the report."""
    from .labels import write_root_files
    from .report import RunFindings, flag_objects, poor_fit_frames, write_report
    from .truth import ground_truth_errors

    cfg, video, keys, init, objs = s.cfg, s.video, s.keys, s.init, s.objs
    write_root_files(s.video_dir, s.objects, cfg.models)
    T_wc = np.stack([np.array(d["T_world_from_cam"]) for d in s.final])
    refined = np.stack([s.refined[k] for k in keys])
    stages = {
        "init": (np.eye(4)[None], np.stack([init[k] for k in keys]), [s.i0]),
        "refine": (np.eye(4)[None], refined, [s.i0]),
        "tracking": (np.stack([np.array(d["T_world_from_cam"]) for d in s.tracked]), refined, None),
        "global": (T_wc, objs, None),
    }
    with timed(hook, "scoring"):
        errors = ground_truth_errors(cfg.truth, keys, s.models, stages, s.symmetric) if cfg.truth else {}
    rms = np.array([d["rms_m"] for d in s.final])
    inliers = np.array([d["inliers"] for d in s.final])
    poor = poor_fit_frames(rms, inliers, cfg.poor_fit_rms)
    flags = flag_objects(keys, video.frame_ids, s.refine_records, s.global_records, s.support, cfg.support)
    f0 = video.frame_ids[s.i0]
    found = RunFindings(keys=keys, objects=s.objects, tracked=s.tracked, final=s.final, errors=errors, poor=poor,
                        init_frame=f0, units=s.units, refine=s.refine_records, global_moves=s.global_records, flags=flags)
    with timed(hook, "8_report"):
        write_report(Path(cfg.out) / "report", video, s.video_dir, found)
    return AnnotateResult(s.video_dir, keys, objs, T_wc, rms, inliers, errors, [video.frame_ids[i] for i in poor],
                          {k: f["reasons"] for k, f in flags.items() if f["flagged"]}, f0)
