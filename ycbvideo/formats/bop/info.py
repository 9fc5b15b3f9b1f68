"""BOP ground-truth info and masks, computed as bop_toolkit's ``calc_gt_info`` / ``calc_gt_masks`` do.

For each annotated object: its depth rendered alone (``d_obj``) and the frame's depth (``d_img``: the
measured depth where the frame has one, else the rendered depth of all its objects together) are turned
into distances from the camera centre (``depth_to_distance``). Then, with the tolerance ``delta``
(BOP: 15 mm):

- ``mask``: the object's silhouette in the image, ``d_obj > 0``;
- ``mask_visib``: ``d_obj > 0`` and (``d_obj - d_img <= delta`` or ``d_img == 0``): BOP'19 visibility,
  where a pixel without a depth measurement counts as visible;
- ``px_count_all``: silhouette pixels including the part outside the image (the object is rendered on
  a canvas three times the image size where its projection leaves the image);
- ``px_count_valid``: silhouette pixels in the image with ``d_img > 0``;
- ``px_count_visib``: pixels of ``mask_visib``; ``visib_fract = px_count_visib / px_count_all`` (0 where
  ``px_count_all`` is 0);
- ``bbox_obj``, ``bbox_visib``: ``[x, y, width, height]`` of the whole silhouette (may extend past the
  image) and of ``mask_visib``, width = x_max - x_min as bop_toolkit's ``calc_2d_bbox``; ``[-1, -1, -1, -1]``
  where nothing is visible.

Depths come from the project renderer (``ycbvideo.render.Renderer``), metres; pixel centres at integer
coordinates.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Sequence

import numpy as np

from ycbvideo.errors import BadInputError
from ycbvideo.geometry import pixel_rays, project, transform_points
from ycbvideo.geometry.camera import Camera

if TYPE_CHECKING:
    from ycbvideo.render import Renderer

BOP_DELTA = 0.015  # m: bop_toolkit's visibility tolerance (15 mm)
NO_BOX = [-1, -1, -1, -1]


@dataclass
class GtInfo:
    """One object's scene_gt_info entry and its two masks (H x W bool)."""

    entry: dict
    mask: np.ndarray
    mask_visib: np.ndarray


def depth_to_distance(depth: np.ndarray, K: np.ndarray) -> np.ndarray:
    """H x W distance from the camera centre of each pixel's surface point (same unit as ``depth``)."""
    h, w = depth.shape
    v, u = np.mgrid[0:h, 0:w]
    return depth * np.linalg.norm(pixel_rays(K, np.stack([u, v], axis=-1)), axis=-1)


def visible_mask(dist_img: np.ndarray, dist_obj: np.ndarray, delta: float = BOP_DELTA) -> np.ndarray:
    """BOP'19 visibility: H x W bool where the object is rendered and not behind the scene by more than
    ``delta``, or where the image has no measurement."""
    diff = dist_obj.astype(np.float32) - dist_img.astype(np.float32)
    return (dist_obj > 0) & ((diff <= delta) | (dist_img == 0))


def bbox_xywh(mask: np.ndarray, dx: int = 0, dy: int = 0) -> list[int]:
    """``[x, y, w, h]`` of a mask's pixels shifted by (-dx, -dy), w = x_max - x_min; NO_BOX when empty."""
    v, u = np.nonzero(mask)
    if u.size == 0:
        return list(NO_BOX)
    return [int(u.min()) - dx, int(v.min()) - dy, int(u.max() - u.min()), int(v.max() - v.min())]


def _inside_image(camera: Camera, T: np.ndarray, vertices: np.ndarray) -> bool:
    """Whether every vertex (V x 3, object frame, m) at pose T (T_cam_from_obj) lies in front of the camera and
    projects inside its image (then the whole silhouette does too: it lies in the projections' convex hull)."""
    p = transform_points(T, vertices)
    if np.any(p[:, 2] <= 0):
        return False
    u, v = project(camera.K, p).T
    return bool(u.min() >= -0.5 and v.min() >= -0.5 and u.max() <= camera.width - 0.5 and v.max() <= camera.height - 0.5)


def object_depth(renderer: "Renderer", camera: Camera, name: str, T: np.ndarray,
                 vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(H x W depth (m) of the object alone in ``camera``'s image, its full silhouette on a 3W x 3H canvas
    centred on the image: the image is the canvas's middle block)."""
    width, height = camera.width, camera.height
    if _inside_image(camera, T, vertices):
        d = renderer.render(camera, [(name, T)], depth=True).depth
        big = np.zeros((3 * height, 3 * width), dtype=bool)
        big[height:2 * height, width:2 * width] = d > 0
        return d, big
    canvas = replace(camera, cx=camera.cx + width, cy=camera.cy + height, width=3 * width, height=3 * height)
    d_big = renderer.render(canvas, [(name, T)], depth=True).depth
    return np.ascontiguousarray(d_big[height:2 * height, width:2 * width]), d_big > 0


def gt_infos(
    renderer: "Renderer",
    camera: Camera,
    objects: Sequence[tuple[str, np.ndarray]],
    vertices: dict[str, np.ndarray],
    depth: np.ndarray | None = None,
    delta: float = BOP_DELTA,
) -> list[GtInfo]:
    """scene_gt_info entries and masks of ``objects`` ((name, T_cam_from_obj) pairs, metres) in one image.

    Args:
        renderer: a Renderer holding every object's mesh.
        camera: the image's camera (K and size).
        vertices: name -> V x 3 mesh vertices (m), to tell whether a projection leaves the image.
        depth: H x W measured depth (m, 0 = none); None: the rendered depth of ``objects`` together.
        delta: visibility tolerance (m).
    """
    K, width, height = camera.K, camera.width, camera.height
    if depth is None:
        depth = renderer.render(camera, list(objects), depth=True).depth if objects else np.zeros((height, width), np.float32)
    elif depth.shape != (height, width):
        raise BadInputError("depth", f"is {depth.shape[1]}x{depth.shape[0]}, the image {width}x{height}")
    dist_img = depth_to_distance(np.asarray(depth, dtype=np.float64), K)
    out = []
    for name, T in objects:
        d_obj, big = object_depth(renderer, camera, name, T, vertices[name])
        dist_obj = depth_to_distance(d_obj.astype(np.float64), K)
        mask = dist_obj > 0
        visib = visible_mask(dist_img, dist_obj, delta)
        n_all = int(big.sum())
        n_visib = int(visib.sum())
        entry = {
            "bbox_obj": bbox_xywh(big, width, height) if n_visib > 0 else list(NO_BOX),
            "bbox_visib": bbox_xywh(visib),
            "px_count_all": n_all,
            "px_count_valid": int((dist_img[mask] > 0).sum()),
            "px_count_visib": n_visib,
            "visib_fract": float(n_visib / n_all) if n_all > 0 else 0.0,
        }
        out.append(GtInfo(entry, mask, visib))
    return out
