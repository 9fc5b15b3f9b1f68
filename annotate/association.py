"""Data association: which object surface each observed point belongs to.

Each point is claimed by the object whose surface is nearest (smallest |signed distance|), provided it
is within ``max_distance`` of it and that surface faces the camera (a point cannot be seen on a surface
turned away from the viewer). Points outside an object's grid box are never claimed by it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ycbvideo.models.sdf import SdfGrid, sdf_lookup


@dataclass
class ObjectPoints:
    """The points claimed by one object.

    Attributes:
        index: (M,) indices into the point array.
        points_obj: M x 3 points in the object frame, metres.
        distances: (M,) signed distances, metres.
        gradients: M x 3 SDF gradients in the object frame.
    """

    index: np.ndarray
    points_obj: np.ndarray
    distances: np.ndarray
    gradients: np.ndarray


def in_grid_box(grid: SdfGrid, points_obj: np.ndarray, pad: float = 0.0) -> np.ndarray:
    """(N,) bool: points within the grid's box grown by ``pad`` (m)."""
    return np.all((points_obj >= grid.origin - pad) & (points_obj <= grid.upper + pad), axis=1)


def associate(
    points: np.ndarray,
    grids: Sequence[SdfGrid],
    T_obj_from_frame: Sequence[np.ndarray],
    max_distance: float,
    camera_in_frame: np.ndarray | None = None,
    min_facing: float = -0.3,
) -> list[ObjectPoints]:
    """Points (N x 3, in some frame) claimed by each object (nearest surface within ``max_distance``).

    Args:
        points: N x 3 observed points, metres, in the frame the poses map from.
        grids: one SDF grid per object.
        T_obj_from_frame: one 4x4 pose per object.
        max_distance: largest |signed distance| (m) a claimed point may have.
        camera_in_frame: (3,) camera centre in the same frame; with it, points whose surface normal
            points away from the camera (cosine below ``min_facing``) are not claimed.
    Returns:
        one ObjectPoints per object, in the order of ``grids``.
    """
    n = len(points)
    best = np.full(n, np.inf)
    owner = np.full(n, -1, dtype=np.int64)
    found: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
    for j, (grid, T) in enumerate(zip(grids, T_obj_from_frame)):
        T = np.asarray(T, dtype=np.float64)
        # cheap bounding-sphere test in the points' frame first, then the exact box test
        centre_obj = 0.5 * (grid.origin + grid.upper)
        radius = 0.5 * float(np.linalg.norm(grid.upper - grid.origin))
        centre = T[:3, :3].T @ (centre_obj - T[:3, 3])
        diff = points - centre
        idx = np.flatnonzero(np.einsum("ij,ij->i", diff, diff) < radius * radius)
        q = points[idx] @ T[:3, :3].T + T[:3, 3]
        inside = in_grid_box(grid, q)
        idx, q = idx[inside], q[inside]
        d, g = sdf_lookup(grid, q)
        keep = np.abs(d) < max_distance
        if camera_in_frame is not None:
            c = T[:3, :3] @ camera_in_frame + T[:3, 3]
            view = c - q
            cos = np.einsum("ij,ij->i", g, view) / (np.linalg.norm(g, axis=1) * np.linalg.norm(view, axis=1) + 1e-12)
            keep &= cos > min_facing
        idx, q, d, g = idx[keep], q[keep], d[keep], g[keep]
        closer = np.abs(d) < best[idx]
        best[idx[closer]] = np.abs(d[closer])
        owner[idx[closer]] = j
        found.append((idx, q, d, g))
    out = []
    for j, (idx, q, d, g) in enumerate(found):
        mine = owner[idx] == j
        out.append(ObjectPoints(idx[mine], q[mine], d[mine], g[mine]))
    return out
