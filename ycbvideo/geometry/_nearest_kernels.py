"""numba kernels of ycbvideo.geometry.nearest (imported only where numba is installed).

Compiled on first use with ``cache=True`` (the machine code is kept in __pycache__ beside this file, or in
numba's user cache where that folder is read-only). The squared distances are summed x, y, z in that order
without fused multiply-adds (numba's default, no fastmath), as scipy's cKDTree sums them, so a distance is
the same float64 as cKDTree's.

Two structures over the N x 3 points:

- the grid: cubic cells over the points' box grown by a margin; each cell that holds queries gets as
  candidates the points within ``U`` of the cell (``U``: the least distance from a point to the cell's
  farthest corner), so every query in the cell has its nearest point among them, less the points that
  another candidate beats everywhere in the cell (``drop_dominated``: about 9 of 66 are left on the YCB-Video
  models' points);
- a KD-tree (median splits on the widest side, leaves of at most ``LEAF_SIZE`` points), built once per point
  set, for the queries outside the grid, searched nearer child first from the previous outside query's
  nearest point as the first bound (queries come in spatial runs).
"""

from __future__ import annotations

import numba as nb
import numpy as np

LEAF_SIZE = 8


@nb.njit(cache=True, error_model="numpy")
def candidates(cells, origin, side, points, pool, pool_start, pool_len):
    """Candidate lists of cells (C x 3 integer coordinates of side ``side``) as rows of ``points`` (N x 3).

    Cell i draws from the rows pool[pool_start[i] : pool_start[i] + pool_len[i]] (int32 row numbers). Returns
    (start, length, rows, limit): cell i's candidates are points[rows[start[i] : start[i] + length[i]]], in
    the pool's order; limit[i] is its ``U`` squared.
    """
    n = cells.shape[0]
    h = _grown_half(side)
    limit = np.empty(n)
    count = np.empty(n, np.int64)
    for i in range(n):
        m0 = origin[0] + (cells[i, 0] + 0.5) * side
        m1 = origin[1] + (cells[i, 1] + 0.5) * side
        m2 = origin[2] + (cells[i, 2] + 0.5) * side
        a, b = pool_start[i], pool_start[i] + pool_len[i]
        u = np.inf
        for j in range(a, b):  # the smallest squared distance to the cell's farthest corner
            r = pool[j]
            e0 = abs(points[r, 0] - m0) + h
            e1 = abs(points[r, 1] - m1) + h
            e2 = abs(points[r, 2] - m2) + h
            u = min(u, e0 * e0 + e1 * e1 + e2 * e2)
        k = 0
        for j in range(a, b):
            r = pool[j]
            if _box_gap_sq(points[r, 0], points[r, 1], points[r, 2], m0, m1, m2, h) <= u:
                k += 1
        limit[i] = u
        count[i] = k
    start, total = _offsets(count)
    rows = np.empty(total, np.int32)
    for i in range(n):
        m0 = origin[0] + (cells[i, 0] + 0.5) * side
        m1 = origin[1] + (cells[i, 1] + 0.5) * side
        m2 = origin[2] + (cells[i, 2] + 0.5) * side
        k = start[i]
        for j in range(pool_start[i], pool_start[i] + pool_len[i]):
            r = pool[j]
            if _box_gap_sq(points[r, 0], points[r, 1], points[r, 2], m0, m1, m2, h) <= limit[i]:
                rows[k] = r
                k += 1
    return start, count, rows, limit


@nb.njit(cache=True, error_model="numpy")
def drop_dominated(cells, origin, side, points, start, length, rows, limit, n_blockers):
    """The candidate lists of ``candidates`` without the points that cannot be nearest anywhere in their cell.

    A candidate p is dropped when one of the cell's ``n_blockers`` candidates nearest its centre, p', is
    nearer than p to every point of the (grown) cell by a margin: ``min over the cell of |x - p|^2 -
    |x - p'|^2 > 1e-9 U`` (the minimum of that linear function of x is at a corner). The margin is 10^7
    times the rounding of a computed squared distance, so for every query in the cell the computed distance
    to p' (or to what in turn beats p') is below the computed distance to p: the smallest computed distance
    over the list, the answer, is unchanged. Returns (start, length, rows) as ``candidates`` does.
    """
    n = cells.shape[0]
    h = _grown_half(side)
    kept = np.empty(n, np.int64)
    for i in range(n):
        m = np.empty(3)
        for d in range(3):
            m[d] = origin[d] + (cells[i, d] + 0.5) * side
        a, b = start[i], start[i] + length[i]
        nb_ = min(n_blockers, b - a)
        block = np.empty(nb_, np.int32)
        block_d = np.full(nb_, np.inf)
        for j in range(a, b):  # the candidates nearest the centre, kept in ascending order
            r = rows[j]
            e0 = points[r, 0] - m[0]
            e1 = points[r, 1] - m[1]
            e2 = points[r, 2] - m[2]
            dd = e0 * e0 + e1 * e1 + e2 * e2
            if dd < block_d[nb_ - 1]:
                t = nb_ - 1
                while t > 0 and block_d[t - 1] > dd:
                    block_d[t] = block_d[t - 1]
                    block[t] = block[t - 1]
                    t -= 1
                block_d[t] = dd
                block[t] = r
        margin = 1e-9 * limit[i]
        k = a
        for j in range(a, b):
            r = rows[j]
            dominated = False
            for t in range(nb_):
                rb = block[t]
                if rb == r:
                    continue
                low = 0.0  # min over the cell of sum_d w_d ((x_d - p_d) + (x_d - p'_d)), w = p' - p
                for d in range(3):
                    w = points[rb, d] - points[r, d]
                    low += w * ((m[d] - points[r, d]) + (m[d] - points[rb, d])) - 2.0 * abs(w) * h
                if low > margin:
                    dominated = True
                    break
            if not dominated:
                rows[k] = r
                k += 1
        kept[i] = k - a
    new_start, total = _offsets(kept)
    out = np.empty(total, np.int32)
    for i in range(n):
        out[new_start[i]:new_start[i] + kept[i]] = rows[start[i]:start[i] + kept[i]]
    return new_start, kept, out


@nb.njit(cache=True, inline="always", error_model="numpy")
def _grown_half(side):
    """Half a cell's side grown by a hair: rounding can leave a query 1e-17 outside its reconstructed cell,
    and a larger box only adds candidates (and keeps fewer out as dominated)."""
    return 0.5 * side * (1.0 + 1e-9) + 1e-15


@nb.njit(cache=True, inline="always", error_model="numpy")
def _offsets(count):
    """(start, total): where each of the consecutive lists of ``count`` (C,) lengths starts, and their sum."""
    start = np.zeros(count.shape[0], np.int64)
    for i in range(1, count.shape[0]):
        start[i] = start[i - 1] + count[i - 1]
    total = start[-1] + count[-1] if count.shape[0] else 0
    return start, total


@nb.njit(cache=True, inline="always", error_model="numpy")
def _box_gap_sq(p0, p1, p2, m0, m1, m2, h):
    """Squared distance from point p to the axis-aligned box of centre m and half side h."""
    e0 = max(abs(p0 - m0) - h, 0.0)
    e1 = max(abs(p1 - m1) - h, 0.0)
    e2 = max(abs(p2 - m2) - h, 0.0)
    return e0 * e0 + e1 * e1 + e2 * e2


@nb.njit(cache=True, error_model="numpy")
def build_kd_tree(points, leaf_size):
    """A KD-tree over N x 3 ``points`` (N >= 1): median splits on the widest side of each node's box.

    Returns (lo, hi, first, stop, left, tree_points): node i's box is lo[i]..hi[i] (3,), its points are
    tree_points[first[i]:stop[i]] (the points reordered), its children left[i] and left[i] + 1 (-1: a leaf).
    Node 0 is the root.
    """
    n = points.shape[0]
    perm = np.arange(n)
    cap = 2 * n + 1
    lo = np.empty((cap, 3))
    hi = np.empty((cap, 3))
    first = np.empty(cap, np.int64)
    stop = np.empty(cap, np.int64)
    left = np.full(cap, -1, np.int64)
    todo = np.empty(cap, np.int64)
    first[0], stop[0], todo[0] = 0, n, 0
    nodes, pending = 1, 1
    while pending > 0:
        pending -= 1
        node = todo[pending]
        a, b = first[node], stop[node]
        for d in range(3):
            lo[node, d] = np.inf
            hi[node, d] = -np.inf
        for j in range(a, b):
            for d in range(3):
                v = points[perm[j], d]
                lo[node, d] = min(lo[node, d], v)
                hi[node, d] = max(hi[node, d], v)
        axis = 0
        for d in range(1, 3):
            if hi[node, d] - lo[node, d] > hi[node, axis] - lo[node, axis]:
                axis = d
        if b - a <= leaf_size or hi[node, axis] == lo[node, axis]:
            continue
        idx = perm[a:b].copy()
        perm[a:b] = idx[np.argsort(points[idx, axis], kind="mergesort")]
        mid = (a + b) // 2
        left[node] = nodes
        first[nodes], stop[nodes] = a, mid
        first[nodes + 1], stop[nodes + 1] = mid, b
        todo[pending], todo[pending + 1] = nodes, nodes + 1
        nodes += 2
        pending += 2
    tree_points = np.empty((n, 3))
    for j in range(n):
        tree_points[j] = points[perm[j]]
    return lo[:nodes].copy(), hi[:nodes].copy(), first[:nodes].copy(), stop[:nodes].copy(), left[:nodes].copy(), tree_points


@nb.njit(cache=True, inline="always", error_model="numpy")
def _node_gap_sq(q0, q1, q2, lo, hi, i):
    """Squared distance from q to node i's box (0 inside); never above a computed distance to a point in it."""
    e0 = max(lo[i, 0] - q0, 0.0, q0 - hi[i, 0])
    e1 = max(lo[i, 1] - q1, 0.0, q1 - hi[i, 1])
    e2 = max(lo[i, 2] - q2, 0.0, q2 - hi[i, 2])
    return e0 * e0 + e1 * e1 + e2 * e2


@nb.njit(cache=True, error_model="numpy")
def kd_nearest(q0, q1, q2, tree, best, best_j, stack):
    """(squared distance, row of tree_points) of q's nearest point, starting from the bound ``best`` (the
    squared distance to tree_points[best_j], or inf with best_j -1); ``stack`` is scratch of the tree's size."""
    lo, hi, first, stop, left, tp = tree
    top = 1
    stack[0] = 0
    while top > 0:
        top -= 1
        node = stack[top]
        if _node_gap_sq(q0, q1, q2, lo, hi, node) >= best:
            continue
        child = left[node]
        if child < 0:
            for j in range(first[node], stop[node]):
                d0 = q0 - tp[j, 0]
                d1 = q1 - tp[j, 1]
                d2 = q2 - tp[j, 2]
                d = d0 * d0 + d1 * d1 + d2 * d2
                if d < best:
                    best, best_j = d, j
            continue
        g0 = _node_gap_sq(q0, q1, q2, lo, hi, child)
        g1 = _node_gap_sq(q0, q1, q2, lo, hi, child + 1)
        if g0 <= g1:  # the nearer child last on the stack: searched first
            stack[top], stack[top + 1] = child + 1, child
        else:
            stack[top], stack[top + 1] = child, child + 1
        top += 2
    return best, best_j


@nb.njit(cache=True, inline="always", error_model="numpy")
def cell_of(q0, q1, q2, origin, side, dims):
    """Flat index of the fine cell holding q, or -1 outside the grid (a NaN coordinate falls outside)."""
    inv = 1.0 / side  # hoisted out of the loops by the compiler
    ix = np.floor((q0 - origin[0]) * inv)
    iy = np.floor((q1 - origin[1]) * inv)
    iz = np.floor((q2 - origin[2]) * inv)
    if 0 <= ix < dims[0] and 0 <= iy < dims[1] and 0 <= iz < dims[2]:
        return (int(ix) * dims[1] + int(iy)) * dims[2] + int(iz)
    return -1


@nb.njit(cache=True, inline="always", error_model="numpy")
def _move(A, b, k, p0, p1, p2):
    """q = A[k] p + b[k], each coordinate ``(a0 p0 + a1 p1) + a2 p2 + b``."""
    q0 = (A[k, 0, 0] * p0 + A[k, 0, 1] * p1) + A[k, 0, 2] * p2 + b[k, 0]
    q1 = (A[k, 1, 0] * p0 + A[k, 1, 1] * p1) + A[k, 1, 2] * p2 + b[k, 1]
    q2 = (A[k, 2, 0] * p0 + A[k, 2, 1] * p1) + A[k, 2, 2] * p2 + b[k, 2]
    return q0, q1, q2


@nb.njit(cache=True, parallel=True, error_model="numpy")
def mark_cells(q, origin, side, dims, used):
    """Marks in ``used`` (flat bool over the fine cells) the cells that hold a query of q (Q x 3)."""
    for i in nb.prange(q.shape[0]):
        c = cell_of(q[i, 0], q[i, 1], q[i, 2], origin, side, dims)
        if c >= 0:
            used[c] = True


@nb.njit(cache=True, parallel=True, error_model="numpy")
def mark_moved_cells(A, b, points, origin, side, dims, used):
    """Marks in ``used`` the cells that hold a moved point A_k p_i + b_k (see moved_distances)."""
    for k in nb.prange(A.shape[0]):
        for i in range(points.shape[0]):
            q0, q1, q2 = _move(A, b, k, points[i, 0], points[i, 1], points[i, 2])
            c = cell_of(q0, q1, q2, origin, side, dims)
            if c >= 0:
                used[c] = True


@nb.njit(cache=True, inline="always", error_model="numpy")
def nearest_sq(q0, q1, q2, grid, tree, best_j, stack):
    """(squared distance, tree row) of q's nearest point: from its grid cell's candidates where q lies in the
    grid, else from the KD-tree with tree_points[best_j] (when >= 0) as the first bound (best_j is returned
    unchanged for a query in the grid)."""
    origin, side, dims, start, length, cand = grid
    c = cell_of(q0, q1, q2, origin, side, dims)
    if c >= 0:
        best = np.inf
        for j in range(start[c], start[c] + length[c]):
            d0 = q0 - cand[j, 0]
            d1 = q1 - cand[j, 1]
            d2 = q2 - cand[j, 2]
            best = min(best, d0 * d0 + d1 * d1 + d2 * d2)
        return best, best_j
    tp = tree[5]
    best = np.inf
    if best_j >= 0:
        d0 = q0 - tp[best_j, 0]
        d1 = q1 - tp[best_j, 1]
        d2 = q2 - tp[best_j, 2]
        best = d0 * d0 + d1 * d1 + d2 * d2
    return kd_nearest(q0, q1, q2, tree, best, best_j, stack)


@nb.njit(cache=True, parallel=True, error_model="numpy")
def answer(q, grid, tree, out, runs):
    """out[i] = distance from q[i] (Q x 3) to its nearest point; the queries in ``runs`` parallel runs."""
    n = q.shape[0]
    step = (n + runs - 1) // runs
    for r in nb.prange(runs):
        stack = np.empty(tree[0].shape[0], np.int64)
        best_j = -1
        for i in range(r * step, min(n, (r + 1) * step)):
            d, best_j = nearest_sq(q[i, 0], q[i, 1], q[i, 2], grid, tree, best_j, stack)
            out[i] = np.sqrt(d)


@nb.njit(cache=True, inline="always", error_model="numpy")
def _moved_row(A, b, k, points, order, grid, tree, moved, nearest, stack):
    """Row k of moved_distances: for each point p_o of ``points`` (N x 3, in a spatial order; p_o is row
    i = order[o] of the caller's points), q = A_k p_o + b_k (see _move), moved[i] = |q - p_o| and nearest[i] =
    the distance from q to the nearest of ``points``; ``stack`` is scratch of the tree's size."""
    best_j = -1
    for o in range(order.shape[0]):
        i = order[o]
        p0, p1, p2 = points[o, 0], points[o, 1], points[o, 2]
        q0, q1, q2 = _move(A, b, k, p0, p1, p2)
        d0 = q0 - p0
        d1 = q1 - p1
        d2 = q2 - p2
        moved[i] = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        d, best_j = nearest_sq(q0, q1, q2, grid, tree, best_j, stack)
        nearest[i] = np.sqrt(d)


@nb.njit(cache=True, parallel=True, error_model="numpy")
def moved_distances(A, b, points, order, grid, tree, moved, nearest):
    """For each motion k (A: n x 3 x 3, b: n x 3), the rows moved[k] and nearest[k] (n x N) of _moved_row."""
    for k in nb.prange(A.shape[0]):
        _moved_row(A, b, k, points, order, grid, tree, moved[k], nearest[k], np.empty(tree[0].shape[0], np.int64))


@nb.njit(cache=True, parallel=True, error_model="numpy")
def moved_means(A, b, points, order, grid, tree, moved_mean, nearest_mean):
    """moved_mean[k] and nearest_mean[k]: the means of moved_distances' rows k, summed as numpy's ``mean``
    of a contiguous row sums (pairwise_sum), so they are ``moved[k].mean()`` and ``nearest[k].mean()`` to
    the bit, without the n x N arrays."""
    n = order.shape[0]
    for k in nb.prange(A.shape[0]):
        moved, nearest = np.empty(n), np.empty(n)
        _moved_row(A, b, k, points, order, grid, tree, moved, nearest, np.empty(tree[0].shape[0], np.int64))
        moved_mean[k] = pairwise_sum(moved, 0, n) / n
        nearest_mean[k] = pairwise_sum(nearest, 0, n) / n


@nb.njit(cache=True, error_model="numpy")
def pairwise_sum(a, lo, n):
    """The sum of a[lo : lo + n] in numpy's order for a contiguous float64 run (its ``pairwise_sum``: a run of
    more than 128 values is split in two at half its length rounded down to a multiple of 8 and the halves'
    sums added; a shorter run is _block_sum). Without recursion (numba's cache does not keep recursive
    functions): the halves are visited depth first, their sums on a stack."""
    lows = np.empty(64, np.int64)
    sizes = np.empty(64, np.int64)
    stage = np.zeros(64, np.int64)  # 0: left half next, 1: right half next, 2: both summed
    sums = np.empty(64)
    lows[0], sizes[0] = lo, n
    top, held = 0, 0
    while top >= 0:
        m = sizes[top]
        if m <= 128 or stage[top] == 2:
            if m <= 128:
                sums[held] = _block_sum(a, lows[top], m)
                held += 1
            else:
                held -= 1
                sums[held - 1] = sums[held - 1] + sums[held]
            top -= 1
            continue
        half = m // 2
        half -= half % 8
        lows[top + 1], sizes[top + 1], stage[top + 1] = (lows[top], half, 0) if stage[top] == 0 else (lows[top] + half, m - half, 0)
        stage[top] += 1
        top += 1
    return sums[0]


@nb.njit(cache=True, inline="always", error_model="numpy")
def _block_sum(a, lo, n):
    """numpy's sum of a run of at most 128 values a[lo : lo + n]: fewer than 8 one after another; else 8
    running sums combined as ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7)), then the rest one by one."""
    if n < 8:
        res = 0.0
        for i in range(lo, lo + n):
            res += a[i]
        return res
    r0, r1, r2, r3, r4, r5, r6, r7 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3], a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    while i < n - n % 8:
        j = lo + i
        r0, r1, r2, r3 = r0 + a[j], r1 + a[j + 1], r2 + a[j + 2], r3 + a[j + 3]
        r4, r5, r6, r7 = r4 + a[j + 4], r5 + a[j + 5], r6 + a[j + 6], r7 + a[j + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res
