"""Exact nearest-point distances from many query points to one fixed point set (ADD-S's inner search).

``nearest_distances(points, queries)`` returns, for each query, the Euclidean distance to the closest of
``points``: the same float64 values as ``scipy.spatial.cKDTree(points).query(queries)[0]``, bit for bit
(the squared distance summed x, y, z in that order, then one square root).

With numba installed (the ``fast`` extra) a grid of candidate lists answers the queries that lie within a
margin of the points' bounding box; the rest, and every query without numba, go to scipy's cKDTree.
The grid: cubic cells of side ``s`` over the box grown by the margin; for each cell that holds a query,
its candidates are the points ``p`` whose distance to the cell is at most ``U``, the smallest distance
from any point to the cell's farthest corner. Every query in the cell is at most ``U`` from some point,
so its nearest point is a candidate: the answer is exact. Lists are made only for cells that hold
queries, in two levels: coarse cells (side ``4 s``) from all points, fine cells from their coarse
cell's list (a fine cell's candidates are always among its coarse cell's).
"""

from __future__ import annotations

from contextlib import contextmanager
from typing import Iterator

import numpy as np

MIN_GRID_QUERIES = 50_000  # fewer queries go to the KD-tree: building lists would cost more than it saves
COARSE_FACTOR = 4  # fine cells per coarse cell along each axis
MAX_CELLS = 2_000_000  # fine cells in the grid at most (its two dense index arrays: 16 bytes a cell)


def nearest_distances(
    points: np.ndarray, queries: np.ndarray, margin: float | None = None, workers: int = -1
) -> np.ndarray:
    """(Q,) float64 distance from each query to its nearest point, exactly as cKDTree's ``query``.

    Args:
        points: N x 3 finite points (any unit; metres in this project), N >= 1.
        queries: Q x 3 finite query points in the same frame and unit.
        margin: how far beyond the points' bounding box the grid reaches (same unit); queries
            farther out go to the KD-tree. Default: a quarter of the box's largest side.
        workers: threads (-1: all cores).
    """
    pts = np.ascontiguousarray(points, dtype=np.float64)
    q = np.ascontiguousarray(queries, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) == 0:
        raise ValueError(f"points: expected N x 3 with N >= 1, got shape {pts.shape}")
    if q.ndim != 2 or q.shape[1] != 3:
        raise ValueError(f"queries: expected Q x 3, got shape {q.shape}")
    for name, a in (("points", pts), ("queries", q)):
        if not np.isfinite(a).all():
            raise ValueError(f"{name}: must be finite, without NaN or inf")
    kernels = _kernels()
    if kernels is None or len(q) < MIN_GRID_QUERIES:
        return _kd_tree_distances(pts, q, workers)
    out = np.empty(len(q))
    with _numba_threads(workers):
        inside = _answer_in_grid(_Grid.around(pts, margin), pts, q, kernels, out)
    if not inside.all():
        out[~inside] = _kd_tree_distances(pts, q[~inside], workers)
    return out


def spatial_order(points: np.ndarray, bits: int = 10) -> np.ndarray:
    """(N,) int64 order of N x 3 points along a Morton (Z-order) curve over their bounding box.

    Queries made from points in this order (ADD-S's: the model's points moved by a pose) come in runs that
    fall in the same grid cells, so each cell's candidates stay in the cache: 20-25 % faster answers than
    in a file's order (measured on the YCB-Video models' points.xyz). The order changes no distance.
    """
    pts = np.asarray(points, dtype=np.float64)
    if len(pts) == 0:
        return np.zeros(0, dtype=np.int64)
    lo = pts.min(axis=0)
    span = max(float((pts.max(axis=0) - lo).max()), 1e-300)
    cells = np.minimum(((pts - lo) / span * (1 << bits)).astype(np.uint64), (1 << bits) - 1)
    code = np.zeros(len(pts), dtype=np.uint64)
    for bit in range(bits):
        for axis in range(3):
            code |= ((cells[:, axis] >> np.uint64(bit)) & np.uint64(1)) << np.uint64(3 * bit + axis)
    return np.argsort(code, kind="stable")


def _kd_tree_distances(pts: np.ndarray, q: np.ndarray, workers: int) -> np.ndarray:
    from scipy.spatial import cKDTree

    return cKDTree(pts).query(q, k=1, workers=workers)[0] if len(q) else np.empty(0)


@contextmanager
def _numba_threads(workers: int) -> Iterator[None]:
    """numba's thread count for this thread set to ``workers`` (-1: leave it at all cores), then restored;
    numba's note that an old TBB cannot be its threading layer (it then uses OpenMP) is not shown: it says
    nothing about the answers, and ``ycbv eval`` would print it as a warning on every run."""
    import warnings

    import numba

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="The TBB threading layer", category=numba.NumbaWarning)
        before = numba.get_num_threads()  # the first call starts numba's threads (and its note)
        if workers > 0:
            numba.set_num_threads(min(workers, numba.config.NUMBA_NUM_THREADS))
        try:
            yield
        finally:
            numba.set_num_threads(before)


class _Grid:
    """The fine grid: ``origin`` (3,), cell side ``side``, ``dims`` (3,) int64 fine cells a multiple of 4."""

    def __init__(self, origin: np.ndarray, side: float, dims: np.ndarray):
        self.origin, self.side, self.dims = origin, side, dims

    @classmethod
    def around(cls, pts: np.ndarray, margin: float | None) -> "_Grid":
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        extent = float((hi - lo).max())
        margin = 0.25 * extent if margin is None else float(margin)
        side = _cell_side(hi - lo, len(pts))
        span = hi - lo + 2 * margin
        coarse = np.maximum(np.ceil(span / (side * COARSE_FACTOR)), 1)
        while np.prod(coarse * COARSE_FACTOR) > MAX_CELLS:  # very thin spacing in a large box: coarser cells
            side *= 1.25
            coarse = np.maximum(np.ceil(span / (side * COARSE_FACTOR)), 1)
        return cls(lo - margin, side, (coarse * COARSE_FACTOR).astype(np.int64))


def _cell_side(size: np.ndarray, n_points: int) -> float:
    """Fine cell side: 1.5 x the typical spacing of ``n_points`` points on the surface of a box of ``size``
    (3,) (its sides at least a thousandth of the largest).

    1.5 was the fastest of 0.7-2.8 x on the YCB-Video models' 2,620 points (benchmarks/eval.py's poses):
    smaller cells make more lists, larger ones longer lists.
    """
    d = np.maximum(size, 1e-3 * max(float(size.max()), 1e-12))
    area = 2.0 * (d[0] * d[1] + d[1] * d[2] + d[0] * d[2])
    return 1.5 * float(np.sqrt(area / n_points))


def _answer_in_grid(grid: _Grid, pts: np.ndarray, q: np.ndarray, kernels, out: np.ndarray) -> np.ndarray:
    """Write the distance of each query inside ``grid`` into ``out``; returns the (Q,) bool inside mask."""
    used = np.zeros(int(np.prod(grid.dims)), dtype=np.bool_)
    cell = kernels.cell_of(q, grid.origin, grid.side, grid.dims, used)
    fine = np.flatnonzero(used)
    fine_xyz = np.stack(np.unravel_index(fine, tuple(grid.dims)), axis=1)
    coarse_dims = grid.dims // COARSE_FACTOR
    coarse_of_fine = np.ravel_multi_index(tuple((fine_xyz // COARSE_FACTOR).T), tuple(coarse_dims))
    coarse, parent = np.unique(coarse_of_fine, return_inverse=True)
    coarse_xyz = np.stack(np.unravel_index(coarse, tuple(coarse_dims)), axis=1)
    n = len(pts)
    c_start, c_len, c_pts = kernels.candidates(
        coarse_xyz, grid.origin, grid.side * COARSE_FACTOR, pts,
        np.zeros(len(coarse), np.int64), np.full(len(coarse), n, np.int64),
    )
    f_start, f_len, f_pts = kernels.candidates(fine_xyz, grid.origin, grid.side, c_pts, c_start[parent], c_len[parent])
    start = np.zeros(len(used), np.int64)
    length = np.zeros(len(used), np.int64)
    start[fine], length[fine] = f_start, f_len
    kernels.answer(q, cell, start, length, f_pts, out)
    return cell >= 0


def _kernels():
    """The compiled kernels module, or None where numba is not installed."""
    try:
        from ycbvideo.geometry import _nearest_kernels
    except ImportError:
        return None
    return _nearest_kernels
