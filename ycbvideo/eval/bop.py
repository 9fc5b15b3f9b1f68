"""BOP'19 pose errors (VSD, MSSD, MSPD), their matching and the average recalls, as BOP defines them.

The definitions are those of the BOP benchmark (Hodan et al., ECCV 2018 and the BOP Challenge 2019
evaluation; bop_toolkit's ``pose_error``, ``misc.get_symmetry_transformations``, ``pose_matching`` and
``score``), written here from their published definitions:

- Symmetry transformations: the identity and the object's discrete symmetries; with a continuous symmetry
  (axis a through offset o) each of those is composed with the rotations by ``i * 2 pi / n``,
  ``n = ceil(pi / max_sym_disc_step)`` (315 for BOP's 0.01), i = 0..n-1, about a through o
  (``x -> R x - R o + o``). A symmetry S maps the model onto itself: pose T and T S look the same.
- MSSD (m): ``min_S max_i |T_est x_i - T_gt S x_i|`` over the model points x_i.
- MSPD (px): ``min_S max_i |pi(T_est x_i) - pi(T_gt S x_i)|`` with pi the projection by K.
- VSD, per misalignment tolerance tau: depths of the model rendered alone at the estimated and the true
  pose and the test depth become distances from the camera centre; visibility (BOP'19) is
  ``d_model > 0 and (d_model - d_test <= delta or d_test == 0)``; the estimate's visible mask adds
  the true pose's visible pixels where the estimate is rendered. With U the union and I the intersection
  of the two masks, ``VSD = (#{p in I: |d_gt - d_est| / diameter >= tau} + |U| - |I|) / |U|``, 1 where
  U is empty. delta 15 mm, taus 0.05..0.5 (of the diameter).
- Correctness and matching: per frame and object, the ``n_top`` best-scoring estimates (n_top = the
  target's instance count) are taken in decreasing score; each is matched to the not-yet-matched
  ground-truth instance with the lowest error strictly below the threshold (none if no error is). This
  is done for each threshold separately. MSSD thresholds 0.05..0.5 of the diameter; MSPD 5..50 px, the
  error scaled by 640 / image width; VSD thresholds 0.05..0.5, for each of the 10 taus.
- Recall at a threshold: matched instances / targets; AR_<error> is its mean over the thresholds (and the
  taus), AR the mean of AR_VSD, AR_MSSD and AR_MSPD. Where every instance counts as one target this is
  the mean of the (n, thresholds) correctness matrix (ycbvideo.eval.metrics.average_recall).

Poses are 4x4 ``T_cam_from_obj`` in metres; depths H x W float32 metres with 0 for no measurement.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from ycbvideo.errors import BadInputError
from ycbvideo.geometry import axis_angle_to_matrix, pixel_rays, project
from ycbvideo.models.objects import Symmetry
from ycbvideo.validate import check_array

#: BOP'19: the largest share of the diameter a point travels between consecutive discretised rotations.
MAX_SYM_DISC_STEP = 0.01
#: VSD's visibility tolerance (m): BOP'19 uses 15 mm for every dataset but ITODD.
VSD_DELTA = 0.015
#: VSD misalignment tolerances (share of the diameter) and the correctness thresholds of VSD and MSSD.
VSD_TAUS = np.arange(0.05, 0.51, 0.05)
VSD_THRESHOLDS = np.arange(0.05, 0.51, 0.05)
MSSD_THRESHOLDS = np.arange(0.05, 0.51, 0.05)  # x the object's diameter
MSPD_THRESHOLDS = np.arange(5.0, 51.0, 5.0)  # px at an image width of 640
MSPD_REFERENCE_WIDTH = 640.0


def symmetry_transformations(symmetry: Symmetry, max_sym_disc_step: float = MAX_SYM_DISC_STEP) -> np.ndarray:
    """(k, 4, 4) the object's symmetry transformations (model frame, metres) as BOP discretises them: the
    identity and the discrete ones, each composed with the discretised continuous rotations when there are
    any (see the module docstring); k = (1 + #discrete) x (n per continuous axis, or 1)."""
    if not max_sym_disc_step > 0:
        raise BadInputError("max_sym_disc_step", f"must be > 0, got {max_sym_disc_step}")
    disc = np.concatenate([np.eye(4)[None], symmetry.discrete_matrices()], axis=0)
    if not symmetry.continuous:
        return disc
    n = int(np.ceil(np.pi / max_sym_disc_step))
    cont = []
    for c in symmetry.continuous:  # as BOP: the rotations about every axis, one list
        axis = np.asarray(c.axis, dtype=np.float64)
        offset = np.asarray(c.offset, dtype=np.float64)
        rot = np.tile(np.eye(4), (n, 1, 1))
        rot[:, :3, :3] = axis_angle_to_matrix(np.outer(np.arange(n) * (2.0 * np.pi / n), axis / np.linalg.norm(axis)))
        rot[:, :3, 3] = offset - rot[:, :3, :3] @ offset
        cont.append(rot)
    return np.einsum("dij,cjk->dcik", np.concatenate(cont), disc).reshape(-1, 4, 4)  # continuous after discrete


def _posed(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(..., M, 3) points under pose(s) T (..., 4, 4)."""
    return points @ np.swapaxes(T[..., :3, :3], -1, -2) + T[..., None, :3, 3]


def _checked(T_est: np.ndarray, T_gt: np.ndarray, points: np.ndarray, syms: np.ndarray) -> tuple[np.ndarray, ...]:
    E = check_array("T_est", np.asarray(T_est, dtype=np.float64), (4, 4), finite=True)
    G = check_array("T_gt", np.asarray(T_gt, dtype=np.float64), (4, 4), finite=True)
    P = check_array("points", np.asarray(points, dtype=np.float64), (None, 3), finite=True)
    S = check_array("symmetries", np.asarray(syms, dtype=np.float64), (None, 4, 4), finite=True)
    if len(P) == 0 or len(S) == 0:
        raise BadInputError("points" if len(P) == 0 else "symmetries", "empty")
    return E, G, P, S


def mssd(T_est: np.ndarray, T_gt: np.ndarray, points: np.ndarray, syms: np.ndarray) -> float:
    """Maximum symmetry-aware surface distance (m): ``min_S max_i |T_est x_i - T_gt S x_i|``.

    Args:
        T_est, T_gt: 4x4 poses ``T_cam_from_obj`` (metres).
        points: M x 3 model points (metres, model frame).
        syms: k x 4 x 4 symmetry transformations (``symmetry_transformations``; the identity included).
    """
    E, G, P, S = _checked(T_est, T_gt, points, syms)
    d = np.linalg.norm(_posed(E, P)[None] - _posed(G @ S, P), axis=-1)
    return float(d.max(axis=1).min())


def mspd(T_est: np.ndarray, T_gt: np.ndarray, K: np.ndarray, points: np.ndarray, syms: np.ndarray) -> float:
    """Maximum symmetry-aware projection distance (px): ``min_S max_i |pi(T_est x_i) - pi(T_gt S x_i)|``
    with pi the projection by the 3x3 intrinsics K (arguments otherwise as ``mssd``)."""
    E, G, P, S = _checked(T_est, T_gt, points, syms)
    K = check_array("K", np.asarray(K, dtype=np.float64), (3, 3), finite=True)
    d = np.linalg.norm(project(K, _posed(E, P))[None] - project(K, _posed(G @ S, P)), axis=-1)
    return float(d.max(axis=1).min())


def vsd(depth_test: np.ndarray, depth_est: np.ndarray, depth_gt: np.ndarray, K: np.ndarray, diameter: float,
        taus: Sequence[float] = tuple(VSD_TAUS), delta: float = VSD_DELTA) -> np.ndarray:
    """Visible surface discrepancy (BOP'19, step cost, distances normalised by the diameter) for each tau.

    Args:
        depth_test: H x W measured depth (m, 0 = no measurement).
        depth_est, depth_gt: H x W depth of the model rendered alone at the estimated / true pose (m, 0 off it).
        K: 3x3 intrinsics of the three images.
        diameter: the object's diameter (m).
        taus: misalignment tolerances, shares of the diameter.
        delta: visibility tolerance (m).
    Returns:
        (len(taus),) errors in [0, 1].
    """
    from ycbvideo.formats.bop.info import depth_to_distance, visible_mask

    shape = np.shape(depth_test)
    for name, d in (("depth_est", depth_est), ("depth_gt", depth_gt)):
        if np.shape(d) != shape:
            raise BadInputError(name, f"shape {np.shape(d)} differs from the test depth's {shape}")
    if not diameter > 0:
        raise BadInputError("diameter", f"must be > 0, got {diameter}")
    dist_test, dist_est, dist_gt = (depth_to_distance(np.asarray(d, dtype=np.float64), K) for d in (depth_test, depth_est, depth_gt))
    visib_gt = visible_mask(dist_test, dist_gt, delta)
    visib_est = visible_mask(dist_test, dist_est, delta) | (visib_gt & (dist_est > 0))
    inter = visib_gt & visib_est
    union = int(np.count_nonzero(visib_gt | visib_est))
    if union == 0:
        return np.ones(len(taus))
    dists = np.abs(dist_gt[inter] - dist_est[inter]) / diameter
    outside = union - int(np.count_nonzero(inter))
    return np.array([(np.count_nonzero(dists >= tau) + outside) / union for tau in taus])


def greedy_correct(scores: np.ndarray, errors: np.ndarray, thresholds: np.ndarray) -> np.ndarray:
    """BOP's matching of one frame's estimates of one object to its ground-truth instances, per threshold.

    Estimates go in decreasing score (ties in the given order); each takes the not-yet-matched instance
    with the lowest error strictly below the threshold (the first of equal ones), or none.

    Args:
        scores: (n_est,) confidences of the estimates (already cut to the n_top best).
        errors: (n_est, n_gt) error of each estimate against each instance (inf: not comparable).
        thresholds: (T,) thresholds of correctness, in the errors' unit.
    Returns:
        (n_gt, T) bool: instance j is matched at threshold t.
    """
    err = check_array("errors", np.asarray(errors, dtype=np.float64), (None, None))
    s = check_array("scores", np.asarray(scores, dtype=np.float64).reshape(-1), (err.shape[0],))
    th = np.asarray(thresholds, dtype=np.float64).reshape(-1)
    order = np.argsort(-s, kind="stable")
    matched = np.zeros((err.shape[1], th.size), dtype=bool)
    for t, limit in enumerate(th):
        for e in order:
            cand = np.where(~matched[:, t] & (err[e] < limit), err[e], np.inf)
            if np.isfinite(cand).any():
                matched[int(np.argmin(cand)), t] = True
    return matched


def top_estimates(scores: Sequence[float], n_top: int) -> np.ndarray:
    """Indices of the ``n_top`` best-scoring estimates (stable for ties: the earlier one first)."""
    return np.argsort(-np.asarray(scores, dtype=np.float64), kind="stable")[:max(int(n_top), 0)]


class DepthCaster:
    """Depth images of one model alone at a pose, by ray casting (exact, no OpenGL): one scene per
    model in its own frame, rays moved into that frame for each pose (ycbvideo.geometry.raycast)."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, points: np.ndarray) -> None:
        """``vertices`` V x 3 (m, model frame), ``faces`` F x 3 of the mesh; ``points`` M x 3 (m, model frame)
        bound the pixels cast (the mesh's vertices serve)."""
        from ycbvideo.geometry.raycast import triangle_scene

        self._scene: Any = triangle_scene(vertices, faces)
        self._bound = np.asarray(points, dtype=np.float64)

    def depth(self, T_cam_from_obj: np.ndarray, K: np.ndarray, width: int, height: int) -> np.ndarray:
        """H x W float32 depth (m) of the model at the pose, 0 where a pixel's ray misses it."""
        import open3d as o3d

        out = np.zeros((height, width), dtype=np.float32)
        T = np.asarray(T_cam_from_obj, dtype=np.float64)
        pts = _posed(T, self._bound)
        if np.all(pts[:, 2] <= 0):
            return out
        if np.all(pts[:, 2] > 0):  # cast only the pixels of the projected box
            uv = project(K, pts)
            u0, v0 = np.maximum(np.floor(uv.min(axis=0)).astype(int) - 1, 0)
            u1, v1 = np.minimum(np.ceil(uv.max(axis=0)).astype(int) + 1, [width - 1, height - 1])
        else:
            u0, v0, u1, v1 = 0, 0, width - 1, height - 1
        if u1 < u0 or v1 < v0:
            return out
        v, u = np.mgrid[v0:v1 + 1, u0:u1 + 1]
        rays_cam = pixel_rays(K, np.stack([u, v], axis=-1).astype(np.float64))  # z = 1: t along it is the depth
        R, t = T[:3, :3], T[:3, 3]
        origin = -R.T @ t
        dirs = rays_cam @ R  # R^T d for each ray
        rays = np.concatenate([np.broadcast_to(origin, dirs.shape), dirs], axis=-1).reshape(-1, 6)
        hit = self._scene.cast_rays(o3d.core.Tensor(rays.astype(np.float32)))["t_hit"].numpy().reshape(u.shape)
        out[v0:v1 + 1, u0:u1 + 1] = np.where(np.isfinite(hit), hit, 0.0)
        return out


# ----------------------------------------------------------------------------- a whole evaluation


@dataclass(frozen=True)
class BopObject:
    """What the BOP errors need of one object: ``points`` M x 3 (m, model frame), ``diameter`` (m),
    ``syms`` k x 4 x 4 (``symmetry_transformations``), ``caster`` its DepthCaster (None: no mesh, no VSD)."""

    points: np.ndarray
    diameter: float
    syms: np.ndarray
    caster: DepthCaster | None = None


@dataclass(frozen=True)
class BopView:
    """What the BOP errors need of one frame: ``K`` 3x3, ``width``, ``height`` (px), ``depth`` H x W metres
    (0 = no measurement) or None where the frame has none."""

    K: np.ndarray
    width: int
    height: int
    depth: np.ndarray | None


def _pair_errors(est: np.ndarray, gt: np.ndarray, obj: BopObject, view: BopView, with_vsd: bool) -> tuple[float, float, np.ndarray]:
    """(MSSD m, MSPD px x 640 / width, VSD per tau) of one estimate against one instance; as bop_toolkit,
    MSSD is inf where the centres are a diameter apart and VSD 1 where the bounding spheres' projections
    do not overlap (both beyond every threshold)."""
    scale = MSPD_REFERENCE_WIDTH / view.width
    e_mssd = mssd(est, gt, obj.points, obj.syms) if np.linalg.norm(est[:3, 3] - gt[:3, 3]) < obj.diameter else np.inf
    e_mspd = mspd(est, gt, view.K, obj.points, obj.syms) * scale
    e_vsd = np.ones(len(VSD_TAUS))
    if with_vsd and obj.caster is not None and view.depth is not None and _sphere_projections_overlap(0.5 * obj.diameter, est, gt):
        render = (obj.caster.depth(T, view.K, view.width, view.height) for T in (est, gt))
        e_vsd = vsd(view.depth, next(render), next(render), view.K, obj.diameter)
    return e_mssd, e_mspd, e_vsd


def _sphere_projections_overlap(radius: float, T_a: np.ndarray, T_b: np.ndarray) -> bool:
    """bop_toolkit's approximate test whether the projections of two spheres of ``radius`` at the poses'
    centres overlap (the distance of the centres' normalised projections against r (1/z_a + 1/z_b))."""
    pa, pb = T_a[:3, 3], T_b[:3, 3]
    if pa[2] == 0 or pb[2] == 0:
        return False
    return bool(np.linalg.norm(pa[:2] / pa[2] - pb[:2] / pb[2]) < radius * (1.0 / pa[2] + 1.0 / pb[2]))


def frame_object_errors(scores: Sequence[float], est_poses: Sequence[np.ndarray], gt_poses: np.ndarray, obj: BopObject,
                        view: BopView, with_vsd: bool) -> dict[str, np.ndarray]:
    """The BOP errors and correctness of one object's estimates in one frame.

    Args:
        scores, est_poses: the estimates already cut to the n_top best (``top_estimates``).
        gt_poses: (n_gt, 4, 4) the object's ground-truth instances (the targets) in the frame.
        with_vsd: compute VSD (needs ``obj.caster`` and ``view.depth``).
    Returns:
        "mssd", "mspd": (n_est, n_gt) errors (m, px at width 640); "vsd": (n_est, n_gt, taus);
        "mssd_correct", "mspd_correct": (n_gt, 10) and "vsd_correct": (n_gt, 100) (tau-major) booleans.
    """
    n_gt = len(gt_poses)
    err = [[_pair_errors(np.asarray(e), g, obj, view, with_vsd) for g in gt_poses] for e in est_poses]
    e_mssd = np.array([[p[0] for p in row] for row in err]).reshape(len(est_poses), n_gt)
    e_mspd = np.array([[p[1] for p in row] for row in err]).reshape(len(est_poses), n_gt)
    e_vsd = np.array([[p[2] for p in row] for row in err]).reshape(len(est_poses), n_gt, len(VSD_TAUS))
    s = np.asarray(scores, dtype=np.float64)
    return {"mssd": e_mssd, "mspd": e_mspd, "vsd": e_vsd,
            "mssd_correct": greedy_correct(s, e_mssd, MSSD_THRESHOLDS * obj.diameter),
            "mspd_correct": greedy_correct(s, e_mspd, MSPD_THRESHOLDS),
            "vsd_correct": np.concatenate([greedy_correct(s, e_vsd[:, :, k], VSD_THRESHOLDS) for k in range(len(VSD_TAUS))], axis=1)}
