"""The support plane (table) under the objects: a RANSAC plane fit to a point cloud.

A plane is (n, d) with unit normal n (3,) and offset d: points p on it satisfy ``n . p + d = 0``; the
signed distance ``n . p + d`` is positive on the side of the frame's origin (the camera, for camera-frame
points), i.e. above the table as seen from the camera.
"""

from __future__ import annotations

import numpy as np

from ycbvideo.errors import BadInputError
from ycbvideo.validate import check_array


def plane_distance(plane: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Signed distances (N,) of N x 3 points to ``plane`` = (nx, ny, nz, d)."""
    return points @ plane[:3] + plane[3]


def fit_plane_lsq(points: np.ndarray) -> np.ndarray:
    """Least-squares plane (4,) through N >= 3 points, oriented so that the origin is on its + side."""
    c = points.mean(axis=0)
    _, _, Vt = np.linalg.svd(points - c, full_matrices=False)
    n = Vt[2]
    d = -float(n @ c)
    return np.append(n, d) if d >= 0 else -np.append(n, d)


def fit_support_plane(
    points: np.ndarray, rng: np.random.Generator, threshold: float = 0.005, iterations: int = 200,
    sample: int = 20000,
) -> tuple[np.ndarray, np.ndarray]:
    """The plane with the most points within ``threshold`` (m) of it, refined by least squares.

    Args:
        points: N x 3 points (e.g. camera frame), metres.
        rng: random generator (hypotheses and the subsample are drawn from it).
        threshold: inlier distance, metres.
        iterations: RANSAC hypotheses.
        sample: at most this many points are used for scoring.
    Returns:
        (plane (4,) as (n, d) oriented towards the origin, inlier mask (N,) over all points).
    """
    pts = check_array("points", points, (None, 3), "fiu").astype(np.float64)
    if len(pts) < 3:
        raise BadInputError("points", f"need at least 3 points for a plane, got {len(pts)}")
    sub = pts if len(pts) <= sample else pts[rng.choice(len(pts), sample, replace=False)]
    triples = rng.integers(0, len(sub), size=(iterations, 3))
    a, b, c = sub[triples[:, 0]], sub[triples[:, 1]], sub[triples[:, 2]]
    n = np.cross(b - a, c - a)
    norm = np.linalg.norm(n, axis=1)
    ok = norm > 1e-9
    if not np.any(ok):
        raise BadInputError("points", "all points are collinear: no plane")
    n = n[ok] / norm[ok, None]
    d = -np.einsum("ij,ij->i", n, a[ok])
    counts = (np.abs(sub @ n.T + d) < threshold).sum(axis=0)
    best = int(np.argmax(counts))
    plane = np.append(n[best], d[best])
    for _ in range(2):  # least-squares polish on the inliers
        inl = np.abs(plane_distance(plane, sub)) < threshold
        if inl.sum() < 3:
            break
        plane = fit_plane_lsq(sub[inl])
    if plane[3] < 0:
        plane = -plane
    return plane, np.abs(plane_distance(plane, pts)) < threshold


def plane_in_camera(plane_world: np.ndarray, T_world_from_cam: np.ndarray) -> tuple[np.ndarray, float]:
    """(n, d) of a world plane in the camera frame of T_world_from_cam."""
    R, t = T_world_from_cam[:3, :3], T_world_from_cam[:3, 3]
    return R.T @ plane_world[:3], float(plane_world[:3] @ t + plane_world[3])
