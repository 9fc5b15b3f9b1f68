"""Triangulation of a planar region bounded by closed loops (an outline with holes).

A conforming Delaunay triangulation: the loops' points plus an interior hexagonal grid are triangulated
with scipy's Delaunay; a loop segment missing from the triangulation is split at its midpoint and the
triangulation redone, until every loop segment is an edge. The triangles whose centroid is inside the
region (even-odd rule over all loops) are kept. The loops' segments are then exactly the boundary edges,
so the cap can be stitched to side walls built on the same loop points.
"""

from __future__ import annotations

import numpy as np

from ycbvideo.errors import BadInputError


def point_in_region(points: np.ndarray, loops: list[np.ndarray]) -> np.ndarray:
    """(N,) bool: whether each of (N, 2) points is inside the region of ``loops`` (even-odd rule)."""
    x, y = points[:, 0:1], points[:, 1:2]
    inside = np.zeros(len(points), bool)
    for loop in loops:
        a = loop
        b = np.roll(loop, -1, axis=0)
        crosses = (a[None, :, 1] > y) != (b[None, :, 1] > y)
        with np.errstate(divide="ignore", invalid="ignore"):
            xint = a[None, :, 0] + (y - a[None, :, 1]) * (b[None, :, 0] - a[None, :, 0]) / (b[None, :, 1] - a[None, :, 1])
        inside ^= (np.count_nonzero(crosses & (x < xint), axis=1) % 2).astype(bool)
    return inside


def distance_to_segments(points: np.ndarray, loops: list[np.ndarray]) -> np.ndarray:
    """(N,) distance from each of (N, 2) points to the nearest segment of ``loops``."""
    a = np.concatenate(loops)
    b = np.concatenate([np.roll(loop, -1, axis=0) for loop in loops])
    ab = b - a
    best = np.full(len(points), np.inf)
    for i in range(0, len(points), 2048):
        p = points[i : i + 2048, None, :]
        w = np.clip(((p - a) * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-30), 0.0, 1.0)
        d = np.linalg.norm(p - (a + w[..., None] * ab), axis=-1).min(axis=1)
        best[i : i + 2048] = d
    return best


def hex_grid(lo: np.ndarray, hi: np.ndarray, spacing: float) -> np.ndarray:
    """(N, 2) points of a hexagonal lattice with ``spacing`` covering the box lo..hi."""
    dy = spacing * np.sqrt(3.0) / 2.0
    ys = np.arange(lo[1], hi[1] + dy, dy)
    rows = []
    for j, y in enumerate(ys):
        xs = np.arange(lo[0] + (0.5 * spacing if j % 2 else 0.0), hi[0] + spacing, spacing)
        rows.append(np.stack([xs, np.full_like(xs, y)], axis=1))
    return np.concatenate(rows)


def triangulate_region(
    loops: list[np.ndarray], spacing: float, max_rounds: int = 12
) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    """Triangulate the region bounded by ``loops``.

    Args:
        loops: closed (Ni, 2) loops (last point not repeated): the outline counter-clockwise, holes clockwise.
        spacing: interior point spacing (same unit as the loops).

    Returns:
        (loops, interior, triangles): the loops, possibly with midpoints inserted into segments;
        the (K, 2) interior points; (T, 3) triangles counter-clockwise, indexing the points
        ``np.concatenate(loops + [interior])``.
    """
    from scipy.spatial import Delaunay

    loops = [np.asarray(loop, dtype=np.float64) for loop in loops]
    for i, loop in enumerate(loops):
        if loop.ndim != 2 or loop.shape[1] != 2 or len(loop) < 3:
            raise BadInputError(f"loop {i}", f"expected an N x 2 array with N >= 3, got shape {loop.shape}")
    allpts = np.concatenate(loops)
    lo, hi = allpts.min(axis=0), allpts.max(axis=0)
    # an irrational-looking offset keeps the lattice off the loops' symmetry lines (fewer cocircular points)
    grid = hex_grid(lo + spacing * 0.3183, hi, spacing)
    grid = grid[point_in_region(grid, loops)]
    grid = grid[distance_to_segments(grid, loops) > 0.6 * spacing]
    for _ in range(max_rounds):
        pts = np.concatenate(loops + [grid])
        tri = Delaunay(pts)
        simplices = tri.simplices
        edges = set()
        for e in ((0, 1), (1, 2), (2, 0)):
            ab = np.sort(simplices[:, e], axis=1)
            edges.update(map(tuple, ab.tolist()))
        missing_any = False
        new_loops = []
        start = 0
        for loop in loops:
            n = len(loop)
            idx = np.arange(start, start + n)
            nxt = np.roll(idx, -1)
            present = np.array([(min(a, b), max(a, b)) in edges for a, b in zip(idx, nxt)])
            if present.all():
                new_loops.append(loop)
            else:
                missing_any = True
                out = []
                for k in range(n):
                    out.append(loop[k])
                    if not present[k]:
                        out.append(0.5 * (loop[k] + loop[(k + 1) % n]))
                new_loops.append(np.array(out))
            start += n
        loops = new_loops
        if not missing_any:
            break
    else:
        raise BadInputError("outline", f"could not make a conforming triangulation in {max_rounds} rounds")
    centroids = pts[simplices].mean(axis=1)
    simplices = simplices[point_in_region(centroids, loops)]
    p = pts[simplices]
    cross = (p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1]) - (p[:, 1, 1] - p[:, 0, 1]) * (p[:, 2, 0] - p[:, 0, 0])
    simplices = np.where((cross < 0)[:, None], simplices[:, ::-1], simplices)
    # Qhull closes runs of collinear points on the convex hull with flat slivers: drop them
    flat = np.abs(cross) <= 1e-9 * float(np.ptp(allpts, axis=0).max()) ** 2
    return loops, grid, simplices[~flat].astype(np.int64)


def signed_area(loop: np.ndarray) -> float:
    """Signed area of a closed (N, 2) loop: positive when counter-clockwise."""
    x, y = loop[:, 0], loop[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))
