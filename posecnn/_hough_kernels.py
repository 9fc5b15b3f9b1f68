"""numba kernels of posecnn.hough's loops over pixels x centres (imported only where numba is installed).

Compiled on first use with ``cache=True`` (the machine code is kept in __pycache__ beside this file, or in
numba's user cache where that folder is read-only); serial (a parallel kernel's second thread spin-waits,
doubling the CPU time on a 2-core machine). Every kernel computes what the torch path computes, with the
same float32 operations in the same order (no fastmath, so no fused multiply-adds and no reordered sums),
so its results are the torch path's bit for bit:

- the inlier test needs the distance's square root as torch computes it (torch's float32 root is not the
  correctly rounded one), so it is two kernels around one torch root: ``squared_distances`` writes each
  (pixel, centre) pair's squared distance, the caller takes the root in place, ``choose_centres`` decides;
- ``line_sums`` adds each centre's line terms in pixel order (index_add's order), float32;
- ``window_counts`` counts each pixel's window in the canvas directly (no box sums over the whole grid);
- ``walk_votes`` walks each ray's steps inside the grid (no steps past the exit, no sort by length).

Arrays: pixel columns are (N,) float32; centre ids (J, N) int64, row j the j-th centre each of the first
``ns[j]`` pixels may take (``ns`` non-increasing); centre coordinates (R,) float32.
"""

from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(cache=True, error_model="numpy")
def squared_distances(u, v, cx, cy, ids, ns, out):
    """``out[j, i]`` = the float32 squared distance from pixel i (``u``, ``v``) to centre ``ids[j, i]``, for the
    first ``ns[j]`` pixels of each row j (the rest left as they are): (cx - u)^2 + (cy - v)^2, summed x, y."""
    for j in range(ids.shape[0]):
        for i in range(ns[j]):
            c = ids[j, i]
            dx = cx[c] - u[i]
            dy = cy[c] - v[i]
            out[j, i] = dx * dx + dy * dy


@nb.njit(cache=True, error_model="numpy")
def choose_centres(u, v, nx, ny, cx, cy, ids, ns, dist, inlier_cos, half, tiny):
    """(N,) int64 the centre each pixel is an inlier of, -1 for none: of its centres (row by row), the nearest
    (``dist``: (J, N) float32 distances) that its direction (``nx``, ``ny``) points at within ``inlier_cos``
    or that lies within ``half`` (0.5) px, the first of equals. The cosine is (dx nx + dy ny) / max(dist,
    ``tiny``). The thresholds are float32, compared in float32."""
    n = u.shape[0]
    best = np.full(n, -1, np.int64)
    for i in range(n):
        near = np.float32(np.inf)
        for j in range(ids.shape[0]):
            if i >= ns[j]:
                break
            c = ids[j, i]
            dx = cx[c] - u[i]
            dy = cy[c] - v[i]
            d = dist[j, i]
            cos = (dx * nx[i] + dy * ny[i]) / max(d, tiny)
            ok = cos > inlier_cos or d < half
            if ok and (j == 0 or d < near):
                best[i] = c
                near = d
    return best


@nb.njit(cache=True, error_model="numpy")
def line_sums(owner, lines, k):
    """((k, 5) float32 the sums of the (N, 5) float32 ``lines`` of each centre's pixels, in pixel order;
    (k,) int64 their numbers). ``owner``: (N,) int64 the centre of each pixel, -1 for none."""
    sums = np.zeros((k, lines.shape[1]), np.float32)
    counts = np.zeros(k, np.int64)
    for i in range(owner.shape[0]):
        o = owner[i]
        if o >= 0:
            counts[o] += 1
            for c in range(lines.shape[1]):
                sums[o, c] += lines[i, c]
    return sums, counts


@nb.njit(cache=True, error_model="numpy")
def window_counts(pos, layer, r, full, cells):
    """(M,) int64 for each of the M pixels at canvas cells ``pos`` ((M,) int64, distinct, each at least r rows
    and columns inside a grid of rows of ``full`` cells, ``cells`` in all), the number of them with its
    ``layer`` ((M,) int64 >= 0) in its window (2 r + 1 cells square), itself included."""
    grid = np.zeros(cells, np.int32)
    m = pos.shape[0]
    for i in range(m):
        grid[pos[i]] = layer[i] + 1
    out = np.empty(m, np.int64)
    for i in range(m):
        mark = layer[i] + 1
        k = 0
        for dr in range(-r, r + 1):
            row = pos[i] + dr * full
            for dc in range(-r, r + 1):
                if grid[row + dc] == mark:
                    k += 1
        out[i] = k
    return out


@nb.njit(cache=True, error_model="numpy")
def walk_votes(sx, sy, nx, ny, base, steps, t, wc, cells):
    """(cells,) float32 vote counts: ray i (start (``sx``, ``sy``), direction (``nx``, ``ny``), cell units,
    float32) adds one to cell ``base[i] + x + wc y`` at each of its first ``steps[i]`` steps ``t`` ((S,)
    float32), x and y the truncated float32 ``s + t n``; cells outside [0, ``cells``) are not counted."""
    counts = np.zeros(cells, np.float32)
    for i in range(sx.shape[0]):
        for k in range(steps[i]):
            x = np.int64(np.int32(sx[i] + t[k] * nx[i]))
            y = np.int64(np.int32(sy[i] + t[k] * ny[i]))
            at = x + wc * y + base[i]
            if 0 <= at < cells:
                counts[at] += 1.0
    return counts


@nb.njit(cache=True, error_model="numpy")
def class_distances(busy, starts, first, count, centre_ids, u, v, cx, cy, out):
    """``squared_distances`` for the pixels of the classes ``busy`` ((B,) int64 slots): class s holds pixels
    ``starts[s]:starts[s + 1]`` and may take the centres ``centre_ids[first[s]: first[s] + count[s]]``;
    ``out[p, j]``: pixel p's squared distance to its class's j-th centre ((P, J) float32)."""
    for s in busy:
        for p in range(starts[s], starts[s + 1]):
            for j in range(count[s]):
                c = centre_ids[first[s] + j]
                dx = cx[c] - u[p]
                dy = cy[c] - v[p]
                out[p, j] = dx * dx + dy * dy


@nb.njit(cache=True, error_model="numpy")
def class_owners(busy, starts, first, count, centre_ids, rank, u, v, nx, ny, cx, cy, dist, inlier_cos, half,
                 tiny, pos, all_counts, r, full, grid, min_agreement, owner, lines):
    """One pass of the joint refinement over the pixels of the classes ``busy`` (as ``class_distances``;
    ``dist``: its distances, rooted): each pixel's centre as ``choose_centres`` chooses it, less the strays
    (inliers whose window, ``window_counts``' with ``rank`` (R,) as the layer, holds less than
    ``min_agreement`` of the (P,) ``all_counts`` pixels of their class), written into ``owner`` (P,) int64.
    ``grid``: zeros of the canvas's size (integers), left zero. Returns ((C,) int64 the pixels of each class
    whose owner changed, the centres' ``line_sums`` over the new owners (pixel order), their inlier counts)."""
    k = cx.shape[0]
    fresh = np.full(starts[-1], -1, np.int64)
    for s in busy:  # the inlier test
        ids = centre_ids[first[s]: first[s] + count[s]]
        ccx, ccy = cx[ids], cy[ids]
        for p in range(starts[s], starts[s + 1]):
            near = np.float32(np.inf)
            best = -1
            up, vp, nxp, nyp = u[p], v[p], nx[p], ny[p]
            for j in range(ids.shape[0]):
                dx = ccx[j] - up
                dy = ccy[j] - vp
                d = dist[p, j]
                cos = (dx * nxp + dy * nyp) / max(d, tiny)
                if (cos > inlier_cos or d < half) and (j == 0 or d < near):
                    best = ids[j]
                    near = d
            fresh[p] = best
            if best >= 0:
                grid[pos[p]] = rank[best] + 1
    stray = np.zeros(starts[-1], np.bool_)
    for s in busy:  # the strays, counted with every inlier marked
        for p in range(starts[s], starts[s + 1]):
            if fresh[p] >= 0:
                mark = rank[fresh[p]] + 1
                n = 0
                for dr in range(-r, r + 1):
                    row = pos[p] + dr * full
                    for dc in range(-r, r + 1):
                        n += grid[row + dc] == mark
                stray[p] = np.float32(n) / np.float32(all_counts[p]) < min_agreement
    changed = np.zeros(starts.shape[0] - 1, np.int64)
    sums = np.zeros((k, lines.shape[1]), np.float32)
    inliers = np.zeros(k, np.int64)
    for s in busy:
        for p in range(starts[s], starts[s + 1]):
            if fresh[p] >= 0:
                grid[pos[p]] = 0
                if stray[p]:
                    fresh[p] = -1
            o = fresh[p]
            if o != owner[p]:
                changed[s] += 1
                owner[p] = o
            if o >= 0:
                inliers[o] += 1
                for c in range(lines.shape[1]):
                    sums[o, c] += lines[p, c]
    return changed, sums, inliers


@nb.njit(cache=True, error_model="numpy")
def candidate_distances(idx, mine, moving, u, v, cx, cy, out):
    """``out[i]`` = the float32 squared distance from pixel ``idx[i]`` to its candidate centre ``mine[i]``
    ((M,) int64 each), for the pixels whose candidate is ``moving`` ((L,) bool); the others left as they are."""
    for i in range(idx.shape[0]):
        c = mine[i]
        if moving[c]:
            dx = cx[c] - u[idx[i]]
            dy = cy[c] - v[idx[i]]
            out[i] = dx * dx + dy * dy


@nb.njit(cache=True, error_model="numpy")
def candidate_owners(idx, mine, moving, u, v, nx, ny, cx, cy, dist, inlier_cos, half, tiny, owner, lines):
    """One round of the search's refinement over the pixels ``idx`` whose candidate ``mine`` is ``moving``
    (``candidate_distances``' arrays; ``dist`` rooted): each pixel an inlier of its candidate or not
    (``choose_centres`` with one centre), written into ``owner`` ((M,) int64, -1 for none). Returns ((L,) bool
    the candidates whose inliers changed, the moving candidates' ``line_sums`` over their new inliers (pixel
    order), their inlier counts)."""
    k = cx.shape[0]
    changed = np.zeros(k, np.bool_)
    sums = np.zeros((k, lines.shape[1]), np.float32)
    inliers = np.zeros(k, np.int64)
    for i in range(idx.shape[0]):
        c = mine[i]
        if not moving[c]:
            continue
        p = idx[i]
        dx = cx[c] - u[p]
        dy = cy[c] - v[p]
        d = dist[i]
        cos = (dx * nx[p] + dy * ny[p]) / max(d, tiny)
        o = c if cos > inlier_cos or d < half else -1
        if o != owner[i]:
            changed[c] = True
            owner[i] = o
        if o >= 0:
            inliers[o] += 1
            for m in range(lines.shape[1]):
                sums[o, m] += lines[p, m]
    return changed, sums, inliers
