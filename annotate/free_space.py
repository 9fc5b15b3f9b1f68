"""Space an object cannot occupy: in front of the observed depth, and beneath the support plane.

Free space. The depth image says more than where surfaces are: along each pixel's ray, the space in front of the
observed surface is empty. An object pose that puts a camera-facing part of the model in front of the
observed depth (by more than a margin) contradicts the measurement even where no observed point is near
the model (an object floating above the table, or slid out along an axis onto the visible table).

The model is represented by samples of its surface (from its SDF grid), each with its outward normal. A
sample ``p`` at camera depth ``z`` projecting to a pixel with observed depth ``z_obs`` violates free
space when ``z_obs > z + margin``; its residual is ``r = z + margin - z_obs`` (< 0), the depth by which it
must move back along the view direction. Pixels without depth or outside the image say nothing. Samples on
surfaces turned away from the camera are skipped (they are hidden by the model's own front side).

Support. Nothing sinks into the table: a sample below the support plane by more than a margin has the
residual ``r = s + margin`` (< 0), ``s`` its signed height above the plane. This holds objects whose
height the depth does not fix (a mug seen only through a gap between others, its rim and foot hidden).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ycbvideo.geometry import project
from ycbvideo.models.sdf import SdfGrid, sdf_lookup
from ycbvideo.validate import check_array


@dataclass(frozen=True)
class SurfaceSamples:
    """Points on a model's surface (N x 3, object frame, m) and their unit outward normals (N x 3)."""

    points: np.ndarray
    normals: np.ndarray


def surface_samples(grid: SdfGrid, spacing: float = 0.003) -> SurfaceSamples:
    """Surface samples of an SDF grid about ``spacing`` (m) apart: voxel centres near the zero level set,
    moved onto it along the gradient, one per ``spacing`` cube."""
    v = grid.values
    idx = np.argwhere(np.abs(v) < 0.75 * grid.voxel_size)
    p = grid.origin + idx * grid.voxel_size
    d, g = sdf_lookup(grid, p)
    p = p - d[:, None] * g / np.maximum(np.linalg.norm(g, axis=1, keepdims=True), 1e-12)
    _, first = np.unique(np.floor(p / spacing).astype(np.int64), axis=0, return_index=True)
    p = p[np.sort(first)]
    _, g = sdf_lookup(grid, p)
    return SurfaceSamples(p, g / np.maximum(np.linalg.norm(g, axis=1, keepdims=True), 1e-12))


@dataclass(frozen=True)
class DepthView:
    """An observed depth image (H x W float metres, 0 = none) and its 3x3 intrinsics K."""

    depth: np.ndarray
    K: np.ndarray

    def __post_init__(self) -> None:
        check_array("depth", self.depth, (None, None), "fiu")
        check_array("K", self.K, (3, 3), "fiu", finite=True)


def violations(samples: SurfaceSamples, T_cam_from_obj: np.ndarray, view: DepthView, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """(indices (M,) of the violating samples, residuals (M,) metres, all < 0) at pose ``T_cam_from_obj``."""
    R, t = T_cam_from_obj[:3, :3], T_cam_from_obj[:3, 3]
    pc = samples.points @ R.T + t
    facing = np.einsum("ij,ij->i", samples.normals @ R.T, pc) < 0
    z = pc[:, 2]
    ok = facing & (z > 1e-3)
    K = view.K
    h, w = view.depth.shape
    u, v = np.rint(project(K, pc)).T
    ok &= (u >= 0) & (u < w) & (v >= 0) & (v < h)
    idx = np.flatnonzero(ok)
    z_obs = view.depth[v[idx].astype(np.int64), u[idx].astype(np.int64)].astype(np.float64)
    bad = (z_obs > 0) & (z_obs > z[idx] + margin)
    return idx[bad], z[idx[bad]] + margin - z_obs[bad]


def _push_rows(points_obj: np.ndarray, direction_obj: np.ndarray) -> np.ndarray:
    """Jacobian rows (N x 6) of ``direction . (T^-1 p)`` for object points p under a left increment
    (v, w) of T = T_obj_from_X, ``direction`` (3,) the unit axis in the object frame: with
    ``T <- exp(xi) T`` a point lands at ``T^-1 exp(-xi) p`` so the derivative is ``[-e, -(p x e)]``."""
    return np.concatenate([-np.broadcast_to(direction_obj, points_obj.shape), -np.cross(points_obj, direction_obj)], axis=1)


def support_terms(samples: SurfaceSamples, T_obj_from_x: np.ndarray, plane_x: np.ndarray, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """Jacobian rows (M x 6) and residuals (M,) of the samples more than ``margin`` (m) beneath the plane
    ``plane_x`` = (n, d) (frame x, n pointing up, towards the camera), for a left increment of
    ``T_obj_from_x`` (see :func:`free_space_terms`)."""
    R, t = T_obj_from_x[:3, :3], T_obj_from_x[:3, 3]
    n_obj = R @ plane_x[:3]
    height = (samples.points - t) @ n_obj + plane_x[3]  # n . (R^T (p - t)) + d
    below = height < -margin
    return _push_rows(samples.points[below], n_obj), height[below] + margin


def resting_above(samples: SurfaceSamples, T_obj_from_x: np.ndarray, plane_x: np.ndarray) -> bool:
    """Whether most of the object (the median sample) is above the plane at this pose: only then can the
    plane be its support (a rough pose may dip into it; an object beyond a wrongly found plane does not)."""
    R, t = T_obj_from_x[:3, :3], T_obj_from_x[:3, 3]
    return bool(np.median((samples.points - t) @ (R @ plane_x[:3]) + plane_x[3]) > 0)


def free_space_terms(samples: SurfaceSamples, T_obj_from_cam: np.ndarray, view: DepthView, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """Jacobian rows (M x 6) and residuals (M,) of the violating samples for a left increment (v, w) of
    ``T_obj_from_cam`` (object frame; the convention of :mod:`annotate.gauss_newton`).

    With ``T_obj_from_cam <- exp(xi) T_obj_from_cam`` a model point p (object frame) lands at camera
    depth ``z = e . (exp(-xi) p - t)`` (``e``: the camera's z axis in the object frame), so
    ``dz/dv = -e`` and ``dz/dw = -(p x e)``; the observed depth is held fixed.
    """
    idx, r = violations(samples, np.linalg.inv(T_obj_from_cam), view, margin)
    return _push_rows(samples.points[idx], T_obj_from_cam[:3, 2]), r  # column 2: the camera z axis


@dataclass(frozen=True)
class Silhouette:
    """Where the depth shows something standing on the support plane, as a distance: ``distance`` (H x W
    float32) pixels from each pixel to the nearest foreground pixel (measured, more than a margin above the
    plane; 0 on it), ``gradient`` (2 x H x W: d/du, d/dv) and the intrinsics ``K``."""

    distance: np.ndarray
    gradient: np.ndarray
    K: np.ndarray


def silhouette_of(view: DepthView, plane_cam: np.ndarray, margin: float) -> Silhouette:
    """The :class:`Silhouette` of a depth image with its support plane (n, d), camera frame, n up: the
    foreground is the measured pixels more than ``margin`` (m) above the plane, opened by a 3 x 3 square
    (single noisy table pixels are no foreground)."""
    import cv2

    from ycbvideo.geometry import pixel_rays

    depth = np.asarray(view.depth, dtype=np.float64)
    h, w = depth.shape
    v, u = np.mgrid[0:h, 0:w]
    valid = np.isfinite(depth) & (depth > 0)
    height = (pixel_rays(view.K, np.stack([u, v], axis=-1)) * np.where(valid, depth, 0.0)[..., None]) @ plane_cam[:3] + plane_cam[3]
    fg = cv2.morphologyEx((valid & (height > margin)).astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    distance = cv2.distanceTransform(1 - fg, cv2.DIST_L2, 5)
    gv, gu = np.gradient(distance)
    return Silhouette(distance, np.stack([gu, gv]).astype(np.float32), np.asarray(view.K, dtype=np.float64))


def silhouette_terms(samples: SurfaceSamples, T_obj_from_cam: np.ndarray, silhouette: Silhouette,
                     max_cos: float = 0.3) -> tuple[np.ndarray, np.ndarray]:
    """Jacobian rows (M x 6) and residuals (M,) of the model's outline samples (normals within ``max_cos`` of
    perpendicular to their view ray) that project off the observed foreground: the residual is their distance
    to it in metres at their depth (``distance`` x z / fx), for a left increment of ``T_obj_from_cam`` (the
    convention of :func:`free_space_terms`: a model point p lands at q = R^T (exp(-xi) p - t), so
    dq/dv = -R^T and dq/dw = R^T [p]x)."""
    R, t = T_obj_from_cam[:3, :3], T_obj_from_cam[:3, 3]
    q = (samples.points - t) @ R  # R^T (p - t), camera frame
    n = samples.normals @ R
    z = q[:, 2]
    outline = (z > 1e-3) & (np.abs(np.einsum("ij,ij->i", n, q)) < max_cos * np.linalg.norm(q, axis=1))
    K = silhouette.K
    h, w = silhouette.distance.shape
    uv = project(K, q[outline])
    iu, iv = np.rint(uv).astype(np.int64).T
    inside = (iu >= 0) & (iu < w) & (iv >= 0) & (iv < h)
    idx = np.flatnonzero(outline)[inside]
    iu, iv = iu[inside], iv[inside]
    r_px = silhouette.distance[iv, iu].astype(np.float64)
    off = r_px > 0
    idx, iu, iv, r_px = idx[off], iu[off], iv[off], r_px[off]
    if not len(idx):
        return np.zeros((0, 6)), np.zeros(0)
    qc, zc, p = q[idx], z[idx], samples.points[idx]
    g = silhouette.gradient[:, iv, iu].T.astype(np.float64)  # M x 2, d distance / d(u, v)
    du = np.stack([K[0, 0] / zc, K[0, 1] / zc, -(K[0, 0] * qc[:, 0] + K[0, 1] * qc[:, 1]) / zc ** 2], axis=1)
    dv = np.stack([np.zeros_like(zc), K[1, 1] / zc, -K[1, 1] * qc[:, 1] / zc ** 2], axis=1)
    # r = distance(u, v) z / fx: d r / d q = (z / fx) (g_u du/dq + g_v dv/dq) + (distance / fx) e_z
    dr_dq = (zc / K[0, 0])[:, None] * (g[:, :1] * du + g[:, 1:] * dv)
    dr_dq[:, 2] += r_px / K[0, 0]
    skew = np.zeros((len(p), 3, 3))
    skew[:, 0, 1], skew[:, 0, 2], skew[:, 1, 2] = -p[:, 2], p[:, 1], -p[:, 0]
    skew[:, 1, 0], skew[:, 2, 0], skew[:, 2, 1] = p[:, 2], -p[:, 1], p[:, 0]
    dq_dw = np.einsum("ji,mjk->mik", R, skew)  # R^T [p]x
    J = np.concatenate([-dr_dq @ R.T, np.einsum("mi,mik->mk", dr_dq, dq_dw)], axis=1)
    return J, r_px * zc / K[0, 0]
