"""Depth units against the models: stop before annotating a video whose depth PNG is read in the wrong unit.

A depth PNG holds integers; the factor (units per metre) is a convention of the camera that wrote it
(YCB-Video: 10000, most RGB-D cameras: 1000, BOP: ``depth_scale`` mm per unit). A wrong factor scales every
point by 10 or 1000 and the annotation is garbage without any error. The init poses say where the objects
are in metres (a person placed their models over the colour image); the observed depth at the pixels the
models cover must agree with those poses' depth. Where the median ratio over the objects is far from 1
the run stops with an error that names the factor used, where it came from, and the factor that would fit.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np

from ycbvideo.errors import BadInputError
from ycbvideo.geometry import project

#: Ratios of observed to expected depth outside [1 / MAX_RATIO, MAX_RATIO] stop the run.
MAX_RATIO = 3.0
#: Common depth factors (PNG units per metre), to suggest the one that fits.
COMMON_FACTORS = (1.0, 100.0, 1000.0, 4000.0, 5000.0, 10000.0)


def depth_ratio(depth: np.ndarray, K: np.ndarray, T_cam_from_obj: np.ndarray, points_obj: np.ndarray,
                min_pixels: int = 20) -> float | None:
    """Median observed depth at the pixels the model points (P x 3, object frame, m) project to at the pose,
    over the median depth of those points (None where fewer than ``min_pixels`` land on measured depth)."""
    pc = points_obj @ T_cam_from_obj[:3, :3].T + T_cam_from_obj[:3, 3]
    pc = pc[pc[:, 2] > 1e-3]
    if len(pc) == 0:
        return None
    h, w = depth.shape
    u, v = np.rint(project(K, pc)).astype(np.int64).T
    ok = (u >= 0) & (u < w) & (v >= 0) & (v < h)
    z_obs = depth[v[ok], u[ok]].astype(np.float64)
    z_model = pc[ok, 2]
    valid = np.isfinite(z_obs) & (z_obs > 0)
    if valid.sum() < min_pixels:
        return None
    return float(np.median(z_obs[valid]) / np.median(z_model[valid]))


@dataclass(frozen=True)
class DepthReading:
    """A depth image as read from its PNG.

    Attributes:
        depth: H x W float metres.
        factor_depth: the PNG units per metre it was read with.
        factor_source: where that factor came from (e.g. "--depth-scale", "cam.json: factor_depth").
        path: the PNG, for messages.
    """

    depth: np.ndarray
    factor_depth: float
    factor_source: str
    path: str


def check_depth_units(reading: DepthReading, K: np.ndarray, poses: Mapping[str, np.ndarray],
                      points: Mapping[str, np.ndarray]) -> dict:
    """Raise BadInputError (naming the PNG, the factor and its source) when the observed depth at the
    objects is off their init poses' depth by more than :data:`MAX_RATIO` (a unit mismatch: 10x, 1000x);
    returns {"ratio": median ratio or None, "per_object": {key: ratio}} for the report.

    Args:
        reading: the init frame's depth and the factor it was read with.
        K: 3x3 intrinsics.
        poses: T_cam_from_obj (4x4) per object key, the init poses of that frame.
        points: model points (P x 3, m) per object key.
    """
    depth, factor_depth, factor_source, where = reading.depth, reading.factor_depth, reading.factor_source, reading.path
    per = {k: depth_ratio(depth, K, T, points[k]) for k, T in poses.items()}
    ratios = [r for r in per.values() if r is not None]
    if not ratios:
        return {"ratio": None, "per_object": per}
    r = float(np.median(ratios))
    if 1.0 / MAX_RATIO <= r <= MAX_RATIO:
        return {"ratio": r, "per_object": per}
    fitting = factor_depth * r  # read values are metres x f_true, divided by f_used: r = f_true / f_used
    nearest = min(COMMON_FACTORS, key=lambda f: abs(np.log(f / fitting)))
    unit = {1.0: "metres", 100.0: "centimetres", 1000.0: "millimetres", 10000.0: "0.1 mm"}.get(nearest, f"1/{nearest:g} m")
    raise BadInputError(where, (
        f"depth units disagree with the models: the observed depth at the {len(ratios)} objects is {r:.3g}x "
        f"the depth of their init poses (median). The depth PNG is read with factor_depth {factor_depth:g} "
        f"units per metre, from {factor_source}; a factor of about {fitting:.4g} would fit (in {unit}: "
        f"{nearest:g}). Pass --depth-scale {nearest:g}, or give factor_depth (or BOP's depth_scale) in the "
        "--camera file"))
