"""Watertight surface primitives on a ``SolidBuilder``: lofts (revolved profiles, swept tubes), grid boxes,
extruded outlines, and tubes grafted onto holes cut in a loft (mug handles, a drill's grip).

All lengths are metres. Lofts stack (M,)-point rings; the rings' points run counter-clockwise seen from
the end the rings advance towards, so that the surface normal ``ds x dt`` points outwards.
"""

from __future__ import annotations

import numpy as np

from ycbvideo.errors import BadInputError
from ycbvideo.models.proxies.mesh import Chart, SolidBuilder, TileSymmetry, closed_ring_index, grid_chart
from ycbvideo.models.proxies.triangulate import triangulate_region


def add_surface(
    b: SolidBuilder,
    index: np.ndarray,
    name: str,
    skip: np.ndarray | None = None,
    flip: bool = False,
    symmetry: TileSymmetry | None = None,
) -> int:
    """Triangulate the vertex-index grid ``index`` (R, C) as one chart named ``name``; returns the chart."""
    chart = grid_chart(name, b.vertex(index), symmetry)
    cid = b.add_chart(chart)
    b.add_grid(index, chart.s, chart.t, cid, skip=skip, flip=flip)
    return cid


def ring_grid(
    b: SolidBuilder, rings: np.ndarray, start_pole: np.ndarray | None = None, end_pole: np.ndarray | None = None
) -> np.ndarray:
    """Add the vertices of (K, M, 3) rings and optional end poles; returns the closed (R, M+1) index grid.

    A pole is a row repeating one vertex, so a cap closes as a fan of triangles around it.
    """
    rings = np.asarray(rings, dtype=np.float64)
    K, M, _ = rings.shape
    idx = b.add_vertices(rings)
    rows = [idx]
    if start_pole is not None:
        rows.insert(0, np.full((1, M), b.add_vertices(np.asarray(start_pole, dtype=np.float64)[None])[0]))
    if end_pole is not None:
        rows.append(np.full((1, M), b.add_vertices(np.asarray(end_pole, dtype=np.float64)[None])[0]))
    return closed_ring_index(np.concatenate(rows, axis=0))


def circle(m: int, phase: float = 0.0) -> np.ndarray:
    """(m, 2) unit circle points counter-clockwise from angle ``phase``."""
    a = phase + 2.0 * np.pi * np.arange(m) / m
    return np.stack([np.cos(a), np.sin(a)], axis=1)


def superellipse(m: int, a: float, b: float, exponent: float = 2.0, phase: float = 0.0) -> np.ndarray:
    """(m, 2) points of |x/a|^e + |y/b|^e = 1, counter-clockwise, at evenly spaced parameter angles."""
    ang = phase + 2.0 * np.pi * np.arange(m) / m
    c, s = np.cos(ang), np.sin(ang)
    p = 2.0 / exponent
    return np.stack([a * np.sign(c) * np.abs(c) ** p, b * np.sign(s) * np.abs(s) ** p], axis=1)


def rounded_rectangle(m: int, half_x: float, half_y: float, radius: float) -> np.ndarray:
    """(m, 2) points of a rounded rectangle, counter-clockwise from (half_x, 0), evenly spaced by arc
    length; with m % 4 == 0 the four extreme points exist exactly."""
    r = min(radius, half_x, half_y)
    ex, ey = half_x - r, half_y - r
    quarter = ex + ey + 0.5 * np.pi * r  # one quadrant's boundary length, from (half_x, 0) to (0, half_y)

    def first_quadrant(d: np.ndarray) -> np.ndarray:
        a = np.clip((d - ey) / max(r, 1e-12), 0.0, 0.5 * np.pi)
        x = np.where(d < ey, half_x, np.where(d < ey + 0.5 * np.pi * r, ex + r * np.cos(a), ex - (d - ey - 0.5 * np.pi * r)))
        y = np.where(d < ey, d, np.where(d < ey + 0.5 * np.pi * r, ey + r * np.sin(a), half_y))
        return np.stack([x, y], axis=1)

    d = np.arange(m) * (4.0 * quarter / m)
    k = np.minimum((d // quarter).astype(int), 3)
    local = d - k * quarter
    mirrored = k % 2 == 1  # quadrants 1 and 3 run from the axis back, mirrored
    q = first_quadrant(np.where(mirrored, quarter - local, local))
    sign_x = np.where((k == 1) | (k == 2), -1.0, 1.0)
    sign_y = np.where(k >= 2, -1.0, 1.0)
    return q * np.stack([sign_x, sign_y], axis=1)


def revolve_rings(profile: np.ndarray, ring: np.ndarray) -> np.ndarray:
    """(K, M, 3) rings: ``ring`` (M, 2) scaled by the profile radius, at the profile height.

    ``profile`` is (K, 2) of (radius, z), or (K, 3) of (radius_x, radius_y, z) for oval sections.
    """
    profile = np.asarray(profile, dtype=np.float64)
    sx = profile[:, 0]
    sy = profile[:, 1] if profile.shape[1] == 3 else profile[:, 0]
    z = profile[:, -1]
    return np.stack(
        [ring[None, :, 0] * sx[:, None], ring[None, :, 1] * sy[:, None], np.broadcast_to(z[:, None], (len(z), len(ring)))],
        axis=-1,
    )


def hole_loops(index: np.ndarray, rows: tuple[int, int], cols: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """The boundary of the cells rows[0]..rows[1]-1 x cols[0]..cols[1]-1 of an index grid, two ways.

    Returns (outward, inward): ``outward`` runs counter-clockwise seen from outside (along +s on row
    rows[0] first), for a tube leaving the surface; ``inward`` is the loop for a tube arriving at the
    surface, starting at (rows[1], cols[0]) so that its vertex k mirrors ``outward``'s vertex k across the
    hole's middle row.
    """
    r0, r1 = rows
    c0, c1 = cols
    bottom = [index[r0, c] for c in range(c0, c1)]
    right = [index[r, c1] for r in range(r0, r1)]
    top = [index[r1, c] for c in range(c1, c0, -1)]
    left = [index[r, c0] for r in range(r1, r0, -1)]
    outward = np.array(bottom + right + top + left)
    top_f = [index[r1, c] for c in range(c0, c1)]
    right_f = [index[r, c1] for r in range(r1, r0, -1)]
    bottom_f = [index[r0, c] for c in range(c1, c0, -1)]
    left_f = [index[r, c0] for r in range(r0, r1)]
    inward = np.array(top_f + right_f + bottom_f + left_f)
    return outward, inward


def hole_mask(index: np.ndarray, holes: list[tuple[tuple[int, int], tuple[int, int]]]) -> np.ndarray:
    """(R-1, C-1) bool mask of the grid cells inside the given (rows, cols) holes."""
    mask = np.zeros((index.shape[0] - 1, index.shape[1] - 1), bool)
    for (r0, r1), (c0, c1) in holes:
        mask[r0:r1, c0:c1] = True
    return mask


def add_tube(
    b: SolidBuilder, start: np.ndarray, middle: np.ndarray, end: np.ndarray | None, name: str, end_pole: np.ndarray | None = None
) -> int:
    """A tube from the existing vertex loop ``start`` (L,) through new rings ``middle`` (K, L, 3) to the
    existing loop ``end`` (L,), or to a new pole ``end_pole`` (3,) that caps it."""
    mid = b.add_vertices(middle)
    rows = [np.asarray(start)[None], mid]
    if end is not None:
        rows.append(np.asarray(end)[None])
    else:
        rows.append(np.full((1, len(start)), b.add_vertices(np.asarray(end_pole, dtype=np.float64)[None])[0]))
    return add_surface(b, closed_ring_index(np.concatenate(rows, axis=0)), name)


# --- boxes -----------------------------------------------------------------------------------------


def add_box(
    b: SolidBuilder,
    extents: np.ndarray,
    cell: float,
    square_axis: int | None = None,
    names: tuple[str, ...] = ("+x", "-x", "+y", "-y", "+z", "-z"),
) -> None:
    """An axis-aligned box centred at the origin, each face a grid of about ``cell``-sized squares.

    Each face's chart has s along ``up x n`` and t along ``up`` for the side faces (``up`` = z, or
    ``square_axis``), and s, t along the other two axes (t mirrored on the bottom face) for the two end faces.

    With ``square_axis`` (the long axis of a square prism: the other two extents equal), the four side
    faces share one chart and the two end faces another, laid out so that every rotation of the prism's
    symmetry group (dihedral, order 8) maps chart coordinates to chart coordinates: the side tile needs
    180-degree and the end tile 90-degree invariance, which the charts request. Cell counts are then even
    and every face is split in a "union jack" pattern (each cell's diagonal points away from the face's
    centre), so the group also maps the triangles onto triangles.
    """
    ext = np.asarray(extents, dtype=np.float64)
    up = 2 if square_axis is None else square_axis
    a1, a2 = (up + 1) % 3, (up + 2) % 3
    if square_axis is not None and abs(ext[a1] - ext[a2]) > 1e-12:
        raise BadInputError("extents", f"a square prism needs equal extents across axis {square_axis}, got {ext}")
    n = np.maximum(1, np.round(ext / cell).astype(int))
    if square_axis is not None:
        n = 2 * np.maximum(1, np.round(ext / (2 * cell)).astype(int))
        n[a2] = n[a1]
    lattice: dict[tuple[int, int, int], int] = {}

    def vid(ijk: tuple[int, int, int]) -> int:
        if ijk not in lattice:
            p = (np.array(ijk) / n - 0.5) * ext
            lattice[ijk] = int(b.add_vertices(p[None])[0])
        return lattice[ijk]

    shared: dict[str, int] = {}
    eye = np.eye(3, dtype=int)
    for axis in range(3):
        for sign in (1, -1):
            normal = sign * eye[axis]
            if axis == up:
                s_axis, t_axis = eye[a1], sign * eye[a2]
            else:
                t_axis = eye[up]
                s_axis = np.cross(eye[up], normal)
            sa, ta = int(np.flatnonzero(s_axis)[0]), int(np.flatnonzero(t_axis)[0])
            ns, nt = n[sa], n[ta]
            index = np.empty((nt + 1, ns + 1), dtype=np.int64)
            for r in range(nt + 1):
                for c in range(ns + 1):
                    ijk = [0, 0, 0]
                    ijk[axis] = n[axis] if sign > 0 else 0
                    ijk[sa] = c if s_axis[sa] > 0 else ns - c
                    ijk[ta] = r if t_axis[ta] > 0 else nt - r
                    index[r, c] = vid(tuple(ijk))
            s = np.arange(ns + 1) / ns
            t = np.arange(nt + 1) / nt
            kind = "end" if axis == up else "side"
            name = names[2 * axis + (0 if sign > 0 else 1)]
            if square_axis is not None and kind in shared:
                cid = shared[kind]
            else:
                symmetry = None if square_axis is None else ("rot90" if kind == "end" else "rot180")
                chart = Chart(
                    kind if square_axis is not None else name,
                    b.vertex(index),
                    s,
                    t,
                    float(ext[sa]),
                    float(ext[ta]),
                    symmetry,
                )
                cid = b.add_chart(chart)
                shared[kind] = cid
            anti = None
            if square_axis is not None:
                cs = (np.arange(ns) + 0.5) - 0.5 * ns
                ct = (np.arange(nt) + 0.5) - 0.5 * nt
                anti = (ct[:, None] * cs[None, :]) < 0
            b.add_grid(index, s, t, cid, anti=anti)


# --- extrusions ------------------------------------------------------------------------------------


def add_extrusion(
    b: SolidBuilder,
    loops: list[np.ndarray],
    thickness,
    spacing: float,
    names: tuple[str, str, str] = ("top", "bottom", "edge"),
) -> None:
    """A slab over the planar region of ``loops`` (outline counter-clockwise, holes clockwise; (N, 2) m),
    between z = -thickness(xy)/2 and +thickness(xy)/2, with caps triangulated at about ``spacing``.

    ``thickness`` maps (N, 2) points to (N,) positive thicknesses (m).
    """
    loops, interior, tris = triangulate_region(loops, spacing)
    pts2 = np.concatenate(loops + [interior])
    half = 0.5 * np.asarray(thickness(pts2), dtype=np.float64)
    if np.any(half <= 0):
        raise BadInputError("thickness", "must be positive everywhere on the outline")
    top = b.add_vertices(np.column_stack([pts2, half]))
    bottom = b.add_vertices(np.column_stack([pts2, -half]))
    lo, hi = pts2.min(axis=0), pts2.max(axis=0)
    size = hi - lo
    for name, idx, sign in ((names[0], top, 1.0), (names[1], bottom, -1.0)):
        gs = np.linspace(lo[0], hi[0], 17)
        gt = np.linspace(lo[1], hi[1], 17)
        gx, gy = np.meshgrid(gs if sign > 0 else gs[::-1], gt, indexing="xy")
        flat = np.column_stack([gx.ravel(), gy.ravel()])
        gz = sign * 0.5 * np.asarray(thickness(flat)).reshape(gx.shape)
        chart = Chart(name, np.stack([gx, gy, gz], -1), np.linspace(0, 1, 17), np.linspace(0, 1, 17), float(size[0]), float(size[1]))
        cid = b.add_chart(chart)
        p = pts2[tris]
        s = (p[..., 0] - lo[0]) / size[0]
        if sign < 0:
            s = 1.0 - s
        uv = np.stack([s, (p[..., 1] - lo[1]) / size[1]], axis=-1)
        f = idx[tris]
        if sign < 0:
            f, uv = f[:, ::-1], uv[:, ::-1]
        b.add_faces(f, uv, cid)
    start = 0
    for loop in loops:
        sl = slice(start, start + len(loop))
        index = closed_ring_index(np.stack([bottom[sl], top[sl]]))
        add_surface(b, index, names[2])
        start += len(loop)


# --- curves ----------------------------------------------------------------------------------------


def bezier(control: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Points (N, D) and unit tangents (N, D) of the cubic Bezier curve with (4, D) ``control`` at (N,) u."""
    c = np.asarray(control, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)[:, None]
    w = 1.0 - u
    p = w**3 * c[0] + 3 * w**2 * u * c[1] + 3 * w * u**2 * c[2] + u**3 * c[3]
    d = 3 * w**2 * (c[1] - c[0]) + 6 * w * u * (c[2] - c[1]) + 3 * u**2 * (c[3] - c[2])
    return p, d / np.linalg.norm(d, axis=1, keepdims=True)


def polyline(points: list[tuple[float, float]], step: float) -> np.ndarray:
    """(N, 2) points along the open polyline through ``points``, at most ``step`` apart, endpoints kept."""
    pts = np.asarray(points, dtype=np.float64)
    out = []
    for a, c in zip(pts[:-1], pts[1:]):
        k = max(1, int(np.ceil(np.linalg.norm(c - a) / step)))
        out.append(a + (c - a) * (np.arange(k) / k)[:, None])
    out.append(pts[-1:])
    return np.concatenate(out)


def resample_loop(loop: np.ndarray, step: float) -> np.ndarray:
    """A closed (N, 2) loop with points inserted so that no segment is longer than ``step``."""
    closed = np.concatenate([loop, loop[:1]])
    return polyline(list(map(tuple, closed)), step)[:-1]
