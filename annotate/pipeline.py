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

import json
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from ycbvideo.atomic import atomic_path, write_text_atomic
from ycbvideo.errors import BadInputError, MissingFileError, check_output_dir
from ycbvideo.formats.frame import parse_instance_key
from ycbvideo.geometry import inverse
from ycbvideo.geometry.symmetry import hold_spin
from ycbvideo.models.model_set import ModelSet
from ycbvideo.models.objects import ObjectSet, load_models_folder_set
from ycbvideo.models.sdf import model_sdf
from ycbvideo.provenance import write_provenance

from .capture import CaptureConfig, CaptureScene, capture
from .correspondences import InitObject, InitPoses, check_init_in_view, read_init_json, resolve_poses, write_init_json
from .global_refine import GlobalConfig, global_refine
from .plane import fit_support_plane
from .refine import RefineConfig, frame_points, refine_frame
from .support import Observed, SupportConfig, model_jump, render_support
from .tracking import SceneModel, TrackingConfig, pixel_rays, plane_in_camera, predict_pose, sampled_points, track_frame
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


def stage_dir(cfg: AnnotateConfig, name: str) -> Path:
    d = Path(cfg.out) / "stages" / name
    d.mkdir(parents=True, exist_ok=True)
    return d


def _pose_json(T: np.ndarray) -> list[list[float]]:
    return np.asarray(T, dtype=np.float64).tolist()


def model_name(key: str) -> str:
    """The model name of an instance key ("my_cup#1" -> "my_cup")."""
    return parse_instance_key(key)[0]


def init_frame_index(video: VideoInput, init: InitPoses, where: str) -> int:
    """Index of init.json's ``frame`` in the video (the first frame where it names none)."""
    if not init.frame:
        return 0
    frame = init.frame.zfill(6) if init.frame.isdigit() else init.frame
    if frame not in video.frame_ids:
        raise BadInputError(f"{where}: frame", f"frame {init.frame!r} is not in the video {video.folder} "
                                               f"(frames {video.frame_ids[0]}..{video.frame_ids[-1]})")
    return video.frame_ids.index(frame)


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


# ----------------------------------------------------------------------------- stages 1-3


def stage_init(cfg: AnnotateConfig, video: VideoInput, objects: ObjectSet) -> tuple[dict[str, np.ndarray], int]:
    """(resolved init-frame poses T_cam_from_obj per instance key (correspondences fitted with that frame's
    depth), the init frame's index)."""
    path = stage_dir(cfg, "1_init") / "init.json"
    if not path.is_file():
        init = read_init_json(cfg.init, objects)
        i0 = init_frame_index(video, init, cfg.init)
        poses = resolve_poses(init, video.depth(video.frame_ids[i0]), video.camera.K)
        objs = [InitObject(o.name, poses[o.key], instance=o.instance) for o in init.objects]
        write_init_json(path, InitPoses(objs, video.frame_ids[i0]))
    init = read_init_json(path, objects)
    return resolve_poses(init), init_frame_index(video, init, str(path))


def stage_sdf(cfg: AnnotateConfig, models: ModelSet, names: list[str]) -> dict:
    """SDF grid per model name (cached in stages/2_sdf)."""
    cache = stage_dir(cfg, "2_sdf")
    return {n: model_sdf(models[n], cache, voxel_size=cfg.sdf_voxel) for n in names}


@dataclass(frozen=True)
class RunContext:
    """What the stages from the refinement on share within one run.

    Attributes:
        cfg: the run's settings.
        video: the video.
        i0: the init frame's index.
        keys: the objects' instance keys, in meta order.
        models: the objects' models (their object set: ``models.objects``).
        symmetric: per instance key, whether a move is measured modulo the object's symmetry (BOP's convention).
        renderer: the run's one ycbvideo.render.Renderer of the models.
        progress: show progress bars.
    """

    cfg: AnnotateConfig
    video: VideoInput
    i0: int
    keys: tuple[str, ...]
    models: ModelSet
    symmetric: dict[str, bool]
    renderer: Any
    progress: bool = True


def _accept(run: RunContext, key: str, before: np.ndarray, after: np.ndarray, inliers: int | None,
            support, searched: bool = False) -> tuple[bool, str, float]:
    """Whether a stage may move object ``key`` from ``before`` to ``after`` (same frame), given the
    refinement's inlier count (None: not a refinement) and the support at ``after``: (accepted, the
    reason where refused, the jump (m)). A ``searched`` pose (the global stage's best of its whole search
    region) may jump without strong support: the jump is what the search is for."""
    cfg = run.cfg.support
    m = run.models[model_name(key)]
    jump = model_jump(after, before, m.points, run.symmetric[key])
    if inliers is not None and inliers < cfg.min_inliers:
        return False, f"{inliers} inlier points (< {cfg.min_inliers})", jump
    if support.status == "unsupported":
        return False, "; ".join(support.reasons), jump
    if support.status in ("hidden", "out_of_view"):
        return False, f"{support.status} in the frame: no depth to support a move", jump
    if not searched and jump > cfg.max_jump * m.diameter and not support.strong(cfg):
        return False, (f"a jump of {jump * 1000:.0f} mm (> {cfg.max_jump:g} x the {m.diameter * 1000:.0f} mm diameter) "
                       "without strong support"), jump
    return True, "", jump


def spin_of_manual_pose(T: np.ndarray, T_manual: np.ndarray, model) -> np.ndarray:
    """``T`` (4x4, init camera / world frame) with its spin about each continuous symmetry axis of ``model``'s
    object set record set to the manual pose's: that angle is unobservable, so the fits must not move it
    (the surface, and so every label, depth and ADD-S, is unchanged). Objects without one: ``T``."""
    for c in model.info.symmetry.continuous:
        T = hold_spin(T, T_manual, np.asarray(c.axis), np.asarray(c.offset))
    return T


def stage_refine(run: RunContext, grids: dict, init: dict[str, np.ndarray]) -> tuple[dict[str, np.ndarray], np.ndarray, dict]:
    """(T_cam0_from_obj per instance key: the refined pose where the depth supports it, else the manual
    one; the support plane (n, d) in the init camera frame; the per-object records of refine.json)."""
    cfg, video = run.cfg, run.video
    path = stage_dir(cfg, "3_refine") / "refine.json"
    if path.is_file():
        data = json.loads(path.read_text())
        return ({k: np.array(o["T_cam_from_obj"]) for k, o in data["objects"].items()}, np.array(data["plane"]),
                data["objects"])
    f0 = video.frame_ids[run.i0]
    depth = video.depth(f0)
    cam = video.camera
    pts = frame_points(depth, cam.K, cfg.refine.pixel_stride)
    plane, _ = fit_support_plane(pts, np.random.default_rng(0), cfg.refine.plane_threshold)
    keys = list(init)
    results = refine_frame(depth, cam.K, {k: grids[model_name(k)] for k in keys}, init, cfg.refine, plane_cam=plane)
    observed = Observed(depth, plane, video.rgb(f0))
    before, _ = render_support(run.renderer, cam, [(model_name(k), init[k]) for k in keys], observed, cfg.support)
    after, _ = render_support(run.renderer, cam, [(model_name(k), results[k].T_cam_from_obj) for k in keys], observed,
                              cfg.support)
    records, poses = {}, {}
    for j, k in enumerate(keys):
        r = results[k]
        ok, reason, jump = _accept(run, k, init[k], r.T_cam_from_obj, r.inliers, after[j])
        poses[k] = r.T_cam_from_obj if ok else init[k]
        records[k] = {"T_cam_from_obj": _pose_json(poses[k]), "T_refined": _pose_json(r.T_cam_from_obj),
                      "accepted": ok, "reason": reason, "jump_mm": jump * 1000, "inliers": int(r.inliers),
                      "rms_m": float(r.rms), "support": after[j].to_json(), "support_manual": before[j].to_json(),
                      "how": "local" if ok else "manual"}
    if cfg.capture.enabled:
        weak = [k for j, k in enumerate(keys) if not records[k]["accepted"] or not after[j].strong(cfg.support)]
        _capture_objects(run, grids, init, poses, records, observed, weak)
    data = {"frame": f0, "objects": records, "plane": np.asarray(plane, dtype=np.float64).tolist()}
    write_text_atomic(path, json.dumps(data, indent=1))
    return poses, np.asarray(plane, dtype=np.float64), records


def _capture_objects(run: RunContext, grids: dict, init: dict[str, np.ndarray], poses: dict[str, np.ndarray],
                     records: dict, observed: Observed, weak: list[str]) -> None:
    """The global stage, in place on ``poses`` and ``records``: each object of ``weak`` (its local fit
    refused, or not strongly supported) is captured from its manual pose (:func:`annotate.capture.capture`)
    with the objects whose poses the frame supports owning their pixels, best seen first, in
    ``capture.rounds`` passes (a later pass for those a pass did not capture). A refused object takes a
    supported capture that :func:`_accept` allows; a supported one only a capture that scores higher by
    ``capture.replace_margin``. Each record gets ``search`` (what the search found) and ``how``
    ("local", "search" or "manual")."""
    cfg = run.cfg
    order = sorted(weak, key=lambda k: -records[k]["support_manual"]["visible_fraction"])
    for _ in range(max(cfg.capture.rounds, 1)):
        pending = [k for k in order if not records[k]["accepted"] or "search" not in records[k]]
        for k in pending:
            name = model_name(k)
            others = tuple((model_name(o), poses[o]) for o in run.keys if o != k and records[o]["accepted"])
            scene = CaptureScene(observed, run.video.camera, run.renderer, others)
            incumbent = poses[k] if records[k]["accepted"] else None
            found = capture(scene, name, grids[name], run.models[name].diameter, start=init[k], incumbent=incumbent,
                            symmetry=run.models[name].info.symmetry, support=cfg.support, cfg=cfg.capture)
            rec = records[k]
            rec["search"] = found.to_json()
            best = found.best
            if best is None:
                continue
            if rec["accepted"]:
                if not best.score > found.incumbent_score + cfg.capture.replace_margin:
                    continue
            else:
                ok, reason, jump = _accept(run, k, init[k], best.T_cam_from_obj, None, best.support, searched=True)
                if not ok:
                    rec["search"]["refused"] = reason
                    continue
            poses[k] = best.T_cam_from_obj
            rec.update({"T_cam_from_obj": _pose_json(best.T_cam_from_obj), "accepted": True, "how": "search",
                        "local_reason": rec["reason"], "reason": "", "support": best.support.to_json(),
                        "jump_mm": model_jump(best.T_cam_from_obj, init[k], run.models[name].points, run.symmetric[k]) * 1000})


# ----------------------------------------------------------------------------- stages 4-6


def _fit_record(fit) -> dict:
    """A tracked frame as the JSON record stored per frame."""
    return {"T_world_from_cam": _pose_json(fit.T_world_from_cam), "inliers": int(fit.inliers),
            "rms_m": float(fit.rms), "lost": bool(fit.lost), "object_inliers": [int(n) for n in fit.object_inliers]}


def track_order(n_frames: int, i0: int) -> list[int]:
    """The order frames are tracked in: the init frame, forward to the last, then backward to the first."""
    return list(range(i0, n_frames)) + list(range(i0 - 1, -1, -1))


def _track_frames(run: RunContext, scene: SceneModel, folder: Path, order: list[int], start_pose, desc: str) -> list[dict]:
    """Track the frames in ``order`` into ``folder`` (one JSON each); ``start_pose(i, done)`` gives the
    starting camera pose of frame i from the records done so far ({index: record}). Resumes after the
    last frame written in that order. Returns the records in frame order."""
    from ycbvideo.progress import progress_bar

    cfg, video = run.cfg, run.video
    done: dict[int, dict] = {}
    for i in order:
        p = folder / f"{video.frame_ids[i]}.json"
        try:
            done[i] = json.loads(p.read_text())
        except (OSError, json.JSONDecodeError):
            break  # missing (or damaged, not possible with atomic writes): redone from here
    cam = video.camera
    rays, sl = pixel_rays(cam.K, cam.height, cam.width, cfg.tracking.pixel_stride)
    for i in progress_bar(order[len(done):], desc=desc, unit="frame", disable=not run.progress, initial=len(done),
                           total=len(order)):
        f = video.frame_ids[i]
        fit = track_frame(sampled_points(video.depth(f), rays, sl), scene, start_pose(i, done), cfg.tracking)
        record = _fit_record(fit)
        write_text_atomic(folder / f"{f}.json", json.dumps(record))
        done[i] = record
    return [done[i] for i in range(len(video.frame_ids))]


def _predicted(i: int, i0: int, done: dict[int, dict], constant_velocity: bool) -> np.ndarray:
    """Start of frame i: identity at the init frame, else extrapolated from its neighbours towards i0."""
    if i == i0:
        return np.eye(4)
    step = 1 if i > i0 else -1
    previous = [np.array(done[k]["T_world_from_cam"]) for k in (i - 2 * step, i - step) if k in done]
    return predict_pose(previous, constant_velocity)


def stage_track(run: RunContext, scene: SceneModel) -> list[dict]:
    """Camera tracking with the objects fixed, forward and backward from the init frame (the world frame)."""
    cfg, i0 = run.cfg, run.i0
    return _track_frames(run, scene, stage_dir(cfg, "4_track"), track_order(len(run.video.frame_ids), i0),
                         lambda i, done: _predicted(i, i0, done, cfg.tracking.constant_velocity), "track")


def key_frames(n_frames: int, every: int, init_index: int = 0) -> list[int]:
    """Indices 0, k, 2k, ..., the last frame and the init frame, sorted."""
    keys = set(range(0, n_frames, max(every, 1))) | {n_frames - 1, init_index}
    return sorted(keys)


def stage_global(run: RunContext, scene: SceneModel, tracked: list[dict]) -> tuple[np.ndarray, np.ndarray, list[int], dict]:
    """(refined T_world_from_cam of the key frames (K x 4 x 4), T_world_from_obj (J x 4 x 4) where the key
    frames support the move (else the refined init-frame pose), key indices, per-object records)."""
    cfg, video, i0 = run.cfg, run.video, run.i0
    folder = stage_dir(cfg, "5_global")
    path, rec_path = folder / "global.npz", folder / "global.json"
    keys = key_frames(len(video.frame_ids), cfg.key_every, i0)
    if path.is_file() and rec_path.is_file():
        with np.load(path) as z:
            return z["T_world_from_cam"], z["T_world_from_obj"], [int(k) for k in z["keys"]], json.loads(rec_path.read_text())
    cam = video.camera
    rays, sl = pixel_rays(cam.K, cam.height, cam.width, cfg.tracking.pixel_stride)
    points = [sampled_points(video.depth(video.frame_ids[k]), rays, sl) for k in keys]
    init = np.stack([np.array(tracked[k]["T_world_from_cam"]) for k in keys])
    res = global_refine(points, scene, init, replace(cfg.global_refine, fixed_frame=keys.index(i0)))
    objs = np.array(res.T_world_from_obj)
    records = _check_global_moves(run, scene, keys, res.T_world_from_cam, objs)
    for j, k in enumerate(run.keys):
        if not records[k]["accepted"]:
            objs[j] = scene.T_world_from_obj[j]
    with atomic_path(path) as tmp:
        np.savez(tmp, T_world_from_cam=res.T_world_from_cam, T_world_from_obj=objs, keys=np.array(keys),
                 rms=res.rms, inliers=res.inliers, cost=np.array(res.cost))
    write_text_atomic(rec_path, json.dumps(records, indent=1))
    return res.T_world_from_cam, objs, keys, records


def _check_global_moves(run: RunContext, scene: SceneModel, keys: list[int], cams: np.ndarray, objs: np.ndarray) -> dict:
    """Per object: its move from its pose in ``scene`` to ``objs`` (J x 4 x 4), and whether the key frames
    (indices ``keys``, refined camera poses ``cams``) support it. A move above
    ``support.max_jump`` x the diameter is checked on up to ``support.jump_check_frames`` key frames
    (the object at its old and new pose, the others at their new ones): accepted where it is strongly
    supported in most frames where it is seen, and agrees with the depth no worse than the old pose."""
    sc, video, models, keys_obj = run.cfg.support, run.video, run.models, run.keys
    cam = video.camera
    out = {}
    picks = np.unique(np.linspace(0, len(keys) - 1, min(sc.jump_check_frames, len(keys))).round().astype(int))
    for j, k in enumerate(keys_obj):
        m = models[model_name(k)]
        jump = model_jump(objs[j], scene.T_world_from_obj[j], m.points, run.symmetric[k])
        rec = {"jump_mm": jump * 1000, "accepted": True, "reason": "", "checked_frames": 0}
        if jump > sc.max_jump * m.diameter:
            new_strong, seen, new_agree, old_agree = 0, 0, [], []
            for p in picks:
                f = video.frame_ids[keys[p]]
                T_cw = inverse(cams[p])
                plane = None if scene.plane_world is None else np.append(*plane_in_camera(scene.plane_world, cams[p]))
                observed = Observed(video.depth(f), plane)
                placed = [(model_name(kk), T_cw @ objs[i]) for i, kk in enumerate(keys_obj)]
                new, _ = render_support(run.renderer, cam, placed, observed, sc)
                placed[j] = (model_name(k), T_cw @ scene.T_world_from_obj[j])
                old, _ = render_support(run.renderer, cam, placed, observed, sc)
                if new[j].status in ("hidden", "out_of_view"):
                    continue
                seen += 1
                new_strong += new[j].strong(sc)
                new_agree.append(new[j].agree_fraction)
                old_agree.append(old[j].agree_fraction if old[j].status not in ("hidden", "out_of_view") else 0.0)
            rec["checked_frames"] = seen
            if seen == 0 or new_strong * 2 <= seen or np.mean(new_agree) < np.mean(old_agree):
                rec["accepted"] = False
                rec["reason"] = (f"global refinement moved it {jump * 1000:.0f} mm (> {sc.max_jump:g} x the "
                                 f"{m.diameter * 1000:.0f} mm diameter) with strong support in {new_strong} of {seen} "
                                 "key frames checked: move refused")
        out[k] = rec
    return out


def stage_final(run: RunContext, scene_refined: SceneModel, tracked: list[dict], key_poses: np.ndarray,
                keys: list[int]) -> list[dict]:
    """Every frame's camera fitted to the refined objects, starting from its nearest key frame's refined
    pose carried over by the tracked relative motion (removing the drift global refinement found)."""
    tracked_T = [np.array(d["T_world_from_cam"]) for d in tracked]
    keys_arr = np.array(keys)

    def start(i: int, done) -> np.ndarray:
        j = int(np.argmin(np.abs(keys_arr - i)))
        k = keys[j]
        return key_poses[j] @ inverse(tracked_T[k]) @ tracked_T[i]

    return _track_frames(run, scene_refined, stage_dir(run.cfg, "6_final"), track_order(len(run.video.frame_ids), run.i0),
                         start, "final")


# ----------------------------------------------------------------------------- what the stages are made from

#: The stage folders in order, and the first one each input of :func:`stage_inputs` affects.
STAGES = ("1_init", "2_sdf", "3_refine", "4_track", "5_global", "6_final", "7_support")
FIRST_STAGE = {"frames": "1_init", "camera": "1_init", "init": "1_init", "models": "2_sdf", "sdf": "2_sdf",
               "refine": "3_refine", "tracking": "4_track", "global": "5_global", "labels": "7_support"}


def stage_inputs(cfg: AnnotateConfig, video: VideoInput, objects: ObjectSet) -> dict[str, str]:
    """What the stages are made from, as ycbvideo.resume digests (keys: :data:`FIRST_STAGE`): the video's
    colour and depth files (size, mtime), the camera and depth factor, the init file's content, the files of
    the models it names (and the set's records), and each stage's settings."""
    from ycbvideo.models.objects import MODELS_INFO_FILE, OBJECTS_FILE
    from ycbvideo.resume import content_digest, digest, folder_stamps, tree_stamp

    wanted = {f"{f}-{kind}.png" for f in video.frame_ids for kind in ("color", "depth")}
    frames = {n: st for n, st in folder_stamps(video.folder).items() if n in wanted}
    names = sorted({model_name(o.key) for o in read_init_json(cfg.init, objects).objects})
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


def run_annotate(cfg: AnnotateConfig, progress: bool = True, force: bool = False) -> AnnotateResult:
    """Run (or resume) every stage; returns the final poses, the flagged objects and, with ``cfg.truth``, the errors.

    ``force``: redo the stages whose inputs changed since they were kept (see :func:`prepare_stages`);
    without it such a rerun is refused. A second run on the same OUT stops at once (ResourceError naming
    the first's PID).
    """
    from ycbvideo.resume import output_lock

    video, objects = check_inputs(cfg)  # everything checked before the first write (the lock file)
    with output_lock(cfg.out, "ycbv annotate"):
        return _run_locked(cfg, video, objects, progress, force)


def _run_locked(cfg: AnnotateConfig, video: VideoInput, objects: ObjectSet, progress: bool, force: bool) -> AnnotateResult:
    """run_annotate's stages, with OUT locked: leftovers of a killed run removed, the kept stages checked
    against their inputs, then every stage run or resumed."""
    from ycbvideo.render import Renderer
    from ycbvideo.resume import remove_temporaries

    from .labels import FinalPoses, write_annotated_video, write_root_files
    from .report import RunFindings, flag_objects, poor_fit_frames, write_report
    from .truth import ground_truth_errors
    from .units import DepthReading, check_depth_units

    out = Path(cfg.out)
    remove_temporaries(out)
    if cfg.data_dir:
        remove_temporaries(cfg.data_dir)
    prepare_stages(cfg, video, objects, force)
    init, i0 = stage_init(cfg, video, objects)
    keys = list(init)
    names = list(dict.fromkeys(model_name(k) for k in keys))
    models = ModelSet.load(cfg.models, names=names, objects=objects)
    write_provenance(out / "annotate_config.json", cfg, objects=objects.to_json(), instances=keys,
                     camera=video.camera.to_json(), factor_source=video.factor_source, init_frame=video.frame_ids[i0])
    f0 = video.frame_ids[i0]
    units = {}
    if cfg.check_units:
        reading = DepthReading(video.depth(f0), video.factor_depth, video.factor_source, str(video.prefix(f0)) + "-depth.png")
        units = check_depth_units(reading, video.camera.K, init, {k: models[model_name(k)].points for k in keys})
    symmetric = {k: models[model_name(k)].is_symmetric("bop") for k in keys}  # ADD(-S) and jumps: BOP's convention
    grids = stage_sdf(cfg, models, names)
    cam = video.camera
    with Renderer(models, width=cam.width, height=cam.height) as renderer:
        run = RunContext(cfg, video, i0, tuple(keys), models, symmetric, renderer, progress)
        refined, plane, refine_records = stage_refine(run, grids, init)
        refined = {k: spin_of_manual_pose(refined[k], init[k], models[model_name(k)]) for k in keys}
        scene = SceneModel([grids[model_name(k)] for k in keys], [refined[k] for k in keys], plane)
        tracked = stage_track(run, scene)
        key_poses, objs, key_idx, global_records = stage_global(run, scene, tracked)
        objs = np.stack([spin_of_manual_pose(objs[j], init[k], models[model_name(k)]) for j, k in enumerate(keys)])
        scene_refined = SceneModel(scene.grids, list(objs), plane)
        final = stage_final(run, scene_refined, tracked, key_poses, key_idx)
        T_wc = np.stack([np.array(d["T_world_from_cam"]) for d in final])
        video_dir = Path(cfg.data_dir) if cfg.data_dir else out / "data" / video.video_id
        support = write_annotated_video(video, FinalPoses(tuple(keys), objs, [inverse(T) for T in T_wc], plane), models,
                                        renderer, video_dir, stage_dir(cfg, "7_support"), support=cfg.support,
                                        vertmap=cfg.vertmap, progress=progress)
    write_root_files(video_dir, objects, cfg.models)
    stages = {
        "init": (np.eye(4)[None], np.stack([init[k] for k in keys]), [i0]),
        "refine": (np.eye(4)[None], np.stack([refined[k] for k in keys]), [i0]),
        "tracking": (np.stack([np.array(d["T_world_from_cam"]) for d in tracked]), np.stack([refined[k] for k in keys]), None),
        "global": (T_wc, objs, None),
    }
    errors = ground_truth_errors(cfg.truth, keys, models, stages, symmetric) if cfg.truth else {}
    rms = np.array([d["rms_m"] for d in final])
    inliers = np.array([d["inliers"] for d in final])
    poor = poor_fit_frames(rms, inliers, cfg.poor_fit_rms)
    flags = flag_objects(keys, video.frame_ids, refine_records, global_records, support, cfg.support)
    found = RunFindings(keys=keys, objects=objects, tracked=tracked, final=final, errors=errors, poor=poor, init_frame=f0,
                        units=units, refine=refine_records, global_moves=global_records, flags=flags)
    write_report(out / "report", video, video_dir, found)
    return AnnotateResult(video_dir, keys, objs, T_wc, rms, inliers, errors, [video.frame_ids[i] for i in poor],
                          {k: f["reasons"] for k, f in flags.items() if f["flagged"]}, f0)
