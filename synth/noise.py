"""A structured-light (Kinect / Asus Xtion class) depth noise model.

Applied to a clean metric depth image (H x W float32 metres, 0 = empty):

- axial noise: Gaussian with sigma(z) = a + b (z - z0)^2, growing with the square of the distance
  (Nguyen, Izadi, Lovell, "Modeling Kinect sensor noise", 3DIMPVT 2012: sigma_z = 0.0012 +
  0.0019 (z - 0.4)^2 m for z in 0.4-3 m), plus a small lateral jitter of the sampling position;
- dropout at depth edges (pixels next to a depth jump lose their measurement with a probability) and
  at grazing angles (surface normal almost perpendicular to the viewing ray);
- quantisation: structured-light sensors measure disparity, so depth steps grow with z^2
  (step = z^2 / (f * baseline) * disparity_step); then the 16-bit PNG factor quantises again.

Every random draw comes from the generator passed in, so a frame's noise is reproducible from its seed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ycbvideo.geometry import pixel_rays


@dataclass(frozen=True)
class DepthNoise:
    """Parameters of the noise model (metres, radians, pixels).

    Attributes:
        sigma_a, sigma_b, sigma_z0: axial sigma(z) = sigma_a + sigma_b (z - sigma_z0)^2.
        lateral_px: sigma of the lateral jitter of the sampling position, pixels (0 = off).
        edge_jump: a depth difference (m) to a 4-neighbour above which a pixel is on a depth edge.
        edge_dropout: probability that an edge pixel loses its measurement.
        grazing_angle: angle (rad) between normal and viewing ray above which pixels drop out.
        random_dropout: probability that any pixel drops out.
        focal_px, baseline_m, disparity_step: disparity quantisation (step = z^2 / (f b) * disparity_step);
            disparity_step 0 turns it off. Defaults: a Kinect-like 580 px, 7.5 cm, 1/8 px.
        max_range: measurements beyond this distance (m) are dropped.
    """

    sigma_a: float = 0.0012
    sigma_b: float = 0.0019
    sigma_z0: float = 0.4
    lateral_px: float = 0.3
    edge_jump: float = 0.02
    edge_dropout: float = 0.5
    grazing_angle: float = np.deg2rad(80.0)
    random_dropout: float = 0.002
    focal_px: float = 580.0
    baseline_m: float = 0.075
    disparity_step: float = 0.125
    max_range: float = 6.0

    def sigma(self, z: np.ndarray) -> np.ndarray:
        """Axial noise sigma (m) at depth z (m)."""
        return self.sigma_a + self.sigma_b * (np.asarray(z) - self.sigma_z0) ** 2


def _normals_cosine(depth: np.ndarray, K: np.ndarray) -> np.ndarray:
    """|cos| of the angle between each pixel's surface normal (from depth gradients) and its viewing ray."""
    h, w = depth.shape
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    P = pixel_rays(K, np.stack([u, v], axis=-1)) * depth.astype(np.float64)[..., None]
    du = np.zeros_like(P)
    dv = np.zeros_like(P)
    du[:, 1:-1] = P[:, 2:] - P[:, :-2]
    dv[1:-1] = P[2:] - P[:-2]
    n = np.cross(du, dv)
    nn = np.linalg.norm(n, axis=-1)
    rn = np.linalg.norm(P, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        cos = np.abs(np.sum(n * P, axis=-1)) / (nn * rn)
    return np.where((nn > 0) & (rn > 0), cos, 1.0)


def depth_edges(depth: np.ndarray, jump: float) -> np.ndarray:
    """H x W bool: pixels whose depth differs from a 4-neighbour by more than ``jump`` (m), or border an empty pixel."""
    d = depth.astype(np.float64)
    edge = np.zeros(d.shape, dtype=bool)
    for axis in (0, 1):
        diff = np.abs(np.diff(d, axis=axis))
        empty = (np.diff(d > 0, axis=axis)) != 0
        e = (diff > jump) | empty
        if axis == 0:
            edge[1:] |= e
            edge[:-1] |= e
        else:
            edge[:, 1:] |= e
            edge[:, :-1] |= e
    return edge & (d > 0)


def apply_depth_noise(depth: np.ndarray, K: np.ndarray, rng: np.random.Generator, model: DepthNoise = DepthNoise()) -> np.ndarray:
    """Noisy copy of a clean H x W float32 metric depth image (0 stays 0; dropped pixels become 0)."""
    d = np.asarray(depth, dtype=np.float64)
    h, w = d.shape
    valid = d > 0
    if model.lateral_px > 0:  # sample each pixel's depth at a jittered position (nearest neighbour)
        v, u = np.mgrid[0:h, 0:w]
        uu = np.clip(np.rint(u + rng.normal(0, model.lateral_px, (h, w))), 0, w - 1).astype(np.int64)
        vv = np.clip(np.rint(v + rng.normal(0, model.lateral_px, (h, w))), 0, h - 1).astype(np.int64)
        d = np.where(valid, d[vv, uu], 0.0)
        valid = d > 0
    out = d + rng.normal(size=d.shape) * model.sigma(d)
    if model.disparity_step > 0:
        fb = model.focal_px * model.baseline_m
        with np.errstate(divide="ignore"):
            disparity = np.where(valid, fb / np.maximum(out, 1e-6), 0.0)
        disparity = np.round(disparity / model.disparity_step) * model.disparity_step
        with np.errstate(divide="ignore"):
            out = np.where(disparity > 0, fb / np.maximum(disparity, 1e-12), 0.0)
    drop = ~valid | (out <= 0) | (out > model.max_range)
    drop |= depth_edges(d, model.edge_jump) & (rng.random(d.shape) < model.edge_dropout)
    drop |= _normals_cosine(d, K) < np.cos(model.grazing_angle)
    drop |= rng.random(d.shape) < model.random_dropout
    return np.where(drop, 0.0, out).astype(np.float32)
