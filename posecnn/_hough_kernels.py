"""numba kernels of posecnn.hough's loops over pixels x centres (imported only where numba is installed).

Compiled on first use with ``cache=True`` (the machine code is kept in __pycache__ beside this file, or in
numba's user cache where that folder is read-only); serial (a parallel kernel's second thread spin-waits,
doubling the CPU time on a 2-core machine). Every kernel computes what the torch path computes, with the
same float32 operations in the same order (no fastmath, so no fused multiply-adds and no reordered sums),
so its results are the torch path's bit for bit:

- the inlier test takes each (pixel, centre) pair's distance as the correctly rounded float32 root of
  (cx - u)^2 + (cy - v)^2 (float32 products and sum), as the torch path does (``hough._rounded_root``):
  a pixel is an inlier of the nearest of its centres whose direction it points at,
  ``(dx nx + dy ny) / max(dist, tiny) > inlier_cos``, or that lies within ``half`` px (the first of equals);
- the owners' line terms (each centre's least-squares ray intersection) are summed in pixel order
  (index_add's order), float32, in the same pass, and ``solve_lines`` moves the centres with the torch
  solve's float32 operations;
- ``window_counts`` counts the pixels' windows in the canvas as sums of row sums at the pixels only (no
  box sums over the whole grid);
- the kernels that read windows take the window as ``window``, the tuple of its offsets (0, 1, .., 2 r):
  its length is part of the type, so each window size is compiled on its own with its loops unrolled
  (the stray count 1.35x faster than over ``range(-r, r + 1)``);
- ``walk_votes`` walks each ray's steps inside the grid (no steps past the exit, no sort by length);
- ``label_sizes`` and ``class_pixels`` find the labelled pixels id by id (a bucket per id in raster order:
  the stable sort's order), ``candidate_pixels``, ``claim_tallies`` and ``claim_sets`` the search's pixel
  sets over the stretches of the classes concerned (a class's pixels are one stretch), ``unclaim`` updates
  the free pixels' window counts around the pixels claimed.

The thresholds are float32 and compared in float32 (as numpy and torch compare float32 arrays with a
Python float). A loop that tests and one that stores and sums are kept apart (separate loops or
functions): fused, LLVM compiled them 2-4x slower here.
"""

from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(cache=True, error_model="numpy")
def window_counts(pos, window, full, grid):
    """(M,) int64 for each of the M pixels at canvas cells ``pos`` ((M,) int64, distinct, each at least r rows
    and columns inside ``grid``, rows of ``full`` cells), the number of them in its window (``window``: the
    offsets 0..2 r), itself included: each pixel adds one to the 2 r + 1 cells of its row around it, and a
    pixel's count is the sum of the 2 r + 1 cells of its column around it (15 steps a pixel where reading the
    window takes 25). ``grid``: zeros (integers holding 2 r + 1), left zero."""
    m, r = pos.shape[0], len(window) // 2
    for i in range(m):
        for dc in window:
            grid[pos[i] + dc - r] += 1
    out = np.empty(m, np.int64)
    for i in range(m):
        k = 0
        for dr in window:
            k += grid[pos[i] + (dr - r) * full]
        out[i] = k
    for i in range(m):
        for dc in window:
            grid[pos[i] + dc - r] = 0
    return out


@nb.njit(cache=True, error_model="numpy")
def unclaim(pos, gone, window, full, grid, counts):
    """``counts`` ((P,) int64, each free pixel's number of free pixels of its class in its window) after the
    pixels ``gone`` ((G,) int64, indices) were claimed: each free pixel loses one for each pixel gone in its
    window, the pixels gone go to 0; what counting the windows anew gives, at the cost of the windows of the
    pixels gone. ``pos``: (P,) int64 the pixels' canvas cells (rows of ``full``); ``window``: the window's
    offsets 0..2 r; ``grid``: (canvas,) int32 i + 1 at each free pixel i's cell, else 0, kept from call to
    call: the pixels gone leave it first."""
    r = len(window) // 2
    for q in gone:
        grid[pos[q]] = 0
    for q in gone:
        corner = pos[q] - r * full - r
        for dr in window:
            row = corner + dr * full
            for dc in window:
                j = grid[row + dc]
                if j > 0:
                    counts[j - 1] -= 1
    for q in gone:
        counts[q] = 0


@nb.njit(cache=True, error_model="numpy")
def walk_votes(sx, sy, nx, ny, base, steps, t, wc, cells):
    """(cells,) float32 vote counts: ray i (start (``sx``, ``sy``), direction (``nx``, ``ny``), cell units,
    float32) adds one to cell ``base[i] + x + wc y`` at each of its first ``steps[i]`` steps ``t`` ((S,)
    float32), x and y the truncated float32 ``s + t n``; cells outside [0, ``cells``) are not counted."""
    counts = np.zeros(cells, np.int32)  # integer counts: 4x faster here than adding float32 ones
    for i in range(sx.shape[0]):
        x0, y0, dx, dy, b = sx[i], sy[i], nx[i], ny[i], base[i]
        for k in range(steps[i]):
            at = b + np.int32(x0 + t[k] * dx) + wc * np.int32(y0 + t[k] * dy)
            if 0 <= at < cells:
                counts[at] += 1
    return counts.astype(np.float32)


@nb.njit(cache=True, error_model="numpy")
def class_owners(busy, starts, first, count, centre_ids, rank, u, v, nx, ny, cx, cy, inlier_cos, half,
                 tiny, pos, all_counts, window, full, grid, min_agreement, owner, lines, scratch):
    """One pass of the joint refinement over the pixels of the classes ``busy`` ((B,) int64 slots; class s
    holds pixels ``starts[s]:starts[s + 1]`` and may take the centres ``centre_ids[first[s]: first[s] +
    count[s]]`` of the (R,) float32 ``cx``, ``cy``): each pixel's centre (the inlier test above), less the strays
    (inliers whose window holds fewer inliers of their centre than ``min_agreement`` of the (P,)
    ``all_counts`` pixels of their class; ``rank``: (R,) each centre's place in its class, the mark of its
    inliers in ``grid``; ``window``: the window's offsets 0..2 r), written into ``owner`` (P,) int64.
    ``grid``: zeros of the canvas's size (integers), left zero. ``scratch``: (P,) int32, float32 and bool
    arrays for the passes' own use (their contents ignored: each pass writes the busy classes' stretches
    before it reads them), allocated once for a frame's passes. Returns ((C,) int64 the pixels of each class
    whose owner changed, (R, 5) float32 the sums of the (P, 5) ``lines`` over each centre's new inliers
    (pixel order), (R,) int64 their numbers).
    The test, the stray count and the settling (with the line sums) are functions of their own: fused into
    one loop, LLVM compiled them 1.5-4x slower."""
    fresh, near, stray = scratch
    _class_inliers(busy, starts, first, count, centre_ids, rank, u, v, nx, ny, cx, cy, inlier_cos, half, tiny,
                   pos, grid, fresh, near)  # every inlier marked, then the strays counted
    _strays(busy, starts, fresh, pos, all_counts, window, full, grid, min_agreement, stray)
    return _settle(busy, starts, fresh, stray, pos, grid, owner, lines, cx.shape[0])


@nb.njit(cache=True, error_model="numpy")
def _settle(busy, starts, fresh, stray, pos, grid, owner, lines, k):
    """The inliers less the strays into ``owner``, their marks cleared: ((C,) int64 the owners changed per
    class, (k, 5) float32 the sums of the ``lines`` of each centre's pixels among the classes ``busy``, in
    pixel order, (k,) int64 their numbers)."""
    changed = np.zeros(starts.shape[0] - 1, np.int64)
    sums = np.zeros((k, lines.shape[1]), np.float32)
    inliers = np.zeros(k, np.int64)
    for s in busy:
        for p in range(starts[s], starts[s + 1]):
            if fresh[p] >= 0:
                grid[pos[p]] = 0
            o = -1 if stray[p] else fresh[p]
            if o != owner[p]:
                changed[s] += 1
                owner[p] = o
            if o >= 0:
                inliers[o] += 1
                _add_line(sums, o, lines, p)
    return changed, sums, inliers


@nb.njit(cache=True, error_model="numpy", inline="always")
def _add_line(sums, o, lines, p):
    """Row p of the (P, 5) ``lines`` added to row o of ``sums`` (the 5 terms written out: a loop over the
    columns ran 1.6x slower)."""
    sums[o, 0] += lines[p, 0]
    sums[o, 1] += lines[p, 1]
    sums[o, 2] += lines[p, 2]
    sums[o, 3] += lines[p, 3]
    sums[o, 4] += lines[p, 4]


@nb.njit(cache=True, error_model="numpy")
def _class_inliers(busy, starts, first, count, centre_ids, rank, u, v, nx, ny, cx, cy, inlier_cos, half, tiny,
                   pos, grid, fresh, near):
    """Over the busy classes' pixels, into (P,) ``fresh`` (int32) ``class_owners``' inlier test, -1: none, and
    each inlier's canvas cell in ``grid`` marked with its centre's rank + 1 (``near``: (P,) float32 room for
    the distances). Centre after centre over a class's pixels (loops without branches, which LLVM vectorises:
    3x faster here than pixel after pixel); a class's first centre writes every pixel of its stretch."""
    for s in busy:
        a, b = starts[s], starts[s + 1]
        for j in range(count[s]):
            c = centre_ids[first[s] + j]
            _nearer_inliers(u[a:b], v[a:b], nx[a:b], ny[a:b], cx[c], cy[c], np.int32(c), j == 0, inlier_cos, half,
                            tiny, fresh[a:b], near[a:b])
        for p in range(a, b):
            if fresh[p] >= 0:
                grid[pos[p]] = rank[fresh[p]] + 1


@nb.njit(cache=True, error_model="numpy")
def _nearer_inliers(u, v, nx, ny, ccx, ccy, c, first, inlier_cos, half, tiny, best, near):
    """One centre (ccx, ccy) of id ``c`` (int32) tested against the (n,) pixels: where it is an inlier's
    centre and nearer than ``near`` (any distance for the ``first`` centre: ``near`` then written),
    ``best`` = c and ``near`` = its distance, in place ((n,) int32, (n,) float32)."""
    if first:
        for p in range(u.shape[0]):
            ok, d = _inlier(ccx - u[p], ccy - v[p], nx[p], ny[p], inlier_cos, half, tiny)
            near[p] = d if ok else np.float32(np.inf)
            best[p] = c if ok else np.int32(-1)
    else:
        for p in range(u.shape[0]):
            ok, d = _inlier(ccx - u[p], ccy - v[p], nx[p], ny[p], inlier_cos, half, tiny)
            ok &= d < near[p]
            near[p] = d if ok else near[p]
            best[p] = c if ok else best[p]


@nb.njit(cache=True, error_model="numpy")
def _strays(busy, starts, fresh, pos, all_counts, window, full, grid, min_agreement, stray):
    """Into (P,) bool ``stray``, over the busy classes' pixels: the inliers (``fresh`` >= 0) whose window
    (``window``: its offsets 0..2 r) in ``grid`` (each inlier marked with its centre's rank + 1) holds less
    than ``min_agreement`` of ``all_counts`` marks of its own (the float32 share n / all below it); False for
    the other pixels. The share grows with n: each pixel's count stops, row by row, at the least n that is no
    stray (a table by ``all``)."""
    side = len(window)
    r = side // 2
    enough = np.empty(side * side + 1, np.int64)  # the least n whose share reaches min_agreement, per all
    for a in range(side * side + 1):
        n = 0
        while n <= a and np.float32(n) / np.float32(max(a, 1)) < min_agreement:
            n += 1
        enough[a] = n
    for s in busy:
        for p in range(starts[s], starts[s + 1]):
            stray[p] = False
            if fresh[p] >= 0:
                mark, need = grid[pos[p]], enough[all_counts[p]]  # its own mark, in the grid's type
                corner, n = pos[p] - r * full - r, 0
                for dr in range(side):
                    row = corner + dr * full
                    for dc in window:
                        n += grid[row + dc] == mark
                    if n >= need:
                        break
                stray[p] = n < need


@nb.njit(cache=True, error_model="numpy")
def candidate_owners(idx, mine, moving, u, v, nx, ny, cx, cy, inlier_cos, half, tiny, owner, lines):
    """One round of the search's refinement over the pixels ``idx`` ((M,) int64), those whose candidate
    ``mine`` ((M,) int64) is ``moving`` ((L,) bool): each pixel an inlier of its candidate (of the (L,) float32
    centres ``cx``, ``cy``) or not (the inlier test above), written into ``owner`` ((M,) int32, -1 for none).
    ``u``, ``v``, ``nx``, ``ny`` ((M,) float32) are the pixels' own (``rays_at``), ``lines`` (P, 5) float32
    every pixel's. Returns ((L,) bool the candidates whose inliers changed, (L, 5) float32 the moving
    candidates' sums of the ``lines`` over their new inliers (pixel order), (L,) int64 their numbers)."""
    changed = _test_candidates(mine, moving, u, v, nx, ny, cx, cy, inlier_cos, half, tiny, owner)
    k = cx.shape[0]
    sums = np.zeros((k, lines.shape[1]), np.float32)
    inliers = np.zeros(k, np.int64)
    i, m = 0, mine.shape[0]
    while i < m:  # run after run of one candidate, apart from the test (inline, 4x slower)
        c, e = mine[i], i + 1
        while e < m and mine[e] == c:
            e += 1
        if moving[c]:
            inliers[c] += _run_line_sums(idx[i:e], owner[i:e], c, lines, sums[c])
        i = e
    return changed, sums, inliers


@nb.njit(cache=True, error_model="numpy")
def _run_line_sums(idx, owner, c, lines, out):
    """The number of the pixels ``idx`` whose ``owner`` is c; their (P, 5) ``lines`` added to the (5,) ``out``
    in their order (float32, in registers)."""
    a, b, d, e, f = out[0], out[1], out[2], out[3], out[4]
    n = 0
    for i in range(idx.shape[0]):
        if owner[i] == c:
            p = idx[i]
            a, b, d, e, f = a + lines[p, 0], b + lines[p, 1], d + lines[p, 2], e + lines[p, 3], f + lines[p, 4]
            n += 1
    out[0], out[1], out[2], out[3], out[4] = a, b, d, e, f
    return n


@nb.njit(cache=True, error_model="numpy")
def _test_candidates(mine, moving, u, v, nx, ny, cx, cy, inlier_cos, half, tiny, owner):
    """``candidate_owners``' inlier test, into ``owner``; (L,) bool the candidates whose inliers changed. Run
    after run of pixels with the same candidate (the search's order: one run each), each run a loop without
    branches (vectorised: 5x faster here than pixel after pixel); any order is right."""
    changed = np.zeros(cx.shape[0], np.bool_)
    i, m = 0, mine.shape[0]
    while i < m:
        c, e = mine[i], i + 1
        while e < m and mine[e] == c:
            e += 1
        if moving[c]:
            changed[c] = _test_run(u[i:e], v[i:e], nx[i:e], ny[i:e], cx[c], cy[c], np.int32(c), inlier_cos, half,
                                   tiny, owner[i:e])
        i = e
    return changed


@nb.njit(cache=True, error_model="numpy")
def _test_run(u, v, nx, ny, ccx, ccy, c, inlier_cos, half, tiny, owner):
    """The (n,) pixels tested against one candidate (ccx, ccy) of id ``c``: ``owner`` ((n,) int32) c or -1,
    in place; whether any changed."""
    changed = 0
    for p in range(u.shape[0]):
        ok, _ = _inlier(ccx - u[p], ccy - v[p], nx[p], ny[p], inlier_cos, half, tiny)
        o = c if ok else np.int32(-1)
        changed |= o != owner[p]
        owner[p] = o
    return changed != 0


@nb.njit(cache=True, error_model="numpy")
def rays_at(idx, u, v, nx, ny):
    """The (M,) float32 ``u``, ``v``, ``nx``, ``ny`` of the pixels ``idx`` ((M,) int64), gathered in one pass."""
    m = idx.shape[0]
    ou, ov, onx, ony = np.empty(m, u.dtype), np.empty(m, v.dtype), np.empty(m, nx.dtype), np.empty(m, ny.dtype)
    for i in range(m):
        p = idx[i]
        ou[i], ov[i], onx[i], ony[i] = u[p], v[p], nx[p], ny[p]
    return ou, ov, onx, ony


@nb.njit(cache=True, error_model="numpy")
def solve_lines(sums, counts, cx, cy, which, tol):
    """The centres ``which`` ((K,) bool) of (K,) float32 ``cx``, ``cy`` moved in place to the least-squares
    intersection of their rays: from the (K, 5) float32 sums (a, b, d, e, f) of their line terms and their
    (K,) int64 numbers, (d e - b f, a f - b e) / (a d - b^2) where the determinant exceeds ``tol`` (float32
    1e-3) n^2 (n at least 1), else kept: posecnn.hough._solved_lines in the same float32 operations."""
    for k in range(cx.shape[0]):
        if not which[k]:
            continue
        a, b, d, e, f = sums[k, 0], sums[k, 1], sums[k, 2], sums[k, 3], sums[k, 4]
        n = max(np.float32(counts[k]), np.float32(1.0))
        det = a * d - b * b
        if det > tol * (n * n):
            cx[k] = (d * e - b * f) / det
            cy[k] = (a * f - b * e) / det


@nb.njit(cache=True, error_model="numpy", inline="always")
def _inlier(dx, dy, nxp, nyp, inlier_cos, half, tiny):
    """(whether a pixel at offset (dx, dy) from a centre, direction (nxp, nyp), is its inlier: ``(dx nxp + dy
    nyp) / max(dist, tiny) > inlier_cos`` or ``dist < half``; dist) in float32, dist the correctly rounded
    root. No branches (the caller's loop vectorises)."""
    d = np.sqrt(dx * dx + dy * dy)
    dd = d if d > tiny else tiny
    return (d < half) | ((dx * nxp + dy * nyp) / dd > inlier_cos), d


@nb.njit(cache=True, error_model="numpy")
def label_sizes(label):
    """(n,) int64 the number of pixels of each id 0..n-1 among the positive entries of the (HW,) integer
    ``label``, n = its largest id + 1 (0 where none is positive)."""
    top = 0
    for i in range(label.shape[0]):
        top = max(top, label[i])
    sizes = np.zeros(top + 1 if top > 0 else 0, np.int64)
    for i in range(label.shape[0]):
        if label[i] > 0:
            sizes[label[i]] += 1
    return sizes


@nb.njit(cache=True, error_model="numpy")
def class_pixels(label, wanted, first, maps, k_step, i_step, min_pixels, shortest):
    """The pixels of the ids ``wanted`` ((n,) bool) whose direction has a length above ``shortest`` (float32),
    ids with fewer than ``min_pixels`` of them left out: (wanted ids (C,) bool over the n, (M,) int64 their
    pixels (raster index), id after id in raster order; (M,) float32 nx, ny (the unit direction) and Tz;
    (M,) int64 each pixel's slot 0..C-1; (C,) int64 each slot's pixels). Channel k of pixel i is at
    ``maps[k * k_step + i * i_step]`` (float32), id c's nx, ny, Tz at channels ``first[c]`` ((n,) int64) and the
    two after it; the length is the correctly rounded float32 root of the float32 nx^2 + ny^2, and the
    directions are divided by it in float32."""
    n = wanted.shape[0]
    good = np.zeros(n, np.int64)
    for i in range(label.shape[0]):
        c = label[i]
        if 0 < c < n and wanted[c]:
            at = first[c] * k_step + i * i_step
            if np.sqrt(maps[at] * maps[at] + maps[at + k_step] * maps[at + k_step]) > shortest:
                good[c] += 1
    keep = np.zeros(n, np.bool_)
    slot_of = np.full(n, -1, np.int64)
    start = np.zeros(n, np.int64)
    total, slots = 0, 0
    for c in range(n):
        if wanted[c] and good[c] >= min_pixels:
            keep[c] = True
            slot_of[c] = slots
            start[c] = total
            total += good[c]
            slots += 1
    flat = np.empty(total, np.int64)
    nx, ny, depth = np.empty(total, np.float32), np.empty(total, np.float32), np.empty(total, np.float32)
    slot, counts = np.empty(total, np.int64), np.zeros(slots, np.int64)
    for i in range(label.shape[0]):
        c = label[i]
        if 0 < c < n and keep[c]:
            at = first[c] * k_step + i * i_step
            x, y = maps[at], maps[at + k_step]
            norm = np.sqrt(x * x + y * y)
            if norm > shortest:
                j = start[c]
                start[c] += 1
                flat[j], nx[j], ny[j], depth[j] = i, x / norm, y / norm, maps[at + 2 * k_step]
                slot[j] = slot_of[c]
                counts[slot_of[c]] += 1
    return keep, flat, nx, ny, depth, slot, counts


@nb.njit(cache=True, error_model="numpy")
def claim_tallies(starts, taken, free, claimed, voter):
    """((T,) int64 the free voters left, (T,) int64 the voters claimed) of each class ``taken`` ((T,) int64
    slots; class s holds the pixels ``starts[s]:starts[s + 1]``); ``free``, ``claimed``, ``voter``: (P,) bool."""
    left, gone = np.zeros(taken.shape[0], np.int64), np.zeros(taken.shape[0], np.int64)
    for k in range(taken.shape[0]):
        for p in range(starts[taken[k]], starts[taken[k] + 1]):
            if voter[p]:
                left[k] += free[p]
                gone[k] += claimed[p]
    return left, gone


@nb.njit(cache=True, error_model="numpy")
def claim_sets(starts, taken, anew, free, claimed, voter):
    """The pixels (ascending indices) of the classes ``taken`` ((T,) int64 slots, ascending): (the voters whose
    votes are counted, the free voters of the classes ``anew`` ((T,) bool) and the claimed ones of the
    others; the claimed pixels)."""
    n = starts[taken[-1] + 1] - starts[taken[0]] if taken.shape[0] else 0
    voters, gone = np.empty(n, np.int64), np.empty(n, np.int64)
    a = c = 0
    for k in range(taken.shape[0]):
        for p in range(starts[taken[k]], starts[taken[k] + 1]):
            if voter[p] and (free[p] if anew[k] else claimed[p]):
                voters[a] = p
                a += 1
            if claimed[p]:
                gone[c] = p
                c += 1
    return voters[:a], gone[:c]


@nb.njit(cache=True, error_model="numpy")
def candidate_pixels(starts, live, free):
    """((M,) int64 the free pixels (``free``: (P,) bool) of the classes ``live`` ((L,) int64 slots, ascending;
    class s holds the pixels ``starts[s]:starts[s + 1]``), ascending; (M,) int64 each one's place in
    ``live``)."""
    n = 0
    for k in range(live.shape[0]):
        n += starts[live[k] + 1] - starts[live[k]]
    idx, mine = np.empty(n, np.int64), np.empty(n, np.int64)
    m = 0
    for k in range(live.shape[0]):
        for p in range(starts[live[k]], starts[live[k] + 1]):
            if free[p]:
                idx[m] = p
                mine[m] = k
                m += 1
    return idx[:m], mine[:m]


@nb.njit(cache=True, error_model="numpy")
def window_peaks(acc, r, least):
    """(n, H, W) bool the cells of the (n, H, W) float32 accumulators ``acc`` (no NaN) that are the largest of
    their window (2 r + 1 cells square, cut at the borders), above 0 and at least ``least[k]`` ((n,) float32)
    in accumulator k: ``acc >= max_pool2d(acc, 2 r + 1, stride=1, padding=r) & (acc > 0) & (acc >= least)``.
    A cell is a peak where no cell of its window is larger (the test stops at the first)."""
    n, h, w = acc.shape
    out = np.zeros((n, h, w), np.bool_)
    for k in range(n):
        for i in range(h):
            for j in range(w):
                x = acc[k, i, j]
                if not (x > 0 and x >= least[k]):
                    continue
                peak = True
                for a in range(max(i - r, 0), min(i + r + 1, h)):
                    for b in range(max(j - r, 0), min(j + r + 1, w)):
                        if acc[k, a, b] > x:
                            peak = False
                            break
                    if not peak:
                        break
                out[k, i, j] = peak
    return out


@nb.njit(cache=True, error_model="numpy")
def claimed_pixels(n, idx, owner, good):
    """(n,) bool: the pixels ``idx[i]`` ((M,) int64) whose candidate ``owner[i]`` ((M,) int64, -1: none) is
    ``good`` ((L,) bool); the others False."""
    out = np.zeros(n, np.bool_)
    for i in range(idx.shape[0]):
        o = owner[i]
        if o >= 0 and good[o]:
            out[idx[i]] = True
    return out


@nb.njit(cache=True, error_model="numpy")
def group_bounds(group, x, groups, big):
    """((G,), (G,)) the least and the largest of the (N,) ``x`` (no NaN) in each group (``group``: (N,) int64
    0..G-1, G = ``groups``), in ``x``'s dtype; ``big`` and ``-big`` where a group has none."""
    lo, hi = np.empty(groups, x.dtype), np.empty(groups, x.dtype)
    lo[:] = big
    hi[:] = -big
    for i in range(group.shape[0]):
        g = group[i]
        if x[i] < lo[g]:
            lo[g] = x[i]
        if x[i] > hi[g]:
            hi[g] = x[i]
    return lo, hi


@nb.njit(cache=True, error_model="numpy")
def ray_votes(sel, u, v, nx, ny, group, groups, hc, wc, t, cell, margin, half, eps, tiny, hx, hy):
    """(groups hc wc,) float32 the votes of the rays ``sel`` ((M,) int64 indices into the (P,) ``u``, ``v``,
    ``nx``, ``ny``; ray i into grid ``group[i]``), posecnn.hough._vote_grids' in one pass, every scalar in the
    rays' float dtype: each ray starts at ``(p + half + margin) / cell`` (cell units), leaves the grid
    [0, hx] x [0, hy] (``hx = wc - eps``) at t_exit (the nearer of its two exits, a direction's part clamped
    to ``tiny``; ``- eps`` at the low sides), and walks the steps ``t`` ((S,), ascending) below t_exit
    (``walk_votes``)."""
    m = sel.shape[0]
    sx, sy, dx, dy = np.empty(m, u.dtype), np.empty(m, u.dtype), np.empty(m, u.dtype), np.empty(m, u.dtype)
    base, steps = np.empty(m, np.int64), np.empty(m, np.int64)
    for k in range(m):
        i = sel[k]
        x, y, ax, ay = (u[i] + half + margin) / cell, (v[i] + half + margin) / cell, nx[i], ny[i]
        ex = (hx - x) / (ax if ax > tiny else tiny) if ax > 0 else (x - eps) / (-ax if -ax > tiny else tiny)
        ey = (hy - y) / (ay if ay > tiny else tiny) if ay > 0 else (y - eps) / (-ay if -ay > tiny else tiny)
        sx[k], sy[k], dx[k], dy[k] = x, y, ax, ay
        base[k] = group[i] * (hc * wc)
        steps[k] = np.searchsorted(t, min(ex, ey))  # the steps t < t_exit
    return walk_votes(sx, sy, dx, dy, base, steps, t, wc, groups * hc * wc)


@nb.njit(cache=True, error_model="numpy")
def agreements(idx, owner, tile_of, tiles, pos, free_counts, window, full, grid):
    """posecnn.hough._agreements' shares: for each of the ``tiles`` candidates asked (``tile_of``: (L,) int64
    each candidate's tile, -1: not asked), (T,) float32 the lower median and (T,) float32 the least over its
    inliers (the pixels ``idx[i]`` whose ``owner[i]`` it is) of the float32 share n / f: n the inliers of the
    asked candidates in the pixel's window (``window_counts``: one candidate per class), f its
    ``free_counts``. ``pos``: (P,) canvas cells; ``window``: the window's offsets 0..2 r; ``grid``: zeros of
    the canvas's size, left zero. The shares' pairs (n, f) are counted where a table of them per tile stays
    small (2^20 entries in all), else each tile's shares are sorted."""
    m = 0
    for i in range(idx.shape[0]):
        if owner[i] >= 0 and tile_of[owner[i]] >= 0:
            m += 1
    on, tile = np.empty(m, np.int64), np.empty(m, np.int64)
    sizes = np.zeros(tiles, np.int64)
    k = 0
    for i in range(idx.shape[0]):
        if owner[i] >= 0 and tile_of[owner[i]] >= 0:
            on[k], tile[k] = pos[idx[i]], tile_of[owner[i]]
            sizes[tile[k]] += 1
            k += 1
    mine = window_counts(on, window, full, grid)
    most = len(window) ** 2
    median, least = np.zeros(tiles, np.float32), np.zeros(tiles, np.float32)
    if tiles * (most + 1) * (most + 1) > 1 << 20:  # large windows: each tile's shares sorted
        first = np.zeros(tiles + 1, np.int64)
        for j in range(tiles):
            first[j + 1] = first[j] + sizes[j]
        shares, fill, k = np.empty(m, np.float32), first[:-1].copy(), 0
        for i in range(idx.shape[0]):
            if owner[i] >= 0 and tile_of[owner[i]] >= 0:
                shares[fill[tile[k]]] = np.float32(mine[k]) / np.float32(free_counts[idx[i]])
                fill[tile[k]] += 1
                k += 1
        for j in range(tiles):
            if sizes[j]:
                ordered = np.sort(shares[first[j]: first[j + 1]])
                median[j], least[j] = ordered[(sizes[j] - 1) // 2], ordered[0]
        return median, least
    # a share n / f takes few values (0 <= n <= f <= the window's cells): each tile's pairs (n, f) counted,
    # the pairs walked by their float32 share
    pairs = np.zeros((tiles, (most + 1) * (most + 1)), np.int64)
    k = 0
    for i in range(idx.shape[0]):
        if owner[i] >= 0 and tile_of[owner[i]] >= 0:
            pairs[tile[k], mine[k] * (most + 1) + free_counts[idx[i]]] += 1
            k += 1
    value = np.full((most + 1) * (most + 1), np.inf, np.float32)
    for n in range(most + 1):
        for f in range(1, most + 1):
            value[n * (most + 1) + f] = np.float32(n) / np.float32(f)
    order = np.argsort(value)
    for j in range(tiles):
        below, half, seen = 0, (sizes[j] - 1) // 2, False
        for q in order:
            if pairs[j, q]:
                if not seen:
                    least[j], seen = value[q], True
                below += pairs[j, q]
                if below > half:
                    median[j] = value[q]
                    break
    return median, least


@nb.njit(cache=True, error_model="numpy")
def row_tops(a):
    """((L,) float32 the largest of each row of the (L, N) float32 ``a`` (no NaN), (L,) int64 its first place,
    (L,) int64 how many entries equal it)."""
    n_rows = a.shape[0]
    top, at, ties = np.empty(n_rows, np.float32), np.zeros(n_rows, np.int64), np.zeros(n_rows, np.int64)
    for i in range(n_rows):
        best = a[i, 0]
        for j in range(a.shape[1]):
            if a[i, j] > best:
                best, at[i] = a[i, j], j
        n = 0
        for j in range(a.shape[1]):
            n += a[i, j] == best
        top[i], ties[i] = best, n
    return top, at, ties


@nb.njit(cache=True, error_model="numpy")
def pixel_rays(flat, width, nx, ny):
    """The (M,) pixels ``flat`` (raster indices in rows of ``width``) with their (M,) float32 unit directions:
    ((M,) int64 columns u and rows v, the same as float32, (M, 5) float32 their lines (a, b, d, a u + b v,
    b u + d v), [[a, b], [b, d]] = I - n n^T: posecnn.hough._Rays.with_lines' float32 operations)."""
    m = flat.shape[0]
    u, v = np.empty(m, np.int64), np.empty(m, np.int64)
    uf, vf = np.empty(m, np.float32), np.empty(m, np.float32)
    lines = np.empty((m, 5), np.float32)
    one = np.float32(1.0)
    for i in range(m):
        v[i] = flat[i] // width
        u[i] = flat[i] - v[i] * width
        x, y = np.float32(u[i]), np.float32(v[i])
        a, b, d = one - nx[i] * nx[i], -(nx[i] * ny[i]), one - ny[i] * ny[i]
        uf[i], vf[i] = x, y
        lines[i, 0], lines[i, 1], lines[i, 2] = a, b, d
        lines[i, 3], lines[i, 4] = a * x + b * y, b * x + d * y
    return u, v, uf, vf, lines


@nb.njit(cache=True, error_model="numpy")
def owned(idx, owner, k):
    """((k,) int64 the number of the (M,) pixels ``idx`` whose ``owner`` ((M,) int64, -1: none) is each of
    0..k-1, (N,) int64 those pixels in their order)."""
    counts = np.zeros(k, np.int64)
    for i in range(owner.shape[0]):
        if owner[i] >= 0:
            counts[owner[i]] += 1
    out, n = np.empty(counts.sum(), np.int64), 0
    for i in range(owner.shape[0]):
        if owner[i] >= 0:
            out[n] = idx[i]
            n += 1
    return counts, out


@nb.njit(cache=True, error_model="numpy")
def centre_stats(owner, depth, u, v, k):
    """Per centre 0..k-1 over the (P,) pixels it owns (``owner``, -1: none): ((k,) int64 their number, (k,)
    float32 their mean ``depth`` (the float32 sum in pixel order over max(n, 1)), (k, 2) float32 the least
    and (k, 2) the largest (u, v); inf and -inf without pixels)."""
    n = np.zeros(k, np.int64)
    total = np.zeros(k, np.float32)
    lo, hi = np.full((k, 2), np.inf, np.float32), np.full((k, 2), -np.inf, np.float32)
    for p in range(owner.shape[0]):
        o = owner[p]
        if o >= 0:
            n[o] += 1
            total[o] += depth[p]
            lo[o, 0], hi[o, 0] = min(lo[o, 0], u[p]), max(hi[o, 0], u[p])
            lo[o, 1], hi[o, 1] = min(lo[o, 1], v[p]), max(hi[o, 1], v[p])
    mean = np.empty(k, np.float32)
    for o in range(k):
        mean[o] = total[o] / np.float32(max(n[o], 1))
    return n, mean, lo, hi
