"""The straightforward computation of Hough voting (posecnn.hough), the one its batched search is pinned
against in test_hough: class after class, instance after instance, each centre's ray intersection solved on
its own, every window share from an integral image, every ray walked to the accumulator's end and masked.
Elementwise arithmetic as in posecnn.hough (float32), sums in pixel order, so the two agree bit for bit."""

from __future__ import annotations

import numpy as np
import torch

from posecnn.hough import HoughDetections, translation_from_center


def walked_votes(pixels, directions, height, width, cell, margin, max_ray_length):
    """(Hc, Wc) votes: every ray walked over all its steps, those outside the grid masked."""
    Hc, Wc = -(-(height + 2 * margin) // cell), -(-(width + 2 * margin) // cell)
    length = max_ray_length if max_ray_length is not None else float(np.hypot(Hc, Wc) * cell)
    start = (pixels + 0.5 + margin) / cell
    t = torch.arange(0.5, length / cell, 1.0, dtype=pixels.dtype)
    hi = torch.tensor([Wc, Hc], dtype=pixels.dtype) - 1e-4
    t_exit = torch.where(directions > 0, (hi - start) / directions.clamp_min(1e-12),
                         (start - 1e-4) / (-directions).clamp_min(1e-12)).amin(dim=1)
    x = (start[:, 0:1] + t[None] * directions[:, 0:1]).long()
    y = (start[:, 1:2] + t[None] * directions[:, 1:2]).long()
    flat = (y * Wc + x)[t[None] < t_exit[:, None]]
    return torch.bincount(flat, minlength=Hc * Wc).to(torch.float32).view(Hc, Wc)


def assign(centers, pixels, directions, inlier_cos):
    """(N,) the nearest of the (K, 2) centres each pixel points at (argmin over them), -1 for none."""
    dx = centers[:, 0:1] - pixels[None, :, 0]
    dy = centers[:, 1:2] - pixels[None, :, 1]
    dist = torch.sqrt((dx * dx + dy * dy).double()).float()  # the correctly rounded float32 root
    cos = (dx * directions[None, :, 0] + dy * directions[None, :, 1]) / dist.clamp_min(1e-6)
    dist = torch.where((cos > inlier_cos) | (dist < 0.5), dist, torch.full_like(dist, float("inf")))
    best = dist.argmin(dim=0)
    return torch.where(torch.isfinite(dist.min(dim=0).values), best, torch.full_like(best, -1))


def intersect(centers, owner, pixels, directions):
    """(K, 2) each centre's least-squares ray intersection, solved centre by centre."""
    out = centers.clone()
    for j in range(centers.shape[0]):
        n, p = directions[owner == j], pixels[owner == j]
        a, b, d = 1.0 - n[:, 0] * n[:, 0], -n[:, 0] * n[:, 1], 1.0 - n[:, 1] * n[:, 1]
        S = torch.zeros(1, 6).index_add_(0, torch.zeros(len(n), dtype=torch.long), torch.stack(
            [a, b, d, a * p[:, 0] + b * p[:, 1], b * p[:, 0] + d * p[:, 1], torch.ones_like(a)], dim=1))[0]
        det = S[0] * S[2] - S[1] ** 2
        if det > 1e-3 * S[5].clamp_min(1) ** 2:
            out[j] = torch.stack([(S[2] * S[3] - S[1] * S[4]) / det, (S[0] * S[4] - S[1] * S[3]) / det])
    return out


def local_share(inlier, pixels, window):
    """(N,) the share of each pixel's window's pixels that are inliers, from integral images."""
    r = window // 2
    u, v = pixels[:, 0].long() - int(pixels[:, 0].min()), pixels[:, 1].long() - int(pixels[:, 1].min())
    grids = torch.zeros(2, int(v.max()) + 2 * r + 2, int(u.max()) + 2 * r + 2)
    grids[0, v + r + 1, u + r + 1] = 1.0
    grids[1, v[inlier] + r + 1, u[inlier] + r + 1] = 1.0
    S = grids.cumsum(1).cumsum(2)
    box_ = S[:, v + 2 * r + 1, u + 2 * r + 1] - S[:, v, u + 2 * r + 1] - S[:, v + 2 * r + 1, u] + S[:, v, u]
    return box_[1] / box_[0]


def drop_strays(owner, pixels, k, cfg):
    out = owner.clone()
    for j in range(k):
        mine = owner == j
        if bool(mine.any()):
            out[mine & (local_share(mine, pixels, cfg.agreement_window) < cfg.min_agreement)] = -1
    return out


def class_instances(pixels, directions, height, width, cfg):
    """One class: (centres (K, 2), owner (N,), votes (K,)) or None, one instance at a time."""
    n = pixels.shape[0]
    voters = torch.linspace(0, n - 1, min(n, cfg.max_voting_pixels)).round().long()
    is_voter = torch.zeros(n, dtype=torch.bool)
    is_voter[voters] = True

    def votes_of(sel):
        return walked_votes(pixels[sel], directions[sel], height, width, cfg.cell, cfg.margin, cfg.max_ray_length)

    acc = votes_of(voters)
    min_score = max(cfg.min_vote_fraction * voters.numel(), cfg.min_inliers * voters.numel() / n)
    free = torch.ones(n, dtype=torch.bool)
    centers, votes, rejected, r = [], [], 0, cfg.nms_radius
    for _ in range(3 * cfg.max_instances):
        if len(centers) == cfg.max_instances or rejected == cfg.max_rejections:
            break
        pooled = torch.nn.functional.max_pool2d(acc[None, None], 2 * r + 1, stride=1, padding=r)[0, 0]
        is_peak = (acc >= pooled) & (acc >= min_score) & (acc > 0)
        if not bool(is_peak.any()):
            break
        i, j = torch.nonzero(is_peak)[torch.argsort(acc[is_peak], descending=True)[0]].tolist()
        score = acc[i, j]
        idx = torch.nonzero(free)[:, 0]
        c = ((torch.tensor([j, i]).float() + 0.5) * cfg.cell - 0.5 - cfg.margin)[None]
        owner = assign(c, pixels[idx], directions[idx], cfg.inlier_cos)
        for _ in range(cfg.refine_iterations):
            c = intersect(c, owner, pixels[idx], directions[idx])
            owner = assign(c, pixels[idx], directions[idx], cfg.inlier_cos)
        inl = owner >= 0
        agreement = float(local_share(inl, pixels[idx], cfg.agreement_window)[inl].median()) if inl.any() else 0.0
        if not (all(float((c[0] - o).norm()) >= cfg.min_separation for o in centers)
                and int(inl.sum()) >= cfg.min_inliers and agreement >= cfg.min_agreement):
            acc[max(i - r, 0): i + r + 1, max(j - r, 0): j + r + 1] = 0
            rejected += 1
            continue
        rejected = 0
        centers.append(c[0])
        votes.append(score)
        free[idx[inl]] = False
        left = torch.nonzero(free & is_voter)[:, 0]
        if left.numel() < min_score:
            break
        claimed = idx[inl][is_voter[idx[inl]]]
        acc = (acc - votes_of(claimed)).clamp_min(0) if claimed.numel() < left.numel() else votes_of(left)
    if not centers:
        return None
    centers, votes = torch.stack(centers), torch.stack(votes)
    k = centers.shape[0]
    owner = drop_strays(assign(centers, pixels, directions, cfg.inlier_cos), pixels, k, cfg)
    for _ in range(min(cfg.refine_iterations, 1) if k == 1 else 2 * cfg.refine_iterations):
        centers = intersect(centers, owner, pixels, directions)
        owner = drop_strays(assign(centers, pixels, directions, cfg.inlier_cos), pixels, k, cfg)
    return centers, owner, votes


def straightforward_hough(label, center, K_, cfg):
    """hough_voting, class after class."""
    parts = []
    for c in torch.unique(label).tolist():
        if c == 0 or 3 * c + 2 >= center.shape[0]:
            continue
        v, u = torch.nonzero(label == c, as_tuple=True)
        dirs = center[3 * c: 3 * c + 2, v, u].T
        norm = dirs.norm(dim=1)
        ok = norm > 1e-3
        if int(ok.sum()) < cfg.min_pixels:
            continue
        pixels = torch.stack([u[ok], v[ok]], dim=1).float()
        depth = center[3 * c + 2, v[ok], u[ok]]
        found = class_instances(pixels, dirs[ok] / norm[ok, None], *label.shape, cfg)
        if found is None:
            continue
        centers, owner, votes = found
        for j in range(centers.shape[0]):
            mine = owner == j
            n = int(mine.sum())
            if n:
                Tz = torch.zeros(1).index_add_(0, torch.zeros(n, dtype=torch.long), depth[mine]) / n  # in order
                parts.append(HoughDetections(
                    torch.zeros(1, dtype=torch.long), torch.tensor([c]), centers[j: j + 1], Tz,
                    translation_from_center(centers[j: j + 1], Tz, torch.as_tensor(K_, dtype=torch.float32)),
                    torch.cat([pixels[mine].amin(0), pixels[mine].amax(0)])[None], torch.tensor([n]), votes[j: j + 1]))
    return HoughDetections.cat(parts)
