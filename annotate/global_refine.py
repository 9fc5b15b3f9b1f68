"""Global refinement: camera poses of many frames and the objects' world poses, refined together.

Tracking holds the object configuration fixed at its first-frame estimate, so whatever that estimate
got wrong (a side unseen in the first frame, a slightly misplaced object) is absorbed into the camera
poses, and tracking errors of single frames stay. Here every object pose ``T_world_from_obj`` and every
camera pose ``T_world_from_cam`` (but one, which fixes the gauge) are unknowns of one robust
least-squares problem over all the frames given (all, or key frames):

    sum over frames k, objects j, points p claimed by j in frame k of  rho( sdf_j(T_obj_j_from_world T_world_from_cam_k p) )
    + plane_weight x sum over the support-plane points of  rho( n . (T_world_from_cam_k p) + d )

with a Huber rho, solved by Levenberg-Marquardt on se(3) increments (cameras: right increments, camera
frame; objects: left increments of T_obj_from_world, object frame). Each residual touches one camera
and one object, so the normal equations are block-sparse with block-diagonal camera and object parts;
the camera blocks are eliminated exactly (Schur complement), leaving a 6J x 6J system for J objects.
The points are re-associated (nearest surface, see :func:`annotate.tracking.associate_frame`) at the
start of each outer iteration.

Two terms per object keep what the video does not determine where it was: no model surface sinks into
the support plane (see :mod:`annotate.free_space`; an object seen only through a gap, its foot and top
hidden, would otherwise slide along its axis), and, optionally (``prior``), the directions of an object's
pose that its points over all frames leave weak (a can's spin, a mug's with the handle never seen) are
pulled towards the starting pose (:func:`annotate.gauss_newton.weak_directions`) instead of drifting with the noise.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ycbvideo.errors import BadInputError
from ycbvideo.geometry import inverse
from ycbvideo.models.sdf import sdf_lookup
from ycbvideo.progress import progress_bar
from ycbvideo.validate import check_array

from .free_space import SurfaceSamples, resting_above, support_terms, surface_samples
from .gauss_newton import (WeakDirections, increment_pose, nearest_rigid, normal_equations, robust_weights, sdf_jacobian,
                           weak_directions)
from .plane import plane_in_camera
from .tracking import SceneModel, associate_frame


@dataclass(frozen=True)
class GlobalConfig:
    """Settings of the global refinement.

    Attributes:
        outer_iterations: re-associations of the points.
        inner_iterations: Levenberg-Marquardt steps per association.
        inlier_distance: largest |signed distance| (m) of a claimed point. 10 mm: tracking leaves the
            poses within a few mm, and a wider band lets stray points (depth-edge samples, neighbours)
            pull small objects: a soup can on a 60-frame simulated video moved 3.6 mm away from the
            truth at 15 mm (ADD 0.5 -> 4.1 mm), 1.8 mm ADD at 10 mm; the demo video is the same at both.
        min_facing: object surfaces turned away from the camera (cosine below) claim no points.
        loss_scale: Huber scale, metres.
        plane_weight: weight of support-plane points (0: unused; the plane itself stays fixed).
        max_points_per_frame: object points per frame are evenly subsampled to at most this many.
        max_plane_points: plane points per frame, at most.
        damping: initial Levenberg-Marquardt damping (relative to the diagonal).
        fixed_frame: index of the camera whose pose is held (the gauge).
        weak_threshold, prior, prior_radius: an object's pose directions whose information (from its
            points in all frames) is below ``weak_threshold`` x its best-determined direction's are
            pulled towards the starting pose with ``prior`` x that information (rotations counted at
            ``prior_radius`` m/rad); 0 (the default) turns it off: on the demo video (90 frames, 5
            objects) a prior of 3e-3 held the sugar box at its first-frame error, 5.1 mm ADD after global
            refinement against 2.0 mm without it (mean over the objects 1.80 against 0.99 mm).
        support_weight: weight of a model surface sample beneath the support plane (0: off).
        support_margin: a sample is beneath the plane when more than this (m) below it.
        sample_spacing: spacing (m) of the model surface samples of the support term.
    """

    outer_iterations: int = 4
    inner_iterations: int = 3
    inlier_distance: float = 0.010
    min_facing: float = -0.3
    loss_scale: float = 0.004
    plane_weight: float = 0.3
    max_points_per_frame: int = 3000
    max_plane_points: int = 500
    damping: float = 1e-4
    fixed_frame: int = 0
    weak_threshold: float = 3e-2
    prior: float = 0.0
    prior_radius: float = 0.05
    support_weight: float = 1.0
    support_margin: float = 0.002
    sample_spacing: float = 0.003


@dataclass
class GlobalResult:
    """Refined poses and fit statistics.

    Attributes:
        T_world_from_cam: (F, 4, 4) camera poses.
        T_world_from_obj: (J, 4, 4) object poses.
        rms: (F,) RMS signed distance (m) of each frame's claimed object points at the end.
        inliers: (F,) claimed object points per frame at the end.
        cost: robust cost after each accepted step (the first entry: at the start).
    """

    T_world_from_cam: np.ndarray
    T_world_from_obj: np.ndarray
    rms: np.ndarray
    inliers: np.ndarray
    cost: list[float]


@dataclass
class _FrameData:
    """One frame's claimed points, fixed during the inner iterations."""

    sets: list[tuple[int, np.ndarray]]  # (object index, camera-frame points)
    plane: np.ndarray


@dataclass
class _ObjectTerms:
    """Per-object terms that do not involve the cameras: support (samples beneath the plane) and the
    prior on weak directions towards the starting pose (the weak basis fixed per outer iteration)."""

    samples: list[SurfaceSamples | None]
    start: np.ndarray  # (J, 4, 4) starting T_obj_from_world
    weak: list[WeakDirections | None]

    def rows(self, j: int, T_obj_from_world: np.ndarray, plane: np.ndarray | None, config: "GlobalConfig"):
        """(H 6x6, b 6, cost) of object j's terms at its pose."""
        H, b, cost = np.zeros((6, 6)), np.zeros(6), 0.0
        if self.samples[j] is not None and plane is not None:
            J, r = support_terms(self.samples[j], T_obj_from_world, plane, config.support_margin)
            if len(r):
                Hs, bs = normal_equations(J, r, config.support_weight * robust_weights(r, config.loss_scale, "huber"))
                H, b = H + Hs, b + bs
                cost += config.support_weight * _huber_cost(r, config.loss_scale)
        if self.weak[j] is not None:
            P, e = self.weak[j].prior_terms(T_obj_from_world @ inverse(self.start[j]))
            H, b, cost = H + P, b + P @ e, cost + 0.5 * float(e @ P @ e)
        return H, b, cost

    def cost(self, objs: np.ndarray, plane: np.ndarray | None, config: "GlobalConfig") -> float:
        return sum(self.rows(j, T, plane, config)[2] for j, T in enumerate(objs))


def _huber_cost(r: np.ndarray, k: float) -> float:
    a = np.abs(r)
    return float(np.sum(np.where(a <= k, 0.5 * r * r, k * (a - 0.5 * k))))


def _subsample(points: np.ndarray, n: int) -> np.ndarray:
    return points if len(points) <= n else points[:: int(np.ceil(len(points) / n))]


def global_refine(
    points_cam: Sequence[np.ndarray],
    scene: SceneModel,
    T_world_from_cam: np.ndarray,
    config: GlobalConfig = GlobalConfig(),
    progress: bool = False,
) -> GlobalResult:
    """Refine camera poses and object world poses together over the given frames.

    Args:
        points_cam: per frame, the observed points (N_k x 3, camera frame, metres), e.g. the depth
            sampled every few pixels.
        scene: the objects (grids, initial T_world_from_obj) and optional support plane (world frame).
        T_world_from_cam: (F, 4, 4) initial camera poses (e.g. from tracking).
        config: solver settings.
        progress: show a bar "global refinement", one step per re-association, with the cost.
    Returns:
        GlobalResult with the refined poses.
    """
    cams = check_array("T_world_from_cam", T_world_from_cam, (None, 4, 4), "fiu", finite=True).astype(np.float64).copy()
    F, J = len(cams), len(scene.grids)
    if len(points_cam) != F:
        raise BadInputError("points_cam", f"{len(points_cam)} point sets but {F} camera poses")
    if not 0 <= config.fixed_frame < F:
        raise BadInputError("GlobalConfig.fixed_frame", f"{config.fixed_frame} not in 0..{F - 1}")
    pts = [check_array(f"points_cam[{k}]", p, (None, 3), "fiu").astype(np.float64) for k, p in enumerate(points_cam)]
    objs = np.stack([inverse(T) for T in scene.T_world_from_obj])  # T_obj_from_world, the unknowns
    use_plane = scene.plane_world is not None and config.plane_weight > 0
    support = scene.plane_world is not None and config.support_weight > 0
    samples = [surface_samples(g, config.sample_spacing) if support else None for g in scene.grids]
    samples = [S if S is not None and resting_above(S, T, scene.plane_world) else None for S, T in zip(samples, objs)]
    terms = _ObjectTerms(samples, objs.copy(), [None] * J)
    plane = scene.plane_world
    lam = config.damping
    costs: list[float] = []
    bar = progress_bar(total=config.outer_iterations, desc="global refinement", unit="round", disable=not progress)
    for _ in range(config.outer_iterations):
        data = _associate_all(pts, scene, cams, objs, config, use_plane)
        system = _normal_equations(data, scene, cams, objs, config)
        if config.prior > 0:
            terms.weak = [weak_directions(H, config.weak_threshold, config.prior, config.prior_radius) for H in system.Hoo]
        cost = _cost(data, scene, cams, objs, config) + terms.cost(objs, plane, config)
        costs.append(cost)
        for inner in range(config.inner_iterations):
            blocks = system if inner == 0 else _normal_equations(data, scene, cams, objs, config)
            for j in range(J):
                H, b, _ = terms.rows(j, objs[j], plane, config)
                blocks.Hoo[j] += H
                blocks.bo[j] += b
            while True:
                d_cam, d_obj = _solve_schur(blocks, lam, config.fixed_frame)
                new_cams = np.stack([nearest_rigid(T @ increment_pose(d)) for T, d in zip(cams, d_cam)])
                new_cams[config.fixed_frame] = cams[config.fixed_frame]  # the gauge stays exactly as given
                new_objs = np.stack([nearest_rigid(increment_pose(d) @ T) for T, d in zip(objs, d_obj)])
                new_cost = _cost(data, scene, new_cams, new_objs, config) + terms.cost(new_objs, plane, config)
                if new_cost <= cost:
                    cams, objs, cost = new_cams, new_objs, new_cost
                    lam = max(lam / 3.0, 1e-9)
                    costs.append(cost)
                    break
                lam *= 10.0
                if lam > 1e6:
                    break
            if lam > 1e6:
                lam = config.damping
                break
        bar.set_postfix(cost=f"{costs[-1]:.4g}")
        bar.update(1)
    bar.close()
    rms, inliers = _frame_stats(pts, scene, cams, objs, config)
    return GlobalResult(cams, np.stack([inverse(T) for T in objs]), rms, inliers, costs)


def _scene_at(scene: SceneModel, objs: np.ndarray) -> SceneModel:
    return SceneModel(scene.grids, [inverse(T) for T in objs], scene.plane_world)


def _associate_all(pts, scene, cams, objs, config: GlobalConfig, use_plane: bool) -> list[_FrameData]:
    current = _scene_at(scene, objs)
    out = []
    for p, T in zip(pts, cams):
        claimed, plane = associate_frame(p, current, T, config.inlier_distance, config.min_facing, list(objs))
        total = sum(len(c.index) for c in claimed)
        keep = max(1, int(np.ceil(total / config.max_points_per_frame)))
        sets = [(j, p[c.index[::keep]]) for j, c in enumerate(claimed) if len(c.index)]
        out.append(_FrameData(sets, _subsample(plane, config.max_plane_points) if use_plane else plane[:0]))
    return out


def _residuals(fd: _FrameData, scene: SceneModel, T_wc: np.ndarray, objs: np.ndarray):
    """Yield (object index or -1 for the plane, camera-frame points, residuals, object-frame points,
    object-frame gradients or plane normal in camera, R_obj_from_cam)."""
    for j, p in fd.sets:
        T = objs[j] @ T_wc  # T_obj_from_cam
        q = p @ T[:3, :3].T + T[:3, 3]
        d, g = sdf_lookup(scene.grids[j], q)
        yield j, p, d, q, g, T[:3, :3]
    if len(fd.plane):
        n_c, d_c = plane_in_camera(scene.plane_world, T_wc)
        yield -1, fd.plane, fd.plane @ n_c + d_c, None, n_c, None


def _cost(data, scene, cams, objs, config: GlobalConfig) -> float:
    total = 0.0
    for fd, T in zip(data, cams):
        for j, _, r, *_ in _residuals(fd, scene, T, objs):
            total += (config.plane_weight if j < 0 else 1.0) * _huber_cost(r, config.loss_scale)
    return total


@dataclass(frozen=True)
class _NormalBlocks:
    """The normal equations of the cameras and objects, by blocks: J^T W J of the cameras ``Hcc``
    (F,6,6), of the objects ``Hoo`` (J,6,6) and between them ``Hco`` (F,J,6,6); J^T W r of the cameras
    ``bc`` (F,6) and of the objects ``bo`` (J,6)."""

    Hcc: np.ndarray
    Hoo: np.ndarray
    Hco: np.ndarray
    bc: np.ndarray
    bo: np.ndarray


def _normal_equations(data, scene, cams, objs, config: GlobalConfig) -> _NormalBlocks:
    """The blocks of J^T W J and J^T W r over the frames' claimed points (see :class:`_NormalBlocks`)."""
    F, J = len(cams), len(objs)
    Hcc, Hoo, Hco = np.zeros((F, 6, 6)), np.zeros((J, 6, 6)), np.zeros((F, J, 6, 6))
    bc, bo = np.zeros((F, 6)), np.zeros((J, 6))
    for k, (fd, T) in enumerate(zip(data, cams)):
        for j, p, r, q, g, R in _residuals(fd, scene, T, objs):
            if j < 0:  # plane: only the camera moves it
                Jc = sdf_jacobian(p, np.broadcast_to(g, p.shape))
                w = config.plane_weight * robust_weights(r, config.loss_scale, "huber")
                Jw = Jc * w[:, None]
                Hcc[k] += Jw.T @ Jc
                bc[k] += Jw.T @ r
                continue
            Jo = sdf_jacobian(q, g)  # left increment of T_obj_from_world, object frame
            Jc = sdf_jacobian(p, g @ R)  # right increment of T_world_from_cam, camera frame
            w = robust_weights(r, config.loss_scale, "huber")
            Jcw, Jow = Jc * w[:, None], Jo * w[:, None]
            Hcc[k] += Jcw.T @ Jc
            Hoo[j] += Jow.T @ Jo
            Hco[k, j] += Jcw.T @ Jo
            bc[k] += Jcw.T @ r
            bo[j] += Jow.T @ r
    return _NormalBlocks(Hcc, Hoo, Hco, bc, bo)


def _solve_schur(blocks: _NormalBlocks, lam: float, fixed: int) -> tuple[np.ndarray, np.ndarray]:
    """Damped Gauss-Newton steps (cameras (F,6), objects (J,6)) by eliminating the camera blocks; the
    camera ``fixed`` gets no step."""
    Hcc, Hoo, Hco, bc, bo = blocks.Hcc, blocks.Hoo, blocks.Hco, blocks.bc, blocks.bo
    F, J = Hcc.shape[0], Hoo.shape[0]
    eye = np.eye(6)
    S = np.zeros((6 * J, 6 * J))
    s = -bo.reshape(-1).copy()
    for j in range(J):
        S[6 * j: 6 * j + 6, 6 * j: 6 * j + 6] = Hoo[j] + lam * np.diag(np.diag(Hoo[j])) + 1e-12 * eye
    Ainv = np.zeros((F, 6, 6))
    for k in range(F):
        if k == fixed:
            continue
        A = Hcc[k] + lam * np.diag(np.diag(Hcc[k])) + 1e-12 * eye
        Ainv[k] = np.linalg.pinv(A) if np.linalg.cond(A) > 1e12 else np.linalg.inv(A)
        B = Hco[k].transpose(1, 0, 2).reshape(6, 6 * J)  # 6 x 6J
        AiB = Ainv[k] @ B
        S -= B.T @ AiB
        s += AiB.T @ bc[k]  # - (-B^T A^-1 bc)
    try:
        d_obj = np.linalg.solve(S, s)
    except np.linalg.LinAlgError:
        d_obj = np.linalg.lstsq(S, s, rcond=None)[0]
    d_cam = np.zeros((F, 6))
    for k in range(F):
        if k == fixed:
            continue
        B = Hco[k].transpose(1, 0, 2).reshape(6, 6 * J)
        d_cam[k] = -Ainv[k] @ (bc[k] + B @ d_obj)
    return d_cam, d_obj.reshape(J, 6)


def _frame_stats(pts, scene, cams, objs, config: GlobalConfig) -> tuple[np.ndarray, np.ndarray]:
    current = _scene_at(scene, objs)
    rms, n = np.full(len(cams), np.nan), np.zeros(len(cams), dtype=np.int64)
    for k, (p, T) in enumerate(zip(pts, cams)):
        claimed, _ = associate_frame(p, current, T, config.inlier_distance, config.min_facing, list(objs))
        d = np.concatenate([c.distances for c in claimed])
        n[k] = d.size
        if d.size:
            rms[k] = float(np.sqrt(np.mean(d ** 2)))
    return rms, n
