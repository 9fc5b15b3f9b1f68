"""``ycbv synth-video``: a simulated RGB-D video of one static clutter scene, with exact ground truth.

The camera moves like a hand-held one: an orbit around the clutter (azimuth sweep, slowly varying
radius and elevation) plus smooth jitter of position and aim, at 30 fps. Lights are fixed in the world.

Output root:
- ``data/NNNN/FFFFFF-{color,depth,label}.png``, ``-box.txt``, ``-meta.mat``: a YCB-Video video, frames
  from 1, ``rotation_translation_matrix`` = T_cam_from_world (world: the table, z up), the depth with the
  sensor noise model applied; ``data/NNNN/camera.json`` and ``objects.txt`` (what annotate needs).
- ``ground_truth/NNNN.npz``: the exact truth kept apart: ``T_cam_from_world`` (F x 4 x 4),
  ``T_world_from_obj`` (N x 4 x 4), ``names`` (N,), ``K``.
Resumable: a rerun renders only the frames whose meta.mat is missing (the temporary files of a killed
run are removed first). ``data/NNNN/.ycbv-inputs.json`` records what the video was made from (the config,
the models' files): a rerun with other inputs is refused naming them, or with ``force`` renders the video
again. One writer per video folder at a time (``.ycbv.lock``; a second stops naming the first's PID).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ycbvideo.atomic import atomic_path, write_text_atomic
from ycbvideo.errors import BadInputError
from ycbvideo.formats.frame import Frame, ObjectAnnotation, model_box
from ycbvideo.formats.root import attach_object_set
from ycbvideo.geometry.camera import YCBV_CAMERA_UW, Camera
from ycbvideo.models.model_set import ModelSet
from ycbvideo.provenance import write_provenance
from ycbvideo.render.lights import Light
from ycbvideo.render.renderer import Look

from .compose import FrameConfig, SceneRenderer
from .noise import DepthNoise, apply_depth_noise
from .scene import PlacedShape, Scene, SceneConfig, look_at, sample_lights


@dataclass(frozen=True)
class VideoConfig:
    """A simulated video.

    Attributes:
        frames: number of frames (numbered from 1).
        objects: object names in the scene (a name given twice places two instances); empty draws 4-6 at random.
        video_id: the NNNN of data/NNNN.
        camera: intrinsics, image size and the depth PNG factor: the depth is written at the camera's
            ``factor_depth`` where it states one (a BOP camera.json with depth_scale 1.0: 1000, millimetres),
            else at YCB-Video's 10000; camera.json and meta.mat record the factor written (:func:`written_camera`).
        fps: frame rate (the jitter's frequencies are in Hz).
        radius: (min, max) orbit radius (m).
        elevation_deg: (min, max) mean camera elevation above the table.
        sweep_deg_per_s: mean azimuth speed of the orbit, degrees per second (12: 120 degrees in 10 s).
        jitter_m, jitter_aim_m: amplitude of the smooth hand-held jitter of the position and of the aim point.
        depth_noise: the sensor model applied to the video's depth (None: exact depth).
        distractors: allow distractor shapes in the scene.
        distractor_models: a models folder of other objects that join the distractors (unlabelled).
        seed: scene, path and noise seed.
        vertmap: render each frame's vertex map into its meta.mat (YCB-Video's field; about 1 MB a frame
            at 640 x 480, most of the video's bytes); False leaves the field out (``ycbv demo`` does: the
            annotation reads colour, depth and camera.json only).
    """

    frames: int = 300
    objects: tuple[str, ...] = ()
    video_id: int = 0
    camera: Camera = YCBV_CAMERA_UW
    fps: float = 30.0
    radius: tuple[float, float] = (0.6, 0.85)
    elevation_deg: tuple[float, float] = (35.0, 60.0)
    sweep_deg_per_s: float = 12.0
    jitter_m: float = 0.006
    jitter_aim_m: float = 0.004
    depth_noise: DepthNoise | None = field(default_factory=DepthNoise)
    distractors: bool = False
    distractor_models: str | None = None
    seed: int = 0
    vertmap: bool = True


def _smooth_noise(rng: np.random.Generator, t: np.ndarray, amplitude: float, dims: int = 3) -> np.ndarray:
    """T x dims smooth random signal: three sinusoids per axis at 0.2-1.5 Hz, peak about ``amplitude``."""
    out = np.zeros((len(t), dims))
    for _ in range(3):
        f = rng.uniform(0.2, 1.5, dims)
        ph = rng.uniform(0, 2 * np.pi, dims)
        out += np.sin(2 * np.pi * f[None, :] * t[:, None] + ph[None, :]) * (amplitude / 3)
    return out


def camera_path(cfg: VideoConfig, centre: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """F x 4 x 4 T_cam_from_world of a hand-held-like orbit around ``centre`` (world, m)."""
    t = np.arange(cfg.frames) / cfg.fps
    duration = max(t[-1], 1e-9)
    ease = 0.5 - 0.5 * np.cos(np.pi * t / duration)  # ease in and out; mean speed sweep_deg_per_s
    az0 = rng.uniform(0, 2 * np.pi)
    azimuth = az0 + np.deg2rad(cfg.sweep_deg_per_s) * duration * ease
    elev0 = np.deg2rad(rng.uniform(*cfg.elevation_deg))
    elevation = elev0 + np.deg2rad(5.0) * np.sin(2 * np.pi * t / 8.0 + rng.uniform(0, 2 * np.pi))  # 8 s period
    r0 = rng.uniform(*cfg.radius)
    radius = r0 + 0.04 * np.sin(2 * np.pi * t / 11.0 + rng.uniform(0, 2 * np.pi))  # 11 s period
    eye = centre + radius[:, None] * np.stack(
        [np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)], axis=1)
    eye += _smooth_noise(rng, t, cfg.jitter_m)
    aim = centre + _smooth_noise(rng, t, cfg.jitter_aim_m)
    roll = np.deg2rad(3.0) * _smooth_noise(rng, t, 1.0, 1)[:, 0]
    return np.stack([look_at(e, a, r) for e, a, r in zip(eye, aim, roll)])


def world_lights_in_camera(lights_world: list[Light], T_cam_from_world: np.ndarray) -> list[Light]:
    """Lights given in the world frame, expressed in the camera frame (as the renderer takes them)."""
    R, t = T_cam_from_world[:3, :3], T_cam_from_world[:3, 3]
    out = []
    for L in lights_world:
        out.append(Light(L.kind, L.intensity, L.color, tuple(R @ np.asarray(L.direction)), tuple(R @ np.asarray(L.position) + t)))
    return out


def video_dir(out: str | Path, video_id: int) -> Path:
    return Path(out) / "data" / f"{video_id:04d}"


def _scene_for_video(sr: SceneRenderer, cfg: VideoConfig, rng: np.random.Generator) -> Scene:
    """A clutter scene of exactly cfg.objects (or 4-6 random classes)."""
    names = list(cfg.objects)
    for n in names:
        sr.models.objects.info(n)  # UnknownObjectError naming the set
        if n not in sr.shapes:
            raise BadInputError(f"--objects {n}", "no model for this class in the models folder")
    n_objects = len(names) if names else None
    scene_cfg = SceneConfig(min_objects=n_objects or 4, max_objects=n_objects or 6,
                            max_distractors=3 if cfg.distractors or cfg.distractor_models else 0)
    from .scene import sample_scene

    pool = names or sr.names
    for attempt in range(20):
        scene = sample_scene(int(rng.integers(1 << 31)), pool, sr.shapes, sr.distractors, scene_cfg)
        if not names or len(scene.objects) == len(names):
            return scene
    raise BadInputError("--objects", f"could not place all of {names} in one clutter scene")


def video_input_digests(models: ModelSet, cfg: VideoConfig) -> dict[str, str]:
    """What a video is made from, as ycbvideo.resume digests: the config, and the models' files (or, for a
    set without a folder, its object set)."""
    from ycbvideo.resume import digest, tree_stamp

    out = {"config": digest(cfg), "models": tree_stamp([models.root]) if models.root is not None
           else digest(models.objects.to_json())}
    if cfg.distractor_models is not None:
        out["distractors"] = tree_stamp([cfg.distractor_models])
    return out


def written_camera(cfg: VideoConfig) -> Camera:
    """The video's camera with the depth factor its PNGs are written at: the camera's own, else 10000."""
    from dataclasses import replace

    from ycbvideo.formats.native import DEFAULT_FACTOR_DEPTH

    return replace(cfg.camera, factor_depth=float(cfg.camera.factor_depth or DEFAULT_FACTOR_DEPTH))


def _discard_video(out: Path, vdir: Path, video_id: int) -> None:
    """Remove what synth-video wrote of a video (``force``): its frames, camera.json, objects.txt and ground
    truth; other files (an init.json placed there) stay."""
    for p in vdir.iterdir():
        if p.is_file() and (p.name[:6].isdigit() and p.name[6:7] == "-" or p.name in ("camera.json", "objects.txt")):
            p.unlink()
    (out / "ground_truth" / f"{video_id:04d}.npz").unlink(missing_ok=True)


def synth_video(models: ModelSet, cfg: VideoConfig, out: str | Path, progress: bool = True, force: bool = False) -> Path:
    """Render the video (resumably) and its ground truth; returns the video folder.

    ``force``: where the inputs changed since the kept frames were rendered (:func:`video_input_digests`),
    render the video again; without it such a rerun is refused (BadInputError naming what changed). Where no
    frame was kept (a first run that stopped on a bad input, e.g. an unknown object), the new inputs are recorded.
    """
    from ycbvideo.resume import changed_inputs, output_lock, record_inputs, refuse_changed, remove_temporaries

    if cfg.frames < 2:
        raise BadInputError("--frames", f"a video needs at least 2 frames, got {cfg.frames}")
    out = Path(out)
    vdir = video_dir(out, cfg.video_id)
    with output_lock(vdir, "ycbv synth-video"):
        remove_temporaries(vdir)
        remove_temporaries(out / "ground_truth")
        digests = video_input_digests(models, cfg)
        changed = changed_inputs(vdir, digests)
        if changed and not force and any(vdir.glob("[0-9][0-9][0-9][0-9][0-9][0-9]-meta.mat")):
            raise refuse_changed(vdir, changed, "the video")  # only kept frames can be lost
        if changed or force:
            _discard_video(out, vdir, cfg.video_id)
        record_inputs(vdir, digests)
        _render_video(models, cfg, out, vdir, progress)
    return vdir


def _render_video(models: ModelSet, cfg: VideoConfig, out: Path, vdir: Path, progress: bool) -> None:
    """synth_video's work, with the video folder locked: the scene, the path, the truth and every frame
    whose meta.mat is missing."""
    from ycbvideo.progress import progress_bar

    from ycbvideo.formats.native import frame_file, write_frame

    sr = SceneRenderer(models, FrameConfig(cfg.camera, depth_noise=None, distractor_models=cfg.distractor_models))
    try:
        rng = np.random.default_rng([cfg.seed, 17])
        scene = _scene_for_video(sr, cfg, rng)
        world_objects = [(o.name, o.T_world_from_obj) for o in scene.objects]
        centre = np.mean([T[:3, 3] for _, T in world_objects], axis=0)
        path = camera_path(cfg, centre, rng)
        lights_world = sample_lights(rng, (2, 3))
        table = int(rng.integers(sr.n_tables))
        _write_truth(out, cfg, path, world_objects)
        write_text_atomic(vdir / "camera.json", __import__("json").dumps(written_camera(cfg).to_json(), indent=1))
        write_text_atomic(vdir / "objects.txt", "".join(f"{n}\n" for n, _ in world_objects))
        write_provenance(out / f"synth_video_{cfg.video_id:04d}.json", cfg, objects=[n for n, _ in world_objects],
                         object_set=models.objects.to_json())
        if models.root is not None:
            attach_object_set(out, models.root, models.objects)
        K = cfg.camera.K
        for i in progress_bar(range(cfg.frames), desc=f"synth-video {cfg.video_id:04d}", unit="frame", disable=not progress):
            prefix = vdir / f"{i + 1:06d}"
            if frame_file(prefix, "meta.mat").is_file():
                continue
            T_cw = path[i]
            frame_scene = Scene([PlacedShape(T, name=n) for n, T in world_objects],
                                [PlacedShape(d.T_world_from_obj, distractor=d.distractor) for d in scene.distractors],
                                T_cw, world_lights_in_camera(lights_world, T_cw), support=True)
            frame = _render_video_frame(sr, frame_scene, table, K, np.random.default_rng([cfg.seed, i + 1]), cfg)
            write_frame(prefix, frame)
    finally:
        sr.close()


def _render_video_frame(sr: SceneRenderer, scene: Scene, table: int, K: np.ndarray, rng, cfg: VideoConfig) -> Frame:
    cam = cfg.camera
    objects = scene.camera_poses()
    scenery = [(f"distractor_{d.distractor:02d}", scene.T_cam_from_world @ d.T_world_from_obj) for d in scene.distractors]
    scenery.append((f"table_{table:02d}", scene.T_cam_from_world))
    res = sr.renderer.render(cam, objects, scenery=scenery, depth=True, label=True, vertmap=cfg.vertmap, color=True,
                             look=Look(lights=scene.lights))
    depth = res.depth if cfg.depth_noise is None else apply_depth_noise(res.depth, K, rng, cfg.depth_noise)
    annotations = [ObjectAnnotation(n, T, box=model_box(K, T, sr.models[n]), class_id=sr.models.objects.id_of(n))
                   for n, T in objects]
    return Frame(rgb=res.color, depth=depth, label=res.label, K=K, objects=annotations,
                 T_cam_from_world=scene.T_cam_from_world, vertmap=res.vertmap, factor_depth=written_camera(cfg).factor_depth,
                 instance_label=res.instance.astype(np.uint8))


def _write_truth(out: Path, cfg: VideoConfig, path: np.ndarray, world_objects) -> None:
    gt = out / "ground_truth" / f"{cfg.video_id:04d}.npz"
    gt.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(gt) as tmp:
        np.savez(tmp, T_cam_from_world=path, T_world_from_obj=np.stack([T for _, T in world_objects]),
                 names=np.array([n for n, _ in world_objects]), K=cfg.camera.K)


def read_truth(out: str | Path, video_id: int) -> dict:
    """The ground truth of a simulated video: T_cam_from_world (F x 4 x 4), T_world_from_obj (N x 4 x 4),
    names (list), K (3 x 3); ``T_cam_from_obj(f, i)`` follows as T_cam_from_world[f] @ T_world_from_obj[i]."""
    from ycbvideo.errors import MissingFileError

    path = Path(out) / "ground_truth" / f"{video_id:04d}.npz"
    if not path.is_file():
        raise MissingFileError(path)
    with np.load(path) as z:
        return {"T_cam_from_world": z["T_cam_from_world"], "T_world_from_obj": z["T_world_from_obj"],
                "names": [str(n) for n in z["names"]], "K": z["K"]}
