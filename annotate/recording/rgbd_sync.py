"""Two RGB-D streams made one: colour and depth frames paired by time, and depth moved into the colour
camera. Arrays follow docs/conventions.md: depth H x W float metres (0: no reading), poses 4x4
``T_a_from_b``, OpenCV pinhole cameras (ycbvideo.geometry.camera.Camera)."""

from __future__ import annotations

from pathlib import Path
from typing import Iterable

import numpy as np

from ycbvideo.errors import BadInputError
from ycbvideo.geometry import depth_to_points, is_rotation, project, transform_points
from ycbvideo.geometry.camera import Camera
from ycbvideo.validate import read_json_file

FOOTPRINT_CAP = 16  # a depth pixel covers at most 16 x 16 colour pixels (a 16 times finer colour camera)
# each footprint grown by this many colour pixels on every side: neighbouring depth pixels at slightly
# different depths project their shared edge a little apart (the baseline's parallax), and without it
# colour pixel centres in those slivers stayed empty (0.4 % of a 640 x 480 image in the test scene)
FOOTPRINT_MARGIN = 0.25


def pair_by_time(color_ns: Iterable[int], depth_ns: Iterable[int], tolerance_ns: int) -> list[tuple[int, int]]:
    """One-to-one (colour index, depth index) pairs, in colour-time order.

    Each colour frame takes the depth frame nearest to it in time where they differ by at most
    ``tolerance_ns``; where two colour frames want the same depth frame, the nearer one keeps it (the
    other is left without a partner). Indices are into the given sequences (any order).
    """
    c = np.asarray(list(color_ns), dtype=np.int64)
    d = np.asarray(list(depth_ns), dtype=np.int64)
    if c.size == 0 or d.size == 0:
        return []
    order = np.argsort(d, kind="stable")
    ds = d[order]
    pos = np.searchsorted(ds, c)
    left, right = np.clip(pos - 1, 0, ds.size - 1), np.clip(pos, 0, ds.size - 1)
    nearest = np.where(np.abs(ds[left] - c) <= np.abs(ds[right] - c), left, right)
    dt = np.abs(ds[nearest] - c)
    taken: set[int] = set()
    pairs = []
    for i in np.lexsort((c, dt)):  # nearest first, then earlier
        j = int(order[nearest[i]])
        if dt[i] <= tolerance_ns and j not in taken:
            taken.add(j)
            pairs.append((int(i), j))
    return sorted(pairs, key=lambda p: (c[p[0]], p[0]))


def register_depth(depth_m: np.ndarray, depth_camera: Camera, color_camera: Camera,
                   T_color_from_depth: np.ndarray) -> np.ndarray:
    """Depth seen by ``depth_camera`` (H x W float metres, 0: none) in ``color_camera``: a
    ``color_camera.height x color_camera.width`` float32 image of z in the colour frame, metres.

    Each depth pixel is a small square of surface at its depth; its corners (u -+ 0.5, v -+ 0.5) are
    moved into the colour camera and it covers the colour pixels whose centres fall inside (grown by
    FOOTPRINT_MARGIN), or the one nearest its centre where it covers none (so neither a finer colour
    camera nor a finer depth camera leaves holes on a smooth surface). Where several depth pixels cover one colour pixel the nearest
    surface wins; 0 where none does.
    """
    T = np.asarray(T_color_from_depth, dtype=np.float64)
    H, W = color_camera.height, color_camera.width
    out = np.zeros((H, W), dtype=np.float32)
    points, vu = depth_to_points(depth_camera.K, np.asarray(depth_m, dtype=np.float64))
    if points.shape[0] == 0:
        return out
    centre = transform_points(T, points)
    # the pixel's corners (u - 0.5, v - 0.5) and (u + 0.5, v + 0.5) at its depth, in the colour frame
    half = points[:, 2:3] * (0.5 / depth_camera.fx * T[:3, 0] + 0.5 / depth_camera.fy * T[:3, 1])
    first, last = centre - half, centre + half
    front = (centre[:, 2] > 0) & (first[:, 2] > 0) & (last[:, 2] > 0)
    a, b = project(color_camera.K, first[front]), project(color_camera.K, last[front])
    mid, z = project(color_camera.K, centre[front]), centre[front, 2]
    lo, hi = np.minimum(a, b) - FOOTPRINT_MARGIN, np.maximum(a, b) + FOOTPRINT_MARGIN
    start = np.ceil(lo).astype(np.int64)  # first colour pixel centre inside, per axis
    span = np.ceil(hi).astype(np.int64) - start  # how many centres inside
    start = np.where(span > 0, start, np.rint(mid).astype(np.int64))
    span = np.clip(span, 1, FOOTPRINT_CAP)
    flat, zs = [], []
    for dr in range(int(span[:, 1].max())):
        for dc in range(int(span[:, 0].max())):
            sel = (dc < span[:, 0]) & (dr < span[:, 1])
            c, r = start[sel, 0] + dc, start[sel, 1] + dr
            inside = (r >= 0) & (r < H) & (c >= 0) & (c < W)
            flat.append(r[inside] * W + c[inside])
            zs.append(z[sel][inside])
    nearest = np.full(H * W, np.inf)
    np.minimum.at(nearest, np.concatenate(flat), np.concatenate(zs))  # a z-buffer: the nearest surface wins
    out.reshape(-1)[np.isfinite(nearest)] = nearest[np.isfinite(nearest)]
    return out


def read_extrinsic(path: str | Path) -> np.ndarray:
    """``T_color_from_depth`` (4x4) from a JSON file: ``{"T_color_from_depth": 4x4}`` or a bare 4x4 list
    (metres; maps depth-camera points into the colour camera)."""
    path = Path(path)
    data = read_json_file(path, "extrinsic file")
    value = data.get("T_color_from_depth") if isinstance(data, dict) else data
    try:
        T = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        T = np.zeros(0)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)) or not np.allclose(T[3], [0, 0, 0, 1]) or not is_rotation(T[:3, :3], 1e-4):
        raise BadInputError(f"{path}: T_color_from_depth", "expected a 4x4 rigid transform (rotation, translation in m, "
                                                           "last row 0 0 0 1)")
    return T
