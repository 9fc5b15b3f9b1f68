"""Signed-distance collision checks between posed meshes, and the stable resting poses of a mesh.

Each shape is prepared once (a signed distance grid for fast approximate queries, an open3d ray-casting
scene for exact ones, surface samples, its stable poses); checks between two posed shapes then query
each one's surface samples against the other's signed distance (negative inside).

With numba installed (the ``fast`` extra) the fast checks are compiled (``_collision_kernels``): a check
along a slide's track, or of points against a grid, is one call that interpolates the samples in the
grid as scipy's ``map_coordinates(order=1, mode="nearest")`` does (the same float64 values) and stops at
the first one deeper than the limit; the tracks' intervals and the box tests are compiled too. Without
numba the numpy/scipy path answers, with the same values and decisions.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from types import ModuleType

import numpy as np
from scipy.ndimage import map_coordinates

from ycbvideo.compiled import kernels_module


def _kernels() -> ModuleType | None:
    """The compiled kernels module (synth._collision_kernels), or None where numba is not installed."""
    return kernels_module("synth._collision_kernels")


@dataclass
class CollisionShape:
    """A watertight mesh prepared for penetration queries.

    Attributes:
        vertices: V x 3 float64, shape frame, metres.
        faces: F x 3 int.
        n_samples: surface points used to test this shape against others.
        seed: for the surface samples.
        voxel_size: spacing (m) of the signed distance grid used by the fast checks.
        cache_dir: where the grid is cached (None: not stored).
    """

    vertices: np.ndarray
    faces: np.ndarray
    n_samples: int = 250
    seed: int = 0
    voxel_size: float = 0.004
    cache_dir: str | None = None
    _scene: object = field(default=None, repr=False)

    @classmethod
    def from_trimesh(cls, mesh, n_samples: int = 250, seed: int = 0, cache_dir: str | None = None) -> "CollisionShape":
        return cls(np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces), n_samples, seed,
                   cache_dir=cache_dir)

    @cached_property
    def grid(self):
        """The shape's signed distance grid (ycbvideo.models.sdf.SdfGrid), 1 cm beyond its bounding box."""
        from ycbvideo.models.sdf import cached_sdf_grid

        return cached_sdf_grid(self.vertices, self.faces, self.cache_dir, "shape", self.voxel_size, 0.01)

    @cached_property
    def trimesh(self):
        import trimesh

        return trimesh.Trimesh(self.vertices, self.faces, process=False)

    @cached_property
    def samples(self) -> np.ndarray:
        """About n_samples x 3 points on the surface (shape frame), plus every vertex of the convex hull."""
        return self._surface_points(self.n_samples)

    @cached_property
    def dense_samples(self) -> np.ndarray:
        """Eight times as many surface points, for the final check of a placement."""
        return self._surface_points(8 * self.n_samples)

    @cached_property
    def sample_columns(self) -> np.ndarray:
        """3 x N: ``samples`` as columns (C-contiguous, for the checks' transforms and box tests)."""
        return np.ascontiguousarray(self.samples.T)

    @cached_property
    def dense_sample_columns(self) -> np.ndarray:
        """3 x N: ``dense_samples`` as columns."""
        return np.ascontiguousarray(self.dense_samples.T)

    def _surface_points(self, n: int) -> np.ndarray:
        import trimesh

        pts, _ = trimesh.sample.sample_surface(self.trimesh, n, seed=self.seed)
        return np.vstack([pts, self.trimesh.convex_hull.vertices])

    @cached_property
    def box(self) -> tuple[np.ndarray, np.ndarray]:
        """(3,), (3,) the vertices' least and largest corner (shape frame, m), widened by two grid voxels:
        a point beyond it lies outside the mesh, and so do the voxel centres around it (both signed
        distances, the grid's and the exact one, are positive there)."""
        pad = 2.0 * self.voxel_size
        return self.vertices.min(axis=0) - pad, self.vertices.max(axis=0) + pad

    @cached_property
    def radius(self) -> float:
        """Largest distance of a vertex from the shape origin (m)."""
        return float(np.linalg.norm(self.vertices, axis=1).max())

    def approx_signed_distance(self, points: np.ndarray) -> np.ndarray:
        """(N,) signed distance (m, negative inside) of N x 3 shape-frame points, trilinear in the grid."""
        from ycbvideo.models.sdf import sdf_lookup

        return sdf_lookup(self.grid, points, gradient=False)

    @cached_property
    def _box_in_grid(self) -> bool:
        """Whether the widened box lies inside the grid's voxel centres (so do the points checked)."""
        g, (lo, hi) = self.grid, self.box
        return bool(np.all(lo >= g.origin) and np.all(hi <= g.upper))

    def approx_in_box(self, points: np.ndarray) -> np.ndarray:
        """(K,) ``approx_signed_distance`` of 3 x K shape-frame points (columns) inside the widened box,
        the same values: with the box inside the grid, the trilinear interpolant in one C call on their
        voxel coordinates (a quarter of sdf_lookup's time for the few points of a check), or the compiled
        kernel's loop (the same float64 values)."""
        if not self._box_in_grid:
            return self.approx_signed_distance(points.T)  # sdf_lookup's bound beyond the grid
        g, kernels = self.grid, _kernels()
        if kernels is not None:
            out = np.empty(points.shape[1])
            kernels.sdf_at(g.values, g.origin, g.voxel_size, points, out)
            return out
        return map_coordinates(g.values, (points - g.origin[:, None]) / g.voxel_size, order=1, mode="nearest",
                               output=np.float64)

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """(N,) exact signed distance (m, negative inside) of N x 3 points given in the shape frame."""
        import open3d as o3d

        from ycbvideo.geometry.raycast import triangle_scene

        if self._scene is None:
            self._scene = triangle_scene(self.vertices, self.faces)
        q = o3d.core.Tensor(np.ascontiguousarray(points, dtype=np.float32))
        return self._scene.compute_signed_distance(q).numpy().astype(np.float64)

    def exactly_deeper(self, points: np.ndarray, limit: float) -> bool:
        """Whether any of N x 3 shape-frame points lies more than ``limit`` (m, >= 0) inside the mesh, i.e.
        ``signed_distance(points).min() < -limit``, the same answer at a fraction of its cost: open3d's
        signed distance is its unsigned distance (closest point, about 4.5 us a point here) times the sign
        of its inside test (ray parity, 0.3 us), so the inside test runs on every point and the distance
        only on the points inside (on synth's scenes 10-30 % less time than signed_distance: most points
        of a dense check near a contact are inside the other shape by less than the allowed depth)."""
        import open3d as o3d

        if self._scene is None:
            self.signed_distance(points[:0])
        q = np.ascontiguousarray(points, dtype=np.float32)
        inside = self._scene.compute_occupancy(o3d.core.Tensor(q)).numpy() > 0
        if not inside.any():
            return False
        d = self._scene.compute_distance(o3d.core.Tensor(np.ascontiguousarray(q[inside]))).numpy().astype(np.float64)
        return bool(np.any(d > limit))

    @cached_property
    def stable_poses(self) -> tuple[np.ndarray, np.ndarray]:
        """(K x 4 x 4 rotations that rest the shape on z = 0 with its lowest point at z = 0, K probabilities).

        Cached in ``cache_dir`` (they take about a second for a detailed mesh)."""
        from pathlib import Path

        from ycbvideo.atomic import atomic_path
        from ycbvideo.models.sdf import mesh_key

        path = None if self.cache_dir is None else Path(self.cache_dir) / f"stable-{mesh_key(self.vertices, self.faces, 0.0, 0.0)[:20]}.npz"
        if path is not None and path.is_file():
            with np.load(path) as z:
                return z["poses"], z["probs"]
        poses, probs = self._compute_stable_poses()
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            with atomic_path(path) as tmp:
                np.savez(tmp, poses=poses, probs=probs)
        return poses, probs

    def _compute_stable_poses(self) -> tuple[np.ndarray, np.ndarray]:
        import trimesh

        poses, probs = trimesh.poses.compute_stable_poses(self.trimesh, n_samples=1)
        poses = np.asarray(poses, dtype=np.float64)
        probs = np.asarray(probs, dtype=np.float64)
        keep = probs > 1e-3
        poses, probs = poses[keep], probs[keep]
        for T in poses:  # translation only lifts the shape onto the plane; x, y are chosen by the sampler
            T[:3, 3] = 0.0
            T[2, 3] = -float((self.vertices @ T[:3, :3].T)[:, 2].min())
        return poses, probs / probs.sum()


def _depth_in(target: CollisionShape, pts: np.ndarray, dense: bool) -> float:
    """Deepest interpenetration (m, >= 0) of 3 x K points (``target``'s frame, inside its widened box) in
    ``target``: the grid's signed distances, or with ``dense`` exact ones where the grid cannot rule a
    point out (its error < voxel diagonal). 0 for no points."""
    if not pts.shape[1]:
        return 0.0
    sd = target.approx_in_box(pts)
    if dense:
        near = sd < np.sqrt(3.0) * target.voxel_size
        sd = target.signed_distance(pts[:, near].T) if np.any(near) else np.zeros(1)
    return float(-min(sd.min(), 0.0))


def _deeper_in(target: CollisionShape, pts: np.ndarray, limit: float, dense: bool) -> bool:
    """Whether ``_depth_in(target, pts, dense) > limit`` (m, >= 0), for 3 x K points."""
    if not pts.shape[1]:
        return False
    sd = target.approx_in_box(pts)
    if not dense:
        return bool(sd.min() < -limit)
    near = sd < np.sqrt(3.0) * target.voxel_size
    return bool(np.any(near)) and target.exactly_deeper(pts[:, near].T, limit)


def _in_box(pts: np.ndarray, box: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """3 x K: the columns of 3 x N points ``pts`` inside ``box`` (lo, hi)."""
    lo, hi = box
    kernels = _kernels()
    if kernels is not None:
        return kernels.in_box(pts, lo, hi)
    x, y, z = pts
    return pts[:, (x >= lo[0]) & (x <= hi[0]) & (y >= lo[1]) & (y <= hi[1]) & (z >= lo[2]) & (z <= hi[2])]


def _moved_samples(a: CollisionShape, T_world_from_a: np.ndarray, b: CollisionShape, T_world_from_b: np.ndarray,
                   dense: bool):
    """Yield (t, points): for (s, t) = (b, a) then (a, b), s's surface samples (dense: eight times as many)
    in t's frame, 3 x N. Nothing where the bounding spheres are apart."""
    T_ab = np.linalg.inv(T_world_from_a) @ T_world_from_b
    if np.linalg.norm(T_ab[:3, 3]) > a.radius + b.radius:
        return
    for second, (s, t) in enumerate(((b, a), (a, b))):
        T = np.linalg.inv(T_ab) if second else T_ab  # the second way's transform only where it is looked at
        yield t, T[:3, :3] @ (s.dense_sample_columns if dense else s.sample_columns) + T[:3, 3:]


def _samples_in_boxes(a: CollisionShape, T_world_from_a: np.ndarray, b: CollisionShape, T_world_from_b: np.ndarray,
                      dense: bool):
    """Yield (t, points): ``_moved_samples``' points that lie inside t's widened box (``CollisionShape.box``;
    those beyond it have positive distances), 3 x K."""
    for t, pts in _moved_samples(a, T_world_from_a, b, T_world_from_b, dense):
        yield t, _in_box(pts, t.box)


def _moved_deeper_in(target: CollisionShape, pts: np.ndarray, limit: float, dense: bool) -> bool:
    """``_deeper_in(target, _in_box(pts, target.box), limit, dense)`` for 3 x N points (``target``'s frame):
    compiled where the kernels are installed, the box test and the grid in one call (fast: up to the first
    point deeper than the limit; dense: the float32 points that the exact check looks at)."""
    kernels = _kernels() if target._box_in_grid else None
    if kernels is None:
        return _deeper_in(target, _in_box(pts, target.box), limit, dense)
    g, (lo, hi) = target.grid, target.box
    if not dense:
        return kernels.box_deeper(g.values, g.origin, g.voxel_size, pts, lo, hi, limit)
    near = kernels.near_in_box(g.values, g.origin, g.voxel_size, pts, lo, hi, float(np.sqrt(3.0) * target.voxel_size))
    return len(near) > 0 and target.exactly_deeper(near, limit)


def penetration(
    a: CollisionShape, T_world_from_a: np.ndarray, b: CollisionShape, T_world_from_b: np.ndarray, dense: bool = False,
    limit: float | None = None,
) -> float:
    """Deepest interpenetration (m, >= 0) between two posed shapes: how far a surface sample of one lies
    inside the other, both ways. Fast: the signed distance grids; ``dense``: eight times the samples and
    exact signed distances. 0 where they do not overlap. With ``limit``, the second way is skipped where
    the first already goes deeper than it (a depth above ``limit`` is returned, not always the deepest).

    Broad phase: bounding spheres, then only the samples inside the other shape's widened box
    (``CollisionShape.box``) are looked up; those beyond it have positive distances and add nothing."""
    depth = 0.0
    for t, pts in _samples_in_boxes(a, T_world_from_a, b, T_world_from_b, dense):
        depth = max(depth, _depth_in(t, pts, dense))
        if limit is not None and depth > limit:
            break
    return depth


def penetrates(a: CollisionShape, T_world_from_a: np.ndarray, b: CollisionShape, T_world_from_b: np.ndarray,
               limit: float, dense: bool = False) -> bool:
    """Whether ``penetration(a, T_world_from_a, b, T_world_from_b, dense) > limit`` (m, >= 0): the same
    answer, the second way looked at only where the first is not deeper than ``limit``."""
    return any(_moved_deeper_in(t, pts, limit, dense)
               for t, pts in _moved_samples(a, T_world_from_a, b, T_world_from_b, dense))


@dataclass
class _Track:
    """One shape's surface samples seen from another shape (the target) while one of the two slides:
    sample i is at ``cols[:3, i] + r * step`` (target frame, m) at slide distance r (m), and inside the
    target's widened box for r in [cols[3, i], cols[4, i]] (its entry and exit); only the samples that
    enter it are kept, and some is inside only for r in [first, last]."""

    cols: np.ndarray  # 5 x K: x, y, z at r = 0, enter, leave
    step: np.ndarray  # (3,)
    first: float
    last: float

    @classmethod
    def of(cls, samples: np.ndarray, T_target_from_s: np.ndarray, step: np.ndarray, box,
           kernels: ModuleType | None = None) -> "_Track":
        """The track of 3 x N ``samples`` (their shape's frame) placed by ``T_target_from_s`` at r = 0 and
        moving by ``step`` (3,) (target frame) per metre of r; ``box``: the target's (lo, hi); ``kernels``:
        the compiled kernels, or None for numpy (the same intervals)."""
        start = T_target_from_s[:3, :3] @ samples + T_target_from_s[:3, 3:]  # 3 x N
        step = np.ascontiguousarray(step, dtype=np.float64).reshape(3)
        if kernels is not None:
            cols, first, last = kernels.track_of(start, step, *box)
            return cls(cols, step, first, last)
        enter, leave = np.full(samples.shape[1], -np.inf), np.full(samples.shape[1], np.inf)
        for k, (lo, hi) in enumerate(zip(*box)):
            x = start[k]
            if step[k] == 0:  # not moving along this axis: inside its slab for every r, or for none
                out = (x < lo) | (x > hi)
                enter[out], leave[out] = np.inf, -np.inf
                continue
            a, b = (lo - x) / step[k], (hi - x) / step[k]  # r where the slab is entered / left
            if step[k] < 0:
                a, b = b, a
            np.maximum(enter, a, out=enter)
            np.minimum(leave, b, out=leave)
        keep = np.flatnonzero(enter <= leave)
        enter, leave = enter[keep], leave[keep]
        first, last = (float(enter.min()), float(leave.max())) if len(keep) else (np.inf, -np.inf)
        return cls(np.vstack([start[:, keep], enter[None], leave[None]]), step, first, last)

    def at(self, r: float) -> np.ndarray:
        """3 x K' the samples inside the target's box at slide distance ``r`` (target frame, m)."""
        if not self.first <= r <= self.last:
            return self.cols[:3, :0]
        return self.cols[:3, (self.cols[3] <= r) & (self.cols[4] >= r)] + r * self.step[:, None]

    def deeper_in(self, target: CollisionShape, r: float, limit: float, kernels: ModuleType | None) -> bool:
        """Whether a sample at slide distance ``r`` (m) lies more than ``limit`` (m) inside ``target`` by its
        grid: ``_deeper_in(target, self.at(r), limit, dense=False)``, in one compiled call where ``kernels``
        is not None (the same positions and values, stopping at the first sample deeper than the limit)."""
        if not self.first <= r <= self.last:
            return False
        if kernels is None or not target._box_in_grid:
            return _deeper_in(target, self.at(r), limit, False)
        g = target.grid
        return kernels.track_deeper(g.values, g.origin, g.voxel_size, self.cols, self.step, r, limit)


class Slide:
    """One shape sliding along a straight line among fixed posed shapes (scene.place_touching's search):
    ``collides(r)`` answers what :func:`penetration` against each fixed shape would, at the pose whose
    translation is ``T_world_from_shape``'s plus ``r * direction``.

    For the fast checks, each fixed shape's samples in the sliding shape's frame, and the sliding shape's
    in the fixed shape's, move linearly with r: they are transformed once per fixed shape (on the first
    check that needs them), with the r-interval in which each sample lies inside the other's widened box,
    so that a check at r looks up only the samples whose interval holds r. The bounding sphere test is an
    r-interval per fixed shape too. The dense checks (one or a few per slide) are penetration()'s. The
    answers are penetration()'s; only the rounding of the fast checks' sample positions differs (about
    1e-17 m, where a decision would need a depth within that of the limit to change)."""

    def __init__(self, shape: CollisionShape, T_world_from_shape: np.ndarray, direction: np.ndarray,
                 fixed: list[tuple[CollisionShape, np.ndarray]]) -> None:
        """``direction``: (3,) world vector; ``fixed``: [(shape, T_world_from_shape)]."""
        self.shape, self.fixed, self.T0 = shape, fixed, T_world_from_shape
        self.direction = np.asarray(direction, dtype=np.float64)
        self.T_shape_from_world = np.linalg.inv(T_world_from_shape)
        # r-interval where the bounding spheres meet: |w - r d| <= R with w = c - t0, a quadratic in r
        w = np.array([T[:3, 3] for _, T in fixed]).reshape(-1, 3) - T_world_from_shape[:3, 3]
        reach = np.array([shape.radius + s.radius for s, _ in fixed])
        dd, along = self.direction @ self.direction, w @ self.direction
        disc = along ** 2 - dd * (np.einsum("ij,ij->i", w, w) - reach ** 2)
        half = np.sqrt(np.maximum(disc, 0.0))
        near = np.where(disc >= 0, (along - half) / dd, np.inf), np.where(disc >= 0, (along + half) / dd, -np.inf)
        self.near = near[0].tolist(), near[1].tolist()  # Python floats: the same tests, faster per check
        self.order = list(range(len(fixed)))  # the last fixed shape hit first (faster; same answers)
        self.tracks: dict[tuple[int, bool], _Track] = {}
        self.kernels = _kernels()  # the compiled fast checks, or None for numpy's

    def _track(self, k: int, into_shape: bool) -> _Track:
        """Fixed shape k's samples in the sliding shape's frame (``into_shape``), or the sliding shape's in
        fixed shape k's; made on first use."""
        if (k, into_shape) not in self.tracks:
            other, T_world_from_other = self.fixed[k]
            T_shape_from_other = self.T_shape_from_world @ T_world_from_other
            if into_shape:
                track = _Track.of(other.sample_columns, T_shape_from_other,
                                  -(self.T_shape_from_world[:3, :3] @ self.direction), self.shape.box, self.kernels)
            else:
                track = _Track.of(self.shape.sample_columns, np.linalg.inv(T_shape_from_other),
                                  np.linalg.inv(T_world_from_other)[:3, :3] @ self.direction, other.box, self.kernels)
            self.tracks[k, into_shape] = track
        return self.tracks[k, into_shape]

    def pose(self, r: float) -> np.ndarray:
        """4 x 4 T_world_from_shape at slide distance ``r``."""
        T = self.T0.copy()
        T[:3, 3] += r * self.direction
        return T

    def collides(self, r: float, limit: float, dense: bool = False) -> bool:
        """Whether the sliding shape at distance ``r`` (m) penetrates a fixed shape by more than ``limit`` (m)."""
        lo, hi = self.near
        for pos, k in enumerate(self.order):
            if not lo[k] <= r <= hi[k]:
                continue  # bounding spheres apart
            if dense:
                other, T_world_from_other = self.fixed[k]
                hit = penetrates(self.shape, self.pose(r), other, T_world_from_other, limit, True)
            else:
                hit = self._track(k, True).deeper_in(self.shape, r, limit, self.kernels) or \
                    self._track(k, False).deeper_in(self.fixed[k][0], r, limit, self.kernels)
            if hit:
                if pos:
                    self.order.insert(0, self.order.pop(pos))
                return True
        return False
