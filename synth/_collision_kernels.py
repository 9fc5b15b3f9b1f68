"""numba kernels of synth.collision's fast checks (imported only where numba is installed).

Compiled on first use with ``cache=True`` (the machine code is kept in __pycache__ beside this file, or in
numba's user cache where that folder is read-only); serial. Each kernel does the numpy/scipy path's float64
operations in the same order (no fastmath, so no fused multiply-adds), so its values are that path's bit for
bit and its decisions the same:

- a sample on a track at slide distance r is ``start + r * step`` (as ``_Track.at``), its voxel coordinate
  ``(p - origin) / voxel_size`` (as ``CollisionShape.approx_in_box``);
- the signed distance there is scipy's ``map_coordinates(values, c, order=1, mode="nearest")`` (scipy
  1.17's ni_interpolation.c): the lower corner ``i = floor(c)`` of the coordinate as it is (not clamped),
  the weights ``w0 = 1 - (c - i)`` and ``w1 = 1 - w0`` (scipy's spline weights: the last is one less the
  others), the corner indices i and i + 1 each clamped to [0, n - 1] ("nearest"), the eight corners taken
  with the last axis fastest, each corner's value (float32 widened) times its x, y then z weight, summed
  from 0.0 in that order;
- the track's r-intervals are ``_Track.of``'s: per axis ``(lo - x) / step`` and ``(hi - x) / step``, the
  largest entry and the least exit, a sample kept where it enters no later than it leaves;
- a dense check's points (``near_in_box``) are rounded to float32 as numpy's cast rounds (to nearest).

The sample positions themselves (rotation times the samples) stay numpy's matrix products: BLAS's sums
differ from a loop's in the last bit for about a third of the coordinates here.
"""

from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(cache=True, inline="always")
def _axis(c, n):
    """(lower index, upper index, lower weight, upper weight) of voxel coordinate ``c`` on an axis of ``n``
    voxels, as scipy's order-1 "nearest" interpolation takes them: the weights from the coordinate itself
    (not clamped), the two indices each clamped to [0, n - 1]."""
    f = np.floor(c)
    i = int(f)
    w0 = 1.0 - (c - f)
    return min(max(i, 0), n - 1), min(max(i + 1, 0), n - 1), w0, 1.0 - w0


@nb.njit(cache=True)
def _trilinear(values, c0, c1, c2):
    """The interpolated value (float64) of ``values`` (nx, ny, nz) at voxel coordinates (c0, c1, c2)."""
    i0, i1, a0, a1 = _axis(c0, values.shape[0])
    j0, j1, b0, b1 = _axis(c1, values.shape[1])
    k0, k1, d0, d1 = _axis(c2, values.shape[2])
    t = 0.0
    t += np.float64(values[i0, j0, k0]) * a0 * b0 * d0
    t += np.float64(values[i0, j0, k1]) * a0 * b0 * d1
    t += np.float64(values[i0, j1, k0]) * a0 * b1 * d0
    t += np.float64(values[i0, j1, k1]) * a0 * b1 * d1
    t += np.float64(values[i1, j0, k0]) * a1 * b0 * d0
    t += np.float64(values[i1, j0, k1]) * a1 * b0 * d1
    t += np.float64(values[i1, j1, k0]) * a1 * b1 * d0
    t += np.float64(values[i1, j1, k1]) * a1 * b1 * d1
    return t


@nb.njit(cache=True, inline="always")
def _sdf(values, origin, voxel_size, x, y, z):
    """The grid's interpolated signed distance at the point (x, y, z) (the grid's frame, m)."""
    return _trilinear(values, (x - origin[0]) / voxel_size, (y - origin[1]) / voxel_size, (z - origin[2]) / voxel_size)


@nb.njit(cache=True)
def sdf_at(values, origin, voxel_size, points, out):
    """Fill ``out`` (K,) float64 with the grid's signed distances at 3 x K points (the grid's frame, m):
    ``values`` (nx, ny, nz) at voxel centres ``origin + voxel_size * index``."""
    for i in range(points.shape[1]):
        out[i] = _sdf(values, origin, voxel_size, points[0, i], points[1, i], points[2, i])


@nb.njit(cache=True)
def track_deeper(values, origin, voxel_size, track, step, r, limit):
    """Whether a sample of ``track`` (5 x K: x, y, z at r = 0, then the r where it enters and leaves the
    box) whose interval holds ``r`` lies at ``start + r * step`` (``step`` (3,), m per m of r) where the
    grid's signed distance is below ``-limit`` (stops at the first)."""
    s0, s1, s2 = r * step[0], r * step[1], r * step[2]
    for i in range(track.shape[1]):
        if (track[3, i] <= r) & (track[4, i] >= r):
            sd = _sdf(values, origin, voxel_size, track[0, i] + s0, track[1, i] + s1, track[2, i] + s2)
            if sd < -limit:
                return True
    return False


@nb.njit(cache=True)
def track_of(start, step, lo, hi):
    """(5 x K track, first, last) of 3 x N points ``start`` moving by ``step`` (3,) per unit of r through
    the box [lo, hi] ((3,) each): the points that are inside it for some r (in their order), each with the
    interval [enter, leave] of r in which it is, and the least entry and largest exit (inf, -inf for none)."""
    n = start.shape[1]
    enter, leave = np.full(n, -np.inf), np.full(n, np.inf)
    for k in range(3):
        for i in range(n):
            x = start[k, i]
            if step[k] == 0.0:  # not moving along this axis: inside its slab for every r, or for none
                if x < lo[k] or x > hi[k]:
                    enter[i], leave[i] = np.inf, -np.inf
                continue
            a, b = (lo[k] - x) / step[k], (hi[k] - x) / step[k]
            if step[k] < 0.0:
                a, b = b, a
            enter[i] = max(enter[i], a)
            leave[i] = min(leave[i], b)
    keep = 0
    for i in range(n):
        keep += enter[i] <= leave[i]
    track = np.empty((5, keep))
    first, last, j = np.inf, -np.inf, 0
    for i in range(n):
        if enter[i] <= leave[i]:
            for k in range(3):
                track[k, j] = start[k, i]
            track[3, j], track[4, j] = enter[i], leave[i]
            first, last, j = min(first, enter[i]), max(last, leave[i]), j + 1
    return track, first, last


@nb.njit(cache=True, inline="always")
def _inside(points, i, lo, hi):
    """Whether column i of 3 x N ``points`` lies in the box [lo, hi] (bounds included). The six tests are
    and-ed without branches: short-circuited, in_box took 44 us for 2,260 points here, 3.7 us so."""
    x, y, z = points[0, i], points[1, i], points[2, i]
    return (lo[0] <= x) & (x <= hi[0]) & (lo[1] <= y) & (y <= hi[1]) & (lo[2] <= z) & (z <= hi[2])


@nb.njit(cache=True)
def in_box(points, lo, hi):
    """3 x K: the columns of 3 x N ``points`` inside the box [lo, hi] ((3,) each, bounds included)."""
    n = points.shape[1]
    inside = np.empty(n, dtype=np.bool_)
    count = 0
    for i in range(n):
        inside[i] = _inside(points, i, lo, hi)
        count += inside[i]
    out = np.empty((3, count))
    j = 0
    for i in range(n):
        if inside[i]:
            for k in range(3):
                out[k, j] = points[k, i]
            j += 1
    return out


@nb.njit(cache=True)
def box_deeper(values, origin, voxel_size, points, lo, hi, limit):
    """Whether a column of 3 x N ``points`` inside the box [lo, hi] has a grid signed distance below
    ``-limit`` (``any_deeper`` of ``in_box``'s points; stops at the first)."""
    for i in range(points.shape[1]):
        if _inside(points, i, lo, hi):
            sd = _sdf(values, origin, voxel_size, points[0, i], points[1, i], points[2, i])
            if sd < -limit:
                return True
    return False


@nb.njit(cache=True)
def near_in_box(values, origin, voxel_size, points, lo, hi, bound):
    """K x 3 float32 (rounded to nearest, as numpy casts): the columns of 3 x N ``points`` inside the box
    [lo, hi] whose grid signed distance is below ``bound``, in their order."""
    n = points.shape[1]
    near = np.zeros(n, dtype=np.bool_)
    count = 0
    for i in range(n):
        if _inside(points, i, lo, hi):
            sd = _sdf(values, origin, voxel_size, points[0, i], points[1, i], points[2, i])
            near[i] = sd < bound
            count += near[i]
    out = np.empty((count, 3), dtype=np.float32)
    j = 0
    for i in range(n):
        if near[i]:
            for k in range(3):
                out[j, k] = np.float32(points[k, i])
            j += 1
    return out
