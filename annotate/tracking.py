"""Camera tracking against the fixed object configuration (the second stage after first-frame refinement).

The objects' poses relative to each other stay fixed: each has a pose ``T_world_from_obj`` in a world
frame (the first camera frame, by default). For every next depth frame the camera pose
``T_world_from_cam`` is optimised so that the observed points fit the union of the object SDFs, and
optionally the support plane, by robust Gauss-Newton on a right increment of the camera pose
(``T_world_from_cam <- T_world_from_cam @ increment``: camera-frame points ``p -> R p + v``). Each
frame starts from the previous pose extrapolated at constant velocity.

Points are the depth sampled every ``pixel_stride`` pixels; each is claimed by the nearest object surface
within ``inlier_distance`` (see :mod:`annotate.association`), or by the plane where no object claims it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterable, Sequence

import numpy as np

from ycbvideo.errors import BadInputError
from ycbvideo.geometry import inverse, rotation_angle
from ycbvideo.geometry import DepthSampler
from ycbvideo.models.sdf import SdfGrid, sdf_lookup
from ycbvideo.validate import check_array

from .association import ObjectPoints, associate
from .gauss_newton import Loss, increment_pose, nearest_rigid, robust_weights, sdf_jacobian, solve_damped
from .plane import plane_in_camera


@dataclass(frozen=True)
class TrackingConfig:
    """Settings of the camera tracker.

    Attributes:
        pixel_stride: the depth is sampled every ``pixel_stride`` pixels in both directions.
        inlier_distance: largest |signed distance| (m) of a point claimed by an object or the plane.
        rounds: most re-associations per frame; a round that moves the camera less than ``settled``
            (m; rotations count at ``settled_radius`` m/rad) ends the frame.
        iterations: Gauss-Newton iterations per round (fixed association).
        loss: robust loss; ``loss_scale`` (m) is its scale.
        loss_scale: robust scale, metres.
        damping: Levenberg-Marquardt damping on diag(H).
        min_facing: points on object surfaces turned away from the camera (cosine below) are ignored.
        plane_weight: weight of the support-plane points relative to object points (0: plane unused).
        max_plane_points: at most this many plane points enter each frame (evenly subsampled).
        min_points: fewer claimed object points than this mark the frame as lost (the predicted pose is
            kept).
        constant_velocity: predict each frame from the last two; otherwise from the last one.
    """

    pixel_stride: int = 4
    inlier_distance: float = 0.015
    rounds: int = 2
    settled: float = 0.001
    settled_radius: float = 0.5
    iterations: int = 3
    loss: Loss = "huber"
    loss_scale: float = 0.004
    damping: float = 1e-4
    min_facing: float = -0.3
    plane_weight: float = 0.3
    max_plane_points: int = 1500
    min_points: int = 50
    constant_velocity: bool = True


@dataclass
class SceneModel:
    """The fixed object configuration tracked through a video.

    Attributes:
        grids: one SDF grid per object (model frame).
        T_world_from_obj: one 4x4 pose per object, world frame.
        plane_world: support plane (4,) (n, d) in the world frame, or None.
    """

    grids: list[SdfGrid]
    T_world_from_obj: list[np.ndarray]
    plane_world: np.ndarray | None = None

    def __post_init__(self) -> None:
        if len(self.grids) != len(self.T_world_from_obj) or not self.grids:
            raise BadInputError("SceneModel", f"{len(self.grids)} grids but {len(self.T_world_from_obj)} poses")
        self.T_world_from_obj = [check_array(f"T_world_from_obj[{i}]", T, (4, 4), "fiu", finite=True).astype(np.float64)
                                 for i, T in enumerate(self.T_world_from_obj)]
        if self.plane_world is not None:
            self.plane_world = check_array("plane_world", self.plane_world, (4,), "fiu", finite=True).astype(np.float64)


@dataclass
class FrameFit:
    """One tracked frame: the camera pose, the number of claimed object points, their RMS distance
    (m), the plane points used, whether the frame was lost, and the points each object claimed."""

    T_world_from_cam: np.ndarray
    inliers: int
    rms: float
    plane_points: int = 0
    lost: bool = False
    object_inliers: tuple[int, ...] = ()


@dataclass
class TrackingResult:
    """A tracked sequence: (F, 4, 4) camera poses and per-frame (F,) inliers, rms (m), lost flags."""

    T_world_from_cam: np.ndarray
    inliers: np.ndarray
    rms: np.ndarray
    lost: np.ndarray
    fits: list[FrameFit] = field(default_factory=list, repr=False)


def track_frame(
    points_cam: np.ndarray, scene: SceneModel, T_world_from_cam: np.ndarray, config: TrackingConfig = TrackingConfig(),
) -> FrameFit:
    """Optimise the camera pose of one frame from ``T_world_from_cam`` (the prediction).

    Args:
        points_cam: N x 3 observed points, camera frame, metres.
        scene: the fixed objects (and plane) in the world frame.
        T_world_from_cam: 4x4 starting pose.
        config: solver settings.
    """
    T = np.array(T_world_from_cam, dtype=np.float64)
    T_obj_from_world = [inverse(Tw) for Tw in scene.T_world_from_obj]
    use_plane = scene.plane_world is not None and config.plane_weight > 0
    fit = FrameFit(T.copy(), 0, float("nan"), 0, True)
    for _ in range(config.rounds):
        T_round = T
        claimed, plane_pts = associate_frame(points_cam, scene, T, config.inlier_distance, config.min_facing, T_obj_from_world)
        n_obj = sum(len(c.index) for c in claimed)
        if n_obj < config.min_points:
            fit.object_inliers = tuple(len(c.index) for c in claimed)
            return fit
        sets = [(j, points_cam[c.index]) for j, c in enumerate(claimed) if len(c.index)]
        if not use_plane:
            plane_pts = plane_pts[:0]
        elif len(plane_pts) > config.max_plane_points:
            plane_pts = plane_pts[:: int(np.ceil(len(plane_pts) / config.max_plane_points))]
        residuals: list[np.ndarray] = []
        for _ in range(config.iterations):
            H = np.zeros((6, 6))
            b = np.zeros(6)
            residuals = []
            for j, p in sets:
                Tj = T_obj_from_world[j] @ T
                R = Tj[:3, :3]
                d, g = sdf_lookup(scene.grids[j], p @ R.T + Tj[:3, 3])
                residuals.append(d)
                Jr = sdf_jacobian(p, g @ R)  # gradient in the camera frame: R^T g
                w = robust_weights(d, config.loss_scale, config.loss)
                Jw = Jr * w[:, None]
                H += Jw.T @ Jr
                b += Jw.T @ d
            if len(plane_pts):
                n_c, d_c = plane_in_camera(scene.plane_world, T)
                r = plane_pts @ n_c + d_c
                Jp = sdf_jacobian(plane_pts, np.broadcast_to(n_c, plane_pts.shape))
                w = config.plane_weight * robust_weights(r, config.loss_scale, config.loss)
                Jw = Jp * w[:, None]
                H += Jw.T @ Jp
                b += Jw.T @ r
            T = T @ increment_pose(solve_damped(H, b, config.damping))
        d = np.concatenate(residuals)  # at the pose before the last step: close to the final one
        fit = FrameFit(nearest_rigid(T), n_obj, float(np.sqrt(np.mean(d ** 2))), len(plane_pts), False,
                       tuple(len(c.index) for c in claimed))
        moved = inverse(T_round) @ T
        if np.linalg.norm(moved[:3, 3]) < config.settled and rotation_angle(moved[:3, :3]) * config.settled_radius < config.settled:
            break  # the association would not change: skip the next round
    return fit


def associate_frame(
    points_cam: np.ndarray, scene: SceneModel, T_world_from_cam: np.ndarray, inlier_distance: float,
    min_facing: float = -0.3, T_obj_from_world: list[np.ndarray] | None = None,
) -> tuple[list[ObjectPoints], np.ndarray]:
    """Points (camera frame) claimed by each object, and the points claimed by the support plane (M x 3).

    With a plane, a point goes to whichever is nearer, the plane or the nearest object surface: table
    points beside an object's foot must not pull on the object. ``T_obj_from_world`` (the inverses of
    the scene's poses) may be passed to save recomputing them.
    """
    if T_obj_from_world is None:
        T_obj_from_world = [inverse(T) for T in scene.T_world_from_obj]
    poses = [Tow @ T_world_from_cam for Tow in T_obj_from_world]  # T_obj_from_cam
    claimed = associate(points_cam, scene.grids, poses, inlier_distance, np.zeros(3), min_facing)
    if scene.plane_world is None:
        return claimed, np.zeros((0, 3))
    n_c, d_c = plane_in_camera(scene.plane_world, T_world_from_cam)
    to_plane = np.abs(points_cam @ n_c + d_c)
    free = to_plane < inlier_distance
    for c in claimed:
        mine = np.abs(c.distances) < to_plane[c.index]
        free[c.index[mine]] = False
        c.index, c.points_obj, c.distances, c.gradients = c.index[mine], c.points_obj[mine], c.distances[mine], c.gradients[mine]
    return claimed, points_cam[free]


def predict_pose(previous: Sequence[np.ndarray], constant_velocity: bool = True) -> np.ndarray:
    """Next T_world_from_cam from the earlier ones: the last, moved again by the last inter-frame motion
    (constant velocity) where there are two."""
    if len(previous) >= 2 and constant_velocity:
        motion = inverse(previous[-2]) @ previous[-1]  # T_cam(k-2)_from_cam(k-1)
        return nearest_rigid(previous[-1] @ motion)
    return np.array(previous[-1], dtype=np.float64)


def track_sequence(
    depths: Iterable[np.ndarray],
    K: np.ndarray,
    scene: SceneModel,
    config: TrackingConfig = TrackingConfig(),
    T_world_from_cam0: np.ndarray | None = None,
) -> TrackingResult:
    """Track the camera through depth frames (each H x W float metres, 0 = none).

    The first frame's pose is ``T_world_from_cam0`` (identity: the world is the first camera frame) and
    is optimised too; each later frame starts from the constant-velocity prediction.
    """
    sampler = None
    shape = None
    fits: list[FrameFit] = []
    poses: list[np.ndarray] = []
    for k, depth in enumerate(depths):
        depth = np.asarray(depth)
        if depth.ndim != 2:
            raise BadInputError(f"depth frame {k}", f"expected H x W, got shape {depth.shape}")
        if sampler is None or depth.shape != shape:
            shape = depth.shape
            sampler = DepthSampler.of(K, shape[1], shape[0], config.pixel_stride)
        if k == 0:
            start = np.eye(4) if T_world_from_cam0 is None else np.asarray(T_world_from_cam0, dtype=np.float64)
        else:
            start = predict_pose(poses, config.constant_velocity)
        fit = track_frame(sampler.points(depth), scene, start, config)
        fits.append(fit)
        poses.append(fit.T_world_from_cam)
    if not fits:
        raise BadInputError("depths", "no frames")
    return TrackingResult(
        np.stack(poses), np.array([f.inliers for f in fits]), np.array([f.rms for f in fits]),
        np.array([f.lost for f in fits]), fits)

