"""Training targets of PoseCNN from an annotated frame (functions on arrays).

- ``instance_map``: which object each labelled pixel shows (labels hold classes only; a class seen twice
  is split with the vertmap, else by the nearest projected centre).
- ``center_targets``: per pixel of class c, channels ``3c, 3c+1`` the unit direction (nx, ny) from the
  pixel to its object's projected centre and ``3c+2`` the centre's depth Tz (metres). The loss weighs
  exactly those 3 channels of each labelled pixel, so the weights follow from the label image
  (``losses.center_loss`` with ``label``; ``center_weights`` builds them as an array).
- ``visible_boxes``: (x1, y1, x2, y2) bounds of each object's visible pixels (what Hough voting's inlier
  boxes estimate), NaN for an object not in view.
- ``resize_intrinsics`` / ``resize_nearest``: the half-pixel convention (pixel centres at integers) used
  for every resize, so that resized labels, centres and K agree.
"""

from __future__ import annotations

import numpy as np

from ycbvideo.errors import BadInputError
from ycbvideo.geometry import project
from ycbvideo.geometry.camera import scale_intrinsics
from ycbvideo.validate import check_array


def resize_intrinsics(K: np.ndarray, sx: float, sy: float) -> np.ndarray:
    """K of an image scaled by (sx, sy): ``f' = s f``, ``c' = s (c + 0.5) - 0.5`` (pixel centres at integers;
    :func:`ycbvideo.geometry.camera.scale_intrinsics`)."""
    return scale_intrinsics(K, sx, sy)


def resize_nearest(image: np.ndarray, *, width: int, height: int) -> np.ndarray:
    """``image`` (H, W, ...) resized to ``width`` x ``height`` pixels by taking, for each output pixel, the input
    pixel holding its centre (the same mapping as ``resize_intrinsics``). The size is keyword-only: two ints
    in the wrong order would give a silently wrong image."""
    H, W = image.shape[:2]
    rows = np.minimum(((np.arange(height) + 0.5) * H / height).astype(np.int64), H - 1)
    cols = np.minimum(((np.arange(width) + 0.5) * W / width).astype(np.int64), W - 1)
    return image[rows[:, None], cols[None, :]]


def instance_map(label: np.ndarray, class_ids: np.ndarray, poses: np.ndarray, K: np.ndarray,
                 vertmap: np.ndarray | None = None) -> np.ndarray:
    """(H, W) int64 index of the object each pixel shows, -1 for the background or an unannotated class.

    Args:
        label: (H, W) class ids; class_ids: (N,) 1-based class of each object; poses: (N, 4, 4)
        ``T_cam_from_obj``; K: 3x3.
        vertmap: (H, W, 3) model coordinates per pixel (metres), used to split classes present more than
            once: a pixel goes to the instance whose pose reprojects its model point closest to it.
            Without it such pixels go to the instance whose projected centre is nearest.
    """
    label = check_array("label", label, (None, None), "iu")
    class_ids = np.asarray(class_ids, dtype=np.int64).reshape(-1)
    poses = check_array("poses", np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4), (class_ids.size, 4, 4))
    out = np.full(label.shape, -1, dtype=np.int64)
    for c in np.unique(class_ids):
        objs = np.flatnonzero(class_ids == c)
        v, u = np.nonzero(label == c)
        if objs.size == 1:
            out[v, u] = objs[0]
            continue
        uv = np.stack([u, v], axis=1).astype(np.float64)
        if vertmap is not None:
            x = vertmap[v, u].astype(np.float64)  # (P, 3) model frame
            err = np.stack([np.linalg.norm(project(K, x @ poses[i, :3, :3].T + poses[i, :3, 3]) - uv, axis=1)
                            for i in objs])
        else:
            centres = project(K, poses[objs, :3, 3])
            err = np.linalg.norm(uv[None] - centres[:, None], axis=2)
        out[v, u] = objs[np.argmin(np.nan_to_num(err, nan=np.inf), axis=0)]
    return out


def center_targets(instances: np.ndarray, class_ids: np.ndarray, centers: np.ndarray, depths: np.ndarray,
                   num_classes: int) -> np.ndarray:
    """Centre-branch targets.

    Args:
        instances: (H, W) object index per pixel (-1 none), as ``instance_map``.
        class_ids: (N,) class of each object; centers: (N, 2) projected object origins (u, v), pixels;
        depths: (N,) Tz of each object, metres; num_classes: n (background included).
    Returns:
        target (3n, H, W) float32, 0 outside the objects' channels. A pixel exactly at its centre gets
        direction (0, 0).
    """
    H, W = instances.shape
    class_ids = np.asarray(class_ids, dtype=np.int64).reshape(-1)
    if class_ids.size and (class_ids.min() < 1 or class_ids.max() >= num_classes):
        raise BadInputError("class_ids", f"must be in 1..{num_classes - 1}, got {class_ids.tolist()}")
    target = np.zeros((3 * num_classes, H, W), dtype=np.float32)
    v, u = np.nonzero(instances >= 0)
    obj = instances[v, u]
    c = class_ids[obj]
    d = np.asarray(centers, dtype=np.float64)[obj] - np.stack([u, v], axis=1)
    norm = np.linalg.norm(d, axis=1, keepdims=True)
    n = np.divide(d, norm, out=np.zeros_like(d), where=norm > 0)
    for k, values in enumerate((n[:, 0], n[:, 1], np.asarray(depths, dtype=np.float64)[obj])):
        target[3 * c + k, v, u] = values
    return target


def center_weights(label: np.ndarray, num_classes: int) -> np.ndarray:
    """(3n, H, W) float32 weights of the centre targets implied by ``label`` (H, W) class ids: 1 on the
    channels ``3c .. 3c+2`` of each pixel of class c > 0, 0 elsewhere."""
    label = np.asarray(label)
    weight = np.zeros((3 * num_classes,) + label.shape, dtype=np.float32)
    v, u = np.nonzero(label > 0)
    for k in range(3):
        weight[3 * label[v, u] + k, v, u] = 1.0
    return weight


def visible_boxes(instances: np.ndarray, n_objects: int) -> np.ndarray:
    """(N, 4) float32 (x1, y1, x2, y2) inclusive bounds of each object's pixels; NaN rows where none."""
    out = np.full((n_objects, 4), np.nan, dtype=np.float32)
    v, u = np.nonzero(instances >= 0)
    obj = instances[v, u]
    for i in np.unique(obj):
        sel = obj == i
        out[i] = (u[sel].min(), v[sel].min(), u[sel].max(), v[sel].max())
    return out
