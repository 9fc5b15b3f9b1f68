"""One synthetic scene -> one annotated Frame: render, composite the background, add depth noise.

``SceneRenderer`` owns the per-process state (the renderer with the models, distractor and table
libraries uploaded once, the collision shapes); ``make_frame(index)`` is a pure function of the
config and the frame's seed.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ycbvideo.formats.frame import Frame, ObjectAnnotation, model_box
from ycbvideo.geometry.camera import Camera
from ycbvideo.models.model_set import ModelSet
from ycbvideo.render.renderer import Look, Shading

from .collision import CollisionShape
from .noise import DepthNoise, apply_depth_noise
from .scene import Scene, SceneConfig, sample_scene
from .scenery import background_image, distractor_library, list_backgrounds, table_library

ZNEAR, ZFAR = 0.05, 6.0  # clipping planes (m) of every synthetic render


@dataclass(frozen=True)
class FrameConfig:
    """What each synthetic frame looks like.

    Attributes:
        camera: intrinsics and image size (default: YCB-Video's asus-uw, 640 x 480).
        scene: how scenes are drawn.
        depth_noise: the sensor noise model, or None for exact depth.
        vertmap: render the vertex map into meta.mat (about 0.9 MB a frame).
        backgrounds: a folder of the user's images for the background, or None (procedural).
        min_visible_pixels: objects with fewer visible pixels are left out of the annotation.
        library_seed: seed of the distractor and table libraries.
        shading: "phong": every output of a frame from one render pass (pyrender's matte look without
            multisampling, plus the optional Blinn-Phong lobe; see ycbvideo.render); "pbr": pyrender's
            physically based, multisampled colour and a second pass for the rest (several times slower on a
            CPU).
        specular: "phong": each frame's strength of the optional white Blinn-Phong lobe (its share of the
            light, normalised), drawn uniformly from this (min, max), for randomised highlights. The default
            (0, 0) leaves it out: the frames then look like "pbr" frames (the matte dielectric's own GGX
            highlight), which is what the training comparison in benchmarks/RESULTS.md ("Training on the
            matched look") measures; 0.2 washes the textures out.
        shininess: "phong": each frame's Blinn-Phong exponent, drawn log-uniformly from this (min, max).
        antialias: "phong": colour supersampled antialias x antialias per pixel (odd; 1 = off, the
            default); labels, depth and vertex map are never blended.
        distractor_models: a models folder of other objects (another object set) whose meshes join the
            procedural distractor library: drawn, never labelled. It may share no name with the targets.
    """

    camera: Camera
    scene: SceneConfig = SceneConfig()
    depth_noise: DepthNoise | None = None
    vertmap: bool = False
    backgrounds: str | None = None
    min_visible_pixels: int = 50
    library_seed: int = 0
    shading: Shading = "phong"
    specular: tuple[float, float] = (0.0, 0.0)
    shininess: tuple[float, float] = (8.0, 64.0)
    antialias: int = 1
    distractor_models: str | None = None

    PHONG_ONLY: ClassVar[tuple[str, ...]] = ("specular", "shininess", "antialias")  # unused by "pbr"

    def __post_init__(self) -> None:
        from ycbvideo.errors import BadInputError
        from ycbvideo.render.renderer import SHADINGS

        if self.shading not in SHADINGS:
            raise BadInputError("shading", f"expected one of {', '.join(SHADINGS)}, got {self.shading!r}")
        if not 0.0 <= self.specular[0] <= self.specular[1]:
            raise BadInputError("specular", f"need 0 <= min <= max, got {self.specular}")
        if not 0.0 < self.shininess[0] <= self.shininess[1]:
            raise BadInputError("shininess", f"need 0 < min <= max, got {self.shininess}")
        if self.antialias < 1 or self.antialias % 2 == 0 or (self.antialias > 1 and self.shading != "phong"):
            raise BadInputError("antialias", f"an odd number >= 1, and 1 with pbr shading; got {self.antialias}")


def collision_shapes(models: ModelSet, cfg: FrameConfig, cache_dir: str | None = None,
                     ) -> tuple[dict[str, CollisionShape], list[CollisionShape], list]:
    """(collision shape per class name, distractor collision shapes, distractor trimeshes) of a model set
    and the distractor library of ``cfg.library_seed``; grids and stable poses cached in ``cache_dir``."""
    shapes = {m.name: CollisionShape.from_trimesh(m.mesh, cache_dir=cache_dir) for m in models}
    dis = distractor_library(cfg.library_seed) + distractor_meshes(cfg.distractor_models, models)
    return shapes, [CollisionShape.from_trimesh(m, cache_dir=cache_dir) for m in dis], dis


def distractor_models(folder: str | None, targets: ModelSet) -> ModelSet | None:
    """The models folder ``folder`` of objects to draw as distractors beside ``targets`` (None where None).

    Raises BadInputError where the folder holds an object of the targets' set: it would be drawn without a
    label, so the frames' labels would be wrong."""
    if folder is None:
        return None
    from ycbvideo.errors import BadInputError

    others = ModelSet.load(folder)
    shared = sorted(set(others.names) & set(targets.names))
    if shared:
        raise BadInputError(f"distractor models {folder}", f"hold target objects ({', '.join(shared)}): they would "
                                                           "appear unlabelled; use a folder of other objects")
    return others


def distractor_meshes(folder: str | None, targets: ModelSet) -> list:
    """The meshes of :func:`distractor_models` (none where ``folder`` is None)."""
    others = distractor_models(folder, targets)
    return [] if others is None else [m.mesh for m in others]


def warm_caches(models: ModelSet, cfg: FrameConfig, cache_dir: str) -> None:
    """Compute every shape's signed distance grid and stable poses into ``cache_dir`` once, so that the
    workers of a run read them instead of each computing them again (seconds per class), and sample one
    scene, which compiles the collision kernels into numba's cache where numba is installed (3.5 s once on
    a fresh machine, which every worker would otherwise spend at the same time; 0.6 s to load)."""
    shapes, distractors, _ = collision_shapes(models, cfg, cache_dir)
    for shape in [*shapes.values(), *distractors]:
        shape.grid
        if cfg.scene.mode != "flying":
            shape.stable_poses
    sample_scene(0, models.names, shapes, distractors, cfg.scene)


class SceneRenderer:
    """Per-process scene synthesis: models, libraries and the renderer, made once."""

    def __init__(self, models: ModelSet, cfg: FrameConfig, cache_dir: str | None = None) -> None:
        """``cache_dir``: where the collision shapes' signed distance grids are cached."""
        from ycbvideo.render import Renderer

        self.cfg = cfg
        self.models = models
        self.names = models.names
        self.shapes, self.distractors, dis = collision_shapes(models, cfg, cache_dir)
        tables = table_library(cfg.library_seed + 1)
        self.scenery_keys = [f"distractor_{i:02d}" for i in range(len(dis))] + [f"table_{i:02d}" for i in range(len(tables))]
        self.n_tables = len(tables)
        self.backgrounds = list_backgrounds(cfg.backgrounds) if cfg.backgrounds else None
        self.renderer = Renderer(models, scenery=dict(zip(self.scenery_keys, [*dis, *tables])), shading=cfg.shading,
                                 width=cfg.camera.width, height=cfg.camera.height, znear=ZNEAR, zfar=ZFAR)

    def close(self) -> None:
        self.renderer.close()

    def scene(self, seed: int) -> Scene:
        """The scene of ``seed``."""
        return sample_scene(seed, self.names, self.shapes, self.distractors, self.cfg.scene)

    def render_scene(self, scene: Scene, rng: np.random.Generator, noise: bool = True) -> Frame:
        """Render a scene into an annotated Frame (colour with background, depth, label, meta)."""
        cam = self.cfg.camera
        K = cam.K
        T_cw = scene.T_cam_from_world
        objects = scene.camera_poses()
        scenery = [(f"distractor_{d.distractor:02d}", T_cw @ d.T_world_from_obj) for d in scene.distractors]
        if scene.support:
            scenery.append((f"table_{int(rng.integers(self.n_tables)):02d}", T_cw))
        res = self.renderer.render(cam, objects, scenery=scenery, depth=True, vertmap=self.cfg.vertmap, color=True,
                                   look=self.shading_of(scene))
        bg = background_image(rng, cam.width, cam.height, self.backgrounds)
        import cv2

        rgb = res.color  # the render's own array: the background goes in in place (cv2: 15x np.copyto)
        cv2.copyTo(bg, (res.instance == 0).view(np.uint8), rgb)
        depth = res.depth
        if noise and self.cfg.depth_noise is not None:
            depth = apply_depth_noise(depth, K, rng, self.cfg.depth_noise)
        annotations = []
        keep = np.zeros(len(objects) + 1, dtype=bool)
        renumber = np.zeros(len(objects) + 1, dtype=np.uint8)  # rendered instance -> index in the meta, 1-based
        visible = np.bincount(res.instance.reshape(-1), minlength=len(objects) + 1)
        for i, (name, T) in enumerate(objects):
            if visible[i + 1] >= self.cfg.min_visible_pixels:
                keep[i + 1] = True
                annotations.append(ObjectAnnotation(name, T, box=model_box(K, T, self.models[name]),
                                                    class_id=self.models.objects.id_of(name)))
                renumber[i + 1] = len(annotations)
        instance = res.instance  # 0..len(objects): scenery is 0 there
        label = np.take(np.where(keep, np.concatenate([[0], res.class_ids]), 0).astype(np.uint8), instance)  # one look-up
        vertmap = None
        if res.vertmap is not None:
            vertmap = np.where((label > 0)[..., None], res.vertmap, 0).astype(np.float32)
        instance_label = renumber[instance] if len(set(n for n, _ in objects)) < len(objects) else None
        return Frame(rgb=rgb.astype(np.uint8, copy=False), depth=depth, label=label, K=K, objects=annotations,
                     T_cam_from_world=T_cw, vertmap=vertmap, background_mask=label == 0, instance_label=instance_label)

    def warm_up(self) -> None:
        """Compile now every shader variant the frames can need (one per number of directional and point
        lights, see ycbvideo.render), by rendering a tiny view once with each: a worker pays these up front
        instead of in its first frames (50-100 ms each on llvmpipe; next to nothing once Mesa's on-disk
        shader cache holds them)."""
        if self.cfg.shading != "phong":
            return
        from ycbvideo.render import Light

        lo, hi = self.cfg.scene.lights
        specular = self.cfg.specular[1]
        T = np.eye(4)
        T[2, 3] = 1.0
        tiny = Camera(20.0, 20.0, 8.0, 6.0, 16, 12)
        for n in range(lo, hi + 1):
            for n_point in range(n + 1):
                lights = [Light("directional")] * (n - n_point) + [Light("point")] * n_point
                self.renderer.render(tiny, [(self.names[0], T)], depth=True, vertmap=self.cfg.vertmap, color=True,
                                     look=Look("phong", lights, specular=specular))

    def shading_of(self, scene: Scene) -> Look:
        """The look of a scene's render: its lights and the configured pipeline, and for "phong" its specular
        strength and shininess, drawn from their own stream of the scene's seed (so they change neither the
        scene nor its background). "phong" without supersampling leaves the scenery unlit
        (``Look.shade_scenery``): ``render_scene`` paints the background over every pixel that is not an
        object's, so the frames are the same, and the table's shading (most of the image) is saved."""
        cfg = self.cfg
        if cfg.shading != "phong":
            return Look(cfg.shading, scene.lights)
        rng = np.random.default_rng([scene.seed, 2])
        specular = float(rng.uniform(*cfg.specular))
        shininess = float(np.exp(rng.uniform(np.log(cfg.shininess[0]), np.log(cfg.shininess[1]))))
        return Look("phong", scene.lights, specular=specular, shininess=shininess, antialias=cfg.antialias,
                    shade_scenery=cfg.antialias > 1)

    def make_frame(self, seed: int) -> Frame:
        """The frame of ``seed``: its scene, then its rendering (the render draws from the same seed's stream)."""
        scene = self.scene(seed)
        return self.render_scene(scene, np.random.default_rng([seed, 1]))


def frame_seed(base_seed: int, index: int) -> int:
    """The seed of frame ``index`` of a set: independent streams from (base_seed, index)."""
    return int(np.random.SeedSequence([base_seed, index]).generate_state(1)[0])
