"""synth._collision_kernels: the compiled fast checks give the numpy/scipy path's values bit for bit (scipy's
map_coordinates interpolation, _Track.of's intervals, the box test) and its decisions, and synth.collision
answers the same with the kernels and without them (numba absent: ``_kernels`` returning None)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.ndimage import map_coordinates

pytest.importorskip("numba")

from synth import _collision_kernels as K  # noqa: E402
from synth import collision  # noqa: E402
from synth.collision import _Track  # noqa: E402


def _scipy_sdf(values: np.ndarray, origin: np.ndarray, voxel: float, points: np.ndarray) -> np.ndarray:
    """(K,) CollisionShape.approx_in_box's numpy/scipy values at 3 x K points."""
    return map_coordinates(values, (points - origin[:, None]) / voxel, order=1, mode="nearest", output=np.float64)


def _grid_and_points(rng: np.random.Generator, n_points: int = 400):
    """A random float32 grid (some axes of 1 or 2 voxels), its origin and voxel, and 3 x n points: inside,
    on voxel planes, on the last voxel plane of each axis, and up to two voxels beyond the grid."""
    shape = tuple(int(s) for s in rng.integers(1, 10, 3))
    values = rng.normal(0.0, 0.01, shape).astype(np.float32)
    origin, voxel = rng.normal(0.0, 0.1, 3), 0.004
    n = np.array(shape, dtype=float)[:, None]
    c = rng.uniform(-2.0, 1.0, (3, n_points)) + rng.uniform(0.0, 1.0, (3, n_points)) * (n + 1)
    c[:, :60] = np.floor(c[:, :60])  # on voxel planes
    for axis in range(3):
        c[axis, 60 + 40 * axis: 100 + 40 * axis] = n[axis, 0] - 1  # the last voxel plane
    return values, origin, voxel, origin[:, None] + c * voxel


def test_interpolation_is_map_coordinates_bit_for_bit():
    """sdf_at against scipy's order-1 "nearest" interpolation on 40 random grids, on and off the voxel
    planes, on each axis' last plane and beyond the grid (where scipy does not clamp the coordinate)."""
    rng = np.random.default_rng(1)
    for _ in range(40):
        values, origin, voxel, pts = _grid_and_points(rng)
        out = np.full(pts.shape[1], np.nan)
        K.sdf_at(values, origin, voxel, pts, out)
        np.testing.assert_array_equal(out, _scipy_sdf(values, origin, voxel, pts))


def test_box_deeper_is_the_minimum_below_minus_the_limit_wherever_the_deep_point_is():
    """box_deeper is ``sd.min() < -limit`` over the points in its box: with one point deeper than the limit
    first, in the middle, last or nowhere (it stops at the first), with the limit exactly a point's depth
    (not deeper), and with the deepest point outside the box."""
    rng = np.random.default_rng(2)
    values, origin, voxel, pts = _grid_and_points(rng, 200)
    sd = _scipy_sdf(values, origin, voxel, pts)
    deepest = int(np.argmin(sd))
    everywhere = np.full(3, -np.inf), np.full(3, np.inf)
    for limit in (-sd[deepest], -sd[deepest] * 0.999, -np.median(sd)):
        for where in (0, 100, 199):
            moved = np.insert(np.delete(np.arange(200), deepest), where, deepest)
            p = np.ascontiguousarray(pts[:, moved])
            assert K.box_deeper(values, origin, voxel, p, *everywhere, limit) == bool(sd.min() < -limit)
    assert K.box_deeper(values, origin, voxel, pts, *everywhere, -sd.min() * 0.999)
    lo, hi = everywhere[0].copy(), everywhere[1].copy()
    lo[0] = np.nextafter(pts[0, deepest], np.inf)  # the deepest point just outside, the next deepest in
    inside = pts[0] >= lo[0]
    limit = -sd[inside].min() * 0.999
    assert K.box_deeper(values, origin, voxel, pts, lo, hi, limit)
    assert not K.box_deeper(values, origin, voxel, pts, lo, hi, -sd[inside].min())


def _random_track(rng: np.random.Generator, kernels, zero_axis: int | None):
    """A _Track of 300 random samples through a 6 cm box, moving along a random step (one component zero
    where ``zero_axis`` is set), built with ``kernels`` (None: numpy)."""
    samples = rng.uniform(-0.05, 0.05, (3, 300))
    angle = rng.uniform(0, 2 * np.pi)
    T = np.eye(4)
    T[:2, :2] = [[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]]
    T[:3, 3] = rng.uniform(-0.02, 0.02, 3)
    step = rng.normal(size=3)
    if zero_axis is not None:
        step[zero_axis] = 0.0
    box = (np.full(3, -0.03), np.full(3, 0.03))
    return _Track.of(samples, T, step, box, kernels)


def test_tracks_and_their_checks_are_the_numpy_paths():
    """_Track.of's intervals compiled and in numpy are the same arrays (a moving axis of zero step too), and
    at 60 slide distances track_deeper answers as the numpy path's samples at(r) in the grid."""
    rng = np.random.default_rng(3)
    values = rng.normal(0.0, 0.01, (17, 17, 17)).astype(np.float32)
    origin, voxel = np.full(3, -0.032), 0.004
    answers = set()
    for trial, zero_axis in enumerate((None, 0, 2, None)):
        seed = int(rng.integers(1 << 30))
        fast, slow = (_random_track(np.random.default_rng(seed), k, zero_axis) for k in (K, None))
        np.testing.assert_array_equal(fast.cols, slow.cols)
        assert (fast.first, fast.last) == (slow.first, slow.last)
        assert fast.cols.shape[1] > 0
        for r in np.linspace(slow.first - 0.01, slow.last + 0.01, 60):
            pts = slow.at(r)
            sd = _scipy_sdf(values, origin, voxel, pts) if pts.shape[1] else np.zeros(1)
            limit = 0.01
            want = bool(sd.min() < -limit) and slow.first <= r <= slow.last
            assert K.track_deeper(values, origin, voxel, fast.cols, fast.step, r, limit) == want, (trial, r)
            answers.add(want)
        # an interval holds its ends: at the first entry and the last exit some sample is looked at (any
        # sample counts with an infinite negative limit), one ulp outside them none
        for r, inside in ((slow.first, True), (slow.last, True), (np.nextafter(slow.first, -np.inf), False),
                          (np.nextafter(slow.last, np.inf), False)):
            assert (slow.at(r).shape[1] > 0) == inside
            assert K.track_deeper(values, origin, voxel, fast.cols, fast.step, r, -np.inf) == inside
    assert answers == {True, False}


def test_the_box_tests_keep_the_columns_inside_bounds_included():
    """in_box against the boolean mask, with points exactly on the box's faces; near_in_box against the
    numpy path's dense selection: those in the box whose grid distance is below the bound, as float32."""
    rng = np.random.default_rng(4)
    values, origin, voxel, pts = _grid_and_points(rng, 500)
    lo, hi = np.quantile(pts, 0.2, axis=1), np.quantile(pts, 0.9, axis=1)
    pts[0, :20], pts[1, 20:40], pts[2, 40:60] = lo[0], hi[1], hi[2]
    x, y, z = pts
    want = pts[:, (x >= lo[0]) & (x <= hi[0]) & (y >= lo[1]) & (y <= hi[1]) & (z >= lo[2]) & (z <= hi[2])]
    assert 0 < want.shape[1] < 500
    np.testing.assert_array_equal(K.in_box(pts, lo, hi), want)
    bound = float(np.median(_scipy_sdf(values, origin, voxel, want)))
    near = want[:, _scipy_sdf(values, origin, voxel, want) < bound].T.astype(np.float32)
    got = K.near_in_box(values, origin, voxel, pts, lo, hi, bound)
    assert got.dtype == np.float32 and 0 < len(got) < want.shape[1]
    np.testing.assert_array_equal(got, near)


@pytest.fixture(scope="module")
def shapes():
    """A box and a cylinder of 5-12 cm (grids computed, not cached)."""
    pytest.importorskip("open3d")
    import trimesh

    meshes = [trimesh.creation.box([0.08, 0.05, 0.12]), trimesh.creation.cylinder(0.03, 0.1, sections=16)]
    return [collision.CollisionShape.from_trimesh(m, n_samples=120, seed=i) for i, m in enumerate(meshes)]


def _slide_answers(shapes, seed: int) -> list:
    """Slide.collides (fast) along 3 slides of 50 distances, penetrates() at 50 pose pairs (fast and dense) and the
    grid values of the cylinder's samples in the box, with whichever kernels synth.collision takes."""
    rng = np.random.default_rng(seed)
    out = []
    for trial in range(3):
        moving, fixed = shapes[trial % 2], shapes[(trial + 1) % 2]
        T_fixed = np.eye(4)
        angle = rng.uniform(0, 2 * np.pi)
        direction = np.array([np.cos(angle), np.sin(angle), 0.0])
        T0 = np.eye(4)
        T0[:3, 3] = -0.2 * direction + [0.0, 0.0, rng.uniform(-0.02, 0.02)]
        slide = collision.Slide(moving, T0, direction, [(fixed, T_fixed)])
        out += [slide.collides(r, 0.001) for r in np.linspace(0.0, 0.4, 50)]
    for i in range(50):
        T = np.eye(4)
        T[:3, 3] = rng.uniform(-0.09, 0.09, 3)
        out.append(collision.penetrates(shapes[0], np.eye(4), shapes[1], T, 0.001, dense=i % 2 == 1))
    return out + shapes[0].approx_in_box(collision._in_box(shapes[1].sample_columns, shapes[0].box)).tolist()


def test_the_collision_checks_answer_the_same_without_numba(shapes, monkeypatch):
    """synth.collision's checks (slides, penetrates fast and dense, approx_in_box's values) with the kernels and
    with ``_kernels`` returning None (numba absent) give the same answers and values; both answers occur."""
    assert collision._kernels() is K
    compiled = _slide_answers(shapes, 5)
    monkeypatch.setattr(collision, "_kernels", lambda: None)
    assert _slide_answers(shapes, 5) == compiled
    assert {True, False} <= set(compiled)
