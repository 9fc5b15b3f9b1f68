"""Signed-distance collision checks between posed meshes, and the stable resting poses of a mesh.

Each shape is prepared once (a signed distance grid for fast approximate queries, an open3d ray-casting
scene for exact ones, surface samples, its stable poses); checks between two posed shapes then query
each one's surface samples against the other's signed distance (negative inside).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np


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

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """(N,) exact signed distance (m, negative inside) of N x 3 points given in the shape frame."""
        import open3d as o3d

        from ycbvideo.geometry.raycast import triangle_scene

        if self._scene is None:
            self._scene = triangle_scene(self.vertices, self.faces)
        q = o3d.core.Tensor(np.ascontiguousarray(points, dtype=np.float32))
        return self._scene.compute_signed_distance(q).numpy().astype(np.float64)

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
    T_ab = np.linalg.inv(T_world_from_a) @ T_world_from_b
    if np.linalg.norm(T_ab[:3, 3]) > a.radius + b.radius:
        return 0.0
    depth = 0.0
    for s, t, T in ((b, a, T_ab), (a, b, np.linalg.inv(T_ab))):
        if limit is not None and depth > limit:
            break
        pts = (s.dense_samples if dense else s.samples) @ T[:3, :3].T + T[:3, 3]  # s's samples in t's frame
        lo, hi = t.box
        pts = pts[np.all((pts >= lo) & (pts <= hi), axis=1)]
        if not len(pts):
            continue
        sd = t.approx_signed_distance(pts)
        if dense:  # exact distances where the grid cannot rule a point out (its error < voxel diagonal)
            near = sd < np.sqrt(3.0) * t.voxel_size
            sd = t.signed_distance(pts[near]) if np.any(near) else np.zeros(1)
        depth = max(depth, float(-min(sd.min(), 0.0)))
    return depth
