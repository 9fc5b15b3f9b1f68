"""ycbvideo.geometry.nearest: the grid search gives cKDTree's distances bit for bit, on shapes it was not tuned on."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from ycbvideo.geometry import axis_angle_to_matrix
from ycbvideo.geometry import nearest
from ycbvideo.geometry.nearest import MIN_GRID_QUERIES, NearestIndex, _kernels, moved_points, nearest_distances

needs_numba = pytest.mark.skipif(_kernels() is None, reason="numba not installed: only the KD-tree path exists")


def _box_surface(rng: np.random.Generator, n: int, half: np.ndarray) -> np.ndarray:
    p = rng.uniform(-1, 1, size=(n, 3))
    axis = rng.integers(0, 3, size=n)
    p[np.arange(n), axis] = np.sign(p[np.arange(n), axis])
    return p * half


def _rigid_queries(rng: np.random.Generator, pts: np.ndarray, n_poses: int, rot: float, shift: float) -> np.ndarray:
    """The points under n_poses random rigid motions (rot radians per axis, shift per axis): ADD-S's queries."""
    out = []
    for _ in range(n_poses):
        R = axis_angle_to_matrix(rng.normal(size=3) * rot)
        out.append(pts @ R.T + rng.normal(size=3) * shift)
    return np.concatenate(out)


SHAPES = {
    # name: (points, queries); every set has >= MIN_GRID_QUERIES queries so the grid path runs
    "box, near and far estimates": lambda rng: (
        p := _box_surface(rng, 2620, np.array([0.045, 0.035, 0.015])),
        np.concatenate([_rigid_queries(rng, p, 20, 0.08, 0.01), _rigid_queries(rng, p, 5, 1.0, 0.1)]),
    ),
    "thin flat disc (zero thickness)": lambda rng: (
        p := np.column_stack([rng.uniform(-0.1, 0.1, (3000, 2)), np.zeros(3000)]),
        _rigid_queries(rng, p, 20, 0.3, 0.02),
    ),
    "a line of points": lambda rng: (
        p := np.column_stack([np.linspace(0, 0.3, 500), np.zeros(500), np.zeros(500)]),
        rng.normal(scale=0.05, size=(60_000, 3)) + [0.15, 0, 0],
    ),
    "one point": lambda rng: (np.array([[0.01, -0.02, 0.5]]), rng.normal(size=(60_000, 3))),
    "large object in millimetres": lambda rng: (
        p := _box_surface(rng, 8000, np.array([400.0, 250.0, 30.0])),
        _rigid_queries(rng, p, 10, 0.05, 20.0),
    ),
    "sphere, queries near its centre (every point nearly as near)": lambda rng: (
        p := (lambda v: v / np.linalg.norm(v, axis=1, keepdims=True))(rng.normal(size=(2000, 3))),
        rng.normal(scale=1e-3, size=(60_000, 3)),
    ),
    "clustered points with exact ties": lambda rng: (
        p := np.repeat(rng.integers(0, 5, size=(300, 3)).astype(np.float64) * 0.01, 3, axis=0),
        np.round(rng.uniform(-0.01, 0.05, size=(80_000, 3)), 3),
    ),
}


@needs_numba
@pytest.mark.parametrize("name", sorted(SHAPES))
def test_grid_search_equals_kd_tree_bit_for_bit(name):
    pts, q = SHAPES[name](np.random.default_rng(7))
    assert len(q) >= MIN_GRID_QUERIES
    expected = cKDTree(pts).query(q)[0]
    got = nearest_distances(pts, q)
    assert got.dtype == np.float64 and got.shape == (len(q),)
    assert np.array_equal(got, expected), f"{name}: max |diff| {np.abs(got - expected).max()}"


@needs_numba
def test_margin_and_threads_do_not_change_the_answer():
    rng = np.random.default_rng(3)
    pts = _box_surface(rng, 2000, np.array([0.05, 0.05, 0.05]))
    q = _rigid_queries(rng, pts, 40, 0.5, 0.05)
    expected = cKDTree(pts).query(q)[0]
    for margin, workers in ((0.0, -1), (0.01, 1), (0.5, 2)):
        assert np.array_equal(nearest_distances(pts, q, margin=margin, workers=workers), expected)


def _motions(rng: np.random.Generator, n: int, rot: float, shift: float) -> tuple[np.ndarray, np.ndarray]:
    return np.stack([axis_angle_to_matrix(rng.normal(size=3) * rot) for _ in range(n)]), rng.normal(size=(n, 3)) * shift


def test_moved_distances_are_the_kd_tree_answer_with_or_without_numba(monkeypatch):
    """ADD's and ADD-S's per-point distances for 30 motions: |q - p| and cKDTree's distance from q, bit for bit,
    where q = moved_points(A, b, p); the path without numba gives the same arrays."""
    rng = np.random.default_rng(4)
    pts = _box_surface(rng, 1500, np.array([0.04, 0.02, 0.06]))
    A, b = _motions(rng, 30, 0.3, 0.03)
    A[:3], b[:3] = _motions(rng, 3, 2.0, 0.5)  # three far off: their queries leave the grid for the KD-tree
    q = moved_points(A, b, pts)
    expected_near = cKDTree(pts).query(q.reshape(-1, 3))[0].reshape(30, -1)
    d = q - pts[None]
    expected_moved = np.sqrt((d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1]) + d[..., 2] * d[..., 2])
    moved, near = NearestIndex(pts).moved_distances(A, b)
    assert np.array_equal(near, expected_near) and np.array_equal(moved, expected_moved)
    np.testing.assert_allclose(moved, np.linalg.norm(pts @ np.transpose(A, (0, 2, 1)) + b[:, None] - pts, axis=-1), atol=1e-15)
    monkeypatch.setattr(nearest, "_kernels", lambda: None)
    moved_kd, near_kd = NearestIndex(pts).moved_distances(A, b)
    assert np.array_equal(near_kd, expected_near) and np.array_equal(moved_kd, expected_moved)


@pytest.mark.parametrize("n_points", [1500, 7, 130])
def test_moved_means_are_the_rows_means_to_the_bit_with_or_without_numba(monkeypatch, n_points):
    """ADD's and ADD-S's means from moved_means (summed in the compiled pass) equal numpy's means of
    moved_distances' rows bit for bit, far-off motions (the KD-tree's queries) included, on both paths."""
    rng = np.random.default_rng(12)
    pts = _box_surface(rng, n_points, np.array([0.05, 0.03, 0.02]))
    A, b = _motions(rng, 40, 0.1, 0.01)
    A[:4], b[:4] = _motions(rng, 4, 2.0, 0.4)
    moved, near = NearestIndex(pts).moved_distances(A, b)
    for numba_path in (True, False):
        if not numba_path:
            monkeypatch.setattr(nearest, "_kernels", lambda: None)
        moved_mean, near_mean = NearestIndex(pts).moved_means(A, b)
        assert np.array_equal(moved_mean, moved.mean(axis=1)) and np.array_equal(near_mean, near.mean(axis=1)), numba_path


@needs_numba
def test_dense_motions_build_every_cell_and_answer_exactly():
    """Where the moved points outnumber the grid's cells DENSE_QUERIES times, every cell gets its list (no
    marking pass) and the answers stay cKDTree's, near and far-off motions alike; fewer motions build only
    the cells they use."""
    rng = np.random.default_rng(14)
    pts = _box_surface(rng, 400, np.array([0.05, 0.03, 0.02]))
    index = NearestIndex(pts)
    n = -(-nearest.DENSE_QUERIES * index._grid.n_cells // len(pts))
    A, b = _motions(rng, n, 0.1, 0.01)
    A[:5], b[:5] = _motions(rng, 5, 2.0, 0.3)
    few = NearestIndex(pts)
    few.moved_distances(A[-3:], b[-3:])
    assert 0 < few._built.sum() < few._grid.n_cells
    moved, near = index.moved_distances(A, b)
    assert index._built.all()
    q = moved_points(A, b, pts)
    assert np.array_equal(near, cKDTree(pts).query(q.reshape(-1, 3))[0].reshape(n, -1))


@needs_numba
def test_the_compiled_sum_is_numpys_to_the_bit():
    """pairwise_sum (numpy's summation order) against numpy's sum of a contiguous run, for lengths across its
    block size (128) and split points, on values of very different sizes (where the order shows)."""
    rng = np.random.default_rng(13)
    for n in [*range(1, 300), 1023, 1024, 2620, 10_001]:
        a = rng.random(n + 3) * 10.0 ** rng.integers(-8, 8, size=n + 3)
        assert _kernels().pairwise_sum(a, 3, n) == np.add.reduce(a[3:]), n
    a = np.full(1000, 0.1)
    assert _kernels().pairwise_sum(a, 0, 1000) != sum(a.tolist())  # the order matters on these values


@needs_numba
def test_an_index_answers_later_queries_in_new_cells_exactly():
    """The grid's lists are built for the cells the queries use and kept: later queries elsewhere add cells."""
    rng = np.random.default_rng(9)
    pts = _box_surface(rng, 2000, np.array([0.05, 0.03, 0.02]))
    index = NearestIndex(pts)
    for shift in (0.002, 0.02, 0.002, 0.2):
        q = _rigid_queries(rng, pts, 5, 0.2, shift)
        assert np.array_equal(index.distances(q), cKDTree(pts).query(q)[0]), shift


@needs_numba
def test_dominated_candidates_are_dropped(monkeypatch):
    """A cell keeps few candidates: the points another candidate beats everywhere in the cell are dropped
    (on a box's surface, about a sixth of the points within U remain)."""
    rng = np.random.default_rng(6)
    pts = _box_surface(rng, 2620, np.array([0.045, 0.035, 0.015]))
    index = NearestIndex(pts)
    q = _rigid_queries(rng, pts, 20, 0.05, 0.01)
    used = np.zeros(index._grid.n_cells, dtype=bool)
    _kernels().mark_cells(np.ascontiguousarray(q), index._grid.origin, index._grid.side, index._grid.dims, used)
    kept = index._grid.candidate_lists(used, index._ordered, _kernels())[1][used].mean()
    monkeypatch.setattr(nearest, "BLOCKERS", 0)
    within_u = index._grid.candidate_lists(used, index._ordered, _kernels())[1][used].mean()
    assert kept < 0.35 * within_u, (kept, within_u)
    assert np.array_equal(index.distances(q), cKDTree(pts).query(q)[0])


def test_non_finite_input_is_refused_as_the_kd_tree_refuses_it():
    rng = np.random.default_rng(5)
    pts = _box_surface(rng, 1000, np.array([0.05, 0.05, 0.05]))
    q = rng.normal(scale=0.05, size=(MIN_GRID_QUERIES + 10, 3))
    q[97, 1] = np.nan
    with pytest.raises(ValueError, match="queries: must be finite"):
        nearest_distances(pts, q)
    q[97, 1] = np.inf
    with pytest.raises(ValueError, match="queries: must be finite"):
        nearest_distances(pts, q)
    pts[3, 0] = np.nan
    with pytest.raises(ValueError, match="points: must be finite"):
        nearest_distances(pts, q[:10])


def test_few_queries_and_bad_shapes():
    pts = np.eye(3)
    q = np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    assert np.array_equal(nearest_distances(pts, q), cKDTree(pts).query(q)[0])
    assert nearest_distances(pts, np.zeros((0, 3))).shape == (0,)
    with pytest.raises(ValueError, match="points"):
        nearest_distances(np.zeros((0, 3)), q)
    with pytest.raises(ValueError, match="queries"):
        nearest_distances(pts, np.zeros((4, 2)))


@needs_numba
def test_a_fresh_process_shows_no_numba_warning():
    """numba's start-up notes (the old TBB that open3d loads, which numba cannot use) would reach `ycbv eval`'s
    output as warnings (the demo imports open3d before it evaluates)."""
    import subprocess
    import sys

    pytest.importorskip("open3d")
    code = ("import open3d, numpy as np; from ycbvideo.geometry.nearest import nearest_distances; "
            "p = np.random.default_rng(0).normal(size=(500, 3)); q = np.random.default_rng(1).normal(size=(60000, 3)); "
            "print(nearest_distances(p, q).shape)")
    run = subprocess.run([sys.executable, "-W", "error", "-c", code], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0 and run.stdout.strip() == "(60000,)", run.stderr
    assert "Warning" not in run.stderr, run.stderr


def test_spatial_order_is_a_permutation_that_keeps_neighbours_close():
    from ycbvideo.geometry.nearest import spatial_order

    rng = np.random.default_rng(2)
    pts = _box_surface(rng, 3000, np.array([0.05, 0.03, 0.02]))
    order = spatial_order(pts)
    assert np.array_equal(np.sort(order), np.arange(len(pts)))
    step = np.linalg.norm(np.diff(pts[order], axis=0), axis=1)
    assert np.median(step) < 0.25 * np.median(np.linalg.norm(np.diff(pts, axis=0), axis=1))
    assert spatial_order(np.zeros((0, 3))).shape == (0,) and spatial_order(np.ones((4, 3))).tolist() == [0, 1, 2, 3]
