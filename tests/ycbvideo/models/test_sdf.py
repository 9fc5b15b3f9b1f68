"""SDF grids: values against exact distances, gradients against finite differences, the disk cache."""

from __future__ import annotations

import os

import numpy as np
import pytest
import trimesh

from ycbvideo.errors import BadInputError
from ycbvideo.models.sdf import SdfGrid, cached_sdf_grid, compute_sdf_grid, load_sdf_grid, mesh_key, model_sdf, sdf_lookup

RADIUS = 0.05
HALF = np.array([0.04, 0.025, 0.015])


@pytest.fixture(scope="module")
def sphere_grid() -> SdfGrid:
    m = trimesh.creation.icosphere(subdivisions=4, radius=RADIUS)
    return compute_sdf_grid(m.vertices, m.faces, voxel_size=0.002, margin=0.02)


@pytest.fixture(scope="module")
def box_grid() -> SdfGrid:
    m = trimesh.creation.box(extents=2 * HALF)
    return compute_sdf_grid(m.vertices, m.faces, voxel_size=0.002, margin=0.02)


def box_sdf(p: np.ndarray) -> np.ndarray:
    """Exact signed distance of the centred box with half sizes HALF."""
    q = np.abs(p) - HALF
    return np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1), 0)


def test_sphere_values_match_exact_distance(sphere_grid):
    rng = np.random.default_rng(0)
    p = rng.uniform(-0.065, 0.065, size=(4000, 3))
    exact = np.linalg.norm(p, axis=1) - RADIUS
    near = np.abs(exact) < 0.015  # away from the centre, where |p| - r has a kink
    d = sphere_grid.distance(p)
    assert np.abs(d[near] - exact[near]).max() < 3e-4
    assert np.all(d[exact < -0.003] < 0) and np.all(d[exact > 0.003] > 0)


def test_box_values_and_sign(box_grid):
    rng = np.random.default_rng(1)
    p = rng.uniform(-1, 1, size=(4000, 3)) * (HALF + 0.018)
    d = box_grid.distance(p)
    assert np.abs(d - box_sdf(p)).max() < 1.5e-3  # trilinear error at edges and corners is below a voxel
    faces = np.abs(np.abs(p) - HALF).min(axis=1) > 0.004
    assert np.median(np.abs(d - box_sdf(p))) < 2e-4
    assert np.all(np.sign(d[faces]) == np.sign(box_sdf(p[faces])))


def test_gradient_matches_finite_differences(box_grid, sphere_grid):
    rng = np.random.default_rng(2)
    for grid in (box_grid, sphere_grid):
        # points at cell interiors (trilinear is smooth there), inside and outside the grid box
        cells = rng.integers(0, np.array(grid.shape) - 1, size=(300, 3))
        p = grid.origin + grid.voxel_size * (cells + rng.uniform(0.2, 0.8, size=(300, 3)))
        far = grid.origin - 0.01 + rng.uniform(-0.01, 0.0, size=(50, 3))  # beyond the lower corner
        p = np.vstack([p, far])
        _, g = grid.lookup(p)
        h = 1e-6
        fd = np.stack([(grid.distance(p + h * e) - grid.distance(p - h * e)) / (2 * h) for e in np.eye(3)], axis=1)
        np.testing.assert_allclose(g, fd, atol=1e-5)
    # on the sphere the gradient is the outward normal
    q = rng.normal(size=(200, 3))
    q = q / np.linalg.norm(q, axis=1, keepdims=True) * (RADIUS + 0.005)
    _, g = sphere_grid.lookup(q)
    cos = np.sum(g * q, axis=1) / np.linalg.norm(g, axis=1) / np.linalg.norm(q, axis=1)
    assert cos.min() > 0.99
    assert np.abs(np.linalg.norm(g, axis=1) - 1).max() < 0.05


def test_outside_grid_is_box_distance_plus_boundary_value(sphere_grid):
    p = np.array([[0.5, 0.0, 0.0], [0.0, -0.3, 0.2]])
    c = np.clip(p, sphere_grid.origin, sphere_grid.upper)
    expected = np.linalg.norm(p - c, axis=1) + sphere_grid.distance(c)
    np.testing.assert_allclose(sphere_grid.distance(p), expected, rtol=1e-12)
    exact = np.linalg.norm(p, axis=1) - RADIUS
    assert np.all(sphere_grid.distance(p) >= exact - 1e-4)  # an upper bound of the true distance
    d, g = sphere_grid.lookup(p[:1])
    np.testing.assert_allclose(g[0], [1, 0, 0], atol=0.05)  # boundary face's tangential slope


def test_cache_hit_reuses_file(tmp_path, monkeypatch):
    m = trimesh.creation.box(extents=[0.03, 0.02, 0.01])
    g1 = cached_sdf_grid(m.vertices, m.faces, tmp_path, "box", voxel_size=0.003, margin=0.01)
    files = list(tmp_path.glob("box-*.npz"))
    assert len(files) == 1
    mtime = os.stat(files[0]).st_mtime_ns
    import ycbvideo.models.sdf as sdf_mod

    def fail(*a, **k):
        raise AssertionError("recomputed despite a cache file")

    monkeypatch.setattr(sdf_mod, "compute_sdf_grid", fail)
    g2 = cached_sdf_grid(m.vertices, m.faces, tmp_path, "box", voxel_size=0.003, margin=0.01)
    np.testing.assert_array_equal(g1.values, g2.values)
    np.testing.assert_array_equal(g1.origin, g2.origin)
    assert os.stat(files[0]).st_mtime_ns == mtime
    monkeypatch.undo()
    # other parameters or another mesh: another key, another file
    cached_sdf_grid(m.vertices, m.faces, tmp_path, "box", voxel_size=0.004, margin=0.01)
    assert len(list(tmp_path.glob("box-*.npz"))) == 2
    assert mesh_key(m.vertices, m.faces, 0.003, 0.01) != mesh_key(m.vertices * 1.01, m.faces, 0.003, 0.01)
    assert not list(tmp_path.glob(".*tmp*"))  # no temporary files left behind


def test_corrupt_or_foreign_cache_file(tmp_path):
    bad = tmp_path / "x.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(BadInputError, match="x.npz"):
        load_sdf_grid(bad)
    m = trimesh.creation.box(extents=[0.03, 0.02, 0.01])
    g = cached_sdf_grid(m.vertices, m.faces, tmp_path, "b", voxel_size=0.003, margin=0.01)
    (path,) = tmp_path.glob("b-*.npz")
    with pytest.raises(BadInputError, match="another mesh"):
        load_sdf_grid(path, key="0" * 64)
    path.write_bytes(b"garbage")  # a corrupt cache file is recomputed and replaced
    g2 = cached_sdf_grid(m.vertices, m.faces, tmp_path, "b", voxel_size=0.003, margin=0.01)
    np.testing.assert_array_equal(g.values, g2.values)
    assert load_sdf_grid(path).shape == g.shape


def test_bad_input():
    m = trimesh.creation.box(extents=[0.03, 0.02, 0.01])
    with pytest.raises(BadInputError, match="voxel_size"):
        compute_sdf_grid(m.vertices, m.faces, voxel_size=0.0)
    with pytest.raises(BadInputError, match="faces"):
        compute_sdf_grid(m.vertices, m.faces + 100)
    g = compute_sdf_grid(m.vertices, m.faces, voxel_size=0.005, margin=0.01)
    with pytest.raises(BadInputError, match="points_obj"):
        sdf_lookup(g, np.zeros((4, 2)))


def test_real_mesh_surface_fits_model_points(real_models, tmp_path):
    """The mug's points.xyz (YCB-Video model frame) lie on the zero level set of its shifted scan mesh."""
    grid = model_sdf(real_models["025_mug"], tmp_path, voxel_size=0.002, margin=0.02)
    d = grid.distance(real_models["025_mug"].points)
    assert np.median(np.abs(d)) < 1.5e-3


def test_saved_grid_is_deflated_and_exact(tmp_path):
    """The cache file is a compressed .npz (a truncated-looking far field deflates to a small share of the
    raw float32 grid) and reads back bit for bit."""
    from ycbvideo.models.sdf import save_sdf_grid

    m = trimesh.creation.box(extents=[0.06, 0.04, 0.02])
    g = compute_sdf_grid(m.vertices, m.faces, voxel_size=0.002, margin=0.01)
    path = save_sdf_grid(tmp_path / "g.npz", g, key="k")
    assert path.stat().st_size < 0.5 * g.values.nbytes
    back = load_sdf_grid(path, key="k")
    np.testing.assert_array_equal(back.values, g.values)
    np.testing.assert_array_equal(back.origin, g.origin)
    assert back.voxel_size == g.voxel_size
