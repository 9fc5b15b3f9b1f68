"""Random scenes: cluttered objects resting on a support plane, or PoseCNN's "flying" objects.

World frame: the support plane is z = 0 with z up; objects rest on it in stable poses, touching and
occluding each other without interpenetration. The camera (OpenCV axes) looks at the clutter from
0.5-1.6 m. Every draw comes from the generator passed in: one seed per scene regenerates it exactly.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, Sequence

import numpy as np

from ycbvideo.geometry import axis_angle_to_matrix, inverse
from ycbvideo.render.lights import Light

from .collision import CollisionShape, Slide, penetrates

SceneMode = Literal["clutter", "flying"]


@dataclass(frozen=True)
class SceneConfig:
    """How scenes are drawn.

    Attributes:
        mode: "clutter" (resting on a plane, touching) or "flying" (random poses in front of the camera).
        min_objects, max_objects: target objects per scene (distinct classes).
        max_distractors: up to this many distractor shapes per scene.
        camera_distance: (min, max) camera distance (m) from the clutter's centre.
        elevation_deg: (min, max) camera elevation above the plane, degrees.
        roll_deg: camera roll about its optical axis, uniform in +-roll_deg.
        look_jitter: the look-at point is moved by up to this much (m) from the clutter centre.
        contact_gap: gap (m) left between touching objects.
        max_penetration: allowed interpenetration (m) between any two shapes.
        flying_min_separation: object centres at least this far apart (m) in flying mode.
        flying_depth: (min, max) object depth (m) in flying mode.
        lights: (min, max) number of directional/point lights.
        duplicates: chance that each chosen object gets a second instance in the scene (several instances
            of one object, as the YCB-Video format allows); 0 draws nothing extra, so scenes of a set made
            without duplicates are unchanged.
    """

    mode: SceneMode = "clutter"
    min_objects: int = 5
    max_objects: int = 8
    max_distractors: int = 5
    camera_distance: tuple[float, float] = (0.5, 1.6)
    elevation_deg: tuple[float, float] = (20.0, 80.0)
    roll_deg: float = 10.0
    look_jitter: float = 0.03
    contact_gap: float = 0.0005
    max_penetration: float = 0.001
    flying_min_separation: float = 0.2
    flying_depth: tuple[float, float] = (0.5, 1.6)
    lights: tuple[int, int] = (1, 4)
    duplicates: float = 0.0

    def __post_init__(self) -> None:
        if not 0.0 <= self.duplicates <= 1.0:
            raise ValueError(f"duplicates must be a probability in [0, 1], got {self.duplicates}")
        if not 1 <= self.min_objects <= self.max_objects:
            raise ValueError(f"need 1 <= min_objects <= max_objects, got {self.min_objects}, {self.max_objects}")
        if self.mode not in ("clutter", "flying"):
            raise ValueError(f"mode must be 'clutter' or 'flying', got {self.mode!r}")


@dataclass
class PlacedShape:
    """A shape in the scene: a target class (``name``) or a distractor (``distractor`` index)."""

    T_world_from_obj: np.ndarray
    name: str | None = None
    distractor: int | None = None


@dataclass
class Scene:
    """One drawn scene.

    Attributes:
        objects: the target objects (class names) with world poses.
        distractors: distractor shapes (indices into the distractor library) with world poses.
        T_cam_from_world: the camera (OpenCV axes).
        lights: in the camera frame.
        support: whether the z = 0 plane is part of the scene (clutter mode).
        seed: the scene's seed.
    """

    objects: list[PlacedShape]
    distractors: list[PlacedShape]
    T_cam_from_world: np.ndarray
    lights: list[Light] = field(default_factory=list)
    support: bool = True
    seed: int = 0

    def camera_poses(self) -> list[tuple[str, np.ndarray]]:
        """[(class name, T_cam_from_obj)] of the target objects."""
        return [(o.name, self.T_cam_from_world @ o.T_world_from_obj) for o in self.objects]


def look_at(eye: np.ndarray, target: np.ndarray, roll: float = 0.0, up: Sequence[float] = (0.0, 0.0, 1.0)) -> np.ndarray:
    """T_cam_from_world of an OpenCV camera at ``eye`` looking at ``target`` with the world's ``up``
    pointing up in the image (camera -y), then rolled by ``roll`` radians about the optical axis."""
    z = np.asarray(target, float) - np.asarray(eye, float)
    z /= np.linalg.norm(z)
    u = np.asarray(up, float)
    y = -(u - (u @ z) * z)
    if np.linalg.norm(y) < 1e-9:  # looking straight along up: any image orientation
        y = np.cross(z, [1.0, 0.0, 0.0])
    y /= np.linalg.norm(y)
    x = np.cross(y, z)
    R_world_from_cam = np.stack([x, y, z], axis=1) @ axis_angle_to_matrix([0.0, 0.0, roll])
    T = np.eye(4)
    T[:3, :3] = R_world_from_cam
    T[:3, 3] = eye
    return inverse(T)


def sample_lights(rng: np.random.Generator, count: tuple[int, int]) -> list[Light]:
    """An ambient term and count[0]..count[1] directional or point lights of random colour and strength
    (camera frame, mostly from the camera's side of the scene)."""
    lights = [Light("ambient", intensity=float(rng.uniform(0.2, 0.5)))]
    for _ in range(int(rng.integers(count[0], count[1] + 1))):
        tint = np.clip(1.0 - rng.uniform(0.0, 0.3, 3), 0.0, 1.0)
        direction = np.array([rng.uniform(-0.8, 0.8), rng.uniform(-0.8, 0.8), 1.0])
        if rng.random() < 0.6:
            lights.append(Light("directional", float(rng.uniform(1.0, 3.5)), tuple(tint), tuple(direction)))
        else:
            pos = -direction * rng.uniform(0.3, 1.0)
            lights.append(Light("point", float(rng.uniform(1.0, 5.0)), tuple(tint), position=tuple(pos)))
    return lights


def _rot_z(angle: float) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = axis_angle_to_matrix([0.0, 0.0, angle])
    return T


def _resting_pose(shape: CollisionShape, rng: np.random.Generator) -> np.ndarray:
    """A stable pose (drawn by its probability) turned by a random yaw, lowest point on z = 0, at x = y = 0."""
    poses, probs = shape.stable_poses
    return _rot_z(rng.uniform(0, 2 * np.pi)) @ poses[rng.choice(len(poses), p=probs)]


def _collides(shape, T, placed, shapes_of, limit, dense: bool = False) -> bool:
    """Whether ``shape`` at pose T penetrates any of ``placed`` by more than ``limit``. A shape it hits
    moves to the front of ``placed`` (a list the caller owns for this one search), so that the next check
    of a nearby pose tries it first; the answer does not depend on the order."""
    for k, p in enumerate(placed):
        other = shapes_of(p)
        if np.linalg.norm(p.T_world_from_obj[:3, 3] - T[:3, 3]) > shape.radius + other.radius:
            continue  # bounding spheres apart
        if penetrates(shape, T, other, p.T_world_from_obj, limit, dense):
            if k:
                placed.insert(0, placed.pop(k))
            return True
    return False


def place_touching(
    shape: CollisionShape,
    T_rest: np.ndarray,
    placed: list[PlacedShape],
    shapes_of,
    rng: np.random.Generator,
    cfg: SceneConfig,
    centre: np.ndarray,
) -> np.ndarray | None:
    """Slide a resting shape in from a random direction towards ``centre`` until it touches the clutter.

    Bisection on the distance along the direction between a free and a colliding position, then steps
    out until a check with dense samples is free too; returns the free pose closest to contact, or None
    where even the start collides. The checks are collision.Slide's (penetration()'s answers, with the
    samples of each pair transformed once per slide instead of once per check).
    """
    angle = rng.uniform(0, 2 * np.pi)
    direction = np.array([np.cos(angle), np.sin(angle), 0.0])
    c = np.array([centre[0], centre[1]])
    far = max((np.linalg.norm(p.T_world_from_obj[:2, 3] - c) + shapes_of(p).radius for p in placed), default=0.0)
    far += shape.radius + 0.01  # beyond every placed shape's bounding sphere

    def at(r: float) -> np.ndarray:
        T = T_rest.copy()
        T[:3, 3] += np.array([centre[0], centre[1], 0.0]) + direction * r
        return T

    if not placed:
        return at(0.0)
    slide = Slide(shape, at(0.0), direction, [(shapes_of(p), p.T_world_from_obj) for p in placed])
    lo, hi = 0.0, far  # lo: colliding (or the centre), hi: free
    if slide.collides(hi, cfg.max_penetration):
        return None
    if not slide.collides(0.0, cfg.max_penetration):
        return at(0.0)
    while hi - lo > 0.001:
        mid = (lo + hi) / 2
        if slide.collides(mid, cfg.max_penetration):
            lo = mid
        else:
            hi = mid
    r = hi + cfg.contact_gap
    while slide.collides(r, cfg.max_penetration, dense=True):
        r += 0.001
        if r > far:
            return None
    return at(r)


def sample_scene(
    seed: int,
    names: Sequence[str],
    shapes: dict[str, CollisionShape],
    distractors: Sequence[CollisionShape],
    cfg: SceneConfig,
) -> Scene:
    """Draw one scene from ``seed``.

    Args:
        names: the classes to draw targets from (distinct per scene, unless ``cfg.duplicates``).
        shapes: collision shape per class name (model frame).
        distractors: the distractor library.
    """
    rng = np.random.default_rng(seed)
    if not names:
        raise ValueError("no object classes to draw scenes from")
    n = int(rng.integers(min(cfg.min_objects, len(names)), min(cfg.max_objects, len(names)) + 1))
    chosen = [names[i] for i in rng.choice(len(names), size=n, replace=False)]
    if cfg.duplicates > 0:
        chosen += [name for name in chosen if rng.random() < cfg.duplicates]
    n_dis = int(rng.integers(0, cfg.max_distractors + 1)) if distractors else 0
    dis_idx = [int(i) for i in rng.choice(len(distractors), size=n_dis, replace=True)] if n_dis else []
    lights = sample_lights(rng, cfg.lights)

    def shape_of(p: PlacedShape) -> CollisionShape:
        return shapes[p.name] if p.name is not None else distractors[p.distractor]

    if cfg.mode == "flying":
        return _flying_scene(seed, rng, chosen, dis_idx, shapes, distractors, cfg, lights, shape_of)

    placed: list[PlacedShape] = []
    order = [(name, None) for name in chosen] + [(None, d) for d in dis_idx]
    for name, d in order:
        shape = shapes[name] if name is not None else distractors[d]
        for _ in range(6):
            centre = np.mean([p.T_world_from_obj[:2, 3] for p in placed], axis=0) if placed else np.zeros(2)
            T = place_touching(shape, _resting_pose(shape, rng), placed, shape_of, rng, cfg, centre)
            if T is not None:
                placed.append(PlacedShape(T, name=name, distractor=d))
                break
    objects = [p for p in placed if p.name is not None]
    centre = np.mean([p.T_world_from_obj[:3, 3] for p in objects], axis=0)
    dist = rng.uniform(*cfg.camera_distance)
    elev = np.deg2rad(rng.uniform(*cfg.elevation_deg))
    azim = rng.uniform(0, 2 * np.pi)
    eye = centre + dist * np.array([np.cos(elev) * np.cos(azim), np.cos(elev) * np.sin(azim), np.sin(elev)])
    target = centre + rng.uniform(-cfg.look_jitter, cfg.look_jitter, 3)
    T_cw = look_at(eye, target, np.deg2rad(rng.uniform(-cfg.roll_deg, cfg.roll_deg)))
    return Scene(objects, [p for p in placed if p.name is None], T_cw, lights, support=True, seed=seed)


def _random_rotation(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    from ycbvideo.geometry import quat_to_matrix

    return quat_to_matrix(q)


def _flying_scene(seed, rng, chosen, dis_idx, shapes, distractors, cfg, lights, shape_of) -> Scene:
    """Random poses in front of a camera at the world origin; object centres >= min separation apart,
    each centre projecting into the middle 80% of a 640 x 480 YCB-Video view (tan half-angles 0.3, 0.22)."""
    placed: list[PlacedShape] = []
    for name, d in [(n, None) for n in chosen] + [(None, d) for d in dis_idx]:
        shape = shapes[name] if name is not None else distractors[d]
        for _ in range(200):
            z = rng.uniform(*cfg.flying_depth)
            t = np.array([rng.uniform(-0.3, 0.3) * z, rng.uniform(-0.22, 0.22) * z, z])
            T = np.eye(4)
            T[:3, :3] = _random_rotation(rng)
            T[:3, 3] = t
            far_enough = all(np.linalg.norm(p.T_world_from_obj[:3, 3] - t) >= cfg.flying_min_separation for p in placed)
            if far_enough and not _collides(shape, T, placed, shape_of, cfg.max_penetration):
                placed.append(PlacedShape(T, name=name, distractor=d))
                break
    objects = [p for p in placed if p.name is not None]
    return Scene(objects, [p for p in placed if p.name is None], np.eye(4), lights, support=False, seed=seed)
