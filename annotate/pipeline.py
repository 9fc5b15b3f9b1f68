"""``ycbv annotate VIDEO``: the whole annotation of one recorded RGB-D video, stage by stage, resumable.

Stages, each with its own folder under ``OUT/stages/``:

1. ``1_init``: the first frame's manual poses (init.json, correspondences fitted) -> ``init.json``;
2. ``2_sdf``: the objects' signed distance grids (cached);
3. ``3_refine``: SDF refinement of each pose in the first depth frame, and the support plane -> ``refine.json``;
4. ``4_track``: the camera tracked through the depth video with the objects fixed -> one JSON per frame;
5. ``5_global``: camera poses of the key frames and the objects' poses refined together -> ``global.npz``;
6. ``6_final``: every frame's camera re-fitted to the refined objects, starting from the key frames ->
   one JSON per frame;
7. the annotated video ``OUT/data/NNNN/`` (label, box, meta, colour, depth for every frame);
8. ``OUT/report/``: per-frame residual and inlier plots, overlays, the frames with a poor fit, and, for a
   simulated video with its ground truth, the ADD error after each stage.

World frame: the first camera frame. A rerun skips finished stages and frames; a killed run loses at
most the frame in flight.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ycbvideo.atomic import atomic_path, write_text_atomic
from ycbvideo.errors import BadInputError, MissingFileError
from ycbvideo.geometry import inverse
from ycbvideo.models import ModelSet
from ycbvideo.provenance import write_provenance
from ycbvideo.sdf import model_sdf

from .correspondences import InitPoses, read_init_json, resolve_poses, write_init_json
from .global_refine import GlobalConfig, global_refine
from .plane import fit_support_plane
from .refine import RefineConfig, frame_points, refine_frame
from .tracking import SceneModel, TrackingConfig, pixel_rays, predict_pose, sampled_points, track_frame
from .video import VideoInput, open_video


@dataclass(frozen=True)
class AnnotateConfig:
    """One annotation run.

    Attributes:
        video: folder of FFFFFF-color.png / -depth.png frames.
        models: the object models folder.
        out: output root (stages/, data/NNNN/, report/).
        init: init.json with the first frame's poses.
        camera: camera file; default camera.json beside the frames or the first meta.mat.
        sdf_voxel: SDF grid spacing (m).
        key_every: every k-th frame is a key frame of the global refinement (the last one too).
        poor_fit_rms: frames whose final RMS distance (m) exceeds this are named in the report.
        vertmap: write the vertex map into every meta.mat.
        truth: ground truth of a simulated video (synth-video's ground_truth/NNNN.npz) to score each
            stage against; None for a real recording.
        data_dir: where the annotated frames go; default ``out/data/<video id>``.
        refine, tracking, global_refine: the stages' settings.
    """

    video: str
    models: str
    out: str
    init: str
    camera: str | None = None
    sdf_voxel: float = 0.002
    key_every: int = 3
    poor_fit_rms: float = 0.004
    vertmap: bool = True
    truth: str | None = None
    data_dir: str | None = None
    refine: RefineConfig = field(default_factory=RefineConfig)
    tracking: TrackingConfig = field(default_factory=TrackingConfig)
    global_refine: GlobalConfig = field(default_factory=GlobalConfig)


@dataclass
class AnnotateResult:
    """What a run produced: the output video folder, final poses and the per-stage errors (with truth)."""

    video_dir: Path
    names: list[str]
    T_world_from_obj: np.ndarray
    T_world_from_cam: np.ndarray
    rms: np.ndarray
    inliers: np.ndarray
    errors: dict[str, dict[str, float]]
    poor_frames: list[str]


def stage_dir(cfg: AnnotateConfig, name: str) -> Path:
    d = Path(cfg.out) / "stages" / name
    d.mkdir(parents=True, exist_ok=True)
    return d


def _pose_json(T: np.ndarray) -> list[list[float]]:
    return np.asarray(T, dtype=np.float64).tolist()


# ----------------------------------------------------------------------------- stages 1-3


def stage_init(cfg: AnnotateConfig, video: VideoInput) -> dict[str, np.ndarray]:
    """Resolved first-frame poses T_cam0_from_obj (correspondences fitted with the first depth)."""
    path = stage_dir(cfg, "1_init") / "init.json"
    if not path.is_file():
        init = read_init_json(cfg.init)
        poses = resolve_poses(init, video.depth(video.frame_ids[0]), video.camera.K)
        from .correspondences import InitObject

        write_init_json(path, InitPoses([InitObject(n, T) for n, T in poses.items()], video.frame_ids[0]))
    return resolve_poses(read_init_json(path))


def stage_sdf(cfg: AnnotateConfig, models: ModelSet, names: list[str]) -> dict:
    """SDF grid per object (cached in stages/2_sdf)."""
    cache = stage_dir(cfg, "2_sdf")
    return {n: model_sdf(models[n], cache, voxel_size=cfg.sdf_voxel) for n in names}


def stage_refine(cfg: AnnotateConfig, video: VideoInput, grids: dict, init: dict[str, np.ndarray]) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """(refined T_cam0_from_obj per object, support plane (n, d) in the first camera frame)."""
    path = stage_dir(cfg, "3_refine") / "refine.json"
    if path.is_file():
        data = json.loads(path.read_text())
        return {n: np.array(o["T_cam_from_obj"]) for n, o in data["objects"].items()}, np.array(data["plane"])
    depth = video.depth(video.frame_ids[0])
    pts = frame_points(depth, video.camera.K, cfg.refine.pixel_stride)
    plane, _ = fit_support_plane(pts, np.random.default_rng(0), cfg.refine.plane_threshold)
    results = refine_frame(depth, video.camera.K, grids, init, cfg.refine, plane_cam=plane)
    data = {"objects": {n: {"T_cam_from_obj": _pose_json(r.T_cam_from_obj), "inliers": int(r.inliers), "rms_m": float(r.rms)}
                        for n, r in results.items()},
            "plane": np.asarray(plane, dtype=np.float64).tolist()}
    write_text_atomic(path, json.dumps(data, indent=1))
    return {n: r.T_cam_from_obj for n, r in results.items()}, np.asarray(plane, dtype=np.float64)


# ----------------------------------------------------------------------------- stages 4-6


def _fit_record(fit) -> dict:
    """A tracked frame as the JSON record stored per frame."""
    return {"T_world_from_cam": _pose_json(fit.T_world_from_cam), "inliers": int(fit.inliers),
            "rms_m": float(fit.rms), "lost": bool(fit.lost)}


def _read_fits(folder: Path, frame_ids: tuple[str, ...]) -> list[dict]:
    """The consecutive per-frame results already in ``folder`` (from the first frame on)."""
    out = []
    for f in frame_ids:
        p = folder / f"{f}.json"
        if not p.is_file():
            break
        try:
            out.append(json.loads(p.read_text()))
        except json.JSONDecodeError:
            break  # not possible with atomic writes, but a damaged file is redone
    return out


def _track_frames(cfg, video, scene, folder: Path, start_pose, progress: bool, desc: str) -> list[dict]:
    """Track every frame into ``folder`` (one JSON each); ``start_pose(i, previous_poses)`` gives the
    starting camera pose of frame i. Resumes after the last frame written."""
    from ycbvideo.progress import progress_bar

    done = _read_fits(folder, video.frame_ids)
    poses = [np.array(d["T_world_from_cam"]) for d in done]
    cam = video.camera
    rays, sl = pixel_rays(cam.K, cam.height, cam.width, cfg.tracking.pixel_stride)
    for i in progress_bar(range(len(done), len(video.frame_ids)), desc=desc, unit="frame", disable=not progress,
                  initial=len(done), total=len(video.frame_ids)):
        f = video.frame_ids[i]
        fit = track_frame(sampled_points(video.depth(f), rays, sl), scene, start_pose(i, poses), cfg.tracking)
        record = _fit_record(fit)
        write_text_atomic(folder / f"{f}.json", json.dumps(record))
        poses.append(fit.T_world_from_cam)
        done.append(record)
    return done


def stage_track(cfg: AnnotateConfig, video: VideoInput, scene: SceneModel, progress: bool) -> list[dict]:
    """Camera tracking with the objects fixed; the first frame is the world frame."""
    return _track_frames(cfg, video, scene, stage_dir(cfg, "4_track"),
                         lambda i, poses: np.eye(4) if i == 0 else predict_pose(poses, cfg.tracking.constant_velocity),
                         progress, "track")


def key_frames(n_frames: int, every: int) -> list[int]:
    """Indices 0, k, 2k, ... and the last frame."""
    keys = list(range(0, n_frames, max(every, 1)))
    return keys if keys[-1] == n_frames - 1 else keys + [n_frames - 1]


def stage_global(cfg: AnnotateConfig, video: VideoInput, scene: SceneModel, tracked: list[dict]) -> tuple[np.ndarray, np.ndarray, list[int]]:
    """(refined T_world_from_cam of the key frames (K x 4 x 4), refined T_world_from_obj (J x 4 x 4), key indices)."""
    path = stage_dir(cfg, "5_global") / "global.npz"
    keys = key_frames(len(video.frame_ids), cfg.key_every)
    if path.is_file():
        with np.load(path) as z:
            return z["T_world_from_cam"], z["T_world_from_obj"], [int(k) for k in z["keys"]]
    cam = video.camera
    rays, sl = pixel_rays(cam.K, cam.height, cam.width, cfg.tracking.pixel_stride)
    points = [sampled_points(video.depth(video.frame_ids[k]), rays, sl) for k in keys]
    init = np.stack([np.array(tracked[k]["T_world_from_cam"]) for k in keys])
    res = global_refine(points, scene, init, cfg.global_refine)
    with atomic_path(path) as tmp:
        np.savez(tmp, T_world_from_cam=res.T_world_from_cam, T_world_from_obj=res.T_world_from_obj, keys=np.array(keys),
                 rms=res.rms, inliers=res.inliers, cost=np.array(res.cost))
    return res.T_world_from_cam, res.T_world_from_obj, keys


def stage_final(cfg, video, scene_refined: SceneModel, tracked: list[dict], key_poses: np.ndarray, keys: list[int],
                progress: bool) -> list[dict]:
    """Every frame's camera fitted to the refined objects, starting from its nearest key frame's refined
    pose carried over by the tracked relative motion (removing the drift global refinement found)."""
    tracked_T = [np.array(d["T_world_from_cam"]) for d in tracked]
    keys_arr = np.array(keys)

    def start(i: int, poses) -> np.ndarray:
        j = int(np.argmin(np.abs(keys_arr - i)))
        k = keys[j]
        return key_poses[j] @ inverse(tracked_T[k]) @ tracked_T[i]

    return _track_frames(cfg, video, scene_refined, stage_dir(cfg, "6_final"), start, progress, "final")


# ----------------------------------------------------------------------------- the run


def run_annotate(cfg: AnnotateConfig, progress: bool = True) -> AnnotateResult:
    """Run (or resume) every stage; returns the final poses and, with ``cfg.truth``, the errors."""
    from .labels import write_annotated_video
    from .report import poor_fit_frames, write_report
    from .truth import ground_truth_errors

    video = open_video(cfg.video, cfg.camera)
    if not Path(cfg.init).is_file():
        raise MissingFileError(cfg.init, "init.json with the first frame's poses does not exist")
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    write_provenance(out / "annotate_config.json", cfg)
    init = stage_init(cfg, video)
    names = list(init)
    models = ModelSet.load(cfg.models, names=names)
    grids = stage_sdf(cfg, models, names)
    refined, plane = stage_refine(cfg, video, grids, init)
    scene = SceneModel([grids[n] for n in names], [refined[n] for n in names], plane)
    tracked = stage_track(cfg, video, scene, progress)
    key_poses, objs, keys = stage_global(cfg, video, scene, tracked)
    scene_refined = SceneModel(scene.grids, list(objs), plane)
    final = stage_final(cfg, video, scene_refined, tracked, key_poses, keys, progress)
    T_wc = np.stack([np.array(d["T_world_from_cam"]) for d in final])
    T_wo = {n: objs[i] for i, n in enumerate(names)}
    video_dir = Path(cfg.data_dir) if cfg.data_dir else out / "data" / video.video_id
    write_annotated_video(video, video_dir, models, T_wo, [inverse(T) for T in T_wc], cfg.vertmap, progress)
    stages = {
        "init": (np.eye(4)[None], np.stack([init[n] for n in names])),
        "refine": (np.eye(4)[None], np.stack([refined[n] for n in names])),
        "tracking": (np.stack([np.array(d["T_world_from_cam"]) for d in tracked]), np.stack([refined[n] for n in names])),
        "global": (T_wc, objs),
    }
    errors = ground_truth_errors(cfg.truth, names, models, stages) if cfg.truth else {}
    rms = np.array([d["rms_m"] for d in final])
    inliers = np.array([d["inliers"] for d in final])
    poor = poor_fit_frames(rms, inliers, cfg.poor_fit_rms)
    write_report(out / "report", video, video_dir, names, tracked, final, errors, poor)
    return AnnotateResult(video_dir, names, objs, T_wc, rms, inliers, errors, [video.frame_ids[i] for i in poor])
