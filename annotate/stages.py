"""The annotation's stages as one table (:data:`TABLE`: name, inputs, run), and the stages themselves.

Each :class:`Stage` names its folder under ``OUT/stages/``, the inputs of
:func:`annotate.pipeline.stage_inputs` whose change makes it (and every later stage) be redone, and the
function that runs or resumes it on the run's :class:`StageState`. :func:`annotate.pipeline.run_annotate`
runs the table in order; ``STAGES``, ``FIRST_STAGE`` and the keys of ``stage_inputs`` are derived from it.
A ``hook`` (``hook(name)`` -> a context manager entered around each stage, as a benchmark's timer) sees
every stage by its name.
"""

from __future__ import annotations

import json
from contextlib import ExitStack, nullcontext
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, ContextManager

import numpy as np

from ycbvideo.atomic import atomic_path, write_text_atomic
from ycbvideo.errors import BadInputError
from ycbvideo.formats.frame import instance_model_name
from ycbvideo.geometry import DepthSampler, inverse
from ycbvideo.geometry.symmetry import hold_spin
from ycbvideo.models.model_set import ModelSet
from ycbvideo.models.objects import ObjectSet
from ycbvideo.models.sdf import model_sdf
from ycbvideo.progress import progress_bar
from ycbvideo.provenance import write_provenance

from .capture import CaptureScene, capture
from .correspondences import InitObject, InitPoses, read_init_json, resolve_poses, write_init_json
from .global_refine import global_refine
from .plane import plane_in_camera
from .refine import frame_plane, refine_frame
from .support import Observed, model_jump, render_support
from .tracking import SceneModel, predict_pose, track_frame
from .video import VideoInput

if TYPE_CHECKING:
    from tqdm import tqdm

    from .pipeline import AnnotateConfig

#: A stage hook: called with a stage's name, returns the context manager entered around that stage.
Hook = Callable[[str], ContextManager[Any]]


def stage_dir(cfg: AnnotateConfig, name: str) -> Path:
    d = Path(cfg.out) / "stages" / name
    d.mkdir(parents=True, exist_ok=True)
    return d


def _pose_json(T: np.ndarray) -> list[list[float]]:
    return np.asarray(T, dtype=np.float64).tolist()


def init_frame_index(video: VideoInput, init: InitPoses, where: str) -> int:
    """Index of init.json's ``frame`` in the video (the first frame where it names none)."""
    if not init.frame:
        return 0
    frame = init.frame.zfill(6) if init.frame.isdigit() else init.frame
    if frame not in video.frame_ids:
        raise BadInputError(f"{where}: frame", f"frame {init.frame!r} is not in the video {video.folder} "
                                               f"(frames {video.frame_ids[0]}..{video.frame_ids[-1]})")
    return video.frame_ids.index(frame)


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
    m = run.models[instance_model_name(key)]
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
    plane = frame_plane(depth, cam.K, cfg.refine)
    keys = list(init)
    bar = progress_bar(total=len(keys), desc="refine", unit="object", disable=not run.progress)
    results = refine_frame(depth, cam.K, {k: grids[instance_model_name(k)] for k in keys}, init, cfg.refine, plane_cam=plane)
    bar.update(len(keys))  # the local fit refines all objects together
    observed = Observed(depth, plane, video.rgb(f0))
    before, _ = render_support(run.renderer, cam, [(instance_model_name(k), init[k]) for k in keys], observed, cfg.support)
    after, _ = render_support(run.renderer, cam, [(instance_model_name(k), results[k].T_cam_from_obj) for k in keys], observed,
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
        _capture_objects(run, grids, init, poses, records, observed, weak, bar)
    bar.close()
    data = {"frame": f0, "objects": records, "plane": np.asarray(plane, dtype=np.float64).tolist()}
    write_text_atomic(path, json.dumps(data, indent=1))
    return poses, np.asarray(plane, dtype=np.float64), records


def _capture_objects(run: RunContext, grids: dict, init: dict[str, np.ndarray], poses: dict[str, np.ndarray],
                     records: dict, observed: Observed, weak: list[str], bar: tqdm) -> None:
    """The global stage, in place on ``poses`` and ``records``: each object of ``weak`` (its local fit
    refused, or not strongly supported) is captured from its manual pose (:func:`annotate.capture.capture`)
    with the objects whose poses the frame supports owning their pixels, best seen first, in
    ``capture.rounds`` passes (a later pass for those a pass did not capture). A refused object takes a
    supported capture that :func:`_accept` allows; a supported one only a capture that scores higher by
    ``capture.replace_margin``. Each record gets ``search`` (what the search found) and ``how``
    ("local", "search" or "manual"). ``bar`` (the refinement's progress bar) counts each capture."""
    cfg = run.cfg
    order = sorted(weak, key=lambda k: -records[k]["support_manual"]["visible_fraction"])
    for _ in range(max(cfg.capture.rounds, 1)):
        pending = [k for k in order if not records[k]["accepted"] or "search" not in records[k]]
        bar.total += len(pending)
        bar.set_description("refine: global search")
        for k in pending:
            bar.update(1)
            name = instance_model_name(k)
            others = tuple((instance_model_name(o), poses[o]) for o in run.keys if o != k and records[o]["accepted"])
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
    cfg, video = run.cfg, run.video
    done: dict[int, dict] = {}
    for i in order:
        p = folder / f"{video.frame_ids[i]}.json"
        try:
            done[i] = json.loads(p.read_text())
        except (OSError, json.JSONDecodeError):
            break  # missing (or damaged, not possible with atomic writes): redone from here
    sampler = DepthSampler.of_camera(video.camera, cfg.tracking.pixel_stride)
    for i in progress_bar(order[len(done):], desc=desc, unit="frame", disable=not run.progress, initial=len(done),
                           total=len(order)):
        f = video.frame_ids[i]
        fit = track_frame(sampler.points(video.depth(f)), scene, start_pose(i, done), cfg.tracking)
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
    sampler = DepthSampler.of_camera(video.camera, cfg.tracking.pixel_stride)
    points = [sampler.points(video.depth(video.frame_ids[k])) for k in keys]
    init = np.stack([np.array(tracked[k]["T_world_from_cam"]) for k in keys])
    res = global_refine(points, scene, init, replace(cfg.global_refine, fixed_frame=keys.index(i0)), progress=run.progress)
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
        m = models[instance_model_name(k)]
        jump = model_jump(objs[j], scene.T_world_from_obj[j], m.points, run.symmetric[k])
        rec = {"jump_mm": jump * 1000, "accepted": True, "reason": "", "checked_frames": 0}
        if jump > sc.max_jump * m.diameter:
            new_strong, seen, new_agree, old_agree = 0, 0, [], []
            for p in picks:
                f = video.frame_ids[keys[p]]
                T_cw = inverse(cams[p])
                plane = None if scene.plane_world is None else np.append(*plane_in_camera(scene.plane_world, cams[p]))
                observed = Observed(video.depth(f), plane)
                placed = [(instance_model_name(kk), T_cw @ objs[i]) for i, kk in enumerate(keys_obj)]
                new, _ = render_support(run.renderer, cam, placed, observed, sc)
                placed[j] = (instance_model_name(k), T_cw @ scene.T_world_from_obj[j])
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


# ----------------------------------------------------------------------------- the table


@dataclass
class StageState:
    """What one run's stages read and make, filled in table order.

    Attributes:
        cfg, video, objects, progress: the run's settings, video, object set and whether to show progress bars.
        resources: the run's open resources (the renderer), closed when the run ends.
        init, i0: the init frame's resolved poses T_cam0_from_obj per instance key, and its index (1_init).
        keys, models, symmetric, units: the instance keys in meta order, their models, BOP symmetry per key,
            the depth units check (1_init).
        grids: SDF grid per model name (2_sdf).
        run: the stages' shared :class:`RunContext` (from 3_refine on).
        refined, plane, refine_records: the refined init-frame poses, the support plane (n, d) in the init
            camera, refine.json's records (3_refine).
        scene: the objects at their refined poses (3_refine); tracked: the tracked frames' records (4_track).
        key_poses, objs, key_idx, global_records: the key frames' refined camera poses, T_world_from_obj
            (J x 4 x 4), the key frames' indices, global.json's records (5_global).
        final: every frame's final record (6_final); video_dir, support: the annotated frames and the
            support per frame and object (7_support).
    """

    cfg: AnnotateConfig
    video: VideoInput
    objects: ObjectSet
    progress: bool
    resources: ExitStack
    init: dict[str, np.ndarray] = field(default_factory=dict)
    i0: int = 0
    keys: list[str] = field(default_factory=list)
    models: ModelSet | None = None
    symmetric: dict[str, bool] = field(default_factory=dict)
    units: dict = field(default_factory=dict)
    grids: dict = field(default_factory=dict)
    run: RunContext | None = None
    refined: dict[str, np.ndarray] = field(default_factory=dict)
    plane: np.ndarray | None = None
    refine_records: dict = field(default_factory=dict)
    scene: SceneModel | None = None
    tracked: list[dict] = field(default_factory=list)
    key_poses: np.ndarray | None = None
    objs: np.ndarray | None = None
    key_idx: list[int] = field(default_factory=list)
    global_records: dict = field(default_factory=dict)
    final: list[dict] = field(default_factory=list)
    video_dir: Path | None = None
    support: Any = None


def _run_init(s: StageState) -> None:
    """1_init, then the models of its objects loaded, the run's provenance written and the depth units checked."""
    from .units import DepthReading, check_depth_units

    cfg, video = s.cfg, s.video
    s.init, s.i0 = stage_init(cfg, video, s.objects)
    s.keys = list(s.init)
    names = list(dict.fromkeys(instance_model_name(k) for k in s.keys))
    s.models = ModelSet.load(cfg.models, names=names, objects=s.objects)
    f0 = video.frame_ids[s.i0]
    write_provenance(Path(cfg.out) / "annotate_config.json", cfg, objects=s.objects.to_json(), instances=s.keys,
                     camera=video.camera.to_json(), factor_source=video.factor_source, init_frame=f0)
    if cfg.check_units:
        reading = DepthReading(video.depth(f0), video.factor_depth, video.factor_source, str(video.prefix(f0)) + "-depth.png")
        s.units = check_depth_units(reading, video.camera.K, s.init, {k: s.models[instance_model_name(k)].points for k in s.keys})
    s.symmetric = {k: s.models[instance_model_name(k)].is_symmetric("bop") for k in s.keys}  # ADD(-S) and jumps: BOP's convention


def _run_sdf(s: StageState) -> None:
    """2_sdf."""
    s.grids = stage_sdf(s.cfg, s.models, list(dict.fromkeys(instance_model_name(k) for k in s.keys)))


def _run_refine(s: StageState) -> None:
    """The run's renderer opened, then 3_refine; the refined poses keep the manual spin about continuous axes."""
    from ycbvideo.render import Renderer

    cam = s.video.camera
    renderer = s.resources.enter_context(Renderer(s.models, width=cam.width, height=cam.height))
    s.run = RunContext(s.cfg, s.video, s.i0, tuple(s.keys), s.models, s.symmetric, renderer, s.progress)
    refined, s.plane, s.refine_records = stage_refine(s.run, s.grids, s.init)
    s.refined = {k: spin_of_manual_pose(refined[k], s.init[k], s.models[instance_model_name(k)]) for k in s.keys}
    s.scene = SceneModel([s.grids[instance_model_name(k)] for k in s.keys], [s.refined[k] for k in s.keys], s.plane)


def _run_track(s: StageState) -> None:
    """4_track."""
    s.tracked = stage_track(s.run, s.scene)


def _run_global(s: StageState) -> None:
    """5_global; the objects' poses keep the manual spin about continuous axes."""
    s.key_poses, objs, s.key_idx, s.global_records = stage_global(s.run, s.scene, s.tracked)
    s.objs = np.stack([spin_of_manual_pose(objs[j], s.init[k], s.models[instance_model_name(k)]) for j, k in enumerate(s.keys)])


def _run_final(s: StageState) -> None:
    """6_final."""
    s.final = stage_final(s.run, SceneModel(s.scene.grids, list(s.objs), s.plane), s.tracked, s.key_poses, s.key_idx)


def _run_support(s: StageState) -> None:
    """7_support: the annotated video (OUT/data/NNNN or ``cfg.data_dir``) and each frame's support per object."""
    from .labels import FinalPoses, write_annotated_video

    cfg = s.cfg
    T_wc = np.stack([np.array(d["T_world_from_cam"]) for d in s.final])
    s.video_dir = Path(cfg.data_dir) if cfg.data_dir else Path(cfg.out) / "data" / s.video.video_id
    poses = FinalPoses(tuple(s.keys), s.objs, [inverse(T) for T in T_wc], s.plane)
    s.support = write_annotated_video(s.video, poses, s.models, s.run.renderer, s.video_dir, stage_dir(cfg, "7_support"),
                                      support=cfg.support, vertmap=cfg.vertmap, progress=s.progress)


@dataclass(frozen=True)
class Stage:
    """One stage of the annotation.

    Attributes:
        name: its folder under ``OUT/stages/``.
        inputs: the keys of :func:`annotate.pipeline.stage_inputs` whose change redoes it (and every later stage).
        run: runs or resumes it on the run's state.
    """

    name: str
    inputs: tuple[str, ...]
    run: Callable[[StageState], None]


#: The stages in the order they run.
TABLE: tuple[Stage, ...] = (
    Stage("1_init", ("frames", "camera", "init"), _run_init),
    Stage("2_sdf", ("models", "sdf"), _run_sdf),
    Stage("3_refine", ("refine",), _run_refine),
    Stage("4_track", ("tracking",), _run_track),
    Stage("5_global", ("global",), _run_global),
    Stage("6_final", (), _run_final),
    Stage("7_support", ("labels",), _run_support),
)

#: The stage folders in order, and the first stage each input of ``stage_inputs`` affects.
STAGES: tuple[str, ...] = tuple(st.name for st in TABLE)
FIRST_STAGE: dict[str, str] = {key: st.name for st in TABLE for key in st.inputs}


def timed(hook: Hook | None, name: str) -> ContextManager[Any]:
    """``hook(name)``, or a context that does nothing where there is no hook."""
    return hook(name) if hook is not None else nullcontext()


def run_stages(state: StageState, hook: Hook | None = None) -> StageState:
    """Every stage of :data:`TABLE` in order on ``state`` (each inside ``hook(stage.name)``); returns ``state``."""
    for st in TABLE:
        with timed(hook, st.name):
            st.run(state)
    return state
