"""The proxies' shapes: one function per kind of object, each returning a watertight ``Solid``.

Every function takes the object's axis-aligned extents ``dims`` (3,) in metres (x, y, z of the model frame;
z is up as the object stands) and builds a solid whose bounding box has exactly those extents (to well
under a millimetre); the caller centres it. Nothing here is random.
"""

from __future__ import annotations

import numpy as np

from ycbvideo.errors import BadInputError
from ycbvideo.models.proxies.mesh import Solid, SolidBuilder, rotation, scaling, translation
from ycbvideo.models.proxies.primitives import (
    add_box,
    add_extrusion,
    add_surface,
    add_tube,
    bezier,
    circle,
    hole_loops,
    hole_mask,
    polyline,
    resample_loop,
    revolve_rings,
    ring_grid,
    rounded_rectangle,
    superellipse,
)
from ycbvideo.models.proxies.triangulate import signed_area

# --- boxes and cans --------------------------------------------------------------------------------


def box(dims: np.ndarray) -> Solid:
    """A plain box (cereal, sugar, gelatin boxes), one chart per face named +x, -x, +y, -y, +z, -z;
    faces divided into cells of about 1/16 of the longest side."""
    b = SolidBuilder()
    add_box(b, dims, float(np.max(dims)) / 16.0)
    return b.build()


def square_prism(dims: np.ndarray, axis: int) -> Solid:
    """A box with a square cross-section across ``axis``, charts laid out for its 8-fold symmetry."""
    b = SolidBuilder()
    add_box(b, dims, float(np.max(dims)) / 16.0, square_axis=axis)
    return b.build()


def can(dims: np.ndarray, segments: int = 64) -> Solid:
    """A food can: a cylinder with rolled rims and recessed lids; dims = (diameter, diameter, height)."""
    r, h = 0.5 * dims[0], dims[2]
    rim = min(0.004, 0.1 * h)
    rec = min(0.0025, 0.08 * h)
    profile = [
        (0.0, rec),
        (r - 0.006, rec),
        (r - 0.0035, 0.0),
        (r - 0.0012, 0.0),
        (r, rim),
        *[(r, z) for z in np.linspace(rim, h - rim, 6)[1:-1]],
        (r, h - rim),
        (r - 0.0012, h),
        (r - 0.0035, h),
        (r - 0.006, h - rec),
        (0.0, h - rec),
    ]
    return revolved(np.array(profile), circle(segments))


def revolved(profile: np.ndarray, ring: np.ndarray) -> Solid:
    """A closed solid of revolution: (K, 2) (radius, z) or (K, 3) (rx, ry, z) profile with end points on
    the axis (they become poles), ``ring`` the (M, 2) unit cross-section."""
    profile = np.asarray(profile, dtype=np.float64)
    if profile[0, 0] != 0 or profile[-1, 0] != 0:
        raise BadInputError("profile", "the first and last profile points must lie on the axis (radius 0)")
    b = SolidBuilder()
    index = ring_grid(b, revolve_rings(profile[1:-1], ring), _pole(profile[0]), _pole(profile[-1]))
    add_surface(b, index, "side")
    return b.build()


def _pole(point: np.ndarray) -> np.ndarray:
    return np.array([0.0, 0.0, point[-1]])


def rounded_can(dims: np.ndarray, corner: float = 0.013, segments: int = 64) -> Solid:
    """A can with a rounded-rectangle cross-section (a potted-meat can), rims at both ends."""
    hx, hy, h = 0.5 * dims[0], 0.5 * dims[1], dims[2]
    insets = [(0.005, 0.0015), (0.0025, 0.0), (0.0008, 0.0), (0.0, 0.003), (0.0, h - 0.003), (0.0008, h), (0.0025, h), (0.005, h - 0.0015)]
    rings = np.stack(
        [np.column_stack([rounded_rectangle(segments, hx - d, hy - d, corner - d), np.full(segments, z)]) for d, z in insets]
    )
    b = SolidBuilder()
    index = ring_grid(b, rings, np.array([0.0, 0.0, 0.0015]), np.array([0.0, 0.0, h - 0.0015]))
    add_surface(b, index, "side")
    return b.build()


# --- bottles ---------------------------------------------------------------------------------------


def bottle(sections: np.ndarray, segments: int = 48) -> Solid:
    """A bottle lofted through (K, 5) sections (rx, ry, exponent, z, x offset): superellipse rings
    centred at (x offset, 0), poles at the first and last section (their radii are ignored)."""
    rings = np.stack(
        [
            np.column_stack([superellipse(segments, rx, ry, e) + [dx, 0.0], np.full(segments, z)])
            for rx, ry, e, z, dx in sections[1:-1]
        ]
    )
    b = SolidBuilder()
    first, last = sections[0], sections[-1]
    index = ring_grid(b, rings, np.array([first[4], 0.0, first[3]]), np.array([last[4], 0.0, last[3]]))
    add_surface(b, index, "side")
    return b.build()


def mustard_bottle(dims: np.ndarray) -> Solid:
    """A squeeze bottle: an oval body, a shoulder rising to a neck set towards +x, a cap and a nozzle;
    dims = (width, depth, height)."""
    ax, ay, h = 0.5 * dims[0], 0.5 * dims[1], dims[2]
    neck = ax - 0.019  # the neck's centre, so that cap and body share the +x side
    s = [
        (0, 0, 2.6, 0.002, 0.0),
        (ax - 0.006, ay - 0.005, 2.6, 0.0, 0.0),
        (ax - 0.001, ay - 0.001, 2.6, 0.004, 0.0),
        (ax, ay, 2.6, 0.012, 0.0),
        (ax, ay, 2.6, 0.35 * h, 0.0),
        (ax, ay, 2.6, 0.62 * h, 0.0),
        (0.95 * ax, 0.96 * ay, 2.5, 0.72 * h, 0.05 * neck),
        (0.74 * ax, 0.82 * ay, 2.3, 0.79 * h, 0.25 * neck),
        (0.45 * ax, 0.58 * ay, 2.1, 0.835 * h, 0.6 * neck),
        (0.013, 0.013, 2, 0.845 * h, neck),
        (0.016, 0.016, 2, 0.855 * h, neck),
        (0.016, 0.016, 2, 0.93 * h, neck),
        (0.009, 0.009, 2, 0.95 * h, neck),
        (0.0045, 0.0045, 2, 0.99 * h, neck),
        (0.003, 0.003, 2, h, neck),
        (0, 0, 2, h, neck),
    ]
    return bottle(np.array(s, dtype=np.float64))


def cleanser_bottle(dims: np.ndarray) -> Solid:
    """A squarish cleanser bottle with a shoulder, a neck and a flip-top cap; dims = (width, depth, height)."""
    ax, ay, h = 0.5 * dims[0], 0.5 * dims[1], dims[2]
    s = [
        (0, 0, 3, 0.002),
        (ax - 0.006, ay - 0.006, 3, 0.0),
        (ax - 0.001, ay - 0.001, 3, 0.005),
        (ax, ay, 3, 0.015),
        (ax, ay, 3, 0.40 * h),
        (0.98 * ax, 0.98 * ay, 3, 0.66 * h),
        (0.85 * ax, 0.9 * ay, 2.6, 0.74 * h),
        (0.55 * ax, 0.66 * ay, 2.2, 0.80 * h),
        (0.0155, 0.0155, 2, 0.845 * h),
        (0.0155, 0.0155, 2, 0.87 * h),
        (0.019, 0.019, 2, 0.875 * h),
        (0.019, 0.019, 2, 0.975 * h),
        (0.016, 0.016, 2, 0.995 * h),
        (0.012, 0.012, 2, h),
        (0, 0, 2, h),
    ]
    s = [(*row, 0.0) for row in s]
    return bottle(np.array(s, dtype=np.float64))


def marker(dims: np.ndarray, segments: int = 32) -> Solid:
    """A marker lying along x: a cylinder with a rounded end, a cap ridge and a cone tip;
    dims = (length, diameter, diameter)."""
    L, r = dims[0], 0.5 * dims[1]
    profile = np.array(
        [
            (0.0, 0.0),
            (0.6 * r, 0.0006),
            (0.92 * r, 0.002),
            (r, 0.005),
            (r, 0.38 * L),
            (0.93 * r, 0.39 * L),
            (0.93 * r, 0.41 * L),
            (r, 0.42 * L),
            (r, 0.80 * L),
            (0.78 * r, 0.86 * L),
            (0.36 * r, 0.90 * L),
            (0.33 * r, 0.96 * L),
            (0.20 * r, 0.995 * L),
            (0.0, L),
        ]
    )
    solid = revolved(profile, circle(segments))
    along_x = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
    return solid.transformed(rotation(along_x))


# --- open vessels ----------------------------------------------------------------------------------


def vessel_profile(outer: np.ndarray, wall: float, bottom: float) -> tuple[np.ndarray, int]:
    """The closed profile of an open, thick-walled vessel from its (K, 2) outer wall (radius, z), bottom
    to rim (first point at z = 0, radius > 0; z increasing).

    The inner wall is the outer one offset by ``wall`` along the profile's inward normal, cut where it
    meets the flat inner bottom at height ``bottom``; a half circle of diameter ``wall`` joins the walls
    over the top (the rim). The result is scaled by a hair so that its largest radius and height stay
    those of ``outer``. Returns (profile, k): the outer wall's point i is profile row k + i (row 0 is
    the bottom pole).
    """
    outer = np.asarray(outer, dtype=np.float64)
    tangent = np.gradient(outer, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    inward = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)
    inner = outer + wall * inward
    centre = 0.5 * (outer[-1] + inner[-1])
    a0 = np.arctan2(*(outer[-1] - centre)[::-1])
    ang = a0 + np.linspace(0.0, np.pi, 9)[1:-1]
    rim = centre + 0.5 * wall * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    down = inner[::-1]
    k = int(np.argmax(down[:, 1] <= bottom))
    if k == 0:
        raise BadInputError("vessel", f"the inner wall does not reach the inner bottom at z = {bottom}")
    w = (down[k - 1, 1] - bottom) / (down[k - 1, 1] - down[k, 1])
    r_cut = down[k - 1, 0] + w * (down[k, 0] - down[k - 1, 0])
    profile = np.concatenate(
        [[(0.0, 0.0)], outer, rim, down[:k], [(r_cut, bottom), (0.5 * r_cut, bottom), (0.0, bottom)]]
    )
    profile *= [outer[:, 0].max() / profile[:, 0].max(), outer[:, 1].max() / profile[:, 1].max()]
    return profile, 1


def bowl(dims: np.ndarray, wall: float = 0.004, segments: int = 64) -> Solid:
    """An open bowl: a foot ring, a curved wall, a rounded rim; dims = (diameter, diameter, height)."""
    R, H = 0.5 * dims[0], dims[2]
    u = np.linspace(0.0, 1.0, 12)
    foot = 0.4 * R
    radius = foot + (R - foot) * np.sin(0.5 * np.pi * u) ** 0.8
    z = H * (1.0 - np.cos(0.5 * np.pi * u)) ** 0.9
    outer = np.column_stack([radius, z])
    outer = np.concatenate([[(foot - 0.004, 0.0)], outer[1:]])
    outer[0, 1] = 0.0
    profile, _ = vessel_profile(outer, wall, 0.005)
    return revolved(profile, circle(segments))


def _fit_handle_reach(build, target_max_x: float) -> Solid:
    """Build with a handle reach d such that the solid's largest x is ``target_max_x`` (secant search)."""
    d0, d1 = 0.02, 0.05
    f0 = build(d0).vertices[:, 0].max() - target_max_x
    f1 = build(d1).vertices[:, 0].max() - target_max_x
    for _ in range(30):
        if abs(f1) < 2e-5 or f1 == f0:
            break
        d0, d1, f0 = d1, d1 - f1 * (d1 - d0) / (f1 - f0), f1
        f1 = build(d1).vertices[:, 0].max() - target_max_x
    return build(d1)


def handled_vessel(
    outer: np.ndarray,
    wall: float,
    bottom: float,
    segments: int,
    handle_rows: tuple[int, int],
    handle_rows_span: int,
    handle_cols: int,
    width: float,
    thickness: float,
    spout: float = 0.0,
) -> Solid:
    """An open thick-walled vessel about z with a handle on +x grafted onto its outer wall.

    ``handle_rows`` are the indices (into ``outer``) of the lowest rows of the upper and the lower hole,
    each ``handle_rows_span`` rows high and ``handle_cols`` (even) columns wide; ``thickness`` is the
    handle's size in the plane of its path; the handle reaches out so that the vessel's x extent is
    ``width``. ``spout`` (m) pulls the rim out towards -x into a pouring lip.
    """
    profile, k0 = vessel_profile(outer, wall, bottom)
    ring = circle(segments, phase=np.pi)  # the seam at -x, so the handle (+x) sits mid-grid
    angles = np.pi + 2 * np.pi * np.arange(segments) / segments
    rings = revolve_rings(profile[1:-1], ring)
    if spout > 0:
        top = profile[:, 1].max()
        lip = np.clip((profile[1:-1, 1] - 0.7 * top) / (0.3 * top), 0.0, 1.0) ** 2
        pull = spout * lip[:, None] * np.maximum(0.0, -np.cos(angles))[None, :] ** 6
        rings[..., 0] -= pull
    centre_col = segments // 2
    cols = (centre_col - handle_cols // 2, centre_col + handle_cols // 2)
    holes = [((k0 + r, k0 + r + handle_rows_span), cols) for r in handle_rows]
    target_max_x = width + float(rings[..., 0].min())

    def build(reach: float) -> Solid:
        b = SolidBuilder()
        index = ring_grid(b, rings, _pole(profile[0]), _pole(profile[-1]))
        add_surface(b, index, "side", skip=hole_mask(index, holes))
        upper_out, _ = hole_loops(index, *holes[0])
        _, lower_in = hole_loops(index, *holes[1])
        _graft_handle(b, upper_out, lower_in, reach, thickness)
        return b.build()

    return _fit_handle_reach(build, target_max_x)


def _graft_handle(b: SolidBuilder, start: np.ndarray, end: np.ndarray, reach: float, thickness: float, rings: int = 24) -> None:
    """A handle tube in the x-z plane from the loop ``start`` (leaving the wall towards +x) to ``end``.

    The path is a cubic Bezier from the upper hole's centre out by ``reach`` and back into the lower
    hole; the cross-section follows the holes' shape, rounded (a superellipse of the holes' size), with
    its size across the path plane kept and ``thickness`` in it.
    """
    ps, pe = b.vertex(start), b.vertex(end)
    cs, ce = 0.5 * (ps.min(axis=0) + ps.max(axis=0)), 0.5 * (pe.min(axis=0) + pe.max(axis=0))
    e1 = np.array([0.0, 1.0, 0.0])
    local = np.stack([(ps - cs) @ e1, (ps - cs)[:, 2]], axis=1)  # (across, along the wall's height)
    half_w = 0.5 * (local[:, 0].max() - local[:, 0].min())
    phi = np.arctan2(local[:, 1] / max(local[:, 1].max(), 1e-9), local[:, 0] / max(half_w, 1e-9))
    e = 2.5
    rho = (np.abs(np.cos(phi)) ** e + np.abs(np.sin(phi)) ** e) ** (-1.0 / e)
    sect = np.stack([half_w * rho * np.cos(phi), 0.5 * thickness * rho * np.sin(phi)], axis=1)
    control = np.array([cs, cs + [reach, 0, 0.35 * reach], ce + [reach, 0, -0.1 * reach], ce])
    u = np.linspace(0.0, 1.0, rings + 2)[1:-1]
    c, tangent = bezier(control, u)
    e2 = np.cross(tangent, e1)
    middle = c[:, None, :] + sect[None, :, 0:1] * e1 + sect[None, :, 1:2] * e2[:, None, :]
    add_tube(b, start, middle, end, "handle")


def mug(dims: np.ndarray) -> Solid:
    """An open mug, slightly wider at the top, with a handle on +x; dims = (width with handle, diameter, height)."""
    R_top, H = 0.5 * dims[1], dims[2]
    R_bot = 0.86 * R_top
    z = np.concatenate([[0.0, 0.002], np.linspace(0.0045, H, 18)])
    r = R_bot + (R_top - R_bot) * z / H
    r[0] = R_bot - 0.002
    outer = np.column_stack([r, z])
    rows = (int(np.searchsorted(z, 0.72 * H)), int(np.searchsorted(z, 0.2 * H)))
    return handled_vessel(outer, 0.004, 0.006, 80, rows, 2, 4, dims[0], 0.009)


def pitcher(dims: np.ndarray) -> Solid:
    """An open pitcher with a bulging body, a pouring lip on -x and a handle on +x;
    dims = (width with handle and lip, diameter, height)."""
    R, H = 0.5 * dims[1], dims[2]
    z = np.concatenate([[0.0, 0.003], np.linspace(0.008, H, 30)])
    u = z / H
    r = R * (0.93 + 0.07 * np.sin(np.pi * np.clip(u / 0.55, 0, 1) * 0.5) - 0.12 * np.clip((u - 0.35) / 0.5, 0, 1) ** 1.5)
    r = np.where(u > 0.85, r + (u - 0.85) / 0.15 * 0.04 * R, r)
    r *= R / r.max()
    r[0] = r[1] - 0.003
    outer = np.column_stack([r, z])
    rows = (int(np.searchsorted(z, 0.74 * H)), int(np.searchsorted(z, 0.24 * H)))
    return handled_vessel(outer, 0.0035, 0.005, 64, rows, 2, 4, dims[0], 0.014, spout=0.012)


# --- a power drill ---------------------------------------------------------------------------------


def drill(dims: np.ndarray, segments: int = 48) -> Solid:
    """A cordless drill: a motor housing and a chuck revolved about x (chuck towards +x), a raked grip
    grafted under the housing, ending in a battery pack; dims = (length, battery width, height).

    Built with the rear of the housing at x = 0 and the battery's bottom at z = 0.
    """
    L, W, H = dims
    Rh = 0.030
    za = H - Rh
    xs_housing = np.linspace(0.02, 0.11, 13)
    profile = np.array(
        [
            (0.0, 0.0),
            (0.017, 0.0015),
            (0.026, 0.007),
            (0.0295, 0.014),
            *[(Rh, x) for x in xs_housing],
            (0.027, 0.122),
            (0.023, 0.127),
            (0.023, 0.131),
            (0.019, 0.134),
            *[(0.019 if k % 2 == 0 else 0.0175, x) for k, x in enumerate(np.linspace(0.136, 0.162, 7))],
            (0.016, 0.170),
            (0.011, 0.178),
            (0.006, L - 0.001),
            (0.0035, L),
            (0.0, L),
        ]
    )
    b = SolidBuilder()
    rings = revolve_rings(profile[1:-1], circle(segments))
    # revolve about z, then turn: local z -> +x (the chuck's axis), local x -> +z (angle 0 on top)
    R = np.array([[0.0, 0.0, 1.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]])
    rings = rings @ R.T + [0.0, 0.0, za]
    poles = [np.array([x, 0.0, za]) for x in (0.0, L)]
    index = ring_grid(b, rings, poles[0], poles[1])
    first = 4  # grid row of xs_housing[0]: the pole row, then three profile rows
    rows = (first + 3, first + 9)
    cols = (segments // 2 - 4, segments // 2 + 4)
    add_surface(b, index, "body", skip=hole_mask(index, [(rows, cols)]))
    loop, _ = hole_loops(index, rows, cols)
    p = b.vertex(loop)
    centre = 0.5 * (p.min(axis=0) + p.max(axis=0))
    phi = np.arctan2(p[:, 1] - centre[1], p[:, 0] - centre[0])

    def section(half_x: float, half_y: float, e: float) -> np.ndarray:
        rho = (np.abs(np.cos(phi) / half_x) ** e + np.abs(np.sin(phi) / half_y) ** e) ** (-1.0 / e)
        return np.stack([rho * np.cos(phi), rho * np.sin(phi)], axis=1)

    grip = section(0.021, 0.016, 2.6)
    battery = section(0.045, 0.5 * W, 5.0)
    z_grip_top = float(p[:, 2].min()) - 0.004
    battery_top = 0.036
    zs = np.linspace(z_grip_top, battery_top + 0.002, 9)
    rake = 0.25 * (z_grip_top - zs)  # the grip leans back towards its bottom
    middle = [np.column_stack([grip + [centre[0] - dx, 0.0], np.full(len(grip), z)]) for z, dx in zip(zs, rake)]
    bx = centre[0] - rake[-1] + 0.005
    for z, scale in ((battery_top, 0.97), (battery_top - 0.003, 1.0), (0.004, 1.0), (0.0, 0.97)):
        middle.append(np.column_stack([battery * scale + [bx, 0.0], np.full(len(battery), z)]))
    add_tube(b, loop, np.stack(middle), None, "grip", end_pole=np.array([bx, 0.0, 0.0]))
    return b.build()


# --- flat tools: extruded outlines -----------------------------------------------------------------


def _ellipse_arc(centre, radii, a0: float, a1: float, step: float) -> np.ndarray:
    n = max(2, int(np.ceil(abs(a1 - a0) * max(radii) / step)) + 1)
    a = np.linspace(a0, a1, n)
    return np.column_stack([centre[0] + radii[0] * np.cos(a), centre[1] + radii[1] * np.sin(a)])


def _fit_outline(loops: list[np.ndarray], length: float, width: float) -> list[np.ndarray]:
    """Map loops (any unit) so that their bounding box is [-length/2, length/2] x [-width/2, width/2]."""
    allp = np.concatenate(loops)
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    scale = np.array([length, width]) / (hi - lo)
    return [(loop - 0.5 * (lo + hi)) * scale for loop in loops]


def scissors(dims: np.ndarray) -> Solid:
    """Closed scissors lying flat, blades towards +x: two finger loops (through-holes), a pivot, blades
    thinning towards the tip; dims = (length, width, thickness). Outline drawn in millimetres."""
    step = 2.0
    upper_c, upper_r = (27.0, 22.0), (27.0, 21.5)
    lower_c, lower_r = (30.0, -22.0), (30.0, 21.5)
    outline = np.concatenate(
        [
            polyline([(200.0, 0.0), (150.0, 6.0), (100.0, 9.5), (75.0, 12.0)], step),
            _ellipse_arc(upper_c, upper_r, -0.35, 1.3 * np.pi, step),
            _ellipse_arc(lower_c, lower_r, 0.7 * np.pi, 2.0 * np.pi + 0.35, step),
            polyline([(75.0, -12.0), (100.0, -9.5), (150.0, -6.0), (200.0, 0.0)], step)[:-1],
        ]
    )
    outline = resample_loop(outline, step)
    holes = [
        _ellipse_arc(upper_c, (19.0, 13.5), 2 * np.pi, 0.0, step)[:-1],
        _ellipse_arc(lower_c, (22.0, 13.5), 2 * np.pi, 0.0, step)[:-1],
    ]
    loops = _fit_outline([outline, *holes], dims[0], dims[1])
    t_max = dims[2]
    x_pivot = loops[0][:, 0].min() + 0.45 * dims[0]

    def thickness(p: np.ndarray) -> np.ndarray:
        w = np.clip((p[:, 0] - x_pivot) / (0.15 * dims[0]), 0.0, 1.0)
        tip = np.clip((p[:, 0] - x_pivot) / (0.55 * dims[0]), 0.0, 1.0)
        return t_max * (1.0 - 0.6 * w) * (1.0 - 0.35 * tip)

    b = SolidBuilder()
    add_extrusion(b, loops, thickness, spacing=0.004)
    return b.build()


def spring_clamp(dims: np.ndarray, length_axis: int = 0) -> Solid:
    """A spring clamp lying flat: jaws with a notch at +length, a pivot hub, two handles spreading to the
    other end; dims as (x, y, z) with the length along ``length_axis`` (0 or 1). Mirror-symmetric about
    its length axis, and its thickness symmetric about z = 0, so a half turn about the length axis maps
    it onto itself. Outline drawn in millimetres for a 213 x 165 clamp, then fitted to ``dims``."""
    step = 2.0
    upper = np.concatenate(
        [
            polyline([(213.0, 4.0), (213.0, 17.0), (196.0, 21.0), (172.0, 22.0)], step)[:-1],
            _ellipse_arc((146.0, 0.0), (27.0, 29.0), 0.35 * np.pi, 0.62 * np.pi, step)[:-1],
            polyline([(128.0, 30.0), (70.0, 52.0), (14.0, 82.5), (4.0, 80.0), (0.0, 72.0), (4.0, 64.0), (60.0, 36.0), (112.0, 9.0), (122.0, 0.0)], step),
        ]
    )
    upper = upper[upper[:, 1] > 1e-9]
    notch = polyline([(176.0, 0.0), (213.0, 4.0)], step)[1:-1]
    lower = upper[::-1] * [1.0, -1.0]
    outline = np.concatenate([[(176.0, 0.0)], notch, upper, [(122.0, 0.0)], lower, notch[::-1] * [1.0, -1.0]])
    outline = resample_loop(outline if signed_area(outline) > 0 else outline[::-1], step)
    length, width, thick = (dims[0], dims[1], dims[2]) if length_axis == 0 else (dims[1], dims[0], dims[2])
    (loop,) = _fit_outline([outline], length, width)
    hub_x = loop[:, 0].min() + (146.0 / 213.0) * length

    def thickness(p: np.ndarray) -> np.ndarray:
        d = np.abs(p[:, 0] - hub_x) / (0.22 * length)
        return thick * (0.45 + 0.55 * np.clip(1.3 - d, 0.0, 1.0))

    b = SolidBuilder()
    add_extrusion(b, [loop], thickness, spacing=0.005)
    solid = b.build()
    if length_axis == 1:
        solid = solid.transformed(rotation(np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])))
    return solid


# --- a banana --------------------------------------------------------------------------------------


def banana(dims: np.ndarray, rings: int = 44, segments: int = 20) -> Solid:
    """A banana lying flat: a tube swept along a circular arc in the x-y plane (bulging towards +y),
    thick in the middle, tapering to a stalk at -x and a blunt tip at +x, with five faint ridges;
    fitted per axis to dims = (length, width of the curve, thickness)."""
    half_angle = 0.62
    R = 1.0
    u = np.linspace(0.0, 1.0, rings + 2)[1:-1]
    alpha = half_angle * (2.0 * u - 1.0)
    centre = np.stack([R * np.sin(alpha), R * np.cos(alpha) - R * np.cos(half_angle), np.zeros_like(alpha)], 1)
    tangent = np.stack([np.cos(alpha), -np.sin(alpha), np.zeros_like(alpha)], 1)
    normal = np.stack([np.sin(alpha), np.cos(alpha), np.zeros_like(alpha)], 1)
    z = np.array([0.0, 0.0, 1.0])
    body = np.clip(1.0 - np.abs(2.0 * u - 1.0) ** 2.2, 0.0, 1.0) ** 0.55
    stalk = np.where(u < 0.1, 0.28, 0.0)
    radius = 0.1 * np.maximum(body, stalk) + 0.004
    phi = 2.0 * np.pi * np.arange(segments) / segments
    ridge = 1.0 + 0.05 * np.cos(5.0 * phi)
    ring = np.cos(phi)[None, :, None] * normal[:, None, :] + np.sin(phi)[None, :, None] * z
    pts = centre[:, None, :] + (radius[:, None] * ridge[None, :])[..., None] * ring
    ends = [
        np.array([R * np.sin(-half_angle) - 0.008, 0.0, 0.0]),
        np.array([R * np.sin(half_angle) + 0.004, 0.0, 0.0]),
    ]
    b = SolidBuilder()
    index = ring_grid(b, pts, ends[0], ends[1])
    add_surface(b, index, "peel")
    solid = b.build()
    lo, hi = solid.vertices.min(axis=0), solid.vertices.max(axis=0)
    fit = scaling(np.asarray(dims) / (hi - lo)) @ translation(-lo)
    return solid.transformed(fit)
