"""Building blocks of the proxies against values worked out by hand: triangulated areas, a revolved
prism's exact volume, rounded-rectangle extremes, symmetric atlas tiles."""

from __future__ import annotations

import numpy as np
import pytest

from ycbvideo.errors import BadInputError
from ycbvideo.models.proxies.atlas import symmetrize
from ycbvideo.models.proxies.primitives import circle, rounded_rectangle
from ycbvideo.models.proxies.shapes import revolved
from ycbvideo.models.proxies.triangulate import signed_area, triangulate_region


def test_square_with_a_hole_is_tiled_exactly():
    outer = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    hole = np.array([[0.25, 0.25], [0.25, 0.75], [0.75, 0.75], [0.75, 0.25]], float)  # clockwise
    loops, interior, tris = triangulate_region([outer, hole], spacing=0.1)
    pts = np.concatenate(loops + [interior])
    p = pts[tris]
    area = 0.5 * ((p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1]) - (p[:, 1, 1] - p[:, 0, 1]) * (p[:, 2, 0] - p[:, 0, 0]))
    assert np.all(area > 0)  # counter-clockwise, no slivers
    assert area.sum() == pytest.approx(1.0 - 0.25, abs=1e-12)
    edges = {}
    for t in tris:
        for a, b in ((t[0], t[1]), (t[1], t[2]), (t[2], t[0])):
            edges[(min(a, b), max(a, b))] = edges.get((min(a, b), max(a, b)), 0) + 1
    start = 0
    for loop in loops:  # every loop segment is an edge of exactly one triangle
        n = len(loop)
        for k in range(n):
            a, b = start + k, start + (k + 1) % n
            assert edges[(min(a, b), max(a, b))] == 1
        start += n
    assert sum(1 for c in edges.values() if c == 1) == sum(len(lp) for lp in loops)


def test_bad_loop_is_refused():
    with pytest.raises(BadInputError, match="loop 0"):
        triangulate_region([np.zeros((2, 2))], spacing=0.1)


def test_revolved_prism_has_the_polygon_prisms_volume():
    r, h, m = 0.03, 0.1, 48
    solid = revolved(np.array([(0.0, 0.0), (r, 0.0), (r, h), (0.0, h)]), circle(m)).trimesh()
    assert solid.is_watertight and solid.is_winding_consistent
    assert solid.volume == pytest.approx(0.5 * m * r * r * np.sin(2 * np.pi / m) * h, rel=1e-12)
    np.testing.assert_allclose(solid.extents, [2 * r, 2 * r, h], atol=1e-15)


def test_revolve_needs_poles():
    with pytest.raises(BadInputError, match="profile"):
        revolved(np.array([(0.01, 0.0), (0.01, 0.1), (0.0, 0.1)]), circle(8))


def test_rounded_rectangle_extremes_and_perimeter():
    q = rounded_rectangle(64, 2.0, 1.0, 0.5)
    assert q.shape == (64, 2)
    assert q[:, 0].max() == 2.0 and q[:, 0].min() == -2.0 and q[:, 1].max() == 1.0 and q[:, 1].min() == -1.0
    assert signed_area(q) > 0
    perimeter = np.linalg.norm(np.diff(np.concatenate([q, q[:1]]), axis=0), axis=1).sum()
    assert perimeter == pytest.approx(2 * (3.0 + 1.0) + np.pi * 0.5 * 2, rel=5e-3)


@pytest.mark.parametrize("symmetry, turns", [("rot180", (2,)), ("rot90", (1, 2, 3))])
def test_symmetrized_tiles_are_invariant(symmetry, turns):
    tile = np.random.default_rng(1).random((16, 16 if symmetry == "rot90" else 10, 3))
    out = symmetrize(tile, symmetry)
    for k in turns:
        assert np.array_equal(np.rot90(out, k), out)
    assert not np.array_equal(np.rot90(tile, 2), tile)
