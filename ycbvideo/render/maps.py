"""Functions on arrays that turn a rendered instance image and depth into labels, masks and vertex maps.

The geometry pass draws object i (0-based, in the caller's order) in the colour that encodes i + 1 in
24 bits (R low byte, then G, then B); 0 is the background.
"""

from __future__ import annotations

import numpy as np

from ycbvideo.geometry import backproject
from ycbvideo.validate import check_array

MAX_INSTANCES = 2**24 - 1


def instance_colors(n: int) -> np.ndarray:
    """(n, 3) uint8 RGB codes of instance ids 1..n."""
    if not 0 <= n <= MAX_INSTANCES:
        raise ValueError(f"at most {MAX_INSTANCES} instances per render, got {n}")
    ids = np.arange(1, n + 1, dtype=np.uint32)
    return np.stack([ids & 0xFF, (ids >> 8) & 0xFF, (ids >> 16) & 0xFF], axis=1).astype(np.uint8)


def decode_instances(rgb: np.ndarray) -> np.ndarray:
    """H x W int32 instance ids (0 = background) of an H x W x 3 uint8 image drawn in ``instance_colors``."""
    rgb = check_array("instance image", rgb, (None, None, 3), "u")
    c = rgb.astype(np.int32)
    return c[..., 0] | (c[..., 1] << 8) | (c[..., 2] << 16)


def label_from_instances(instance: np.ndarray, class_ids: np.ndarray) -> np.ndarray:
    """H x W uint8 class-id image (0 = background) from instance ids and each instance's class id (N,)."""
    lut = np.zeros(len(class_ids) + 1, dtype=np.uint8)
    lut[1:] = np.asarray(class_ids, dtype=np.uint8)
    return lut[instance]


def masks_from_instances(instance: np.ndarray, n: int) -> np.ndarray:
    """N x H x W bool: mask i is where instance i + 1 is the nearest surface."""
    return instance[None, :, :] == np.arange(1, n + 1, dtype=instance.dtype)[:, None, None]


def vertmap_from_depth(
    depth: np.ndarray, instance: np.ndarray, K: np.ndarray, T_cam_from_obj: np.ndarray
) -> np.ndarray:
    """H x W x 3 float32 object-frame coordinates (m) of the surface seen at each pixel, 0 where empty.

    Each pixel with depth > 0 is back-projected through K (pixel centres at integer coordinates) and mapped
    by the inverse pose of the instance it shows. Exact up to the depth buffer's precision.

    Args:
        depth: H x W metric depth (m), 0 where empty.
        instance: H x W instance ids (0 = background, i + 1 = object i).
        K: 3x3 intrinsics.
        T_cam_from_obj: N x 4 x 4 poses of the instances.
    """
    H, W = depth.shape
    out = np.zeros((H, W, 3), dtype=np.float32)
    v, u = np.nonzero((instance > 0) & (depth > 0))
    if v.size == 0:
        return out
    pts_cam = backproject(K, np.stack([u, v], axis=1).astype(np.float64), depth[v, u])
    ids = instance[v, u]
    poses = np.asarray(T_cam_from_obj, dtype=np.float64).reshape(-1, 4, 4)
    pts_obj = np.zeros_like(pts_cam)
    for i, T in enumerate(poses):
        sel = ids == i + 1
        pts_obj[sel] = (pts_cam[sel] - T[:3, 3]) @ T[:3, :3]  # R^T (p - t), row-wise
    out[v, u] = pts_obj
    return out
