"""numba kernels of ycbvideo.geometry.nearest (imported only where numba is installed).

Compiled on first use with ``cache=True`` (the machine code is kept in __pycache__ beside this file, or in
numba's user cache where that folder is read-only). The squared distances are summed x, y, z in that order
without fused multiply-adds (numba's default, no fastmath), as scipy's cKDTree sums them.
"""

from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(cache=True, parallel=True)
def cell_of(q, origin, side, dims, used):
    """(Q,) int64 fine cell index of each query (-1 outside the grid); marks the used cells."""
    out = np.empty(q.shape[0], np.int64)
    for i in nb.prange(q.shape[0]):
        ix = np.floor((q[i, 0] - origin[0]) / side)
        iy = np.floor((q[i, 1] - origin[1]) / side)
        iz = np.floor((q[i, 2] - origin[2]) / side)
        # written so that a NaN coordinate (every comparison false) falls outside
        if 0 <= ix < dims[0] and 0 <= iy < dims[1] and 0 <= iz < dims[2]:
            c = (int(ix) * dims[1] + int(iy)) * dims[2] + int(iz)
            out[i] = c
            used[c] = True
        else:
            out[i] = -1
    return out


@nb.njit(cache=True, parallel=True)
def candidates(cells, origin, side, pool, pool_start, pool_len):
    """Candidate lists of cells (C x 3 integer coordinates of side ``side``) from rows of ``pool``.

    Cell i draws from pool[pool_start[i] : pool_start[i] + pool_len[i]]. Returns (start, length,
    points): cell i's candidates are points[start[i] : start[i] + length[i]] (contiguous copies).
    """
    n = cells.shape[0]
    # half side grown by a hair: rounding can leave a query 1e-17 outside its reconstructed cell, and a
    # larger box only adds candidates
    h = 0.5 * side * (1.0 + 1e-9) + 1e-15
    bound = np.empty(n)
    count = np.empty(n, np.int64)
    for i in nb.prange(n):
        m0 = origin[0] + (cells[i, 0] + 0.5) * side
        m1 = origin[1] + (cells[i, 1] + 0.5) * side
        m2 = origin[2] + (cells[i, 2] + 0.5) * side
        a, b = pool_start[i], pool_start[i] + pool_len[i]
        u = np.inf
        for j in range(a, b):  # the smallest squared distance to the cell's farthest corner
            e0 = abs(pool[j, 0] - m0) + h
            e1 = abs(pool[j, 1] - m1) + h
            e2 = abs(pool[j, 2] - m2) + h
            u = min(u, e0 * e0 + e1 * e1 + e2 * e2)
        k = 0
        for j in range(a, b):
            e0 = max(abs(pool[j, 0] - m0) - h, 0.0)
            e1 = max(abs(pool[j, 1] - m1) - h, 0.0)
            e2 = max(abs(pool[j, 2] - m2) - h, 0.0)
            if e0 * e0 + e1 * e1 + e2 * e2 <= u:
                k += 1
        bound[i] = u
        count[i] = k
    start = np.zeros(n, np.int64)
    for i in range(1, n):
        start[i] = start[i - 1] + count[i - 1]
    total = start[n - 1] + count[n - 1] if n else 0
    points = np.empty((total, 3))
    for i in nb.prange(n):
        m0 = origin[0] + (cells[i, 0] + 0.5) * side
        m1 = origin[1] + (cells[i, 1] + 0.5) * side
        m2 = origin[2] + (cells[i, 2] + 0.5) * side
        k = start[i]
        for j in range(pool_start[i], pool_start[i] + pool_len[i]):
            e0 = max(abs(pool[j, 0] - m0) - h, 0.0)
            e1 = max(abs(pool[j, 1] - m1) - h, 0.0)
            e2 = max(abs(pool[j, 2] - m2) - h, 0.0)
            if e0 * e0 + e1 * e1 + e2 * e2 <= bound[i]:
                points[k, 0] = pool[j, 0]
                points[k, 1] = pool[j, 1]
                points[k, 2] = pool[j, 2]
                k += 1
    return start, count, points


@nb.njit(cache=True, parallel=True)
def answer(q, cell, start, length, points, out):
    """out[i] = distance from q[i] to the nearest of its cell's candidates (queries inside the grid)."""
    for i in nb.prange(q.shape[0]):
        c = cell[i]
        if c < 0:
            continue
        q0, q1, q2 = q[i, 0], q[i, 1], q[i, 2]
        best = np.inf
        for j in range(start[c], start[c] + length[c]):
            d0 = q0 - points[j, 0]
            d1 = q1 - points[j, 1]
            d2 = q2 - points[j, 2]
            best = min(best, d0 * d0 + d1 * d1 + d2 * d2)
        out[i] = np.sqrt(best)
