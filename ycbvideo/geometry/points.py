"""Measures of point sets (N x 3, metres): the diameter an object's ADD(-S) thresholds and size checks use."""

from __future__ import annotations

import numpy as np


def points_diameter(points: np.ndarray) -> float:
    """Largest pairwise distance (m) of N x 3 points, exact, via their convex hull."""
    from scipy.spatial import ConvexHull, QhullError

    pts = np.asarray(points, dtype=np.float64)
    try:
        pts = pts[ConvexHull(pts).vertices]
    except (QhullError, ValueError):
        pass  # flat or tiny sets: use all points
    best = 0.0
    for i in range(0, len(pts), 512):
        d = np.linalg.norm(pts[i : i + 512, None, :] - pts[None, :, :], axis=-1)
        best = max(best, float(d.max()))
    return best
