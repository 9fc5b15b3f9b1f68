"""Signed distance grids of object meshes, with vectorised trilinear value and gradient look-ups.

A grid samples the signed distance (metres, negative inside) of a mesh at voxel centres
``origin + voxel_size * (i, j, k)`` in the object (model) frame, over the mesh's bounding box grown by a
margin. Values come from ``open3d.t.geometry.RaycastingScene.compute_signed_distance`` (the sign by ray
parity, majority of a few rays, so the mesh should be closed).

Look-ups interpolate trilinearly inside the grid; the gradient is the exact derivative of that
interpolant. Outside the grid a query point ``p`` is clamped to the nearest grid point ``c`` and gets
``|p - c| + sdf(c)``: an upper bound of the true distance (triangle inequality) that grows with the
distance to the box, so far points are simply far.

Grids are cached on disk as ``.npz`` files keyed by a hash of the mesh (vertices, faces) and the grid
parameters, written atomically.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ycbvideo.atomic import atomic_path
from ycbvideo.errors import BadInputError
from ycbvideo.geometry.raycast import triangle_scene

if TYPE_CHECKING:
    from ycbvideo.models.model_set import ObjectModel

#: Bump when the grid computation changes, so that old cache files are not reused.
SDF_CACHE_VERSION = 1
#: Rays per query for the inside/outside vote (odd).
SIGN_RAYS = 3
#: Most voxels one grid may have (a 20 cm object at 2 mm with 3 cm margin has about 2.2 million).
MAX_VOXELS = 64_000_000


@dataclass(frozen=True)
class SdfGrid:
    """A signed distance grid in an object frame.

    Attributes:
        values: (nx, ny, nz) float32 signed distances in metres (negative inside) at the voxel centres.
        origin: (3,) float64 object-frame position (m) of voxel (0, 0, 0).
        voxel_size: spacing of the voxel centres, metres.
    """

    values: np.ndarray
    origin: np.ndarray
    voxel_size: float

    @property
    def shape(self) -> tuple[int, int, int]:
        return tuple(int(s) for s in self.values.shape)  # type: ignore[return-value]

    @property
    def upper(self) -> np.ndarray:
        """(3,) object-frame position (m) of the last voxel centre."""
        return self.origin + self.voxel_size * (np.array(self.shape) - 1)

    def lookup(self, points_obj: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Signed distances (N,) and their gradients (N x 3) at N x 3 object-frame points (m)."""
        return sdf_lookup(self, points_obj, gradient=True)  # type: ignore[return-value]

    def distance(self, points_obj: np.ndarray) -> np.ndarray:
        """Signed distances (N,) at N x 3 object-frame points (m)."""
        return sdf_lookup(self, points_obj, gradient=False)  # type: ignore[return-value]


# ----------------------------------------------------------------------------- building


def grid_axes(lower: np.ndarray, upper: np.ndarray, voxel_size: float, margin: float) -> tuple[np.ndarray, tuple[int, int, int]]:
    """Origin (3,) and shape of a grid covering the box [lower, upper] grown by ``margin`` (m)."""
    lo = np.asarray(lower, dtype=np.float64) - margin
    hi = np.asarray(upper, dtype=np.float64) + margin
    shape = tuple(int(n) for n in np.ceil((hi - lo) / voxel_size).astype(np.int64) + 1)
    return lo, shape  # type: ignore[return-value]


def compute_sdf_grid(vertices: np.ndarray, faces: np.ndarray, voxel_size: float = 0.002, margin: float = 0.03) -> SdfGrid:
    """Signed distance grid of a triangle mesh.

    Args:
        vertices: V x 3 mesh vertices in the object frame, metres.
        faces: F x 3 vertex indices.
        voxel_size: voxel spacing, metres (2 mm suits 10-20 cm objects).
        margin: distance (m) the grid extends beyond the mesh's bounding box.
    """
    import open3d as o3d

    scene = triangle_scene(vertices, faces)  # checks the mesh: triangles, finite vertices, indices in range
    vertices = np.asarray(vertices, dtype=np.float64)
    if not (np.isfinite(voxel_size) and voxel_size > 0):
        raise BadInputError("voxel_size", f"must be positive, got {voxel_size}")
    if not (np.isfinite(margin) and margin >= 0):
        raise BadInputError("margin", f"must be >= 0, got {margin}")
    origin, shape = grid_axes(vertices.min(axis=0), vertices.max(axis=0), voxel_size, margin)
    if int(np.prod(shape)) > MAX_VOXELS:
        raise BadInputError("voxel_size", f"{voxel_size} m gives a {shape} grid (over {MAX_VOXELS} voxels)")
    axes = [origin[d] + voxel_size * np.arange(shape[d]) for d in range(3)]
    query = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).astype(np.float32)
    values = scene.compute_signed_distance(o3d.core.Tensor(query), nsamples=SIGN_RAYS).numpy()
    return SdfGrid(np.ascontiguousarray(values, dtype=np.float32), origin, float(voxel_size))


def mesh_key(vertices: np.ndarray, faces: np.ndarray, voxel_size: float, margin: float) -> str:
    """Hex hash of a mesh's geometry and the grid parameters: the cache key."""
    h = hashlib.sha256()
    h.update(f"sdf-v{SDF_CACHE_VERSION} voxel={voxel_size!r} margin={margin!r} rays={SIGN_RAYS}".encode())
    h.update(np.ascontiguousarray(vertices, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(faces, dtype=np.int64).tobytes())
    return h.hexdigest()


def save_sdf_grid(path: str | Path, grid: SdfGrid, key: str = "") -> Path:
    """Write ``grid`` to ``path`` (.npz, deflated: the demo's five 2 mm grids take 2.95 MB instead of
    10.8 MB, from 3 % (the cracker box) to 85 % (the mug) of the raw grid; 3-12 ms to read one) atomically."""
    path = Path(path)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            np.savez_compressed(f, values=grid.values, origin=grid.origin, voxel_size=np.float64(grid.voxel_size), key=np.str_(key))
    return path


def load_sdf_grid(path: str | Path, key: str | None = None) -> SdfGrid:
    """Read a grid written by :func:`save_sdf_grid`; BadInputError if it is corrupt or (given ``key``)
    was made from another mesh or other parameters."""
    path = Path(path)
    try:
        with np.load(path) as z:
            values, origin, voxel, stored = z["values"], z["origin"], float(z["voxel_size"]), str(z["key"])
    except Exception as e:  # zipfile / pickle / KeyError variants
        raise BadInputError(path, f"not a readable SDF grid ({type(e).__name__}: {e})") from None
    if values.ndim != 3 or origin.shape != (3,) or not voxel > 0:
        raise BadInputError(path, f"malformed SDF grid (values {values.shape}, origin {origin.shape})")
    if key is not None and stored != key:
        raise BadInputError(path, "SDF grid was computed from another mesh or other grid parameters")
    return SdfGrid(values.astype(np.float32, copy=False), origin.astype(np.float64), voxel)


def cached_sdf_grid(
    vertices: np.ndarray, faces: np.ndarray, cache_dir: str | Path | None, name: str = "mesh",
    voxel_size: float = 0.002, margin: float = 0.03,
) -> SdfGrid:
    """The grid of a mesh, read from ``cache_dir/<name>-<hash>.npz`` where present, else computed and
    stored there (``cache_dir`` None: computed, not stored)."""
    if cache_dir is None:
        return compute_sdf_grid(vertices, faces, voxel_size, margin)
    key = mesh_key(vertices, faces, voxel_size, margin)
    path = Path(cache_dir) / f"{name}-{key[:20]}.npz"
    if path.is_file():
        try:
            return load_sdf_grid(path, key)
        except BadInputError:
            pass  # a corrupt or colliding file: recompute and replace it
    grid = compute_sdf_grid(vertices, faces, voxel_size, margin)
    save_sdf_grid(path, grid, key)
    return grid


def model_sdf(model: "ObjectModel", cache_dir: str | Path | None, voxel_size: float = 0.002, margin: float = 0.03) -> SdfGrid:
    """The SDF grid of an object model's mesh (model frame), cached under ``cache_dir``."""
    mesh = model.mesh
    return cached_sdf_grid(np.asarray(mesh.vertices), np.asarray(mesh.faces), cache_dir, model.name, voxel_size, margin)


# ----------------------------------------------------------------------------- look-ups


def sdf_lookup(grid: SdfGrid, points_obj: np.ndarray, gradient: bool = True) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """Trilinear signed distance (N,) and, with ``gradient``, its gradient (N x 3) at N x 3 points.

    Points outside the grid get ``|p - c| + sdf(c)`` with ``c`` the nearest grid point (see module doc);
    their gradient is the exact derivative of that expression.
    """
    p = np.asarray(points_obj, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise BadInputError("points_obj", f"expected shape Nx3, got {'x'.join(map(str, p.shape))}")
    shape = np.array(grid.values.shape)
    x = (p - grid.origin) / grid.voxel_size  # continuous voxel coordinates
    xc = np.clip(x, 0.0, shape - 1)
    if not gradient:  # the same trilinear interpolant in one C call
        from scipy.ndimage import map_coordinates

        value = map_coordinates(grid.values, xc.T, order=1, mode="nearest", output=np.float64)
        outside = (x - xc) * grid.voxel_size
        return value + np.sqrt(np.einsum("ij,ij->i", outside, outside))
    i0 = np.minimum(xc.astype(np.int64), shape - 2)  # lower corner; cells [i0, i0 + 1]
    f = xc - i0
    sy, sz = shape[1] * shape[2], shape[2]
    base = i0[:, 0] * sy + i0[:, 1] * sz + i0[:, 2]
    flat = grid.values.reshape(-1)
    c = [flat[base + (dx * sy + dy * sz + dz)] for dx in (0, 1) for dy in (0, 1) for dz in (0, 1)]
    fx, fy, fz = f[:, 0], f[:, 1], f[:, 2]
    gx, gy, gz = 1.0 - fx, 1.0 - fy, 1.0 - fz
    # interpolate along z, then y, then x
    c00 = c[0] * gz + c[1] * fz
    c01 = c[2] * gz + c[3] * fz
    c10 = c[4] * gz + c[5] * fz
    c11 = c[6] * gz + c[7] * fz
    c0 = c00 * gy + c01 * fy
    c1 = c10 * gy + c11 * fy
    value = c0 * gx + c1 * fx
    outside = (x - xc) * grid.voxel_size  # exactly zero on the axes inside the grid
    out_dist = np.sqrt(np.einsum("ij,ij->i", outside, outside))
    value = value + out_dist
    if not gradient:
        return value
    d_dx = c1 - c0
    d_dy = (c01 - c00) * gx + (c11 - c10) * fx
    d_dz = ((c[1] - c[0]) * gy + (c[3] - c[2]) * fy) * gx + ((c[5] - c[4]) * gy + (c[7] - c[6]) * fy) * fx
    grad = np.stack([d_dx, d_dy, d_dz], axis=1) / grid.voxel_size
    clamped = (x < 0.0) | (x > shape - 1)
    grad[clamped] = 0.0
    far = out_dist > 0
    if np.any(far):
        grad[far] += outside[far] / out_dist[far, None]
    return value, grad
