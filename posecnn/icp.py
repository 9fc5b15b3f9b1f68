"""ICP refinement of an object pose with a depth image (PoseCNN Sec. VI-D "Pose refinement").

Projective data association: the model is ray-cast at the current pose through the observed pixels, and
each observed point (the depth at a pixel inside the object's mask) is paired with the model surface
point seen at the same pixel. The residual is the distance from the observed point to the plane of that
surface point and its normal; pairs with residuals above a threshold (shrinking over the iterations) are
rejected, and the rest are minimised by Gauss-Newton steps on a rigid motion about the points' centroid.
ICP falls into local minima, so it runs from the initial pose and from several perturbed copies of it,
and the pose with the best alignment score is kept: the fraction of observed points lying within
``inlier_threshold`` of the model surface seen at their pixel, ties broken by the smaller RMS residual.

Units: metres, radians; poses 4x4 ``T_cam_from_obj``; OpenCV camera, pixel centres at integers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ycbvideo.geometry import axis_angle_to_matrix, depth_to_points, perturb_pose, pixel_rays
from ycbvideo.geometry.raycast import triangle_scene
from ycbvideo.validate import check_array


class MeshRaycaster:
    """An open3d ray-casting scene of one mesh in its model frame (metres).

    Args:
        vertices: (V, 3) float; faces: (F, 3) int.
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray) -> None:
        import open3d as o3d

        self._o3d = o3d
        self.scene = triangle_scene(vertices, faces)
        v32 = np.asarray(vertices, dtype=np.float32)  # the scene's own vertices: its surface lies in their box
        self.box = (v32.min(axis=0).astype(np.float64), v32.max(axis=0).astype(np.float64))

    @classmethod
    def from_trimesh(cls, mesh) -> "MeshRaycaster":
        return cls(np.asarray(mesh.vertices), np.asarray(mesh.faces))

    def cast(self, T_cam_from_obj: np.ndarray, K: np.ndarray, pixels: np.ndarray,
             rays: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Depth and surface normal of the model seen at each pixel.

        Args:
            T_cam_from_obj: 4x4 pose; K: 3x3; pixels: (P, 2) (u, v); rays: (P, 3) ``pixel_rays(K, pixels)``
                where the caller has them already (computed here otherwise).
        Returns:
            (depth (P,) metres along the optical axis, inf where the ray misses; normals (P, 3) unit,
            camera frame, facing the camera).
        """
        R, t = T_cam_from_obj[:3, :3], T_cam_from_obj[:3, 3]
        d_cam = pixel_rays(K, pixels) if rays is None else rays  # z = 1: t_hit is the depth
        rays = np.empty((len(d_cam), 6), dtype=np.float32)
        rays[:, :3] = -R.T @ t  # the camera centre in the model frame
        rays[:, 3:] = d_cam @ R
        hit = self.scene.cast_rays(self._o3d.core.Tensor.from_numpy(rays))
        depth = hit["t_hit"].numpy().astype(np.float64)
        normals = hit["primitive_normals"].numpy().astype(np.float64) @ R.T
        away = (normals * d_cam).sum(axis=1) > 0  # turned to face the camera (a zero dot product stays)
        return depth, normals * np.where(away, -1.0, 1.0)[:, None]

    def closest(self, T_cam_from_obj: np.ndarray, points_cam: np.ndarray) -> np.ndarray:
        """(P, 3) closest model surface points (camera frame) of camera-frame points at pose T."""
        R, t = T_cam_from_obj[:3, :3], T_cam_from_obj[:3, 3]
        q = ((points_cam - t) @ R).astype(np.float32)  # R^T (p - t): into the model frame
        found = self.scene.compute_closest_points(self._o3d.core.Tensor(q))["points"].numpy().astype(np.float64)
        return found @ R.T + t

    def closest_within(self, T_cam_from_obj: np.ndarray, points_cam: np.ndarray,
                       max_distance: float) -> tuple[np.ndarray, np.ndarray]:
        """The closest model surface points of the camera-frame points (P, 3) at pose T that may lie within
        ``max_distance`` (m) of the surface: ((P, 3) points, camera frame; (P,) their distances, m).

        A point farther than ``max_distance`` from the model's bounding box (model frame) is farther still
        from its surface: it is not queried, and gets NaN and an infinite distance. The queried points'
        answers are :meth:`closest`'s, bit for bit; the box test keeps a 10 um margin over float32 rounding.
        """
        R, t = T_cam_from_obj[:3, :3], T_cam_from_obj[:3, 3]
        lo, hi = self.box
        q = (points_cam - t) @ R
        outside = np.maximum(np.maximum(lo - q, q - hi), 0.0)
        maybe = np.einsum("ij,ij->i", outside, outside) < (max_distance + 1e-5) ** 2
        near = np.full(points_cam.shape, np.nan)
        dist = np.full(len(points_cam), np.inf)
        if maybe.any():
            near[maybe] = self.closest(T_cam_from_obj, points_cam[maybe])
            dist[maybe] = np.linalg.norm(near[maybe] - points_cam[maybe], axis=1)
        return near, dist


@dataclass(frozen=True)
class ICPConfig:
    """ICP parameters.

    Attributes:
        iterations: Gauss-Newton iterations per start.
        max_distance: residual rejection threshold at the first iteration (m).
        min_distance: the threshold at the last iteration (shrinking geometrically) (m).
        starts: perturbed starting poses besides the initial one.
        perturb_translation: largest perturbation of a start (m).
        perturb_angle: largest perturbation angle of a start (radians).
        inlier_threshold: distance (m) under which an observed point counts as aligned in the score.
        max_points: observed points used (an even subsample of the mask's points).
        min_points: fewer associated points than this stops a start (it keeps its pose).
        damping: damping floor (times the number of pairs) added to the normal equations' diagonal.
    """

    iterations: int = 20
    max_distance: float = 0.03
    min_distance: float = 0.005
    starts: int = 8
    perturb_translation: float = 0.02
    perturb_angle: float = np.radians(10.0)
    inlier_threshold: float = 0.005
    max_points: int = 3000
    min_points: int = 30
    damping: float = 1e-6


@dataclass(frozen=True)
class ICPResult:
    """A refined pose and its alignment.

    Attributes:
        T_cam_from_obj: 4x4 refined pose.
        score: fraction of observed points within ``inlier_threshold`` of the model surface.
        rmse: RMS point-to-plane residual of those points (m); inf where there are none.
        start: which start won (0 = the initial pose).
        n_points: observed points used.
    """

    T_cam_from_obj: np.ndarray
    score: float
    rmse: float
    start: int
    n_points: int


def _residuals(raycaster: MeshRaycaster, T: np.ndarray, K: np.ndarray, pixels: np.ndarray,
               observed: np.ndarray, rays: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(model points (P, 3), normals (P, 3), point-to-plane residuals (P,), NaN where no surface);
    ``rays`` (P, 3) are ``pixel_rays(K, pixels)``, so the model points are ``backproject``'s."""
    depth, normals = raycaster.cast(T, K, pixels, rays)
    ok = np.isfinite(depth)
    model = rays * np.where(ok, depth, 0.0)[:, None]
    r = np.where(ok, ((model - observed) * normals).sum(axis=1), np.nan)
    return model, normals, r


def alignment(raycaster: MeshRaycaster, T: np.ndarray, K: np.ndarray, pixels: np.ndarray, observed: np.ndarray,
              inlier_threshold: float, rays: np.ndarray | None = None) -> tuple[float, float]:
    """(score, rmse) of pose T: the fraction of observed points within ``inlier_threshold`` of the
    model surface seen at their pixel, and the RMS residual of those (``rays``: as for ``cast``)."""
    _, _, r = _residuals(raycaster, T, K, pixels, observed, pixel_rays(K, pixels) if rays is None else rays)
    good = np.abs(r) < inlier_threshold  # False where r is NaN
    rmse = float(np.sqrt(np.mean(r[good] ** 2))) if good.any() else float("inf")
    return float(good.mean()) if len(r) else 0.0, rmse


def _skew_rows(a: np.ndarray) -> np.ndarray:
    """(P, 3, 3) matrices [a]x with [a]x w = a x w."""
    z = np.zeros(len(a))
    return np.stack([np.stack([z, -a[:, 2], a[:, 1]], 1), np.stack([a[:, 2], z, -a[:, 0]], 1),
                     np.stack([-a[:, 1], a[:, 0], z], 1)], axis=1)


@dataclass
class _Pairs:
    """Associations at one pose: point-to-plane pairs (observed O, normal n, residual r), point-to-point
    pairs (model point, observed point) and the robust cost of the pose."""

    O: np.ndarray
    n: np.ndarray
    r: np.ndarray
    near: np.ndarray
    near_obs: np.ndarray
    cost: float


def _pairs(raycaster: MeshRaycaster, T: np.ndarray, K: np.ndarray, pixels: np.ndarray, observed: np.ndarray,
           threshold: float, rays: np.ndarray) -> _Pairs:
    """Associate the observed points with the model at pose T (see ``icp_point_to_plane``; ``rays``: the
    pixels' ``pixel_rays``).

    The cost is the truncated quadratic ``sum min(d^2, threshold^2)`` over every observed point, d its
    pair's residual (a rejected point costs threshold^2), so fewer pairs never lower it.
    """
    model, normals, r = _residuals(raycaster, T, K, pixels, observed, rays)
    # pairs must be near as points too: at grazing pixels a flying (mixed-depth) pixel far behind the
    # surface along the ray can still lie near its tangent plane (model and observed are finite)
    gap = np.linalg.norm(model - observed, axis=1)
    plane = (np.abs(r) < threshold) & (gap < 2.0 * threshold)  # False where r is NaN
    miss = np.isnan(r)
    near, dist = raycaster.closest_within(T, observed[miss], threshold)
    close = dist < threshold
    cost = float(np.sum(r[plane] ** 2) + np.sum(dist[close] ** 2)
                 + threshold**2 * (len(observed) - plane.sum() - close.sum()))
    return _Pairs(observed[plane], normals[plane], r[plane], near[close], observed[miss][close], cost)


def _motion(step: np.ndarray, c: np.ndarray) -> np.ndarray:
    """4x4 rigid motion X -> c + R(w) (X - c) + v of ``step`` = (w, v)."""
    dR = axis_angle_to_matrix(step[:3])
    D = np.eye(4)
    D[:3, :3] = dR
    D[:3, 3] = c - dR @ c + step[3:]
    return D


def _normal_equations(p: _Pairs, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(H, g) of the Gauss-Newton system for a motion about c."""
    # point-to-plane: the tangent plane (X, n) moves with the object, so the distance of O to it is
    # n . (X - D^-1 O) ~ r + ((O - c) x n) . w + n . v (the plane's rotation counts: at grazing pixels
    # X and O lie far apart along the ray)
    J = np.concatenate([np.cross(p.O - c, p.n), p.n], axis=1)
    H, g = J.T @ J, J.T @ p.r
    if len(p.near):
        # point-to-point: e' ~ e - [X - c]x w + v, with e = X - O
        Jp = np.concatenate([-_skew_rows(p.near - c), np.broadcast_to(np.eye(3), (len(p.near), 3, 3))], axis=2)
        Jp = Jp.reshape(-1, 6)
        H, g = H + Jp.T @ Jp, g + Jp.T @ (p.near - p.near_obs).reshape(-1)
    return H, g


def icp_point_to_plane(raycaster: MeshRaycaster, T_init: np.ndarray, K: np.ndarray, pixels: np.ndarray,
                       observed: np.ndarray, config: ICPConfig, rays: np.ndarray | None = None) -> np.ndarray:
    """One ICP run from ``T_init``; returns the 4x4 pose (``rays``: the pixels' ``pixel_rays``, computed
    here where not given).

    Each iteration pairs every observed point with the model surface point seen at its pixel
    (projective association) and takes its point-to-plane residual. Observed points the model misses
    at the current pose are paired with their closest model surface point instead (point-to-point), so
    that the model cannot slide off the mask to shed hard points (an addition to the paper's scheme).
    Pairs further apart than the current threshold are rejected; the rest give a damped Gauss-Newton
    (Levenberg-Marquardt) step on a rigid motion ``X -> c + R(w) (X - c) + v`` of the object about the
    paired observed points' centroid c, accepted only where it lowers the truncated quadratic cost
    (re-associated at the new pose), else retried with more damping.
    """
    T = np.array(T_init, dtype=np.float64)
    n_it = max(config.iterations, 1)
    shrink = (config.min_distance / config.max_distance) ** (1.0 / max(n_it - 1, 1))
    lam = 1e-4
    rays = pixel_rays(K, pixels) if rays is None else rays
    for it in range(n_it):
        threshold = config.max_distance * shrink**it
        p = _pairs(raycaster, T, K, pixels, observed, threshold, rays)
        if len(p.r) + len(p.near) < config.min_points:
            break
        c = np.concatenate([p.O, p.near_obs]).mean(axis=0)
        H, g = _normal_equations(p, c)
        diag = np.diag(np.diag(H)) + config.damping * (len(p.r) + len(p.near)) * np.eye(6)
        for _ in range(6):
            step = -np.linalg.solve(H + lam * diag, g)
            T_new = _motion(step, c) @ T
            if _pairs(raycaster, T_new, K, pixels, observed, threshold, rays).cost < p.cost:
                T, lam = T_new, max(lam / 3.0, 1e-7)
                break
            lam *= 10.0
        else:
            continue  # no step helps at this threshold: try the next (smaller) one
        if np.linalg.norm(step[:3]) < 1e-6 and np.linalg.norm(step[3:]) < 1e-7:
            break
    return T


def refine_pose(depth: np.ndarray, mask: np.ndarray, K: np.ndarray, raycaster: MeshRaycaster,
                T_init: np.ndarray, config: ICPConfig | None = None, rng: np.random.Generator | None = None,
                origin: tuple[int, int] = (0, 0)) -> ICPResult:
    """Refine ``T_init`` against the observed depth inside ``mask``, from several starts, keeping the best.

    Args:
        depth: (H, W) metres (0 = no measurement); mask: (H, W) bool, the object's pixels (e.g. its
            predicted semantic label); K: 3x3; raycaster: the object's mesh; T_init: 4x4.
        config: ICPConfig; rng: for the perturbed starts (default_rng(0) where None).
        origin: (u0, v0), the image pixel at ``depth[0, 0]`` where depth and mask are a crop (the same result
            as the whole image with the mask outside the crop false).
    Returns:
        ICPResult (the initial pose, scored, where the mask holds too few depth points).
    """
    cfg = config or ICPConfig()
    rng = rng or np.random.default_rng(0)
    depth = check_array("depth", depth, (None, None), "f")
    mask = check_array("mask", mask, depth.shape, "b")
    T_init = check_array("T_init", T_init, (4, 4), "fiu", finite=True).astype(np.float64)
    observed, vu = depth_to_points(K, depth, mask, origin)
    if len(observed) > cfg.max_points:
        pick = np.linspace(0, len(observed) - 1, cfg.max_points).round().astype(np.int64)
        observed, vu = observed[pick], vu[pick]
    pixels = vu[:, ::-1].astype(np.float64)
    if len(observed) < cfg.min_points:
        score, rmse = alignment(raycaster, T_init, K, pixels, observed, cfg.inlier_threshold) if len(observed) else (0.0, float("inf"))
        return ICPResult(T_init, score, rmse, 0, len(observed))
    starts = [T_init] + [perturb_pose(T_init, rng, cfg.perturb_translation, cfg.perturb_angle) for _ in range(cfg.starts)]
    best = None
    rays = pixel_rays(K, pixels)
    for k, T0 in enumerate(starts):
        T = icp_point_to_plane(raycaster, T0, K, pixels, observed, cfg, rays)
        score, rmse = alignment(raycaster, T, K, pixels, observed, cfg.inlier_threshold, rays)
        if best is None or (score, -rmse) > (best.score, -best.rmse):
            best = ICPResult(T, score, rmse, k, len(observed))
    return best
