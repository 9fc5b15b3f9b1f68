"""synth.collision: the sliding search's checks (Slide) and penetrates() give penetration()'s answers."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("open3d")

from synth.collision import CollisionShape, Slide, penetrates, penetration  # noqa: E402
from synth.scene import _rot_z  # noqa: E402


@pytest.fixture(scope="module")
def shapes() -> list[CollisionShape]:
    """A box, a cylinder and a capsule of 5-12 cm (grids computed, not cached)."""
    import trimesh

    meshes = [trimesh.creation.box([0.08, 0.05, 0.12]), trimesh.creation.cylinder(0.03, 0.1, sections=16),
              trimesh.creation.capsule(0.06, 0.025, count=[8, 8])]
    return [CollisionShape.from_trimesh(m, n_samples=120, seed=i) for i, m in enumerate(meshes)]


def _pose(rng: np.random.Generator, xy: tuple[float, float], tilt: bool) -> np.ndarray:
    """A yawed (and with ``tilt``, tipped by 90 degrees about x: a moving axis of zero slide component)
    pose at height 0.05 m."""
    T = _rot_z(rng.uniform(0, 2 * np.pi))
    if tilt:
        T[:3, :3] = T[:3, :3] @ np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])
    T[:3, 3] = [xy[0], xy[1], 0.05]
    return T


def test_slide_answers_as_penetration_along_the_whole_line(shapes):
    """At 90 distances along each of 6 slides (a shape pushed through two fixed ones), fast and dense,
    Slide.collides is penetration() > limit against any fixed shape; both answers occur."""
    rng = np.random.default_rng(3)
    limit, seen = 0.001, set()
    for trial in range(6):
        moving, a, b = shapes[trial % 3], shapes[(trial + 1) % 3], shapes[(trial + 2) % 3]
        fixed = [(a, _pose(rng, (0.0, 0.0), trial % 2 == 0)), (b, _pose(rng, (0.09, 0.02), False))]
        angle = rng.uniform(0, 2 * np.pi)
        direction = np.array([np.cos(angle), np.sin(angle), 0.0])
        T0 = _pose(rng, (0.0, 0.0), trial % 2 == 1)
        T0[:3, 3] -= 0.25 * direction  # from 25 cm before the first fixed shape, through it
        slide = Slide(moving, T0, direction, fixed)
        for r in np.linspace(0.0, 0.5, 90):
            T = T0.copy()
            T[:3, 3] += r * direction
            for dense in (False, True):
                want = any(penetration(moving, T, s, Ts, dense) > limit for s, Ts in fixed)
                assert slide.collides(r, limit, dense) == want, (trial, r, dense)
                seen.add(want)
    assert seen == {True, False}


def test_penetrates_is_penetration_above_the_limit(shapes):
    """penetrates() against penetration() over 200 random pose pairs, with limits around the depths."""
    rng = np.random.default_rng(5)
    answers = []
    for _ in range(200):
        a, b = shapes[int(rng.integers(3))], shapes[int(rng.integers(3))]
        Ta, Tb = _pose(rng, (0.0, 0.0), bool(rng.integers(2))), _pose(rng, tuple(rng.uniform(-0.08, 0.08, 2)), False)
        limit = float(rng.choice([0.0, 0.001, 0.005]))
        for dense in (False, True):
            want = penetration(a, Ta, b, Tb, dense) > limit
            assert penetrates(a, Ta, b, Tb, limit, dense) == want
            answers.append(want)
    assert 0.2 < np.mean(answers) < 0.8


def test_penetration_depth_of_two_overlapping_boxes():
    """Two 10 cm cubes, one moved 9 cm along x: 1 cm deep, both ways (grid: within its interpolation
    error of a voxel; dense: exact distances, to float32); 1 cm apart: 0."""
    import trimesh

    cube = CollisionShape.from_trimesh(trimesh.creation.box([0.1, 0.1, 0.1]), n_samples=400)
    T = np.eye(4)
    T[0, 3] = 0.09
    assert penetration(cube, np.eye(4), cube, T, dense=True) == pytest.approx(0.01, abs=1e-6)
    assert penetration(cube, np.eye(4), cube, T) == pytest.approx(0.01, abs=cube.voxel_size / 2)
    T[0, 3] = 0.11
    assert penetration(cube, np.eye(4), cube, T, dense=True) == 0.0


def test_exactly_deeper_is_the_exact_signed_distance_below_minus_the_limit(shapes):
    """CollisionShape.exactly_deeper (inside test first, distance only inside) answers
    signed_distance(points).min() < -limit on batches near the surface, outside only and at depths
    straddling the limit; both answers occur."""
    rng = np.random.default_rng(5)
    seen = set()
    for shape in shapes:
        surface = shape.dense_samples
        for limit in (0.0, 0.001, 0.004):
            for spread in (0.0005, 0.002, 0.006):
                pts = surface[rng.integers(len(surface), size=40)] + rng.normal(0.0, spread, (40, 3))
                expected = bool(shape.signed_distance(pts).min() < -limit)
                assert shape.exactly_deeper(pts, limit) == expected
                seen.add(expected)
        far = surface[:10] * 3.0  # outside the shape (its origin is inside): no distance is computed
        assert not shape.exactly_deeper(far, 0.0) and shape.signed_distance(far).min() > 0
    assert seen == {True, False}


def test_penetration_of_two_instances_of_one_shape_looks_both_ways(shapes):
    """Two poses of the same shape (a scene's duplicate instances, a distractor drawn twice): penetration()
    is the deeper of the two ways, each computed here by hand from the exact signed distances (each way
    with its own transform: the second is the inverse of the first)."""
    rng = np.random.default_rng(9)
    depths = []
    for _ in range(30):
        shape = shapes[int(rng.integers(3))]
        Ta, Tb = _pose(rng, (0.0, 0.0), True), _pose(rng, tuple(rng.uniform(-0.06, 0.06, 2)), bool(rng.integers(2)))
        ways = []
        for T_into_from_other in (np.linalg.inv(Ta) @ Tb, np.linalg.inv(Tb) @ Ta):
            pts = shape.dense_samples @ T_into_from_other[:3, :3].T + T_into_from_other[:3, 3]
            ways.append(max(0.0, -float(shape.signed_distance(pts).min())))
        assert penetration(shape, Ta, shape, Tb, dense=True) == pytest.approx(max(ways), abs=1e-6)
        depths.append(ways)
    depths = np.array(depths)
    assert np.mean(depths.max(axis=1) > 0) > 0.3 and np.abs(depths[:, 0] - depths[:, 1]).max() > 0.005  # the ways differ
