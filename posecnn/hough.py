"""PoseCNN's Hough voting layer (Sec. III-C), vectorised in plain PyTorch, without gradient.

For each class, the pixels labelled with it vote along their predicted rays (unit direction towards the
object centre) into an accumulator over candidate centres (cells of ``cell`` pixels). Centres are the
accumulator's maxima after non-maximum suppression, kept where their support passes three thresholds (the
peak's votes, the number of inlier pixels, and the share of inliers among the class's pixels around
them: rays that agree), taken one at a time so that each instance's own rays are spent, so a class that appears several times gives several centres and
pixels whose directions point anywhere give none. A pixel is an inlier of a centre when its direction
points at it within ``inlier_cos``; a pixel pointing at two centres belongs to the nearer. Each centre is
then refined to sub-pixel precision as the least-squares intersection of its inliers' rays (an addition
to the paper, which stops at the accumulator's resolution). Tz is the mean predicted depth of the inliers,
the box bounds the inliers, and ``T = (Tz (u - cx) / fx, Tz (v - cy) / fy, Tz)``.

Pixel coordinates (u, v) = (column, row), pixel centres at integer coordinates; depths in metres.
The centre map has 3 channels per class: ``3c`` nx, ``3c+1`` ny, ``3c+2`` Tz (the network's layout).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from ycbvideo.errors import BadInputError


@dataclass(frozen=True)
class HoughConfig:
    """Parameters of the Hough voting layer.

    Attributes:
        cell: accumulator cell size in pixels (the voting resolution before refinement).
        max_voting_pixels: at most this many pixels of a class cast votes (evenly spread over its pixels);
            all of them count as inliers.
        inlier_cos: cosine between a pixel's direction and the direction to a centre above which the
            pixel is an inlier of that centre (0.99 ~ 8.1 degrees).
        min_vote_fraction: a centre's accumulator score must reach this fraction of its class's voting
            pixels, and the votes ``min_inliers`` pixels would cast (at the voting rate).
        min_inliers: a centre needs at least this many inlier pixels.
        min_agreement: and around its inliers (median over them, ``agreement_window`` pixels square) at
            least this share of the unclaimed pixels of the class must be inliers too: an object's rays
            agree, those of pixels pointing anywhere do not (~2.5 % of them at inlier_cos 0.99).
        agreement_window: side of that neighbourhood, pixels (odd).
        min_pixels: classes with fewer labelled pixels are skipped.
        nms_radius: non-maximum suppression window half-size, in cells.
        min_separation: centres closer than this (pixels) after refinement are one instance.
        max_instances: at most this many centres per class.
        max_rejections: stop looking for more centres of a class after this many peaks in a row are
            rejected (peaks come best first, so later ones are weaker still); bounds the time on noisy labels.
        margin: candidate centres may lie this many pixels outside the image (truncated objects).
        max_ray_length: rays are followed this far (pixels); None: the accumulator's diagonal.
        refine_iterations: rounds of inlier assignment and least-squares ray intersection (0: none).
    """

    cell: int = 4
    max_voting_pixels: int = 1024
    inlier_cos: float = 0.99
    min_vote_fraction: float = 0.02
    min_inliers: int = 20
    min_agreement: float = 0.3
    agreement_window: int = 5
    min_pixels: int = 20
    nms_radius: int = 2
    min_separation: float = 6.0
    max_instances: int = 5
    max_rejections: int = 3
    margin: int = 0
    max_ray_length: float | None = None
    refine_iterations: int = 3

    def __post_init__(self) -> None:
        if self.cell < 1 or self.max_voting_pixels < 1 or self.max_instances < 1 or self.max_rejections < 1 or self.nms_radius < 0:
            raise BadInputError("hough config", "cell, max_voting_pixels, max_instances, max_rejections must be >= 1, "
                                                "nms_radius >= 0")
        if not -1.0 < self.inlier_cos < 1.0:
            raise BadInputError("hough config inlier_cos", f"must be in (-1, 1), got {self.inlier_cos}")
        if not 0.0 <= self.min_agreement <= 1.0:
            raise BadInputError("hough config min_agreement", f"must be in [0, 1], got {self.min_agreement}")
        if self.agreement_window < 1 or self.agreement_window % 2 == 0:
            raise BadInputError("hough config agreement_window", f"must be an odd number >= 1, got {self.agreement_window}")
        if self.margin < 0 or self.refine_iterations < 0:
            raise BadInputError("hough config", "margin and refine_iterations must be >= 0")


@dataclass
class HoughDetections:
    """R detected object instances (parallel tensors on the input's device).

    Attributes:
        batch_index: (R,) int64 image of each detection.
        class_ids: (R,) int64 class id (1..n-1).
        centers: (R, 2) float (u, v) pixel centre of the object.
        depths: (R,) Tz, metres (mean inlier depth prediction).
        translations: (R, 3) T in the camera frame, metres.
        boxes: (R, 4) (x1, y1, x2, y2) bounds of the inliers, pixels (inclusive).
        inliers: (R,) int64 number of inlier pixels.
        votes: (R,) accumulator score of the centre's peak.
    """

    batch_index: torch.Tensor
    class_ids: torch.Tensor
    centers: torch.Tensor
    depths: torch.Tensor
    translations: torch.Tensor
    boxes: torch.Tensor
    inliers: torch.Tensor
    votes: torch.Tensor

    def __len__(self) -> int:
        return int(self.class_ids.shape[0])

    @classmethod
    def empty(cls, device: torch.device | str = "cpu") -> "HoughDetections":
        z = torch.zeros(0, device=device)
        zi = torch.zeros(0, dtype=torch.long, device=device)
        return cls(zi, zi, z.view(0, 2), z, z.view(0, 3), z.view(0, 4), zi, z)

    @classmethod
    def cat(cls, parts: list["HoughDetections"], device: torch.device | str = "cpu") -> "HoughDetections":
        if not parts:
            return cls.empty(device)
        return cls(*(torch.cat([getattr(p, f) for p in parts]) for f in cls.__dataclass_fields__))


def translation_from_center(centers: torch.Tensor, depths: torch.Tensor, K: torch.Tensor) -> torch.Tensor:
    """(R, 3) ``T = (Tz (u - cx) / fx, Tz (v - cy) / fy, Tz)`` from (R, 2) centres, (R,) Tz and 3x3 K
    (paper Eq. 1 inverted; zero skew)."""
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    return torch.stack([depths * (centers[:, 0] - cx) / fx, depths * (centers[:, 1] - cy) / fy, depths], dim=1)


def vote_accumulator(pixels: torch.Tensor, directions: torch.Tensor, height: int, width: int,
                     cell: int, margin: int = 0, max_ray_length: float | None = None) -> torch.Tensor:
    """Votes cast along rays into a grid of candidate centres.

    Each pixel walks its ray ``p + t n`` for ``t = cell/2, 3 cell/2, ...`` up to ``max_ray_length`` and adds
    one vote to each cell it lands in. The grid covers ``[-margin, width + margin)`` x
    ``[-margin, height + margin)`` in ``cell``-pixel cells; cell (i, j) has its centre at pixel
    ``(cell (j + 0.5) - 0.5 - margin, cell (i + 0.5) - 0.5 - margin)``.

    Args:
        pixels: (M, 2) float (u, v) inside the grid; directions: (M, 2) unit (nx, ny).
    Returns:
        (Hc, Wc) float32 vote counts.
    """
    Hc = -(-(height + 2 * margin) // cell)
    Wc = -(-(width + 2 * margin) // cell)
    length = max_ray_length if max_ray_length is not None else float(np.hypot(Hc, Wc) * cell)
    # in cell units, the grid is [0, Wc) x [0, Hc)
    start = (pixels + 0.5 + margin) / cell
    t = torch.arange(0.5, length / cell, 1.0, device=pixels.device, dtype=pixels.dtype)
    # each ray leaves the grid at t_exit (it starts inside): steps beyond it are dropped, so one
    # comparison per step replaces four bound checks
    eps = 1e-4
    with torch.no_grad():
        hi = torch.tensor([Wc, Hc], device=pixels.device, dtype=pixels.dtype) - eps
        to_hi = (hi - start) / directions.clamp_min(1e-12)
        to_lo = (start - eps) / (-directions).clamp_min(1e-12)
        t_exit = torch.where(directions > 0, to_hi, to_lo).amin(dim=1)
    x = (start[:, 0:1] + t[None] * directions[:, 0:1]).long()  # (M, T); truncation = floor inside the grid
    y = (start[:, 1:2] + t[None] * directions[:, 1:2]).long()
    flat = (y * Wc + x)[t[None] < t_exit[:, None]]
    return torch.bincount(flat, minlength=Hc * Wc).to(torch.float32).view(Hc, Wc)


def _peaks(acc: torch.Tensor, radius: int, min_score: float, k: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Up to k local maxima of ``acc`` (non-maximum suppression in a (2r+1)^2 window) scoring at least
    ``min_score``: ((k', 2) long (i, j) cells, (k',) scores), best first."""
    pooled = torch.nn.functional.max_pool2d(acc[None, None], 2 * radius + 1, stride=1, padding=radius)[0, 0]
    is_peak = (acc >= pooled) & (acc >= min_score) & (acc > 0)
    scores = acc[is_peak]
    cells = torch.nonzero(is_peak)
    order = torch.argsort(scores, descending=True)[:k]
    return cells[order], scores[order]


def _assign(centers: torch.Tensor, pixels: torch.Tensor, directions: torch.Tensor, inlier_cos: float) -> torch.Tensor:
    """(N,) index of the centre each pixel is an inlier of (the nearest among those its direction points
    at within ``inlier_cos``), -1 for none. centers (K, 2), pixels (N, 2), directions (N, 2) unit."""
    d = centers[:, None, :] - pixels[None, :, :]  # (K, N, 2)
    dist = d.norm(dim=2)
    cos = (d * directions[None]).sum(dim=2) / dist.clamp_min(1e-6)
    ok = (cos > inlier_cos) | (dist < 0.5)
    dist = torch.where(ok, dist, torch.full_like(dist, float("inf")))
    best = dist.argmin(dim=0)
    return torch.where(torch.isfinite(dist.min(dim=0).values), best, torch.full_like(best, -1))


def _ray_intersection(centers: torch.Tensor, owner: torch.Tensor, pixels: torch.Tensor,
                      directions: torch.Tensor) -> torch.Tensor:
    """(K, 2) least-squares intersection of each centre's inlier rays: the point minimising the summed
    squared distances to the lines (p, n), i.e. sum (I - n n^T) c = sum (I - n n^T) p. A centre whose
    rays are (near) parallel keeps its position."""
    sel = owner >= 0
    nx, ny = directions[sel, 0], directions[sel, 1]
    px, py = pixels[sel, 0], pixels[sel, 1]
    a, b, d = 1.0 - nx * nx, -nx * ny, 1.0 - ny * ny  # I - n n^T = [[a, b], [b, d]]
    terms = torch.stack([a, b, d, a * px + b * py, b * px + d * py, torch.ones_like(a)], dim=1)
    S = torch.zeros(centers.shape[0], 6, device=pixels.device, dtype=pixels.dtype).index_add_(0, owner[sel], terms)
    det = S[:, 0] * S[:, 2] - S[:, 1] ** 2
    good = det > 1e-3 * S[:, 5].clamp_min(1) ** 2
    safe = torch.where(good, det, torch.ones_like(det))
    u = (S[:, 2] * S[:, 3] - S[:, 1] * S[:, 4]) / safe
    v = (S[:, 0] * S[:, 4] - S[:, 1] * S[:, 3]) / safe
    return torch.where(good[:, None], torch.stack([u, v], dim=1), centers)


def _local_share(inlier: torch.Tensor, pixels: torch.Tensor, window: int) -> torch.Tensor:
    """(N,) for each pixel, the share of the pixels in its ``window`` x ``window`` neighbourhood that are
    inliers: near 1 inside an object whose rays agree, near the chance rate among pixels pointing
    anywhere. Computed on the pixels' bounding box only.

    Args:
        inlier: (N,) bool; pixels: (N, 2) integer-valued (u, v), N >= 1.
    """
    r = window // 2
    u, v = pixels[:, 0].long(), pixels[:, 1].long()
    u, v = u - u.min(), v - v.min()
    # integral images of the pixels and the inliers, with r + 1 zero rows/columns before and r after
    grids = torch.zeros(2, int(v.max()) + 2 * r + 2, int(u.max()) + 2 * r + 2, device=pixels.device)
    grids[0, v + r + 1, u + r + 1] = 1.0
    grids[1, v[inlier] + r + 1, u[inlier] + r + 1] = 1.0
    S = grids.cumsum(1).cumsum(2)
    lo_v, lo_u, hi_v, hi_u = v, u, v + 2 * r + 1, u + 2 * r + 1
    box = S[:, hi_v, hi_u] - S[:, lo_v, hi_u] - S[:, hi_v, lo_u] + S[:, lo_v, lo_u]  # (2, N) window sums
    return box[1] / box[0].clamp_min(1e-9)


def _agreement(inlier: torch.Tensor, pixels: torch.Tensor, window: int) -> float:
    """Median of ``_local_share`` over the inliers (0 without inliers): high for an object, not lowered
    by a few stray inliers far from it."""
    if not bool(inlier.any()):
        return 0.0
    return float(_local_share(inlier, pixels, window)[inlier].median())


def _drop_strays(owner: torch.Tensor, pixels: torch.Tensor, k: int, cfg: HoughConfig) -> torch.Tensor:
    """``owner`` with the inliers whose neighbourhood disagrees (``_local_share`` < ``min_agreement``:
    pixels elsewhere whose rays happen to cross the centre) set to -1."""
    out = owner.clone()
    for j in range(k):
        mine = owner == j
        if bool(mine.any()):
            stray = mine & (_local_share(mine, pixels, cfg.agreement_window) < cfg.min_agreement)
            out[stray] = -1
    return out


def _cell_centre(cell: torch.Tensor, cfg: HoughConfig, dtype: torch.dtype) -> torch.Tensor:
    """(2,) pixel (u, v) at the centre of accumulator cell (i, j)."""
    return (cell.flip(0).to(dtype) + 0.5) * cfg.cell - 0.5 - cfg.margin


def _class_instances(pixels: torch.Tensor, directions: torch.Tensor, height: int, width: int,
                     cfg: HoughConfig) -> tuple[torch.Tensor, ...] | None:
    """Centres (K, 2), owner (N,), votes (K,) of one class's pixels, or None where none is found.

    Instances are taken one at a time, best first: the accumulator's highest peak is refined with the
    pixels not yet claimed; it is an instance where it has ``min_inliers`` inliers, its inliers' neighbours
    agree with it (``_agreement`` >= ``min_agreement``), and it lies ``min_separation`` from the
    instances before it. An instance's inliers are claimed and their votes taken out of the
    accumulator (so its own rays make no second peak); a rejected peak's window is cleared. Then every
    pixel goes to the nearest instance it points at, less the strays whose neighbours disagree
    (``_drop_strays``), and the centres are refined together (more rounds where there are several:
    rays of two instances in line with each other go to the first found until the second is placed).
    """
    n = pixels.shape[0]
    voters = torch.linspace(0, n - 1, min(n, cfg.max_voting_pixels), device=pixels.device).round().long()
    is_voter = torch.zeros(n, dtype=torch.bool, device=pixels.device)
    is_voter[voters] = True

    def votes_of(sel: torch.Tensor) -> torch.Tensor:
        return vote_accumulator(pixels[sel], directions[sel], height, width, cfg.cell, cfg.margin, cfg.max_ray_length)

    acc = votes_of(voters)
    # a peak is worth a look where its votes could come from min_inliers pixels (at the voting rate)
    min_score = max(cfg.min_vote_fraction * voters.numel(), cfg.min_inliers * voters.numel() / n)
    free = torch.ones(n, dtype=torch.bool, device=pixels.device)
    centers: list[torch.Tensor] = []
    votes: list[torch.Tensor] = []
    r = cfg.nms_radius
    rejected_in_a_row = 0
    for _ in range(3 * cfg.max_instances):  # accepted plus rejected peaks
        if len(centers) == cfg.max_instances or rejected_in_a_row == cfg.max_rejections:
            break
        cells, score = _peaks(acc, r, min_score, 1)
        if score.numel() == 0:
            break
        idx = torch.nonzero(free)[:, 0]
        c = _cell_centre(cells[0], cfg, pixels.dtype)[None]
        owner = _assign(c, pixels[idx], directions[idx], cfg.inlier_cos)
        for _ in range(cfg.refine_iterations):
            c = _ray_intersection(c, owner, pixels[idx], directions[idx])
            owner = _assign(c, pixels[idx], directions[idx], cfg.inlier_cos)
        far = all(float((c[0] - o).norm()) >= cfg.min_separation for o in centers)
        good = (far and int((owner >= 0).sum()) >= cfg.min_inliers
                and _agreement(owner >= 0, pixels[idx], cfg.agreement_window) >= cfg.min_agreement)
        if not good:
            i, j = cells[0].tolist()
            acc[max(i - r, 0): i + r + 1, max(j - r, 0): j + r + 1] = 0
            rejected_in_a_row += 1
            continue
        rejected_in_a_row = 0
        mine = idx[owner >= 0]
        centers.append(c[0])
        votes.append(score[0])
        free[mine] = False
        left = torch.nonzero(free & is_voter)[:, 0]
        if left.numel() < min_score:  # too few rays left for another peak
            break
        claimed = mine[is_voter[mine]]  # take the claimed votes out, or count the rest anew: the cheaper
        acc = (acc - votes_of(claimed)).clamp_min(0) if claimed.numel() < left.numel() else votes_of(left)
    if not centers:
        return None
    centers_t, votes_t = torch.stack(centers), torch.stack(votes)
    k = centers_t.shape[0]
    owner = _drop_strays(_assign(centers_t, pixels, directions, cfg.inlier_cos), pixels, k, cfg)
    # jointly: a centre found first may hold rays of one found later (aligned instances), so iterate
    for _ in range(min(cfg.refine_iterations, 1) if k == 1 else 2 * cfg.refine_iterations):
        centers_t = _ray_intersection(centers_t, owner, pixels, directions)
        owner = _drop_strays(_assign(centers_t, pixels, directions, cfg.inlier_cos), pixels, k, cfg)
    return centers_t, owner, votes_t


def hough_voting(label: torch.Tensor, center: torch.Tensor, K: torch.Tensor | np.ndarray,
                 config: HoughConfig | None = None, classes: list[int] | None = None) -> HoughDetections:
    """Object instances of one image from its semantic labels and centre predictions.

    Args:
        label: (H, W) int class id per pixel (0 = background), e.g. the argmax of the semantic scores.
        center: (3n, H, W) float per class (nx, ny, Tz); directions need not be normalised.
        K: 3x3 intrinsics of this image (at this resolution).
        config: thresholds; HoughConfig() where None.
        classes: the class ids to look for; every non-zero id in ``label`` where None.
    Returns:
        HoughDetections (batch_index all 0), sorted by class, then by votes.
    """
    cfg = config or HoughConfig()
    if label.ndim != 2 or center.ndim != 3 or center.shape[1:] != label.shape or center.shape[0] % 3:
        raise BadInputError("hough_voting", f"label must be H x W and center 3n x H x W; got label "
                            f"{tuple(label.shape)}, center {tuple(center.shape)}")
    device = center.device
    K = torch.as_tensor(np.asarray(K) if not torch.is_tensor(K) else K, dtype=torch.float32, device=device)
    H, W = label.shape
    with torch.no_grad():
        center = center.float()
        # the labelled pixels grouped by class with one sort (not one full-image comparison per class)
        v_all, u_all = torch.nonzero(label > 0, as_tuple=True)
        cls_all = label[v_all, u_all].long()
        order = torch.argsort(cls_all, stable=True)
        v_all, u_all, cls_all = v_all[order], u_all[order], cls_all[order]
        ids, counts = torch.unique_consecutive(cls_all, return_counts=True)
        starts = torch.cumsum(counts, 0) - counts
        wanted = None if classes is None else {int(c) for c in classes}
        parts = []
        for c, s0, n_c in zip(ids.tolist(), starts.tolist(), counts.tolist()):
            if (wanted is not None and c not in wanted) or 3 * c + 2 >= center.shape[0]:
                continue
            v, u = v_all[s0: s0 + n_c], u_all[s0: s0 + n_c]
            dirs = center[3 * c: 3 * c + 2, v, u].T
            norm = dirs.norm(dim=1)
            ok = norm > 1e-3
            if int(ok.sum()) < cfg.min_pixels:
                continue
            pixels = torch.stack([u[ok], v[ok]], dim=1).float()
            dirs = dirs[ok] / norm[ok, None]
            depth = center[3 * c + 2, v[ok], u[ok]]
            found = _class_instances(pixels, dirs, H, W, cfg)
            if found is None:
                continue
            centers, owner, votes = found
            k = centers.shape[0]
            sel = owner >= 0
            n_in = torch.bincount(owner[sel], minlength=k)
            depths = torch.zeros(k, device=device).index_add_(0, owner[sel], depth[sel]) / n_in.clamp_min(1)
            big = torch.full((k, 2), float("inf"), device=device)
            lo = big.scatter_reduce(0, owner[sel, None].expand(-1, 2), pixels[sel], "amin")
            hi = (-big).scatter_reduce(0, owner[sel, None].expand(-1, 2), pixels[sel], "amax")
            good = n_in > 0
            parts.append(HoughDetections(
                batch_index=torch.zeros(int(good.sum()), dtype=torch.long, device=device),
                class_ids=torch.full((int(good.sum()),), c, dtype=torch.long, device=device),
                centers=centers[good], depths=depths[good],
                translations=translation_from_center(centers[good], depths[good], K),
                boxes=torch.cat([lo, hi], dim=1)[good], inliers=n_in[good], votes=votes[good]))
        return HoughDetections.cat(parts, device)


def hough_voting_batch(labels: torch.Tensor, centers: torch.Tensor, Ks: torch.Tensor | np.ndarray,
                       config: HoughConfig | None = None, classes: list[int] | None = None) -> HoughDetections:
    """``hough_voting`` for (B, H, W) labels, (B, 3n, H, W) centre maps and (B, 3, 3) or one 3x3 K;
    detections of all images concatenated, ``batch_index`` naming the image; ``classes`` as there."""
    Ks = torch.as_tensor(np.asarray(Ks) if not torch.is_tensor(Ks) else Ks)
    parts = []
    for b in range(labels.shape[0]):
        det = hough_voting(labels[b], centers[b], Ks if Ks.ndim == 2 else Ks[b], config, classes)
        det.batch_index = torch.full_like(det.batch_index, b)
        parts.append(det)
    return HoughDetections.cat(parts, centers.device)


def instance_masks(label: torch.Tensor, center: torch.Tensor, det: HoughDetections, min_cos: float = 0.9) -> torch.Tensor:
    """(H, W) int64: which of the detections ``det`` (of this image) each pixel belongs to, -1 for none.

    A pixel of class c belongs to the nearest detection of class c its predicted direction points at
    within ``min_cos`` (looser than Hough voting's inlier test, so that the mask covers the object and
    not only its best rays); two instances of one class get disjoint masks. Used to crop each
    instance's depth for ICP.

    Args:
        label: (H, W) class ids; center: (3n, H, W) (nx, ny, Tz) per class; det: detections with
            ``class_ids`` (R,) and ``centers`` (R, 2) at this resolution.
    """
    out = torch.full(label.shape, -1, dtype=torch.long, device=label.device)
    with torch.no_grad():
        for c in torch.unique(det.class_ids).tolist():
            which = torch.nonzero(det.class_ids == c)[:, 0]
            v, u = torch.nonzero(label == c, as_tuple=True)
            if v.numel() == 0 or 3 * c + 1 >= center.shape[0]:
                continue
            dirs = center[3 * c: 3 * c + 2, v, u].T.float()
            dirs = dirs / dirs.norm(dim=1, keepdim=True).clamp_min(1e-6)
            pixels = torch.stack([u, v], dim=1).float()
            owner = _assign(det.centers[which].float(), pixels, dirs, min_cos)
            ok = owner >= 0
            out[v[ok], u[ok]] = which[owner[ok]]
    return out
