"""SDF-based refinement of object poses in one depth frame (the first frame of a video).

The observed points near each object pull its pose onto the object's zero level set: robust
Gauss-Newton (iteratively reweighted, Tukey or Huber loss, damped) on a 6-DoF left increment of
``T_obj_from_cam``, one object at a time, with a coarse-to-fine schedule of inlier distances.

Data association: the candidate points of an object are those within a few centimetres of its surface
at the manual pose; they are fixed for the whole refinement, so an object cannot wander off to fit
something else. Several times per level the candidates are re-associated: a point is claimed when it
lies within the level's inlier distance of the surface, on a surface facing the camera, and when no
other object's surface, at its current pose, is nearer (the objects with the most candidate points go
first, so a mostly hidden object meets its neighbours already refined); the Gauss-Newton iterations
between re-associations keep the point set fixed (a consistent robust cost). Points on the support
plane (table), found by RANSAC, are left out, since near an object's bottom they would otherwise pull
it into the table; instead the plane holds the objects up (no model surface sinks into it), which
fixes the height of an object whose foot and top the depth does not show. A few starts around the
manual pose (shifted by 1.5 cm along each camera axis) widen the basin; the one claiming the most
points at the finest level, less its free-space violations, wins. A weak prior holds the directions
the depth leaves undetermined at the manual pose.

Free space (see :mod:`annotate.free_space`): with the depth image given, parts of the model standing in
front of the observed surface push the pose back, with a small weight. Without it an object refined
alone is pulled onto a neighbour's points at the coarse levels (a mug lifted 2 cm and tilted onto the
can beside it fits as many points); with it such poses are out. That push is kept out of the directions
the points leave undetermined (its linearisation there is noise).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from ycbvideo.errors import BadInputError
from ycbvideo.geometry import DepthSampler, inverse
from ycbvideo.models.sdf import SdfGrid, sdf_lookup
from ycbvideo.validate import check_array

from .association import associate
from .free_space import (DepthView, Silhouette, SurfaceSamples, free_space_terms, resting_above, silhouette_of, silhouette_terms,
                         support_terms, surface_samples, violations)
from .gauss_newton import (Loss, WeakDirections, increment_pose, normal_equations, robust_weights, sdf_jacobian,
                           solve_damped, weak_directions)
from .plane import fit_support_plane, plane_distance


@dataclass(frozen=True)
class RefineConfig:
    """Settings of the first-frame SDF refinement.

    Attributes:
        candidate_distance: only points within this distance (m) of an object's surface at its manual
            pose can ever be claimed by it: the region the manual pose vouches for.
        inlier_schedule: inlier distances (m), coarse to fine; one level each.
        rounds: re-associations per level.
        iterations: most Gauss-Newton iterations per round, on that round's points.
        loss: robust loss ("tukey", "huber" or "l2"); its scale is ``loss_scale`` x the level's distance.
        loss_scale: robust scale as a fraction of the level's inlier distance.
        damping: Levenberg-Marquardt damping factor on diag(H).
        min_facing: points whose surface normal has a cosine below this with the view ray are ignored.
        min_points: fewer claimed points than this leave the pose unchanged at that level.
        step_tolerance: a round ends when the step is below this (m, and rad for the rotation).
        start_offsets: the refinement starts from the manual pose and from it shifted by each of these
            camera-frame translations (m); the result claiming the most points at the finest level wins.
        passes: sweeps over the objects. The first refines each object alone from every start; later ones
            continue from the result with the other objects at their refined poses, a point going to
            the nearest object (the neighbours' manual poses are too rough to arbitrate in the first).
        exclude_plane: estimate the support plane and drop points within ``plane_threshold`` (m) of it.
        plane_threshold: RANSAC inlier distance of the plane, metres.
        pixel_stride: the depth is sampled every ``pixel_stride`` pixels in both directions.
        weak_threshold: directions of the pose whose information is below this fraction of the
            best-determined direction's are weak (see :func:`weak_directions`): the free-space push is
            kept out of them and they are pulled towards the manual pose, so that what the depth does
            not determine (e.g. a mug's rotation about its axis with the handle hidden) stays put.
        prior: strength of that pull, as a fraction of the best-determined direction's information.
        first_pass_competes: in the first pass too, a point goes to the nearest object (the others at
            their current poses; the objects with the most candidate points are refined first), so an
            object that is mostly hidden is not pulled onto its neighbours' points.
        prior_radius: metres per radian in the prior (rotations weigh like displacements at this radius).
        free_space_weight: weight of a model surface sample in front of the observed depth relative to an
            observed point (0: no free-space term); needs the depth image (:func:`refine_frame`).
        free_space_margin: a sample violates free space when the observed depth is more than this (m)
            behind it.
        free_space_spacing: spacing (m) of the model surface samples.
        support_weight: weight of a model surface sample beneath the support plane (0: the plane does
            not hold the objects up).
        support_margin: a sample is beneath the plane when more than this (m) below it.
        silhouette_weight: weight of a model outline sample that projects off the observed foreground (the
            pixels more than ``silhouette_margin`` above the support plane), pulled onto it by its distance
            (:func:`annotate.free_space.silhouette_terms`; 0: not used; needs the plane). Off by default: on a
            ray-cast 8 mm bar it lowered the mean ADD-S from 1.8 to 1.6 mm (weight 1, starts 2.5 cm / 15 deg off),
            but a simulated scissors proxy barely above the foreground margin had its outline pulled onto its
            neighbours and ended unsupported (weights 0.3 and 1). Thin objects get their outline from the global
            stage's plane silhouette (:mod:`annotate.search`) instead.
        silhouette_margin: foreground pixels stand more than this (m) above the support plane.
    """

    candidate_distance: float = 0.035
    inlier_schedule: tuple[float, ...] = (0.025, 0.015, 0.01, 0.007, 0.005)
    rounds: int = 3
    iterations: int = 5
    loss: Loss = "tukey"
    loss_scale: float = 1.0
    damping: float = 1e-4
    min_facing: float = -0.3
    min_points: int = 30
    step_tolerance: float = 1e-5
    start_offsets: tuple[tuple[float, float, float], ...] = (
        (0.0, 0.0, 0.0), (0.015, 0.0, 0.0), (-0.015, 0.0, 0.0), (0.0, 0.015, 0.0), (0.0, -0.015, 0.0),
        (0.0, 0.0, 0.015), (0.0, 0.0, -0.015))
    passes: int = 2
    exclude_plane: bool = True
    plane_threshold: float = 0.006
    pixel_stride: int = 2
    prior: float = 3e-3
    weak_threshold: float = 3e-2
    prior_radius: float = 0.05
    first_pass_competes: bool = True
    free_space_weight: float = 0.1
    free_space_margin: float = 0.01
    free_space_spacing: float = 0.003
    support_weight: float = 1.0
    support_margin: float = 0.002
    silhouette_weight: float = 0.0
    silhouette_margin: float = 0.004


@dataclass
class RefineResult:
    """One object's refinement.

    Attributes:
        T_cam_from_obj: the refined 4x4 pose.
        inliers: points claimed at the finest level.
        rms: RMS signed distance (m) of those points at the refined pose.
        iterations: Gauss-Newton iterations run (all starts, levels and passes).
        history: per level of the last pass (inlier distance m, claimed points, RMS m) at its end.
    """

    T_cam_from_obj: np.ndarray
    inliers: int
    rms: float
    iterations: int
    history: list[tuple[float, int, float]] = field(default_factory=list)


def refine_poses(
    points_cam: np.ndarray,
    grids: Mapping[str, SdfGrid],
    poses: Mapping[str, np.ndarray],
    config: RefineConfig = RefineConfig(),
    view: DepthView | None = None,
    plane_cam: np.ndarray | None = None,
) -> dict[str, RefineResult]:
    """Refine each object's T_cam_from_obj so that the observed points lie on its surface.

    Args:
        points_cam: N x 3 observed points in the camera frame, metres (support plane already removed
            where wanted; see :func:`refine_frame`).
        grids: SDF grid per object name (model frame).
        poses: initial T_cam_from_obj per object name (same names as ``grids``).
        config: solver settings.
        view: the depth image the points came from, for the free-space term (None: not used).
        plane_cam: the support plane (4,) (n, d) in the camera frame, n towards the camera: nothing
            sinks into it (None: not used). An object whose manual pose is mostly beneath it is not
            held by it (the plane is not its support).
    Returns:
        RefineResult per object name.
    """
    pts = check_array("points_cam", points_cam, (None, 3), "fiu", finite=True).astype(np.float64)
    names = list(poses)
    for name in names:
        if name not in grids:
            raise BadInputError("grids", f"no SDF grid for {name}")
        check_array(f"poses[{name}]", poses[name], (4, 4), "fiu", finite=True)
    if not config.inlier_schedule or not config.start_offsets:
        raise BadInputError("RefineConfig", "inlier_schedule and start_offsets must not be empty")
    T_obj = [inverse(np.asarray(poses[n], dtype=np.float64)) for n in names]  # T_obj_from_cam
    grid_list = [grids[n] for n in names]
    silhouette = (silhouette_of(view, plane_cam, config.silhouette_margin)
                  if view is not None and plane_cam is not None and config.silhouette_weight > 0 else None)
    space = [_Space.build(g, T, view, plane_cam, silhouette, config) for g, T in zip(grid_list, T_obj)]
    candidates = [pts[associate(pts, [g], [T], config.candidate_distance)[0].index] for g, T in zip(grid_list, T_obj)]
    targets = [_Target(g, c, T, sp) for g, c, T, sp in zip(grid_list, candidates, T_obj, space)]  # T_obj: the manual poses
    iterations = [0] * len(names)
    history: list[list[tuple[float, int, float]]] = [[] for _ in names]
    order = np.argsort([-len(c) for c in candidates], kind="stable")  # the best-seen objects first
    for sweep in range(max(config.passes, 1)):
        for j in order:
            offsets = config.start_offsets if sweep == 0 else ((0.0, 0.0, 0.0),)
            best: tuple[int, np.ndarray, list] | None = None
            for off in offsets:
                start = T_obj[j].copy()
                start[:3, 3] -= start[:3, :3] @ np.asarray(off, dtype=np.float64)  # object moved by +off in the camera
                rivals = _Rivals(grid_list, T_obj, j) if sweep > 0 or config.first_pass_competes else None
                T, hist, its = _refine_one(targets[j], start, config, rivals)
                iterations[j] += its
                score = hist[-1][1] - targets[j].space.violations(T, config)
                if best is None or score > best[0]:
                    best = (score, T, hist)
            T_obj[j], history[j] = best[1], best[2]
    return {
        n: RefineResult(inverse(T_obj[j]), history[j][-1][1], history[j][-1][2], iterations[j], history[j])
        for j, n in enumerate(names)
    }


@dataclass(frozen=True)
class _Space:
    """One object's free-space, support and silhouette constraints (any may be off)."""

    samples: SurfaceSamples | None
    view: DepthView | None
    plane: np.ndarray | None
    silhouette: Silhouette | None = None

    @staticmethod
    def build(grid: SdfGrid, T_obj_from_cam: np.ndarray, view: DepthView | None, plane: np.ndarray | None,
              silhouette: Silhouette | None, config: RefineConfig) -> "_Space":
        view = view if config.free_space_weight > 0 else None
        plane = plane if config.support_weight > 0 else None
        if view is None and plane is None and silhouette is None:
            return _Space(None, None, None)
        samples = surface_samples(grid, config.free_space_spacing)
        if plane is not None and not resting_above(samples, T_obj_from_cam, plane):
            plane = None
        return _Space(samples, view, plane, silhouette)

    def terms(self, T_obj_from_cam: np.ndarray, weak: "WeakDirections", scale: float, config: RefineConfig):
        """(H, b) of the constraints at the pose (zeros where none apply)."""
        H, b = np.zeros((6, 6)), np.zeros(6)
        if self.view is not None:
            J, r = free_space_terms(self.samples, T_obj_from_cam, self.view, config.free_space_margin)
            if len(r):  # its linearisation in the weak directions is noise: kept out of them
                Hf, bf = normal_equations(weak.project_out(J), r, config.free_space_weight * robust_weights(r, scale, "huber"))
                H, b = H + Hf, b + bf
        if self.plane is not None:
            J, r = support_terms(self.samples, T_obj_from_cam, self.plane, config.support_margin)
            if len(r):
                Hs, bs = normal_equations(J, r, config.support_weight * robust_weights(r, scale, "huber"))
                H, b = H + Hs, b + bs
        if self.silhouette is not None:
            J, r = silhouette_terms(self.samples, T_obj_from_cam, self.silhouette)
            if len(r):
                Ho, bo = normal_equations(J, r, config.silhouette_weight * robust_weights(r, scale, "huber"))
                H, b = H + Ho, b + bo
        return H, b

    def violations(self, T_obj_from_cam: np.ndarray, config: RefineConfig) -> int:
        """Samples in front of the observed depth at the pose (0 without the depth)."""
        if self.view is None:
            return 0
        return len(violations(self.samples, inverse(T_obj_from_cam), self.view, config.free_space_margin)[0])


@dataclass(frozen=True)
class _Target:
    """One object as the refinement sees it.

    Attributes:
        grid: its model's SDF grid.
        candidates: N x 3 camera-frame points it may ever claim (near its surface at the manual pose).
        T_init: its manual T_obj_from_cam, which the prior on the weak directions pulls towards.
        space: its free-space and support terms.
    """

    grid: SdfGrid
    candidates: np.ndarray
    T_init: np.ndarray
    space: _Space


@dataclass(frozen=True)
class _Rivals:
    """The objects a point may go to instead: every object's grid and current T_obj_from_cam (entry
    ``index`` is the refined object's own)."""

    grids: list[SdfGrid]
    poses: list[np.ndarray]
    index: int


def _refine_one(target: _Target, start: np.ndarray, config: RefineConfig, rivals: _Rivals | None = None,
                ) -> tuple[np.ndarray, list[tuple[float, int, float]], int]:
    """Coarse-to-fine robust Gauss-Newton of one object's T_obj_from_cam from ``start``. With ``rivals``
    the points nearer to another object are not claimed; without, the object is refined alone.
    Returns (pose, per-level (distance, claimed, rms), iterations)."""
    candidates, grid, space = target.candidates, target.grid, target.space
    if rivals is None:
        grids, poses, j = [grid], [start.copy()], 0
    else:
        grids, poses, j = rivals.grids, list(rivals.poses), rivals.index
        poses[j] = start.copy()
    origin = np.zeros(3)
    its = 0
    hist: list[tuple[float, int, float]] = []
    for max_d in config.inlier_schedule:
        scale = config.loss_scale * max_d
        for _ in range(config.rounds):
            claimed = associate(candidates, grids, poses, max_d, origin, config.min_facing)[j]
            if len(claimed.index) < config.min_points:
                break
            mine = candidates[claimed.index]  # fixed for this round's iterations
            for _ in range(config.iterations):
                its += 1
                q = mine @ poses[j][:3, :3].T + poses[j][:3, 3]
                d, g = sdf_lookup(grid, q)
                H, b = normal_equations(sdf_jacobian(q, g), d, robust_weights(d, scale, config.loss))
                weak = weak_directions(H, config.weak_threshold, config.prior, config.prior_radius)
                Hc, bc = space.terms(poses[j], weak, scale, config)
                H, b = weak.add_prior(H + Hc, b + bc, poses[j] @ inverse(target.T_init))
                xi = solve_damped(H, b, config.damping)
                poses[j] = increment_pose(xi) @ poses[j]
                if np.abs(xi).max() < config.step_tolerance:
                    break
        claimed = associate(candidates, grids, poses, max_d, origin, config.min_facing)[j]
        rms = float(np.sqrt(np.mean(claimed.distances ** 2))) if len(claimed.index) else float("nan")
        hist.append((max_d, int(len(claimed.index)), rms))
    return poses[j], hist, its


def frame_points(depth: np.ndarray, K: np.ndarray, stride: int = 1) -> np.ndarray:
    """Camera-frame points (N x 3, m) of a depth image (H x W, m), sampled every ``stride`` pixels."""
    depth = check_array("depth", depth, (None, None), "fiu")
    return DepthSampler.of(K, depth.shape[1], depth.shape[0], stride).points(depth)


def frame_plane(depth: np.ndarray, K: np.ndarray, config: RefineConfig = RefineConfig(),
                rng: np.random.Generator | None = None) -> np.ndarray:
    """The support plane (4,) (n, d), camera frame, n towards the camera, of a depth image (H x W, m) as the
    refinement fits it: RANSAC drawn from ``rng`` (default: seed 0) over the points every ``pixel_stride``
    pixels, inliers within ``plane_threshold``. BadInputError where the depth has too few points."""
    plane, _ = fit_support_plane(frame_points(depth, K, config.pixel_stride),
                                 rng if rng is not None else np.random.default_rng(0), config.plane_threshold)
    return plane


def refine_frame(
    depth: np.ndarray,
    K: np.ndarray,
    grids: Mapping[str, SdfGrid],
    poses: Mapping[str, np.ndarray],
    config: RefineConfig = RefineConfig(),
    *,
    rng: np.random.Generator | None = None,
    plane_cam: np.ndarray | None = None,
) -> dict[str, RefineResult]:
    """:func:`refine_poses` on a depth image (H x W float metres, 0 = none) with intrinsics K: the
    points are sampled every ``config.pixel_stride`` pixels; with ``config.exclude_plane`` the support
    plane (``plane_cam``, or a RANSAC fit drawn from ``rng``) is removed from them and holds the objects
    up; the whole image gives the free-space term."""
    pts = frame_points(depth, K, config.pixel_stride)
    if config.exclude_plane and len(pts) >= 3:
        if plane_cam is None:
            plane_cam, _ = fit_support_plane(pts, rng if rng is not None else np.random.default_rng(0), config.plane_threshold)
        plane_cam = check_array("plane_cam", plane_cam, (4,), "fiu", finite=True).astype(np.float64)
        pts = pts[plane_distance(plane_cam, pts) > config.plane_threshold]
    else:
        plane_cam = None
    return refine_poses(pts, grids, poses, config, DepthView(np.asarray(depth), np.asarray(K, dtype=np.float64)), plane_cam)
