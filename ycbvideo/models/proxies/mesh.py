"""The proxies' mesh representation: a watertight solid whose triangles carry per-corner texture coordinates.

A ``Solid`` has one vertex per surface point (so it is watertight: every edge is shared by exactly two
triangles); texture seams exist only in the per-corner ``(s, t)`` coordinates, which are local to the
``Chart`` each triangle belongs to. A chart is a rectangle of the texture atlas together with the surface it
covers, given as a grid of points, so that the texture can be painted from 3D positions (``atlas.bake``).

Surfaces are built from vertex-index grids (``SolidBuilder.add_grid``): rows along the chart's ``t``,
columns along ``s``; a closed ring repeats its first column at the end, and a pole (a cap's centre) is a row
that repeats one index. Each cell becomes two triangles whose normal is ``ds x dt``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np

TileSymmetry = Literal["rot180", "rot90"]


@dataclass(frozen=True)
class Chart:
    """A texture chart: the surface that a rectangle of the atlas covers.

    Attributes:
        name: what the chart is (e.g. ``"side"``, ``"top"``); painters may use it.
        grid: (R, C, 3) surface points (metres); texture point (s, t) lies at the bilinear interpolation
            of ``grid`` at parameters (s, t).
        s: (C,) increasing column parameters from 0 to 1.
        t: (R,) increasing row parameters from 0 to 1.
        width: physical size (m) along s, for the texel density.
        height: physical size (m) along t.
        symmetry: the painted tile is made exactly invariant under this image rotation (for the charts of
            symmetric objects whose faces share one tile).
    """

    name: str
    grid: np.ndarray
    s: np.ndarray
    t: np.ndarray
    width: float
    height: float
    symmetry: TileSymmetry | None = None

    def transformed(self, T: np.ndarray) -> "Chart":
        """This chart with its grid mapped by the 4x4 transform ``T``."""
        return replace(self, grid=apply_transform(self.grid, T))


@dataclass(frozen=True)
class Solid:
    """A closed triangle mesh with per-corner chart coordinates.

    Attributes:
        vertices: (V, 3) float64 metres.
        faces: (F, 3) int64 vertex indices, counter-clockwise seen from outside.
        uv: (F, 3, 2) float64 chart-local (s, t) of each triangle corner.
        face_chart: (F,) int64 index into ``charts``.
        charts: the texture charts.
    """

    vertices: np.ndarray
    faces: np.ndarray
    uv: np.ndarray
    face_chart: np.ndarray
    charts: tuple[Chart, ...]

    def transformed(self, T: np.ndarray) -> "Solid":
        """This solid (vertices and chart grids) mapped by the 4x4 rigid or scaling transform ``T``."""
        faces = self.faces if np.linalg.det(T[:3, :3]) > 0 else self.faces[:, ::-1]
        uv = self.uv if np.linalg.det(T[:3, :3]) > 0 else self.uv[:, ::-1]
        return Solid(
            apply_transform(self.vertices, T),
            faces,
            uv,
            self.face_chart,
            tuple(c.transformed(T) for c in self.charts),
        )

    def trimesh(self):
        """The solid as a plain (untextured) trimesh.Trimesh, vertices shared: watertight."""
        import trimesh

        return trimesh.Trimesh(self.vertices, self.faces, process=False)


def apply_transform(points: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Map (..., 3) points by a 4x4 transform."""
    p = np.asarray(points, dtype=np.float64)
    return p @ T[:3, :3].T + T[:3, 3]


def translation(offset: np.ndarray) -> np.ndarray:
    """4x4 transform that adds ``offset`` (3,)."""
    T = np.eye(4)
    T[:3, 3] = offset
    return T


def scaling(factors: np.ndarray) -> np.ndarray:
    """4x4 transform that scales each axis by ``factors`` (3,)."""
    return np.diag([*np.asarray(factors, dtype=np.float64), 1.0])


def rotation(R: np.ndarray) -> np.ndarray:
    """4x4 transform of the 3x3 rotation ``R``."""
    T = np.eye(4)
    T[:3, :3] = R
    return T


def arc_params(points: np.ndarray, axis: int) -> np.ndarray:
    """Normalised cumulative length (0..1) along ``axis`` of a (R, C, 3) grid, averaged over the other axis."""
    d = np.linalg.norm(np.diff(points, axis=axis), axis=-1).mean(axis=1 - axis)
    cum = np.concatenate([[0.0], np.cumsum(d)])
    if cum[-1] <= 0:
        return np.linspace(0.0, 1.0, len(cum))
    return cum / cum[-1]


def grid_chart(name: str, grid: np.ndarray, symmetry: TileSymmetry | None = None) -> Chart:
    """A chart over an (R, C, 3) point grid, parametrised by arc length along rows and columns."""
    s = arc_params(grid, axis=1)
    t = arc_params(grid, axis=0)
    width = float(np.linalg.norm(np.diff(grid, axis=1), axis=-1).sum(axis=1).max())
    height = float(np.linalg.norm(np.diff(grid, axis=0), axis=-1).sum(axis=0).max())
    return Chart(name, np.asarray(grid, dtype=np.float64), s, t, max(width, 1e-6), max(height, 1e-6), symmetry)


@dataclass
class SolidBuilder:
    """Accumulates vertices, charts and grid-shaped surface patches into a ``Solid`` (local, not shared)."""

    _vertices: list[np.ndarray] = field(default_factory=list)
    _faces: list[np.ndarray] = field(default_factory=list)
    _uv: list[np.ndarray] = field(default_factory=list)
    _face_chart: list[np.ndarray] = field(default_factory=list)
    _charts: list[Chart] = field(default_factory=list)
    _count: int = 0

    def add_vertices(self, points: np.ndarray) -> np.ndarray:
        """Add (..., 3) points; returns their indices with the same leading shape."""
        p = np.asarray(points, dtype=np.float64)
        flat = p.reshape(-1, 3)
        idx = np.arange(self._count, self._count + len(flat))
        self._vertices.append(flat)
        self._count += len(flat)
        return idx.reshape(p.shape[:-1])

    def vertex(self, index: np.ndarray) -> np.ndarray:
        """Positions of already added vertices (any index shape)."""
        allv = np.concatenate(self._vertices) if len(self._vertices) != 1 else self._vertices[0]
        return allv[np.asarray(index)]

    def add_chart(self, chart: Chart) -> int:
        """Register a chart; returns its index."""
        self._charts.append(chart)
        return len(self._charts) - 1

    def add_faces(self, faces: np.ndarray, uv: np.ndarray, chart: int) -> None:
        """Add (F, 3) triangles with their (F, 3, 2) chart coordinates on chart ``chart``."""
        faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
        self._faces.append(faces)
        self._uv.append(np.asarray(uv, dtype=np.float64).reshape(-1, 3, 2))
        self._face_chart.append(np.full(len(faces), chart, dtype=np.int64))

    def add_grid(
        self,
        index: np.ndarray,
        s: np.ndarray,
        t: np.ndarray,
        chart: int,
        skip: np.ndarray | None = None,
        flip: bool = False,
        anti: np.ndarray | None = None,
    ) -> None:
        """Triangulate an (R, C) grid of vertex indices with chart parameters ``s`` (C,) and ``t`` (R,).

        Each cell (r, c) gives two triangles with normal ``ds x dt`` (reversed when ``flip``), split along
        its diagonal from (r, c) to (r+1, c+1), or the other one where ``anti`` (R-1, C-1) is true;
        triangles with a repeated index (at poles) are dropped; cells where ``skip`` is true stay open.
        """
        index = np.asarray(index)
        R, C = index.shape
        rr, cc = np.meshgrid(np.arange(R - 1), np.arange(C - 1), indexing="ij")
        keep = np.ones(rr.shape, bool) if skip is None else ~np.asarray(skip, bool)
        other = np.zeros(rr.shape, bool) if anti is None else np.asarray(anti, bool)
        for cells, split in ((keep & ~other, "main"), (keep & other, "anti")):
            r, c = rr[cells], cc[cells]
            a, b, cc1, d = (r, c), (r, c + 1), (r + 1, c + 1), (r + 1, c)
            tris = [(a, b, cc1), (a, cc1, d)] if split == "main" else [(a, b, d), (b, cc1, d)]
            for corners in tris:
                if flip:
                    corners = corners[::-1]
                f = np.stack([index[p] for p in corners], axis=1)
                uv = np.stack([np.stack([s[p[1]], t[p[0]]], axis=-1) for p in corners], axis=1)
                ok = (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])
                self.add_faces(f[ok], uv[ok], chart)

    def build(self) -> Solid:
        """The accumulated solid; vertices not used by any triangle are dropped."""
        vertices = np.concatenate(self._vertices)
        faces = np.concatenate(self._faces)
        used = np.zeros(len(vertices), bool)
        used[faces.ravel()] = True
        remap = np.cumsum(used) - 1
        return Solid(
            vertices[used],
            remap[faces],
            np.concatenate(self._uv),
            np.concatenate(self._face_chart),
            tuple(self._charts),
        )


def closed_ring_index(index: np.ndarray) -> np.ndarray:
    """Append the first column to an (R, M) index grid: the closing seam column of a ring."""
    return np.concatenate([index, index[:, :1]], axis=1)
