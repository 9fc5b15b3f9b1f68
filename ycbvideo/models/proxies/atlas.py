"""Texture atlas for a ``Solid``: pack its charts into one square image, paint the image from the 3D
surface each texel covers, and map the per-corner chart coordinates to atlas UVs.

Image rows run downwards, UV's v upwards (the OBJ convention): chart point (s, t) of a chart placed at
texel column x0, row y0, size w x h, has u = (x0 + s w) / N and v = 1 - (y0 + t h) / N.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ycbvideo.errors import BadInputError
from ycbvideo.models.proxies.mesh import Chart, Solid

PAD = 8  # texels of edge-replicated margin around each chart (keeps filtering from bleeding)
ALIGN = 8  # chart sizes and places are multiples of this, so the first mipmap levels keep each tile whole


@dataclass(frozen=True)
class SurfaceSamples:
    """Surface points that texels cover, given to a painter.

    Attributes:
        p: (n, 3) positions, metres, model frame.
        n: (n, 3) unit outward normals.
        s, t: (n,) chart coordinates in [0, 1].
        chart: the chart's name.
        half: (3,) half extents of the object's bounding box (m), for relative positions.
        size: the chart's physical (width, height) along s and t, metres.
    """

    p: np.ndarray
    n: np.ndarray
    s: np.ndarray
    t: np.ndarray
    chart: str
    half: np.ndarray
    size: tuple[float, float]


Painter = Callable[[SurfaceSamples], np.ndarray]  # -> (n, 3) RGB in [0, 1]


@dataclass(frozen=True)
class Rect:
    """A chart's place in the atlas, in texels: columns x0..x0+w-1, rows y0..y0+h-1."""

    x0: int
    y0: int
    w: int
    h: int


def chart_texels(chart: Chart, density: float) -> tuple[int, int]:
    """(w, h) texels of a chart at ``density`` texels per metre: multiples of ALIGN, square for charts
    with 90-degree symmetry."""
    w = max(1, int(round(chart.width * density / ALIGN))) * ALIGN
    h = max(1, int(round(chart.height * density / ALIGN))) * ALIGN
    if chart.symmetry == "rot90":
        w = h = max(w, h)
    return w, h


def shelf_pack(sizes: list[tuple[int, int]], size: int) -> list[Rect] | None:
    """Place (w, h) rectangles (plus PAD each side) in a size x size square, tallest first, in rows;
    None when they do not fit. Deterministic: ties keep the input order."""
    order = sorted(range(len(sizes)), key=lambda i: (-sizes[i][1], i))
    rects: list[Rect | None] = [None] * len(sizes)
    x = y = row_h = 0
    for i in order:
        w, h = sizes[i][0] + 2 * PAD, sizes[i][1] + 2 * PAD
        if w > size:
            return None
        if x + w > size:
            x, y, row_h = 0, y + row_h, 0
        if y + h > size:
            return None
        rects[i] = Rect(x + PAD, y + PAD, sizes[i][0], sizes[i][1])
        x += w
        row_h = max(row_h, h)
    return rects  # type: ignore[return-value]


def pack_charts(charts: tuple[Chart, ...], size: int) -> list[Rect]:
    """The largest common texel density at which all charts fit a size x size atlas, and their places."""
    area = sum(c.width * c.height for c in charts)
    density = 0.9 * size / np.sqrt(area)
    for _ in range(200):
        rects = shelf_pack([chart_texels(c, density) for c in charts], size)
        if rects is not None:
            return rects
        density *= 0.97
    raise BadInputError("charts", f"cannot pack {len(charts)} charts into a {size}x{size} atlas")


def atlas_uv(solid: Solid, rects: list[Rect], size: int) -> np.ndarray:
    """(F, 3, 2) atlas UVs of each triangle corner."""
    r = np.array([(q.x0, q.y0, q.w, q.h) for q in rects], dtype=np.float64)[solid.face_chart]
    u = (r[:, None, 0] + solid.uv[..., 0] * r[:, None, 2]) / size
    v = 1.0 - (r[:, None, 1] + solid.uv[..., 1] * r[:, None, 3]) / size
    return np.stack([u, v], axis=-1)


def grid_normals(grid: np.ndarray) -> np.ndarray:
    """(R, C, 3) unit normals ds x dt at the nodes of an (R, C, 3) grid: the mean of the adjacent cells'
    normals (cells collapsed to a point, at poles, contribute nothing)."""
    p00, p01, p10, p11 = grid[:-1, :-1], grid[:-1, 1:], grid[1:, :-1], grid[1:, 1:]
    ds = (p01 - p00) + (p11 - p10)
    dt = (p10 - p00) + (p11 - p01)
    cell = np.cross(ds, dt)
    cell /= np.maximum(np.linalg.norm(cell, axis=-1, keepdims=True), 1e-30)
    acc = np.zeros_like(grid)
    acc[:-1, :-1] += cell
    acc[:-1, 1:] += cell
    acc[1:, :-1] += cell
    acc[1:, 1:] += cell
    norm = np.linalg.norm(acc, axis=-1, keepdims=True)
    return np.where(norm > 1e-12, acc / np.maximum(norm, 1e-30), np.array([0.0, 0.0, 1.0]))


def _interval(params: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Index i and fraction f of each x in the increasing breakpoints ``params``: x ~ params[i] + f gap."""
    i = np.clip(np.searchsorted(params, x, side="right") - 1, 0, len(params) - 2)
    f = np.clip((x - params[i]) / np.maximum(params[i + 1] - params[i], 1e-30), 0.0, 1.0)
    return i, f


def sample_chart(chart: Chart, s: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions and unit normals (h, w, 3) on the chart at the lattice of (w,) s and (h,) t values:
    bilinear on the chart's grid (separable: first along t, then along s)."""
    ri, ft = _interval(chart.t, t)
    ci, fs = _interval(chart.s, s)

    def lerp(g: np.ndarray) -> np.ndarray:
        rows = g[ri] * (1.0 - ft)[:, None, None] + g[ri + 1] * ft[:, None, None]  # (h, C, 3)
        return rows[:, ci] * (1.0 - fs)[None, :, None] + rows[:, ci + 1] * fs[None, :, None]

    n = lerp(grid_normals(chart.grid))
    n /= np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-30)
    return lerp(chart.grid), n


def symmetrize(tile: np.ndarray, symmetry: str | None) -> np.ndarray:
    """Make an (h, w, 3) tile exactly invariant under a half turn ("rot180") or a quarter turn ("rot90")
    by copying one half (one quadrant) rotated into the rest. h, w even (and equal for "rot90")."""
    if symmetry is None:
        return tile
    h, w = tile.shape[:2]
    if symmetry == "rot180":
        top = tile[: h // 2]
        return np.concatenate([top, np.rot90(top, 2)], axis=0)
    n = h // 2
    q = tile[:n, :n]
    out = np.empty_like(tile)
    out[:n, :n] = q
    out[:n, n:] = np.rot90(q, -1)
    out[n:, n:] = np.rot90(q, 2)
    out[n:, :n] = np.rot90(q, 1)
    return out


def bake(solid: Solid, rects: list[Rect], size: int, painter: Painter, half: np.ndarray) -> np.ndarray:
    """The (size, size, 3) uint8 atlas: each chart's texels painted at the surface points they cover."""
    img = np.zeros((size, size, 3), dtype=np.float64)
    filled = np.zeros((size, size), bool)
    for chart, r in zip(solid.charts, rects):
        s = (np.arange(r.w) + 0.5) / r.w
        t = (np.arange(r.h) + 0.5) / r.h
        ss, tt = np.meshgrid(s, t, indexing="xy")
        p, n = sample_chart(chart, s, t)
        samples = SurfaceSamples(p.reshape(-1, 3), n.reshape(-1, 3), ss.ravel(), tt.ravel(), chart.name, np.asarray(half), (chart.width, chart.height))
        rgb = painter(samples)
        tile = np.clip(np.asarray(rgb, dtype=np.float64).reshape(r.h, r.w, 3), 0.0, 1.0)
        tile = np.round(tile * 255.0) / 255.0
        tile = symmetrize(tile, chart.symmetry)
        padded = np.pad(tile, ((PAD, PAD), (PAD, PAD), (0, 0)), mode="edge")
        img[r.y0 - PAD : r.y0 + r.h + PAD, r.x0 - PAD : r.x0 + r.w + PAD] = padded
        filled[r.y0 - PAD : r.y0 + r.h + PAD, r.x0 - PAD : r.x0 + r.w + PAD] = True
    img[~filled] = img[filled].mean(axis=0)
    return np.round(img * 255.0).astype(np.uint8)
