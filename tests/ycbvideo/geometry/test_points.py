"""The diameter of a point set: exact (the largest pairwise distance), through the hull or without one."""

import numpy as np
import pytest

from ycbvideo.geometry.points import points_diameter


def test_points_diameter_of_a_unit_cube():
    cube = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float)
    assert points_diameter(cube) == pytest.approx(np.sqrt(3))


def test_points_diameter_equals_the_brute_force_maximum_and_flat_sets_work():
    pts = np.random.default_rng(3).normal(size=(700, 3)) * [0.1, 0.05, 0.02]  # more than one 512-point block
    brute = np.linalg.norm(pts[:, None] - pts[None], axis=-1).max()
    assert points_diameter(pts) == pytest.approx(brute, rel=1e-12)
    flat = np.array([[0.0, 0.0, 0.0], [0.3, 0.0, 0.0], [0.0, 0.4, 0.0], [0.1, 0.1, 0.0]])  # no 3-D hull
    assert points_diameter(flat) == pytest.approx(0.5)
