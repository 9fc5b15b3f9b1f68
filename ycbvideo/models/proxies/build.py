"""Assemble one class's proxy: its solid centred on its bounding box, its texture atlas and UVs, its
model points. Vertices are kept to 1 micrometre, the precision the OBJ file stores, so that the
in-memory proxy and the written one are the same mesh."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ycbvideo.models.proxies.atlas import atlas_uv, bake, pack_charts
from ycbvideo.models.proxies.catalogue import proxy_spec
from ycbvideo.models.proxies.mesh import Solid, translation

if TYPE_CHECKING:
    import trimesh

POINT_COUNT = 2620  # model points per class, as in the YCB-Video models' points.xyz
VERTEX_DECIMALS = 6  # decimals of metres and of UVs, as written to the OBJ


@dataclass(frozen=True)
class Proxy:
    """A built proxy model.

    Attributes:
        name: class name.
        solid: the watertight solid, model frame (bounding box centred at the origin), metres.
        uv: (F, 3, 2) atlas UVs of each triangle corner (v up).
        texture: (N, N, 3) uint8 RGB atlas, row 0 at the top.
        seed: the class's fixed seed.
    """

    name: str
    solid: Solid
    uv: np.ndarray
    texture: np.ndarray
    seed: int

    def mesh(self) -> "trimesh.Trimesh":
        """The untextured, watertight mesh (one vertex per surface point)."""
        return self.solid.trimesh()

    def corner_texture_indices(self) -> tuple[np.ndarray, np.ndarray]:
        """(unique UVs (T, 2), (F, 3) index of each triangle corner's UV in them), in a fixed order."""
        uniq, inverse = np.unique(self.uv.reshape(-1, 2), axis=0, return_inverse=True)
        return uniq, inverse.reshape(-1, 3)

    def textured_mesh(self) -> "trimesh.Trimesh":
        """The textured mesh as renderers take it: vertices split where their UVs differ (texture seams),
        ``visual`` a TextureVisuals with the atlas image."""
        import trimesh
        from PIL import Image

        keys = np.concatenate([self.solid.faces.reshape(-1, 1).astype(np.float64), self.uv.reshape(-1, 2)], axis=1)
        uniq, inverse = np.unique(keys, axis=0, return_inverse=True)
        vertices = self.solid.vertices[uniq[:, 0].astype(np.int64)]
        visual = trimesh.visual.TextureVisuals(uv=uniq[:, 1:], image=Image.fromarray(self.texture))
        return trimesh.Trimesh(vertices, inverse.reshape(-1, 3), visual=visual, process=False)

    def surface_points(self, count: int = POINT_COUNT) -> np.ndarray:
        """(count, 3) points uniformly distributed over the surface (area-weighted), seeded by the class."""
        return sample_surface(self.solid.vertices, self.solid.faces, count, self.seed)


def sample_surface(vertices: np.ndarray, faces: np.ndarray, count: int, seed: int) -> np.ndarray:
    """(count, 3) points drawn uniformly by area on the triangles (F, 3) of (V, 3) vertices."""
    rng = np.random.default_rng(seed)
    tri = vertices[faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    cdf = np.cumsum(area)
    face = np.minimum(np.searchsorted(cdf, rng.random(count) * cdf[-1], side="right"), len(faces) - 1)
    r1, r2 = rng.random(count), rng.random(count)
    sq = np.sqrt(r1)
    a, b, c = (1.0 - sq), sq * (1.0 - r2), sq * r2
    t = tri[face]
    return a[:, None] * t[:, 0] + b[:, None] * t[:, 1] + c[:, None] * t[:, 2]


def build_proxy(name: str) -> Proxy:
    """Build class ``name``'s proxy from its catalogue recipe (deterministic)."""
    spec = proxy_spec(name)
    dims = np.asarray(spec.dims, dtype=np.float64)
    solid = spec.shape(dims)
    lo, hi = solid.vertices.min(axis=0), solid.vertices.max(axis=0)
    solid = solid.transformed(translation(-0.5 * (lo + hi)))
    solid = Solid(
        np.round(solid.vertices, VERTEX_DECIMALS) + 0.0,  # + 0.0 turns -0.0 into 0.0
        solid.faces,
        solid.uv,
        solid.face_chart,
        solid.charts,
    )
    rects = pack_charts(solid.charts, spec.texture_size)
    texture = bake(solid, rects, spec.texture_size, spec.painter, 0.5 * dims)
    uv = np.round(atlas_uv(solid, rects, spec.texture_size), VERTEX_DECIMALS) + 0.0
    return Proxy(name, solid, uv, texture, spec.seed)
