"""Procedural, deterministic textures for the proxies: one painter per class, in colours that resemble the
real objects (red cracker box, blue coffee can, yellow mustard, ...), plus the pattern helpers they share.

A painter maps ``SurfaceSamples`` (3D points, normals and chart coordinates of texels) to (n, 3) RGB in
[0, 1]; ``atlas.bake`` calls it. Randomness comes only from ``value_noise`` with a fixed seed per class.
"""

from __future__ import annotations

import numpy as np

from ycbvideo.models.proxies.atlas import Painter, SurfaceSamples

# --- pattern helpers -------------------------------------------------------------------------------


def colour(r: float, g: float, b: float) -> np.ndarray:
    """An RGB colour (3,) from components in [0, 1]."""
    return np.array([r, g, b], dtype=np.float64)


def solid_fill(n: int, c: np.ndarray) -> np.ndarray:
    """(n, 3) copies of colour ``c``."""
    return np.tile(np.asarray(c, dtype=np.float64), (n, 1))


def blend(base: np.ndarray, c: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """``base`` (n, 3) with colour ``c`` ((3,) or (n, 3)) laid over it by ``mask`` (n,) in [0, 1]."""
    m = np.clip(np.asarray(mask, dtype=np.float64), 0.0, 1.0)
    idx = np.flatnonzero(m > 0)
    c = np.asarray(c, dtype=np.float64)
    c = c[idx] if c.ndim == 2 else c
    out = np.array(base, dtype=np.float64, copy=True)
    w = m[idx, None]
    out[idx] = out[idx] * (1.0 - w) + c * w
    return out


def value_noise(coords: np.ndarray, seed: int, octaves: int = 1) -> np.ndarray:
    """(n,) smooth lattice noise in [0, 1] at (n, D) coordinates (lattice spacing 1), summed over octaves."""
    table = np.random.default_rng(seed).random(4096)
    primes = (73856093, 19349663, 83492791, 2654435761)
    coords = np.asarray(coords, dtype=np.float64)
    D = coords.shape[1]
    total = np.zeros(len(coords))
    weight_sum = 0.0
    for o in range(octaves):
        x = coords * (2.0**o) + 17.17 * o
        i0 = np.floor(x)
        f = x - i0
        f = f * f * (3.0 - 2.0 * f)
        i0 = i0.astype(np.int64)
        hashes = [((i0[:, d] * primes[d]), ((i0[:, d] + 1) * primes[d])) for d in range(D)]
        weights = [(1.0 - f[:, d], f[:, d]) for d in range(D)]
        acc = np.zeros(len(x))
        for corner in range(2**D):
            h = hashes[0][corner & 1]
            w = weights[0][corner & 1]
            for d in range(1, D):
                bit = (corner >> d) & 1
                h = h ^ hashes[d][bit]
                w = w * weights[d][bit]
            acc += w * table[h & 4095]
        total += acc * 0.5**o
        weight_sum += 0.5**o
    return total / weight_sum


def box_mask(u: np.ndarray, v: np.ndarray, u0: float, v0: float, u1: float, v1: float) -> np.ndarray:
    """(n,) 1 inside the rectangle [u0, u1] x [v0, v1], else 0."""
    return ((u >= u0) & (u <= u1) & (v >= v0) & (v <= v1)).astype(np.float64)


def ellipse_mask(u: np.ndarray, v: np.ndarray, cu: float, cv: float, ru: float, rv: float) -> np.ndarray:
    """(n,) 1 inside the ellipse centred (cu, cv) with radii (ru, rv), else 0."""
    return (((u - cu) / ru) ** 2 + ((v - cv) / rv) ** 2 <= 1.0).astype(np.float64)


def text_lines(u: np.ndarray, v: np.ndarray, box: tuple[float, float, float, float], rows: int, seed: int) -> np.ndarray:
    """(n,) 1 where fake printed text lies: ``rows`` lines of words of letter-like strokes in ``box``."""
    u0, v0, u1, v1 = box
    out = np.zeros(len(u))
    inside = np.flatnonzero(box_mask(u, v, u0, v0, u1, v1))
    if len(inside) == 0:
        return out
    a = (u[inside] - u0) / (u1 - u0)
    b = (v[inside] - v0) / (v1 - v0) * rows
    row = np.floor(b)
    in_line = (b - row > 0.2) & (b - row < 0.8)
    words = value_noise(np.stack([a * 9.0, row * 3.7], axis=1), seed) > 0.38
    letters = np.sin(a * (40.0 + 10.0 * rows) * np.pi) > -0.4
    line_end = a < 0.55 + 0.45 * value_noise(np.stack([row * 1.3, np.zeros_like(row)], 1), seed + 1)
    out[inside] = (in_line & words & letters & line_end).astype(np.float64)
    return out


def relative(x: SurfaceSamples) -> np.ndarray:
    """(n, 3) positions scaled to [0, 1] over the object's bounding box."""
    return 0.5 * (x.p / x.half + 1.0)


def around(x: SurfaceSamples) -> np.ndarray:
    """(n,) angle about the z axis in [0, 1), 0 at +x, increasing counter-clockwise."""
    return (np.arctan2(x.p[:, 1], x.p[:, 0]) / (2.0 * np.pi)) % 1.0


def grain(base: np.ndarray, x: SurfaceSamples, seed: int, amount: float = 0.06, period: float = 0.0025) -> np.ndarray:
    """``base`` (n, 3) with a fine multiplicative noise of about ``period`` metres (print, plastic)."""
    st = np.stack([x.s * (x.size[0] / period), x.t * (x.size[1] / period)], axis=1)
    k = 1.0 + amount * (2.0 * value_noise(st, seed) - 1.0)
    return base * k[:, None]


def metal_lid(x: SurfaceSamples, seed: int) -> np.ndarray:
    """Tin-plate grey with concentric pressed rings about the z axis."""
    r = np.hypot(x.p[:, 0], x.p[:, 1])
    shade = 0.74 + 0.08 * np.cos(r * 2.0 * np.pi / 0.005)
    return solid_fill(len(r), colour(0.85, 0.86, 0.88)) * shade[:, None]


def can_painter(label: Painter, seed: int, rim: float = 0.004) -> Painter:
    """A can: ``label`` on the side wall, metal on the lids and the rolled rims."""

    def paint(x: SurfaceSamples) -> np.ndarray:
        metal = (np.abs(x.n[:, 2]) > 0.5) | (np.abs(x.p[:, 2]) > x.half[2] - rim)
        out = label(x)
        return np.where(metal[:, None], metal_lid(x, seed), out)

    return paint


# --- the 21 painters -------------------------------------------------------------------------------


def paint_master_chef_can(x: SurfaceSamples) -> np.ndarray:
    a, z = around(x), relative(x)[:, 2]
    out = solid_fill(len(a), colour(0.09, 0.17, 0.45))
    out = blend(out, colour(0.25, 0.47, 0.82), box_mask(a, z, 0.0, 0.58, 1.0, 0.78))
    out = blend(out, colour(0.82, 0.12, 0.10), ellipse_mask(a, z, 0.25, 0.38, 0.14, 0.13))
    out = blend(out, colour(0.97, 0.97, 0.95), text_lines(a, z, (0.15, 0.32, 0.35, 0.44), 2, 21))
    out = blend(out, colour(0.97, 0.97, 0.95), text_lines(a, z, (0.02, 0.61, 0.98, 0.75), 2, 22))
    out = blend(out, colour(0.95, 0.80, 0.25), text_lines(a, z, (0.55, 0.12, 0.95, 0.50), 6, 23))
    return grain(out, x, 2)


def paint_cracker_box(x: SurfaceSamples) -> np.ndarray:
    s, t = x.s, x.t
    red, yellow, white = colour(0.80, 0.08, 0.06), colour(1.0, 0.80, 0.10), colour(0.97, 0.96, 0.93)
    out = solid_fill(len(s), red)
    if x.chart == "-y":  # the front: logo, crackers, slogan
        out = blend(out, yellow, ellipse_mask(s, t, 0.5, 0.76, 0.44, 0.12))
        out = blend(out, red, text_lines(s, t, (0.16, 0.70, 0.84, 0.82), 2, 31))
        cracker = box_mask((s * 5.0) % 1.0, (t * 6.0) % 1.0, 0.08, 0.08, 0.92, 0.92) * box_mask(s, t, 0.1, 0.12, 0.9, 0.55)
        out = blend(out, colour(0.93, 0.55, 0.12), cracker)
        holes = ellipse_mask((s * 15.0) % 1.0, (t * 18.0) % 1.0, 0.5, 0.5, 0.18, 0.18) * cracker
        out = blend(out, colour(0.70, 0.35, 0.08), holes)
        out = blend(out, white, text_lines(s, t, (0.1, 0.58, 0.9, 0.64), 1, 32))
    elif x.chart == "+y":  # the back: a white panel of small print
        out = blend(out, white, box_mask(s, t, 0.08, 0.08, 0.92, 0.62))
        out = blend(out, colour(0.1, 0.1, 0.1), text_lines(s, t, (0.12, 0.12, 0.88, 0.58), 14, 33))
        out = blend(out, yellow, text_lines(s, t, (0.1, 0.7, 0.9, 0.9), 3, 34))
    elif x.chart in ("+x", "-x"):
        out = blend(out, yellow, box_mask(s, t, 0.0, 0.74, 1.0, 0.86))
        out = blend(out, white, text_lines(s, t, (0.1, 0.15, 0.9, 0.65), 9, 35 if x.chart == "+x" else 36))
    else:
        out = blend(out, white, text_lines(s, t, (0.1, 0.2, 0.9, 0.8), 4, 37 if x.chart == "+z" else 38))
    return grain(out, x, 3)


def paint_sugar_box(x: SurfaceSamples) -> np.ndarray:
    s, t = x.s, x.t
    cream, yellow, blue = colour(0.96, 0.95, 0.90), colour(0.98, 0.78, 0.10), colour(0.10, 0.22, 0.62)
    out = solid_fill(len(s), cream)
    if x.chart in ("-y", "+y"):
        out = blend(out, yellow, box_mask(s, t, 0.0, 0.42, 1.0, 0.80))
        out = blend(out, blue, text_lines(s, t, (0.12, 0.55, 0.88, 0.72), 2, 41 if x.chart == "-y" else 42))
        out = blend(out, blue, box_mask(s, t, 0.0, 0.84, 1.0, 0.88))
        out = blend(out, colour(0.2, 0.2, 0.2), text_lines(s, t, (0.1, 0.06, 0.9, 0.36), 7, 43))
    elif x.chart in ("+x", "-x"):
        out = blend(out, yellow, box_mask(s, t, 0.0, 0.42, 1.0, 0.80))
        out = blend(out, blue, text_lines(s, t, (0.1, 0.1, 0.9, 0.9), 12, 44))
    else:
        out = blend(out, blue, text_lines(s, t, (0.15, 0.3, 0.85, 0.7), 3, 45))
    return grain(out, x, 4)


def paint_tomato_soup_can(x: SurfaceSamples) -> np.ndarray:
    a, z = around(x), relative(x)[:, 2]
    red, white, gold = colour(0.80, 0.07, 0.07), colour(0.96, 0.94, 0.90), colour(0.85, 0.70, 0.25)
    out = np.where((z > 0.48)[:, None], solid_fill(len(a), red), solid_fill(len(a), white))
    out = blend(out, white, text_lines(a, z, (0.05, 0.62, 0.5, 0.80), 1, 51))
    out = blend(out, gold, ellipse_mask(a * 4.0, z, 1.0, 0.30, 0.30, 0.12))
    out = blend(out, red, text_lines(a, z, (0.1, 0.08, 0.45, 0.40), 3, 52))
    out = blend(out, colour(0.15, 0.15, 0.15), text_lines(a, z, (0.55, 0.06, 0.95, 0.42), 8, 53))
    return grain(out, x, 5)


def paint_mustard_bottle(x: SurfaceSamples) -> np.ndarray:
    rel = relative(x)
    z = rel[:, 2]
    a = (np.arctan2(x.p[:, 1] / x.half[1], x.p[:, 0] / x.half[0]) / (2.0 * np.pi)) % 1.0
    yellow, red, white = colour(0.98, 0.80, 0.05), colour(0.80, 0.10, 0.08), colour(0.98, 0.97, 0.93)
    out = solid_fill(len(a), yellow)
    out = np.where((z > 0.845)[:, None], solid_fill(len(a), red), out)
    front = (a > 0.55) & (a < 0.95)
    pennant = front & (z > 0.28) & (z < 0.52) & (np.abs(z - 0.40) < 0.12 * (1.0 - np.abs(a - 0.75) / 0.2) + 0.02)
    out = blend(out, red, pennant.astype(float))
    out = blend(out, white, text_lines(a, z, (0.6, 0.36, 0.9, 0.44), 1, 61))
    out = blend(out, red, text_lines(a, z, (0.08, 0.15, 0.42, 0.55), 8, 62))
    return grain(out, x, 6, amount=0.03)


def paint_tuna_fish_can(x: SurfaceSamples) -> np.ndarray:
    a, z = around(x), relative(x)[:, 2]
    out = solid_fill(len(a), colour(0.55, 0.76, 0.90))
    out = blend(out, colour(0.10, 0.26, 0.56), box_mask(a, z, 0.0, 0.30, 1.0, 0.72))
    out = blend(out, colour(0.95, 0.55, 0.15), ellipse_mask(a * 3.0, z, 0.75, 0.52, 0.25, 0.16))
    out = blend(out, colour(1.0, 0.85, 0.2), text_lines(a, z, (0.35, 0.38, 0.95, 0.64), 2, 71))
    return grain(out, x, 7)


def _small_box(x: SurfaceSamples, base: np.ndarray, logo: np.ndarray, ink: np.ndarray, picture, seed: int) -> np.ndarray:
    """A small food box lying flat: the front on +z with a logo band and a picture, print on the rest."""
    s, t = x.s, x.t
    out = solid_fill(len(s), base)
    if x.chart == "+z":
        out = blend(out, logo, box_mask(s, t, 0.06, 0.62, 0.94, 0.88))
        out = blend(out, ink, text_lines(s, t, (0.12, 0.66, 0.88, 0.84), 2, seed))
        out = picture(out, s, t)
    elif x.chart == "-z":
        out = blend(out, colour(0.97, 0.97, 0.95), box_mask(s, t, 0.08, 0.08, 0.92, 0.92))
        out = blend(out, colour(0.1, 0.1, 0.1), text_lines(s, t, (0.12, 0.12, 0.88, 0.88), 12, seed + 1))
    else:
        out = blend(out, logo, box_mask(s, t, 0.0, 0.0, 0.25, 1.0))
        out = blend(out, colour(0.97, 0.97, 0.95), text_lines(s, t, (0.3, 0.2, 0.95, 0.8), 2, seed + 2 + len(x.chart)))
    return grain(out, x, seed)


def paint_pudding_box(x: SurfaceSamples) -> np.ndarray:
    def picture(out, s, t):
        out = blend(out, colour(0.85, 0.85, 0.88), ellipse_mask(s, t, 0.5, 0.3, 0.3, 0.18))
        return blend(out, colour(0.30, 0.15, 0.06), ellipse_mask(s, t, 0.5, 0.33, 0.25, 0.12))

    return _small_box(x, colour(0.42, 0.23, 0.10), colour(0.15, 0.35, 0.78), colour(0.97, 0.97, 0.95), picture, 81)


def paint_gelatin_box(x: SurfaceSamples) -> np.ndarray:
    def picture(out, s, t):
        berries = ellipse_mask((s * 4.0) % 1.0, (t * 5.0) % 1.0, 0.5, 0.5, 0.35, 0.4) * box_mask(s, t, 0.1, 0.08, 0.9, 0.52)
        out = blend(out, colour(0.95, 0.2, 0.25), berries)
        seeds = ellipse_mask((s * 24.0) % 1.0, (t * 30.0) % 1.0, 0.5, 0.5, 0.15, 0.15) * berries
        return blend(out, colour(0.98, 0.85, 0.3), seeds)

    return _small_box(x, colour(0.82, 0.08, 0.16), colour(0.97, 0.97, 0.95), colour(0.85, 0.1, 0.15), picture, 91)


def paint_potted_meat_can(x: SurfaceSamples) -> np.ndarray:
    def label(x: SurfaceSamples) -> np.ndarray:
        a, z = around(x), relative(x)[:, 2]
        out = solid_fill(len(a), colour(0.10, 0.22, 0.56))
        out = blend(out, colour(0.96, 0.80, 0.16), box_mask(a, z, 0.0, 0.45, 1.0, 0.80))
        out = blend(out, colour(0.80, 0.10, 0.10), text_lines(a, z, (0.05, 0.52, 0.95, 0.74), 2, 101))
        out = blend(out, colour(0.97, 0.97, 0.95), text_lines(a, z, (0.1, 0.12, 0.9, 0.38), 4, 102))
        return grain(out, x, 10)

    return can_painter(label, 10, rim=0.003)(x)


def paint_banana(x: SurfaceSamples) -> np.ndarray:
    t = x.t
    yellow = colour(0.95, 0.84, 0.22)
    out = solid_fill(len(t), yellow)
    out = blend(out, colour(0.62, 0.70, 0.20), np.clip((0.22 - t) / 0.15, 0.0, 1.0) * 0.6)
    out = blend(out, colour(0.40, 0.33, 0.12), (t < 0.07).astype(float))
    out = blend(out, colour(0.22, 0.15, 0.07), (t > 0.975).astype(float))
    ridge = np.abs(((x.s * 5.0) % 1.0) - 0.0)
    out = blend(out, colour(0.80, 0.66, 0.15), np.exp(-((np.minimum(ridge, 1.0 - ridge) / 0.03) ** 2)) * 0.6)
    spots = value_noise(x.p * 900.0, 111)
    out = blend(out, colour(0.45, 0.30, 0.10), np.clip((spots - 0.72) / 0.06, 0.0, 1.0))
    return grain(out, x, 11, amount=0.04)


def paint_pitcher_base(x: SurfaceSamples) -> np.ndarray:
    out = solid_fill(len(x.s), colour(0.20, 0.46, 0.86) if x.chart == "side" else colour(0.16, 0.38, 0.76))
    rim = relative(x)[:, 2] > 0.985
    out = blend(out, colour(0.35, 0.60, 0.92), rim.astype(float))
    return grain(out, x, 19, amount=0.03)


def paint_bleach_cleanser(x: SurfaceSamples) -> np.ndarray:
    z = relative(x)[:, 2]
    a = (np.arctan2(x.p[:, 1] / x.half[1], x.p[:, 0] / x.half[0]) / (2.0 * np.pi)) % 1.0
    out = solid_fill(len(a), colour(0.96, 0.96, 0.95))
    out = np.where((z > 0.872)[:, None], solid_fill(len(a), colour(0.95, 0.45, 0.10)), out)
    panel = box_mask(a, z, 0.58, 0.14, 0.92, 0.64)
    out = blend(out, colour(0.12, 0.35, 0.75), panel)
    out = blend(out, colour(1.0, 0.78, 0.15), ellipse_mask(a * 3.0, z, 2.25, 0.50, 0.22, 0.08) * panel)
    out = blend(out, colour(0.97, 0.97, 0.97), text_lines(a, z, (0.62, 0.2, 0.88, 0.4), 4, 121))
    out = blend(out, colour(0.12, 0.35, 0.75), text_lines(a, z, (0.1, 0.2, 0.4, 0.6), 9, 122))
    return grain(out, x, 12, amount=0.02)


def paint_bowl(x: SurfaceSamples) -> np.ndarray:
    out = solid_fill(len(x.s), colour(0.80, 0.10, 0.09))
    rim = relative(x)[:, 2] > 0.97
    out = blend(out, colour(0.86, 0.16, 0.14), rim.astype(float))
    return grain(out, x, 24, amount=0.03)


def paint_mug(x: SurfaceSamples) -> np.ndarray:
    out = solid_fill(len(x.s), colour(0.72, 0.10, 0.14))
    outer_side = (x.chart == "side") & ((x.n[:, 0] * x.p[:, 0] + x.n[:, 1] * x.p[:, 1]) > 0) & (np.abs(x.n[:, 2]) < 0.5)
    a, z = around(x), relative(x)[:, 2]
    logo = ellipse_mask(a * 3.0, z, 1.5, 0.55, 0.18, 0.16) * outer_side
    out = blend(out, colour(0.96, 0.95, 0.92), logo)
    return grain(out, x, 25, amount=0.02)


def paint_power_drill(x: SurfaceSamples) -> np.ndarray:
    rel = relative(x)
    black, yellow, metal = colour(0.07, 0.07, 0.08), colour(0.95, 0.76, 0.10), colour(0.35, 0.36, 0.38)
    out = solid_fill(len(x.s), black)
    if x.chart == "body":
        side = np.abs(x.n[:, 1]) > 0.55
        out = blend(out, yellow, (side & (rel[:, 0] > 0.18) & (rel[:, 0] < 0.58)).astype(float))
        vents = (rel[:, 0] < 0.16) & (np.sin(rel[:, 0] * 2 * np.pi * 30.0) > 0.3) & side
        out = blend(out, colour(0.02, 0.02, 0.02), vents.astype(float))
        out = np.where((rel[:, 0] > 0.72)[:, None], solid_fill(len(x.s), metal), out)
    else:
        battery = rel[:, 2] < 0.2
        out = np.where(battery[:, None], solid_fill(len(x.s), colour(0.12, 0.12, 0.13)), out)
        out = blend(out, yellow, (battery & (rel[:, 2] > 0.08) & (rel[:, 2] < 0.13)).astype(float))
        ribs = (~battery) & (np.sin(x.p[:, 2] * 2 * np.pi / 0.006) > 0.6)
        out = blend(out, colour(0.15, 0.15, 0.16), ribs.astype(float))
    return grain(out, x, 35, amount=0.04)


def paint_wood_block(x: SurfaceSamples) -> np.ndarray:
    base = colour(0.80, 0.62, 0.40)
    if x.chart == "side":
        warp = value_noise(np.stack([x.s * 3.0, x.t * 1.5], 1), 361, octaves=2)
        g = 0.5 + 0.5 * np.sin(2 * np.pi * (x.s * 11.0 + 1.2 * warp))
    else:
        r = np.hypot(x.s - 0.5, x.t - 0.5)
        warp = value_noise(np.stack([x.s * 4.0, x.t * 4.0], 1), 362, octaves=2)
        g = 0.5 + 0.5 * np.sin(2 * np.pi * (r * 16.0 + 0.6 * warp))
    out = solid_fill(len(x.s), base) * (1.0 - 0.22 * g**3)[:, None]
    fibre = value_noise(np.stack([x.s * 200.0, x.t * 12.0], 1), 363)
    return out * (0.94 + 0.1 * fibre)[:, None]


def paint_scissors(x: SurfaceSamples) -> np.ndarray:
    rel = relative(x)
    handle = rel[:, 0] < 0.42
    steel = colour(0.72, 0.74, 0.78) * (0.9 + 0.15 * value_noise(np.stack([x.p[:, 0] * 2000.0, x.p[:, 1] * 40.0], 1), 371))[:, None]
    out = np.where(handle[:, None], solid_fill(len(x.s), colour(0.10, 0.18, 0.48)), steel)
    pivot = np.hypot(x.p[:, 0] - (-x.half[0] + 0.45 * 2 * x.half[0]), x.p[:, 1]) < 0.0045
    out = blend(out, colour(0.45, 0.45, 0.48), pivot.astype(float))
    return out


def paint_large_marker(x: SurfaceSamples) -> np.ndarray:
    u = relative(x)[:, 0]
    out = solid_fill(len(u), colour(0.06, 0.06, 0.07))
    a = (np.arctan2(x.p[:, 2], x.p[:, 1]) / (2.0 * np.pi)) % 1.0
    label = box_mask(u, a, 0.45, 0.0, 0.78, 1.0)
    out = blend(out, colour(0.95, 0.95, 0.93), label)
    out = blend(out, colour(0.06, 0.06, 0.07), text_lines(u, a, (0.47, 0.1, 0.76, 0.45), 2, 401))
    out = blend(out, colour(0.55, 0.55, 0.58), box_mask(u, a, 0.375, 0.0, 0.425, 1.0))
    out = blend(out, colour(0.25, 0.25, 0.27), (u > 0.9).astype(float))
    return out


def clamp_painter(length_axis: int, pads: np.ndarray, seed: int) -> Painter:
    """A spring clamp: black plastic, coloured jaw pads and hub, ribbed handle grips."""

    def paint(x: SurfaceSamples) -> np.ndarray:
        u = relative(x)[:, length_axis]
        out = solid_fill(len(u), colour(0.07, 0.07, 0.08))
        out = blend(out, pads, (u > 0.86).astype(float))
        hub = np.abs(u - 0.686) < 0.05
        out = blend(out, pads * 0.8, hub.astype(float))
        ribs = (u < 0.3) & (np.sin(u * 2 * np.pi * 40.0) > 0.5)
        out = blend(out, colour(0.16, 0.16, 0.17), ribs.astype(float))
        return grain(out, x, seed, amount=0.03)

    return paint


def paint_foam_brick(x: SurfaceSamples) -> np.ndarray:
    out = solid_fill(len(x.s), colour(0.86, 0.17, 0.12))
    pores = value_noise(np.stack([x.s * 180.0, x.t * 180.0], 1), 611, octaves=2)
    return out * (0.88 + 0.2 * pores)[:, None]
