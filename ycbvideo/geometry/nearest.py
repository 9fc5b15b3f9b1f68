"""Exact nearest-point distances from many query points to one fixed point set (ADD-S's inner search).

``NearestIndex(points)`` prepares a point set once; ``distances(queries)`` returns, for each query, the
Euclidean distance to the closest of the points: the same float64 values as
``scipy.spatial.cKDTree(points).query(queries)[0]``, bit for bit (the squared distance summed x, y, z in that
order, then one square root). ``moved_distances(A, b)`` answers ADD and ADD-S's question in one pass: how far
each point moves under each of n motions, and how far its moved position is from the set.

With numba installed (the ``fast`` extra) the search is compiled (``_nearest_kernels``): a grid of candidate
lists over the points' box grown by a margin (cubic cells of side ``s``; a cell's candidates are the points
within ``U`` of it, ``U`` the smallest distance from any point to the cell's farthest corner, so every query
in the cell has its nearest point among them, less the points another candidate beats everywhere in the
cell), and a KD-tree, built with the index, for the queries outside the grid. The lists are built for the
cells that queries use (every cell where the queries outnumber the cells DENSE_QUERIES times), and kept:
coarse to fine in three levels (cells of ``4 s``, ``2 s`` and ``s``), each from its parent's list.
``moved_means`` gives ADD's and ADD-S's means without the per-point arrays. Without numba, scipy's cKDTree answers, with the same numbers.
"""

from __future__ import annotations

from contextlib import contextmanager
from typing import Iterator

import numpy as np

from ycbvideo.compiled import kernels_module

MIN_GRID_QUERIES = 50_000  # fewer queries go to the KD-tree: building the grid would cost more than it saves
COARSE_FACTOR = 4  # fine cells per coarsest cell along each axis (a power of 2: levels of 4, 2 and 1 fine sides)
BLOCKERS = 12  # candidates near a fine cell's centre that the others are tested against (0: no test)
# Moved points per grid cell from which moved_distances builds every cell's list without marking the used ones:
# on the YCB-Video models' 2,620 points (benchmarks/eval.py's poses, one thread), marking + the used cells' lists
# took 33 against 48 ms at 16 points a cell, 52-59 against 47-54 ms at 85-114.
DENSE_QUERIES = 50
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
    q = _finite_rows("queries", queries)
    if _kernels() is None or len(q) < MIN_GRID_QUERIES:
        return _kd_tree_distances(_finite_rows("points", points, at_least_one=True), q, workers)
    return NearestIndex(points, margin).distances(q, workers)


class NearestIndex:
    """One point set prepared for exact nearest-point queries (built once, queried many times).

    Args:
        points: N x 3 finite points (any unit; metres in this project), N >= 1.
        margin: how far beyond the points' bounding box the grid reaches (same unit); the KD-tree answers
            queries farther out. Default: a quarter of the box's largest side.
    """

    def __init__(self, points: np.ndarray, margin: float | None = None):
        self.points = _finite_rows("points", points, at_least_one=True)
        #: (N,) the points' Morton order: queries made from points in this order fall in runs of nearby cells
        self.order = spatial_order(self.points)
        self._ordered = np.ascontiguousarray(self.points[self.order])
        self._kernels = _kernels()
        self._kd = None
        self._lists, self._built = None, None  # the grid's candidate lists so far, and which cells they cover
        if self._kernels is not None:
            self._grid = _Grid.around(self.points, margin)
            self._tree = self._kernels.build_kd_tree(self.points, self._kernels.LEAF_SIZE)

    def distances(self, queries: np.ndarray, workers: int = -1) -> np.ndarray:
        """(Q,) float64 distance from each of Q x 3 ``queries`` to its nearest point (cKDTree's, bit for bit)."""
        q = _finite_rows("queries", queries)
        if self._kernels is None:
            return self._kd_tree().query(q, k=1, workers=workers)[0] if len(q) else np.empty(0)
        out = np.empty(len(q))
        g = self._grid
        with _numba_threads(workers) as threads:
            used = np.zeros(g.n_cells, dtype=np.bool_)
            self._kernels.mark_cells(q, g.origin, g.side, g.dims, used)
            self._kernels.answer(q, self._lists_for(used), self._tree, out, max(1, min(len(q) // 4096, 8 * threads)))
        return out

    def moved_distances(self, A: np.ndarray, b: np.ndarray, workers: int = -1) -> tuple[np.ndarray, np.ndarray]:
        """How far each point moves under n motions ``q = A_k p_i + b_k`` and how far it lands from the set.

        Args:
            A: n x 3 x 3 matrices, b: n x 3 offsets (same unit as the points); q's coordinates are computed as
                ``(a0 p0 + a1 p1) + a2 p2 + b`` without fused multiply-adds on either path.
        Returns:
            (moved, nearest): two n x N float64 arrays, ``|q_ki - p_i|`` and the distance from q_ki to its
            nearest point (cKDTree's for that q, bit for bit), in the points' order.
        """
        A, b = _motions(A, b)
        n, m = A.shape[0], len(self.points)
        if self._kernels is None:
            q = moved_points(A, b, self.points)
            d = q - self.points[None]
            moved = np.sqrt((d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1]) + d[..., 2] * d[..., 2])
            near = self._kd_tree().query(q.reshape(-1, 3), k=1, workers=workers)[0] if n else np.empty(0)
            return moved, near.reshape(n, m)
        moved, near = np.empty((n, m)), np.empty((n, m))
        with _numba_threads(workers):
            lists = self._lists_for(self._used_by(A, b))
            self._kernels.moved_distances(A, b, self._ordered, self.order, lists, self._tree, moved, near)
        return moved, near

    def moved_means(self, A: np.ndarray, b: np.ndarray, workers: int = -1) -> tuple[np.ndarray, np.ndarray]:
        """The means over the points of moved_distances' two arrays, ``moved.mean(axis=1)`` and
        ``nearest.mean(axis=1)`` to the bit (numpy's pairwise summation, compiled), without the n x N arrays.

        Args:
            A: n x 3 x 3 matrices, b: n x 3 offsets, as moved_distances.
        Returns:
            (moved_mean, nearest_mean): two (n,) float64 arrays (ADD and ADD-S in the points' unit, for the
            motions ``T_est^-1 T_gt``).
        """
        A, b = _motions(A, b)
        if self._kernels is None:
            moved, near = self.moved_distances(A, b, workers)
            return moved.mean(axis=1), near.mean(axis=1)
        moved_mean, near_mean = np.empty(A.shape[0]), np.empty(A.shape[0])
        with _numba_threads(workers):
            lists = self._lists_for(self._used_by(A, b))
            self._kernels.moved_means(A, b, self._ordered, self.order, lists, self._tree, moved_mean, near_mean)
        return moved_mean, near_mean

    def _used_by(self, A: np.ndarray, b: np.ndarray) -> np.ndarray:
        """(cells,) bool: the fine cells that hold a moved point ``A_k p_i + b_k``; every cell where the moved
        points outnumber the cells DENSE_QUERIES times (then nearly all are used, and finding which costs more
        than building the rest)."""
        g = self._grid
        if A.shape[0] * len(self.points) >= DENSE_QUERIES * g.n_cells:
            return np.ones(g.n_cells, dtype=np.bool_)
        used = np.zeros(g.n_cells, dtype=np.bool_)
        self._kernels.mark_moved_cells(A, b, self.points, g.origin, g.side, g.dims, used)
        return used

    def _lists_for(self, used: np.ndarray) -> tuple:
        """The grid with candidate lists for (at least) the cells marked in ``used``, as the kernels take it:
        (origin, side, dims, start, length, candidates); the lists are kept, and a later call builds only
        the cells it adds."""
        g = self._grid
        if self._lists is None:
            start, length, cand = g.candidate_lists(used, self._ordered, self._kernels)
            self._lists = (g.origin, float(g.side), g.dims, start, length, cand)
            self._built = used
            return self._lists
        new = used & ~self._built
        if new.any():
            origin, side, dims, start, length, cand = self._lists
            n_start, n_length, n_cand = g.candidate_lists(new, self._ordered, self._kernels)
            start, length = start.copy(), length.copy()
            start[new], length[new] = n_start[new] + len(cand), n_length[new]
            self._lists = (origin, side, dims, start, length, np.concatenate([cand, n_cand]))
            self._built = self._built | new
        return self._lists

    def _kd_tree(self):
        from scipy.spatial import cKDTree

        if self._kd is None:
            self._kd = cKDTree(self.points)
        return self._kd


def moved_points(A: np.ndarray, b: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(n, N, 3) ``A_k p_i + b_k`` for n x 3 x 3 ``A``, n x 3 ``b`` and N x 3 ``points``, each coordinate
    ``(a0 p0 + a1 p1) + a2 p2 + b`` (the arithmetic of NearestIndex.moved_distances, without FMA); one
    coordinate at a time, so the temporaries are n x N."""
    p0, p1, p2 = (points[None, :, d] for d in range(3))
    out = np.empty((A.shape[0], points.shape[0], 3))
    for r in range(3):
        out[..., r] = (A[:, r, 0, None] * p0 + A[:, r, 1, None] * p1) + A[:, r, 2, None] * p2 + b[:, r, None]
    return out


def _motions(A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``A`` (n x 3 x 3) and ``b`` (n x 3) as contiguous float64 arrays; ValueError for other shapes."""
    A = np.ascontiguousarray(A, dtype=np.float64)
    b = np.ascontiguousarray(b, dtype=np.float64)
    if A.ndim != 3 or A.shape[1:] != (3, 3) or b.shape != (A.shape[0], 3):
        raise ValueError(f"A, b: expected n x 3 x 3 and n x 3, got shapes {A.shape} and {b.shape}")
    return A, b


def _finite_rows(name: str, a: np.ndarray, at_least_one: bool = False) -> np.ndarray:
    """``a`` as a contiguous float64 K x 3 array; ValueError naming ``name`` for another shape or NaN/inf."""
    arr = np.ascontiguousarray(a, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 3 or (at_least_one and len(arr) == 0):
        raise ValueError(f"{name}: expected {'N x 3 with N >= 1' if at_least_one else 'Q x 3'}, got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name}: must be finite, without NaN or inf")
    return arr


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
def _numba_threads(workers: int) -> Iterator[int]:
    """numba's thread count for this thread set to ``workers`` (-1: leave it at all cores), then restored;
    yields the count;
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
            yield numba.get_num_threads()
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
        return cls(np.ascontiguousarray(lo - margin, dtype=np.float64), side, (coarse * COARSE_FACTOR).astype(np.int64))

    @property
    def n_cells(self) -> int:
        return int(np.prod(self.dims))

    def candidate_lists(self, used: np.ndarray, pts: np.ndarray, kernels) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(start, length, candidates): the candidate lists of the fine cells marked in ``used`` (flat bool),
        cell c's the rows start[c] : start[c] + length[c] of ``candidates`` (copies of points of ``pts``);
        the other cells' lists are empty. Built coarse to fine: cells of COARSE_FACTOR fine
        sides from all points, then each level's cells of half the side from their parent's list, each
        level's lists without their dominated points (``drop_dominated``)."""
        fine = np.flatnonzero(used)
        fine_xyz = np.stack(np.unravel_index(fine, tuple(self.dims)), axis=1)
        start, length = np.zeros(1, np.int64), np.full(1, len(pts), np.int64)
        rows = np.arange(len(pts), dtype=np.int32)
        parent_flat, parent_dims = None, None
        factor = COARSE_FACTOR
        while factor >= 1:
            dims = self.dims // factor
            flat, xyz = (fine, fine_xyz) if factor == 1 else _cells_holding(fine_xyz // factor, dims)
            if parent_flat is None:
                parent = np.zeros(len(flat), np.int64)
            else:
                parent = np.searchsorted(parent_flat, np.ravel_multi_index(tuple((xyz // 2).T), tuple(parent_dims)))
            side = self.side * factor
            start, length, rows, limit = kernels.candidates(xyz, self.origin, side, pts, rows, start[parent], length[parent])
            if BLOCKERS:
                start, length, rows = kernels.drop_dominated(xyz, self.origin, side, pts, start, length, rows, limit, BLOCKERS)
            parent_flat, parent_dims = flat, dims
            factor //= 2
        full_start = np.zeros(len(used), np.int64)
        full_length = np.zeros(len(used), np.int64)
        full_start[fine], full_length[fine] = start, length
        return full_start, full_length, pts[rows]


def _cells_holding(xyz: np.ndarray, dims: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The distinct cells among C x 3 integer cell coordinates in a grid of ``dims``: (flat indices sorted,
    their K x 3 coordinates)."""
    flat = np.unique(np.ravel_multi_index(tuple(xyz.T), tuple(dims)))
    return flat, np.stack(np.unravel_index(flat, tuple(dims)), axis=1)


def _cell_side(size: np.ndarray, n_points: int) -> float:
    """Fine cell side: 1.5 x the typical spacing of ``n_points`` points on the surface of a box of ``size``
    (3,) (its sides at least a thousandth of the largest).

    1.5 was the fastest of 0.7-2.8 x on the YCB-Video models' 2,620 points (benchmarks/eval.py's poses):
    smaller cells make more lists, larger ones longer lists.
    """
    d = np.maximum(size, 1e-3 * max(float(size.max()), 1e-12))
    area = 2.0 * (d[0] * d[1] + d[1] * d[2] + d[0] * d[2])
    return 1.5 * float(np.sqrt(area / n_points))


def _kernels():
    """The compiled kernels module, or None where numba is not installed."""
    return kernels_module("ycbvideo.geometry._nearest_kernels")
