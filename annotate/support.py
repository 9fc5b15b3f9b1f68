"""Support of an object's pose by one depth frame: does the observed depth show the object where the pose puts it?

A pose never moves without support (DESIGN.md). The models are rendered at the poses (instance image and
depth, and each object alone for its unoccluded, in-frame silhouette); per object:

- ``in_view_pixels``: pixels of its silhouette inside the image with nothing of the scene in front (its
  full mask); fewer than ``min_pixels`` -> "out_of_view" (no evidence either way);
- ``visible_pixels``: pixels where it is the nearest rendered surface, ``visible_fraction`` = visible /
  in view (occlusion by the other annotated objects); fewer than ``min_pixels`` -> "hidden";
- ``agree_fraction``: of the visible pixels with measured depth, those within ``depth_tolerance`` of the
  rendered depth; ``violation_fraction``: those whose measured surface lies more than the tolerance
  *behind* the model (the model stands in space the sensor saw through: strong evidence against);
  the rest are in front (unannotated occluders);
- ``depth_rms_m``: RMS of measured minus rendered depth over the visible pixels with depth, each
  difference clipped to +-5 cm; ``core_rms_m``: the same over the best 90 % of those pixels (the worst
  tenth, mixed pixels at depth edges and thin unannotated occluders, left out), the one the check uses;
- ``silhouette_iou``: IoU of the visible silhouette with the foreground cue, in a ring around it: pixels
  with measured depth off the support plane (above the table), not explained by another annotated object;
  a pose slid off its object onto the table, or beside it, loses IoU on both sides;
- ``edge_agreement``: share of the silhouette's outline (against background) within ``edge_radius`` pixels
  of a depth discontinuity or a colour edge, the cue that thin objects (scissors, clamps, markers)
  still give when their few depth points do not.

"supported" needs ``agree_pixels >= min_agree_pixels``, ``agree_fraction >= min_agree_fraction``,
``violation_fraction <= max_violation_fraction``, ``core_rms_m <= max_depth_rms`` and
``silhouette_iou >= min_silhouette_iou``; otherwise
"unsupported" with the reasons. A move larger than ``max_jump`` x the object's diameter also needs
"strong" support (the ``jump_*`` thresholds).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Sequence

import numpy as np

from ycbvideo.errors import BadInputError
from ycbvideo.geometry import pixel_rays
from ycbvideo.geometry.camera import Camera


@dataclass(frozen=True)
class SupportConfig:
    """Thresholds of the support checks.

    Attributes:
        depth_tolerance: a visible pixel agrees when |measured - rendered depth| is below this (m).
        min_pixels: fewer in-view pixels: out of view; fewer visible pixels: hidden (no evidence).
        min_agree_pixels: fewer agreeing pixels: unsupported.
        min_agree_fraction: smallest share of agreeing visible pixels (with depth).
        max_violation_fraction: largest share of visible pixels whose measured depth is behind the model.
            On the hard simulated scenes every correct pose (< 1.5 mm ADD-S) stayed at or below 0.023 in
            every frame; the wrong ones were at 0.10 (a box turned onto a wrong pose that fits 90 % of its
            pixels) to 1.0.
        max_depth_rms: largest core depth RMS (m, the best 90 % of the visible pixels). On the hard simulated scenes
            (benchmarks/annotate_hard.py, Kinect-like noise) correct poses had medians of 1.4-2.6 mm (one
            6.4 mm, a wood block at 1.4 mm ADD-S) and poses 2.5-25 mm off 10-40 mm; a sugar box 25 mm off
            passed every other test (agreement 0.90, IoU 0.78). Over all visible pixels the RMS is swayed by
            a few edge pixels (a box 68 % visible behind a wrongly placed can: 8-9 mm at its right pose).
        min_silhouette_iou: smallest IoU of the visible silhouette with the foreground cue.
        min_inliers: a refinement claiming fewer points than this keeps the previous pose.
        max_jump: a stage moving an object's model points by more than this fraction of its diameter (at
            most) needs strong support, else the move is refused.
        jump_agree_fraction, jump_silhouette_iou: strong support.
        max_unsupported_share: an object unsupported in more than this share of the frames where it is in
            view and not hidden is flagged.
        plane_margin: foreground pixels are more than this (m) above the support plane.
        ring_fraction: the IoU ring's width as a fraction of the image width.
        edge_radius: pixels between an outline pixel and an edge that still counts as agreement.
        depth_edge: a depth step (m) between neighbouring pixels larger than this is a discontinuity.
        jump_check_frames: at most this many key frames are rendered to check a large global move.
    """

    depth_tolerance: float = 0.01
    min_pixels: int = 20
    min_agree_pixels: int = 20
    min_agree_fraction: float = 0.5
    max_violation_fraction: float = 0.06
    max_depth_rms: float = 0.008
    min_silhouette_iou: float = 0.4
    min_inliers: int = 30
    max_jump: float = 0.3
    jump_agree_fraction: float = 0.7
    jump_silhouette_iou: float = 0.6
    max_unsupported_share: float = 0.1
    plane_margin: float = 0.01
    ring_fraction: float = 0.015
    edge_radius: int = 2
    depth_edge: float = 0.01
    jump_check_frames: int = 8


@dataclass
class Support:
    """One object's support in one frame (see the module doc); ``status`` is "supported", "unsupported",
    "hidden" or "out_of_view", ``reasons`` say why it is unsupported."""

    in_view_pixels: int
    visible_pixels: int
    visible_fraction: float
    agree_pixels: int
    agree_fraction: float
    violation_fraction: float
    depth_rms_m: float
    silhouette_iou: float
    edge_agreement: float
    core_rms_m: float = float("nan")
    status: str = ""
    reasons: tuple[str, ...] = ()
    failed: tuple[str, ...] = ()

    def to_json(self) -> dict:
        d = asdict(self)
        d["reasons"], d["failed"] = list(self.reasons), list(self.failed)
        return {k: (round(v, 5) if isinstance(v, float) else v) for k, v in d.items()}

    @property
    def supported(self) -> bool:
        return self.status == "supported"

    def strong(self, config: SupportConfig) -> bool:
        """Support enough to accept a large move."""
        return (self.supported and self.agree_fraction >= config.jump_agree_fraction
                and self.silhouette_iou >= config.jump_silhouette_iou)


#: The support checks by name, as ``Support.failed`` and the flags name them.
CHECKS = ("agree_pixels", "agree_fraction", "seen_through", "depth_rms", "silhouette")


def classify(s: Support, config: SupportConfig) -> Support:
    """``s`` with its status, reasons and failed checks set from the thresholds."""
    if s.in_view_pixels < config.min_pixels:
        s.status, s.reasons, s.failed = "out_of_view", (), ()
        return s
    if s.visible_pixels < config.min_pixels:
        s.status, s.reasons, s.failed = "hidden", (), ()
        return s
    failed: list[tuple[str, str]] = []
    if s.agree_pixels < config.min_agree_pixels:
        failed.append(("agree_pixels", f"{s.agree_pixels} pixels agree with the depth (< {config.min_agree_pixels})"))
    if s.agree_fraction < config.min_agree_fraction:
        failed.append(("agree_fraction", f"{100 * s.agree_fraction:.0f}% of the visible pixels agree with the depth "
                                         f"(< {100 * config.min_agree_fraction:.0f}%)"))
    if s.violation_fraction > config.max_violation_fraction:
        failed.append(("seen_through", f"{100 * s.violation_fraction:.0f}% stand in front of the measured surface "
                                       f"(> {100 * config.max_violation_fraction:.0f}%)"))
    if np.isfinite(s.core_rms_m) and s.core_rms_m > config.max_depth_rms:
        failed.append(("depth_rms", f"depth RMS {s.core_rms_m * 1000:.1f} mm over the best 90 % of its pixels "
                                    f"(> {config.max_depth_rms * 1000:.1f} mm)"))
    if s.silhouette_iou < config.min_silhouette_iou:
        failed.append(("silhouette", f"silhouette IoU {s.silhouette_iou:.2f} with the foreground (< {config.min_silhouette_iou:.2f})"))
    s.status = "unsupported" if failed else "supported"
    s.failed, s.reasons = tuple(c for c, _ in failed), tuple(r for _, r in failed)
    return s


def foreground_cue(depth: np.ndarray, K: np.ndarray, plane_cam: np.ndarray | None, margin: float) -> np.ndarray:
    """H x W bool: measured depth that is not the support plane (more than ``margin`` above it, on the
    camera's side); every measured pixel where there is no plane."""
    valid = np.isfinite(depth) & (depth > 0)
    if plane_cam is None:
        return valid
    h, w = depth.shape
    v, u = np.mgrid[0:h, 0:w]
    points = pixel_rays(K, np.stack([u, v], axis=-1)) * np.where(valid, depth, 0.0)[..., None]
    height = points @ plane_cam[:3] + plane_cam[3]
    return valid & (height > margin)


def edge_map(depth: np.ndarray, rgb: np.ndarray | None, step: float) -> np.ndarray:
    """H x W bool: depth discontinuities (a step above ``step`` m to a neighbour, or measured next to
    missing depth) and, with ``rgb``, Canny colour edges."""
    import cv2

    z = np.where(np.isfinite(depth), depth, 0.0).astype(np.float32)
    valid = z > 0
    edges = np.zeros(z.shape, dtype=bool)
    for axis in (0, 1):
        dz = np.abs(np.diff(z, axis=axis))
        jump = (dz > step) | (np.diff(valid.astype(np.int8), axis=axis) != 0)
        if axis == 0:
            edges[:-1] |= jump
            edges[1:] |= jump
        else:
            edges[:, :-1] |= jump
            edges[:, 1:] |= jump
    if rgb is not None:
        gray = cv2.cvtColor(np.ascontiguousarray(rgb[..., :3]), cv2.COLOR_RGB2GRAY)
        edges |= cv2.Canny(gray, 50, 150) > 0
    return edges


@dataclass(frozen=True)
class Observed:
    """What one frame shows, against which rendered poses are checked.

    Attributes:
        depth: H x W measured depth, metres (0 = none).
        plane_cam: the support plane (n, d) in this camera frame, n towards the camera, or None.
        rgb: the colour image (H x W x 3 uint8) for colour edges, or None.
    """

    depth: np.ndarray
    plane_cam: np.ndarray | None = None
    rgb: np.ndarray | None = None


def frame_support(observed: Observed, K: np.ndarray, rendered, config: SupportConfig = SupportConfig()) -> list[Support]:
    """Support of every rendered object in one frame.

    Args:
        observed: the frame's measured depth, support plane and colour.
        K: 3x3 intrinsics.
        rendered: the render of the objects at their poses (a ycbvideo.render.RenderResult, or anything with
            ``instance`` H x W ids (0 = background, i + 1 = object i), ``depth`` H x W metres and
            ``full_masks`` N x H x W, each object's silhouette rendered alone).
    Returns:
        one classified Support per object.
    """
    import cv2

    depth, plane_cam, rgb = observed.depth, observed.plane_cam, observed.rgb
    instance, rendered_depth, full_masks = rendered.instance, rendered.depth, rendered.full_masks
    if instance.shape != depth.shape or rendered_depth.shape != depth.shape or full_masks.shape[1:] != depth.shape:
        raise BadInputError("frame_support", f"depth {depth.shape}, instance {instance.shape}, rendered depth "
                                             f"{rendered_depth.shape} and masks {full_masks.shape} differ in size")
    fg = foreground_cue(depth, K, plane_cam, config.plane_margin)
    edges = cv2.dilate(edge_map(depth, rgb, config.depth_edge).astype(np.uint8),
                       np.ones((2 * config.edge_radius + 1,) * 2, np.uint8)) > 0
    measured = np.isfinite(depth) & (depth > 0)
    ring = max(2, int(round(config.ring_fraction * depth.shape[1])))
    kernel = np.ones((2 * ring + 1, 2 * ring + 1), np.uint8)
    out = []
    for i in range(len(full_masks)):
        vis = instance == i + 1
        n_vis = int(vis.sum())
        m = vis & measured
        diff = depth[m].astype(np.float64) - rendered_depth[m]
        n_m = max(len(diff), 1)
        agree = int((np.abs(diff) < config.depth_tolerance).sum())
        behind = int((diff > config.depth_tolerance).sum())
        clipped = np.clip(diff, -0.05, 0.05) ** 2
        rms = float(np.sqrt(np.mean(clipped))) if len(diff) else float("nan")
        core = float(np.sqrt(np.mean(np.sort(clipped)[: max(1, int(0.9 * len(clipped)))]))) if len(diff) else float("nan")
        if n_vis:
            near = cv2.dilate(vis.astype(np.uint8), kernel) > 0
            explained_elsewhere = (instance > 0) & ~vis
            cue = fg & near & ~explained_elsewhere
            union = int((vis | cue).sum())
            iou = float((vis & cue).sum() / union) if union else 0.0
            outline = vis & ~(cv2.erode(vis.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0)
            outline &= cv2.dilate((instance == 0).astype(np.uint8), np.ones((3, 3), np.uint8)) > 0  # against background
            n_out = int(outline.sum())
            edge = float((outline & edges).sum() / n_out) if n_out else 0.0
        else:
            iou, edge = 0.0, 0.0
        full = int(full_masks[i].sum())
        out.append(classify(Support(full, n_vis, n_vis / full if full else 0.0, agree, agree / n_m, behind / n_m, rms,
                                    iou, edge, core), config))
    return out


def render_support(renderer, camera: Camera, objects: Sequence[tuple[str, np.ndarray]], observed: Observed,
                   config: SupportConfig = SupportConfig()) -> tuple[list[Support], object]:
    """Render ``objects`` ((model name, T_cam_from_obj) pairs, names may repeat) with ``camera`` and measure
    each one's support by the ``observed`` frame; returns (supports, the RenderResult with depth, instance,
    full masks)."""
    res = renderer.render(camera, objects, depth=True, full_masks=True)
    return frame_support(observed, camera.K, res, config), res


def model_jump(T_a: np.ndarray, T_b: np.ndarray, points: np.ndarray, symmetric: bool = False) -> float:
    """Largest displacement (m) of the model points (P x 3) between two poses of the object (same frame);
    for a symmetric object the largest distance of a point at ``T_a`` to the nearest point at ``T_b``
    (a turn the symmetry hides is no move)."""
    pa = points @ T_a[:3, :3].T + T_a[:3, 3]
    pb = points @ T_b[:3, :3].T + T_b[:3, 3]
    if symmetric:
        from scipy.spatial import cKDTree

        return float(cKDTree(pb).query(pa)[0].max())
    return float(np.linalg.norm(pa - pb, axis=1).max())
