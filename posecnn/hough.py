"""PoseCNN's Hough voting layer (Sec. III-C), vectorised in plain PyTorch, without gradient.

For each class, the pixels labelled with it vote along their predicted rays (unit direction towards the
object centre) into an accumulator over candidate centres (cells of ``cell`` pixels). Centres are the
accumulator's maxima after non-maximum suppression, kept where their support passes three thresholds (the
peak's votes, the number of inlier pixels, and the share of inliers among the class's pixels around
them: rays that agree), taken one at a time so that each instance's own rays are spent, so a class that
appears several times gives several centres and pixels whose directions point anywhere give none. A pixel
is an inlier of a centre when its direction points at it within ``inlier_cos``; a pixel pointing at two
centres belongs to the nearer. Each centre is then refined to sub-pixel precision as the least-squares
intersection of its inliers' rays (an addition to the paper, which stops at the accumulator's resolution).
Tz is the mean predicted depth of the inliers, the box bounds the inliers, and ``T = Tz K^-1 (u, v, 1)``
(``(Tz (u - cx) / fx, Tz (v - cy) / fy, Tz)`` without skew).

The classes of a frame are searched together: each round takes the next peak of every class still
searching, and their refinement, inlier counts and neighbourhood shares are single array operations over
all of them (window counts as box sums over the classes' bounding boxes, laid out once a frame); the joint
refinement after the search is batched the same way. Work that would repeat itself is skipped: a candidate
leaves the refinement rounds at its fixed point, and a class whose one instance the search settled (a fixed
point, no stray inliers) keeps it without the joint refinement, which would give it again. The result is
the one class after class would give, bit for bit (tests/posecnn/hough_reference.py is that computation).

On the CPU with numba installed (the ``fast`` extra), the loops over pixels x centres are compiled
(posecnn._hough_kernels): the labelled pixels and their rays, the vote walk, the window counts, the
search's peaks, candidate rounds, agreements and claims (over the stretches of the classes concerned), the
joint refinement's passes and the centres' counts, depths and boxes, each with the torch path's float32
operations in its order (the distances' roots correctly rounded in both), so the detections are the same
bit for bit; without numba, or on a GPU, the torch path runs.

Pixel coordinates (u, v) = (column, row), pixel centres at integer coordinates; depths in metres.
The centre map has 3 channels per class: ``3c`` nx, ``3c+1`` ny, ``3c+2`` Tz (the network's layout), or,
with ``center_ids``, 3 channels for each of the listed ids only, in their order (inference computes the
channels of the labelled classes only: posecnn.predict.run_network).
"""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass
from types import ModuleType

import numpy as np
import torch

from ycbvideo.compiled import kernels_module
from ycbvideo.errors import BadInputError


@contextmanager
def _one_thread(device: torch.device):
    """On the CPU, torch's operations on one thread inside (its setting restored after). Hough voting's
    are small (10^3-10^5 elements, a few microseconds each): split over threads they gained nothing on
    the idle 2-core machine (37.5 ms on one, 38.2 on two), and where the cores are busy with other work
    each operation waits for its threads to be scheduled (a random-weight frame 5-7x slower on two)."""
    threads = torch.get_num_threads()
    if device.type != "cpu" or threads == 1:
        yield
        return
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(threads)


def _kernels(device: torch.device) -> ModuleType | None:
    """The compiled kernels (posecnn._hough_kernels) for tensors on ``device``: None on other devices than the
    CPU, and where numba (the ``fast`` extra) is not installed (the torch path then, the same results)."""
    return kernels_module("._hough_kernels", __package__) if device.type == "cpu" else None


def _where(mask: torch.Tensor) -> torch.Tensor:
    """(M,) int64 the indices of the True entries of the (N,) bool ``mask``, ascending (torch.nonzero's;
    on the CPU through numpy, about 9x faster at 10^5 entries)."""
    if mask.device.type == "cpu":
        return torch.from_numpy(np.flatnonzero(mask.numpy()))
    return torch.nonzero(mask)[:, 0]


def _rounded_root(x: torch.Tensor) -> torch.Tensor:
    """(N,) float32 the correctly rounded square roots of the (N,) float32 ``x`` (a double root rounded
    to float32 is the same value). On the CPU through numpy's float32 root, which is correctly rounded
    (torch's vectorised float32 root is not: 1 in 6 differ by an ulp), about 25x faster than the double."""
    if x.device.type == "cpu":
        return torch.from_numpy(np.sqrt(x.numpy()))
    return torch.sqrt(x.double()).float()


def _stable_sort(keys: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(sorted (N,) int64 ``keys``, the (N,) int64 order): torch.sort(keys, stable=True)'s result. On the CPU,
    small keys (class ids) go through numpy's radix sort for 16-bit integers, about 5x faster."""
    if keys.device.type == "cpu" and keys.numel() and -2**15 <= int(keys.min()) and int(keys.max()) < 2**15:
        order = torch.from_numpy(np.argsort(keys.numpy().astype(np.int16), kind="stable"))
        return _at(keys, order), order
    return torch.sort(keys, stable=True)


def _bounds(group: torch.Tensor, columns: list[torch.Tensor], groups: int, big: float) -> tuple[torch.Tensor, torch.Tensor]:
    """((G, D), (G, D)) the least and the largest of each of the D (N,) ``columns`` (coordinates) in each
    group (``group``: (N,) int64 0..G-1); ``big`` and ``-big`` where a group has none. Column by column
    (one 1-D scatter each: 4x faster than one over an expanded (N, D) index)."""
    kernels = _kernels(group.device)
    if kernels is not None:  # one pass a column, no scatter
        ends = [kernels.group_bounds(group.numpy(), x.contiguous().numpy(), groups, big) for x in columns]
        return tuple(torch.stack([torch.from_numpy(e[k]) for e in ends], dim=1) for k in (0, 1))
    lo = torch.full((groups,), big, dtype=columns[0].dtype, device=group.device)
    hi = torch.full((groups,), -big, dtype=columns[0].dtype, device=group.device)
    return (torch.stack([lo.scatter_reduce(0, group, x, "amin") for x in columns], dim=1),
            torch.stack([hi.scatter_reduce(0, group, x, "amax") for x in columns], dim=1))


def _at(x: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """``x[idx]`` for (M,) int64 ``idx`` along the first dimension (index_select: 3x faster than indexing)."""
    return x.index_select(0, idx)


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
    """(R, 3) ``T = Tz K^-1 (u, v, 1)`` from (R, 2) centres (pixels), (R,) Tz (m) and 3x3 K: the paper's
    Eq. 1 inverted, ``(Tz (u - cx) / fx, Tz (v - cy) / fy, Tz)`` when K has no skew."""
    homogeneous = torch.cat([centers, torch.ones_like(centers[:, :1])], dim=1)
    rays = torch.linalg.solve(K.to(centers.dtype), homogeneous.T).T
    return rays * depths[:, None]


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
    group = torch.zeros(pixels.shape[0], dtype=torch.long, device=pixels.device)
    return _vote_grids(_Rays.of(pixels, directions), None, group, 1, height, width, cell, margin, max_ray_length)[0]


def _vote_grids(rays: "_Rays", sel: torch.Tensor | None, group: torch.Tensor, groups: int, height: int, width: int,
                cell: int, margin: int = 0, max_ray_length: float | None = None) -> torch.Tensor:
    """(groups, Hc, Wc) float32: ``vote_accumulator`` of each group's rays (``group``: (P,) int64 in
    0..groups-1, per ray), of the rays ``sel`` ((M,) indices; None: all), all in one pass."""
    Hc = -(-(height + 2 * margin) // cell)
    Wc = -(-(width + 2 * margin) // cell)
    length = max_ray_length if max_ray_length is not None else float(np.hypot(Hc, Wc) * cell)
    t = torch.arange(0.5, length / cell, 1.0, device=rays.u.device, dtype=rays.u.dtype)
    kernels = _kernels(rays.u.device)
    if kernels is not None:  # each ray set up and walked as far as its exit in one pass
        f = t.numpy().dtype.type  # the rays' float type: torch's scalars meet the tensors in it
        sel = np.arange(rays.u.shape[0]) if sel is None else sel.numpy()
        eps = f(1e-4)
        counts = kernels.ray_votes(sel, *(x.contiguous().numpy() for x in (rays.u, rays.v, rays.nx, rays.ny)),
                                   group.numpy(), groups, Hc, Wc, t.numpy(), f(cell), f(margin), f(0.5), eps, f(1e-12),
                                   f(Wc) - eps, f(Hc) - eps)
        return torch.from_numpy(counts).view(groups, Hc, Wc)
    if sel is not None:
        rays, group = rays.take(sel, lines=False), _at(group, sel)
    pixels, directions = rays.pixels(), rays.directions()
    # in cell units, the grid is [0, Wc) x [0, Hc)
    start = (pixels + 0.5 + margin) / cell
    # each ray leaves the grid at t_exit (it starts inside): its steps inside are the t < t_exit. The rays
    # go by that number, in chunks, each walked as far as its longest; the steps walked past a ray's exit
    # are sent off the grid afterwards, by their places (no comparison per step).
    eps = 1e-4
    hi = torch.tensor([Wc, Hc], device=pixels.device, dtype=pixels.dtype) - eps
    to_hi = (hi - start) / directions.clamp_min(1e-12)
    to_lo = (start - eps) / (-directions).clamp_min(1e-12)
    t_exit = torch.where(directions > 0, to_hi, to_lo).amin(dim=1)
    steps, order = _stable_sort(torch.searchsorted(t, t_exit))  # the t < t_exit of each ray
    sx, sy, nx, ny = (_at(x.contiguous(), order) for x in (*start.T, *directions.T))
    base = _at(group, order) * (Hc * Wc)
    outside = groups * Hc * Wc  # the steps past t_exit are counted here, then dropped
    size = max(256, -(-pixels.shape[0] // 16))
    M = pixels.shape[0]
    starts = list(range(0, M, size))
    walked = steps[[min(a + size, M) - 1 for a in starts]].tolist() if M else []
    shapes = [(min(size, M - a), n) for a, n in zip(starts, walked)]
    # cell numbers in 32 bits where they fit (half the memory traffic of int64)
    index = torch.int32 if outside < 2**31 - 1 else torch.long
    flat = torch.empty(sum(rows * n for rows, n in shapes), dtype=index, device=pixels.device)
    base, at = base.to(index), 0
    for a, (rows, n) in zip(starts, shapes):  # each chunk's cells written into its stretch of ``flat``
        tt = t[:n][None]
        x = (sx[a: a + size, None] + tt * nx[a: a + size, None]).to(index)  # truncation = floor inside the grid
        y = (sy[a: a + size, None] + tt * ny[a: a + size, None]).to(index)
        torch.add(x, y, alpha=Wc, out=flat[at: at + rows * n].view(rows, n)).add_(base[a: a + size, None])
        at += rows * n
    # the places in ``flat`` of each ray's steps past its exit (k >= steps[i]: a few percent), ray by ray:
    # ray i ends at row_end[i] in its chunk's stretch, its last past[i] places are cut
    first = torch.tensor([0] + [rows * n for rows, n in shapes[:-1]], dtype=torch.long, device=steps.device).cumsum(0)
    width = torch.tensor([n for _, n in shapes], dtype=torch.long, device=steps.device)
    chunk = torch.arange(M, device=steps.device) // size
    row_end = _at(first, chunk) + (torch.arange(M, device=steps.device) - chunk * size + 1) * _at(width, chunk)
    past = _at(width, chunk) - steps  # (M,) steps walked past the exit
    cut = torch.repeat_interleave(row_end - past, past)
    cut += torch.arange(cut.numel(), device=steps.device) - torch.repeat_interleave(torch.cumsum(past, 0) - past, past)
    flat.index_fill_(0, cut, outside)
    counts = torch.bincount(flat, minlength=outside + 1)[:outside]
    return counts.to(torch.float32).view(groups, Hc, Wc)


def _best_of(acc: torch.Tensor, is_peak: torch.Tensor, k: int) -> tuple[torch.Tensor, torch.Tensor]:
    """The k best of the (H, W) bool ``is_peak`` cells of ``acc``: ((k', 2) cells, (k',) scores)."""
    scores = acc[is_peak]
    order = torch.argsort(scores, descending=True)[:k]
    return torch.nonzero(is_peak)[order], scores[order]


@dataclass(frozen=True)
class _Rays:
    """N pixels with their unit directions, as contiguous (N,) float columns: (u, v) and (nx, ny); and
    where the ray intersection needs them, each line's terms of it (``with_lines``).

    Attributes:
        lines: (N, 5) float (a, b, d, a u + b v, b u + d v) with [[a, b], [b, d]] = I - n n^T, or None.
    """

    u: torch.Tensor
    v: torch.Tensor
    nx: torch.Tensor
    ny: torch.Tensor
    lines: torch.Tensor | None = None

    @classmethod
    def of(cls, pixels: torch.Tensor, directions: torch.Tensor) -> "_Rays":
        """From (N, 2) (u, v) pixels and (N, 2) unit directions."""
        return cls(*(x.contiguous() for x in (pixels[:, 0], pixels[:, 1], directions[:, 0], directions[:, 1])))

    def with_lines(self) -> "_Rays":
        """These rays with their ``lines`` (each column computed in its place: 1 - x as -x + 1, the same)."""
        lines = torch.empty(self.u.shape[0], 5, dtype=self.u.dtype, device=self.u.device)
        a, b, d, e, f = lines.unbind(1)
        torch.mul(self.nx, self.nx, out=a).neg_().add_(1.0)
        torch.mul(-self.nx, self.ny, out=b)
        torch.mul(self.ny, self.ny, out=d).neg_().add_(1.0)
        torch.mul(a, self.u, out=e).add_(b * self.v)
        torch.mul(b, self.u, out=f).add_(d * self.v)
        return _Rays(self.u, self.v, self.nx, self.ny, lines)

    def take(self, idx: torch.Tensor, lines: bool = True) -> "_Rays":
        """The rays ``idx`` ((M,) indices), with their lines where these have them and ``lines``."""
        return _Rays(_at(self.u, idx), _at(self.v, idx), _at(self.nx, idx), _at(self.ny, idx),
                     _at(self.lines, idx) if lines and self.lines is not None else None)

    def pixels(self) -> torch.Tensor:
        """(N, 2) (u, v)."""
        return torch.stack([self.u, self.v], dim=1)

    def directions(self) -> torch.Tensor:
        """(N, 2) (nx, ny)."""
        return torch.stack([self.nx, self.ny], dim=1)


def _assign(rays: _Rays, options: list[tuple[int, torch.Tensor, torch.Tensor, torch.Tensor]],
            inlier_cos: float) -> torch.Tensor:
    """(N,) the centre each ray's pixel is an inlier of, -1 for none: of the centres it may take, the
    nearest that its direction points at within ``inlier_cos`` (or that lies within 0.5 px), the first
    of equals. ``options``: per rank j, (n_j, cx, cy, id): the j-th centre the first n_j rays may take
    (n_j = N for j = 0, non-increasing), its (n_j,) coordinates and ids (scalars broadcast). On the CPU
    the tests and the choice go through numpy (its float32 comparisons about 8x faster than torch's, and
    a masked copy in place of two selects: the same answers)."""
    if rays.u.device.type == "cpu":
        return _assign_cpu(rays, options, inlier_cos)
    best = near = None
    for j, (n, cx, cy, ids) in enumerate(options):
        dist, cos = _distances_cosines(rays, n, cx, cy)
        ok = (cos > inlier_cos).logical_or_(dist < 0.5)
        if j == 0:  # every ray may take the first
            best = torch.where(ok, ids, -1)
            best = best if best.shape == rays.u.shape else best.expand(rays.u.shape).clone()
            if len(options) > 1:
                near = torch.where(ok, dist, float("inf")).expand(rays.u.shape).clone()
            continue
        closer = ok.logical_and_(dist < near[:n])
        best[:n] = torch.where(closer, ids, best[:n])
        near[:n] = torch.where(closer, dist, near[:n])
    return best


def _assign_cpu(rays: _Rays, options: list[tuple[int, torch.Tensor, torch.Tensor, torch.Tensor]],
                inlier_cos: float) -> torch.Tensor:
    """``_assign`` on the CPU: the distances and cosines in torch (correctly rounded roots), the rest in numpy."""
    best = np.full(rays.u.shape[0], -1, dtype=np.int64)
    near = np.full(rays.u.shape[0], np.inf, dtype=np.float32) if len(options) > 1 else None
    for j, (n, cx, cy, ids) in enumerate(options):
        dist, cos = (x.numpy() for x in _distances_cosines(rays, n, cx, cy))
        ok = np.greater(cos, inlier_cos)
        ok |= dist < 0.5
        if j:
            ok &= dist < near[:n]  # the nearer of equals: the first
        np.copyto(best[:n], ids.numpy(), where=ok)
        if near is not None:
            np.copyto(near[:n], dist, where=ok)
    return torch.from_numpy(best)


def _distances_cosines(rays: _Rays, n: int, cx: torch.Tensor, cy: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """((n,) distance from each of the first n rays' pixels to the centres (cx, cy) ((n,) or scalars),
    (n,) the cosine between its direction and the direction to them). The distances are the correctly rounded
    roots (the compiled kernels' too, and a GPU's)."""
    dx, dy = cx - rays.u[:n], cy - rays.v[:n]
    dist = _rounded_root((dx * dx).add_(dy * dy))
    return dist, dx.mul_(rays.nx[:n]).add_(dy.mul_(rays.ny[:n])).div_(dist.clamp_min(1e-6))  # dx, dy spent


def _ray_intersection(centers: torch.Tensor, owner: torch.Tensor, rays: _Rays) -> torch.Tensor:
    """(K, 2) least-squares intersection of each centre's inlier rays (``owner`` (N,): the centre of each
    ray, -1 for none): the point minimising the summed squared distances to the lines (p, n), i.e.
    sum (I - n n^T) c = sum (I - n n^T) p. A centre whose rays are (near) parallel, or that has none,
    keeps its position. ``rays`` with their lines; the sums in ray order (index_add over the lines' rows)."""
    sel, K = _where(owner >= 0), centers.shape[0]
    to = _at(owner, sel)
    S = torch.zeros(K, 5, device=centers.device, dtype=rays.lines.dtype).index_add_(0, to, _at(rays.lines, sel))
    return _solved_lines(S, torch.bincount(to, minlength=K), centers)  # the sum of ones, exact in S's type


def _solved_lines(S: torch.Tensor, n: torch.Tensor, centers: torch.Tensor) -> torch.Tensor:
    """(K, 2) ``_ray_intersection``'s answer from the (K, 5) sums of the centres' line terms and their (K,)
    numbers of rays; where the (K, 2) ``centers`` keep their place."""
    n = n.to(S.dtype)
    det = S[:, 0] * S[:, 2] - S[:, 1] ** 2
    good = det > 1e-3 * n.clamp_min(1) ** 2
    safe = torch.where(good, det, torch.ones_like(det))
    u = (S[:, 2] * S[:, 3] - S[:, 1] * S[:, 4]) / safe
    v = (S[:, 0] * S[:, 4] - S[:, 1] * S[:, 3]) / safe
    return torch.where(good[:, None], torch.stack([u, v], dim=1), centers)


@dataclass(frozen=True)
class _Canvas:
    """Where the window counts lay out a frame's labelled pixels: each class's bounding box in one uint8
    grid of ``height`` x (``width`` + 2 r) cells, the boxes stacked with r zero rows above, between and
    below them and r zero columns left and right (r = the window's half-size), so that one box sum over
    the grid counts each pixel's window without reaching another class.

    Attributes:
        r: the window's half-size; height, width: the grid's rows and its columns inside the margins.
        pos: (P,) int64 each pixel's cell in the flat grid.
    """

    r: int
    height: int
    width: int
    pos: torch.Tensor

    @property
    def window(self) -> tuple[int, ...]:
        """The window's offsets (0, 1, .., 2 r), as the compiled kernels take it (a size each)."""
        return tuple(range(2 * self.r + 1))

    @property
    def full(self) -> int:
        """The cells of a grid row, margins included (``width + 2 r``)."""
        return self.width + 2 * self.r

    def zeros(self, most: int) -> np.ndarray:
        """(height * full,) zeros, the flat grid, in the smallest of int8 and int32 that holds ``most``."""
        return np.zeros(self.height * self.full, dtype=np.int8 if most < 127 else np.int32)

    @classmethod
    def of(cls, u: torch.Tensor, v: torch.Tensor, slot: torch.Tensor, sizes: list[int], r: int) -> "_Canvas":
        """From the P pixels' (P,) int64 columns ``u`` and rows ``v`` and their (P,) classes 0..C-1, class
        after class in raster order (``sizes``: (C,) pixels of each, none empty)."""
        ends = torch.cumsum(torch.tensor(sizes, device=u.device), 0)
        top, bottom = _at(v, ends - torch.tensor(sizes, device=u.device)), _at(v, ends - 1)  # raster order
        (left,), (right,) = (x.T for x in _bounds(slot, [u], len(sizes), 1 << 40))
        h = bottom - top + 1
        first = torch.cumsum(h + r, 0) - h  # each class's first row; r zero rows before each
        width = int((right - left + 1).max())
        rows, cols = v + _at(first - top, slot), u + _at(r - left, slot)  # cols inside the r-column margins
        return cls(r, int(first[-1] + h[-1]) + r, width, rows * (width + 2 * r) + cols)


@dataclass(frozen=True)
class _Classes:
    """The labelled pixels of the C classes searched in one image, class after class (P in all).

    Attributes:
        ids: (C,) their class ids; sizes: (C,) pixels of each; rays: the P pixels and unit directions;
        canvas: the pixels laid out for window counts; slot: (P,) int64 the class of each pixel, 0..C-1
        (non-decreasing); depth: (P,) predicted Tz, m.
    """

    ids: list[int]
    sizes: list[int]
    rays: _Rays
    canvas: _Canvas
    slot: torch.Tensor
    depth: torch.Tensor


def _window_counts(canvas: _Canvas, sel: torch.Tensor | None, layer: torch.Tensor | None = None) -> torch.Tensor:
    """(M,) int64: for each of the M pixels ``sel`` ((M,) indices; None: all P), the number of pixels of
    ``sel`` in its class and layer in its window (2 r + 1 pixels square), itself included. ``layer``: (M,)
    int64 0..n-1 or None (all 0): the pixels of one class in different layers do not count each other
    (several instances of a class). One separable box sum over the canvas rows that hold the pixels of a
    layer (with r rows more above and below, empty of that layer), the layers' rows stacked."""
    pos = canvas.pos if sel is None else _at(canvas.pos, sel)
    r, width, dev = canvas.r, canvas.width, canvas.pos.device
    full = width + 2 * r
    if pos.numel() == 0:
        return torch.zeros(0, dtype=torch.long, device=dev)
    kernels = _kernels(dev)
    if kernels is not None and layer is None:  # the windows counted at the pixels only
        return torch.from_numpy(kernels.window_counts(pos.numpy(), canvas.window, full, canvas.zeros(2 * r + 1)))
    if layer is None or layer.numel() == 0 or int(layer.max()) == 0:
        first, last = int(pos.min()) // full - r, int(pos.max()) // full + r
        pos, rows = pos - first * full, last - first + 1
    else:
        n = int(layer.max()) + 1
        ends = [torch.full((n,), lim, dtype=pos.dtype, device=dev).scatter_reduce(0, layer, pos, how)
                for lim, how in ((1 << 62, "amin"), (-1, "amax"))]
        first, last = ends[0] // full - r, ends[1] // full + r
        h = torch.where(ends[1] >= 0, last - first + 1, 0)  # 0 for a layer without pixels
        pos, rows = pos + _at(torch.cumsum(h, 0) - h - first, layer) * full, int(h.sum())  # each layer's rows in place
    small = torch.uint8 if (2 * r + 1) ** 2 < 2**8 else torch.int16 if (2 * r + 1) ** 2 < 2**15 else torch.int32
    grid = torch.zeros(rows * full, device=dev, dtype=small)
    grid.index_fill_(0, pos, 1)
    grid = grid.view(rows, full)
    # the sums keep the grid's row length, so that a pixel's window is at a fixed offset from its cell
    across = torch.empty(rows, full, device=dev, dtype=small)
    row_sums = across[:, :width].copy_(grid[:, :width])  # row_sums[i, j]: the window's row i, centred on column j + r
    for k in range(1, 2 * r + 1):
        row_sums += grid[:, k: k + width]
    box = torch.empty(rows - 2 * r, full, device=dev, dtype=small)
    sums = box[:, :width].copy_(row_sums[: rows - 2 * r])  # sums[i, j]: the window centred on (i + r, j + r)
    for k in range(1, 2 * r + 1):
        sums += row_sums[k: k + rows - 2 * r]
    return _at(box.view(-1), pos - (r * full + r)).long()


def _lower_medians(part: torch.Tensor, whole: torch.Tensor, most: int, group: torch.Tensor,
                   groups: int) -> tuple[list[float], list[float]]:
    """(the lower median (``torch.median``'s), the least) of the (n,) float32 shares ``part / whole`` of
    each group (``part``, ``whole``: (n,) int64 counts, 0 <= part <= whole, 1 <= whole <= ``most``;
    ``group``: (n,) int64 0..groups-1, every group non-empty). The shares take few values (a window's
    counts): a histogram of each group's over their sorted values finds both; one sort where there are
    too many values to count."""
    sizes = torch.bincount(group, minlength=groups)
    if groups * (most + 1) * most > 2**20:
        values = part.float() / whole.float()
        ordered = torch.sort(group.double() * 2 + values.double()).values
        first = torch.cumsum(sizes, 0) - sizes
        offset = 2 * torch.arange(groups, device=values.device, dtype=torch.float64)
        return (ordered[first + (sizes - 1) // 2] - offset).tolist(), (ordered[first] - offset).tolist()
    every = torch.arange(most + 1, device=part.device)
    # every share a / b (the same float32 division), its rank among their distinct values
    distinct, rank = torch.unique(every[:, None].float() / every[None, 1:].float(), return_inverse=True)
    R = distinct.numel()
    key = _at(rank.view(-1), part * most + whole - 1)
    below = torch.bincount(group * R + key, minlength=groups * R).view(groups, R).cumsum(1)  # shares <= each value
    median = (below <= ((sizes - 1) // 2)[:, None]).sum(1)  # the first value past (n - 1) // 2 of them
    least = (below == 0).sum(1)
    return _at(distinct, median).tolist(), _at(distinct, least).tolist()


@dataclass
class _Search:
    """Where the instance search of a frame's C classes stands (see ``_search``).

    Attributes:
        classes: the frame's classes; cfg: the thresholds; height, width: the image's size, pixels.
        acc: (C, Hc, Wc) float32 each class's accumulator, less its instances' votes and rejected peaks.
        is_voter: (P,) bool the pixels that vote; min_score: (C,) the votes a peak needs.
        free: (P,) bool the pixels no instance has claimed; free_counts: (P,) int64 the free pixels of its
            class in each pixel's window (``all_counts`` at the start).
        found: per class its (centre (2,), votes) in the order found; rejected: (C,) peaks rejected in a row.
        live: the classes still searching.
        settled: class -> the (n,) pixels (indices) of its first instance's inliers, where its refinement
            ended at a fixed point and none of them is a stray (each has ``min_agreement`` in its window):
            for a class with that one instance the joint refinement would repeat the search (the same
            inliers, the same ray intersection), so it takes these as they are.
        free_cells: on the compiled path, the canvas (``_Canvas``'s cells, int32) with i + 1 at each free
            pixel i's cell of the classes still searching, else 0 (``_claim_compiled`` keeps it); else None.
    """

    classes: _Classes
    cfg: HoughConfig
    height: int
    width: int
    acc: torch.Tensor
    is_voter: torch.Tensor
    min_score: list[float]
    free: torch.Tensor
    free_counts: torch.Tensor
    found: list[list[tuple[torch.Tensor, torch.Tensor]]]
    rejected: list[int]
    live: list[int]
    settled: dict[int, torch.Tensor]
    free_cells: np.ndarray | None = None

    def votes_of(self, sel: torch.Tensor) -> torch.Tensor:
        """(C, Hc, Wc) the votes of the pixels ``sel`` ((M,) indices), per class."""
        return _vote_grids(self.classes.rays, sel, self.classes.slot, len(self.classes.ids), self.height, self.width,
                           self.cfg.cell, self.cfg.margin, self.cfg.max_ray_length)


def _start_search(classes: _Classes, all_counts: torch.Tensor, height: int, width: int, cfg: HoughConfig) -> _Search:
    """The search before its first peak: at most ``max_voting_pixels`` voters per class, evenly spread."""
    C, dev = len(classes.ids), classes.slot.device
    m = [min(n, cfg.max_voting_pixels) for n in classes.sizes]
    first = np.cumsum([0] + classes.sizes)
    voters = torch.cat([torch.linspace(0, n - 1, k, device=dev).round().long() + int(s0)
                        for n, k, s0 in zip(classes.sizes, m, first)])
    is_voter = torch.zeros(classes.slot.shape[0], dtype=torch.bool, device=dev)
    is_voter[voters] = True
    # a peak is worth a look where its votes could come from min_inliers pixels (at the voting rate)
    min_score = [max(cfg.min_vote_fraction * k, cfg.min_inliers * k / n) for n, k in zip(classes.sizes, m)]
    st = _Search(classes, cfg, height, width, torch.zeros(0), is_voter, min_score, torch.ones_like(is_voter),
                 all_counts.clone(), [[] for _ in range(C)], [0] * C, list(range(C)), {})
    st.acc = st.votes_of(voters)
    if _kernels(dev) is not None:
        canvas = classes.canvas
        st.free_cells = np.zeros(canvas.height * canvas.full, dtype=np.int32)
        st.free_cells[canvas.pos.numpy()] = np.arange(1, canvas.pos.shape[0] + 1, dtype=np.int32)
    return st


def _next_peaks(st: _Search) -> tuple[torch.Tensor, torch.Tensor]:
    """The best peak of each live class ((L, 2) cells, (L,) votes); the classes without one, or at
    ``max_instances`` or ``max_rejections``, leave ``st.live``."""
    cfg, r = st.cfg, st.cfg.nms_radius
    live = [s for s in st.live if len(st.found[s]) < cfg.max_instances and st.rejected[s] < cfg.max_rejections]
    if not live:
        st.live = []
        return torch.zeros(0, 2, dtype=torch.long), torch.zeros(0)
    a = st.acc if len(live) == st.acc.shape[0] else st.acc[live]
    # the best peak is the accumulator's maximum (a maximum is the largest of its window): where it is
    # the only cell of its value, it is the answer without the suppression; where it ties, the best of
    # the peaks is whichever the unstable sort of their scores puts first, so those classes take that path
    top, at, ties = _row_tops(a.view(len(live), -1))
    top_, at_, ties_ = top.tolist(), at.tolist(), ties.tolist()
    Wc, peaks, tied = a.shape[2], [], []
    for i, s in enumerate(live):
        if top_[i] <= 0 or top_[i] < st.min_score[s]:
            continue  # no peak
        if ties_[i] == 1:
            peaks.append((s, torch.tensor([[at_[i] // Wc, at_[i] % Wc]]), top[i: i + 1]))
        else:
            tied.append((i, s))
            peaks.append(None)
    if tied:
        b = a[[i for i, _ in tied]]
        is_peak = _window_peaks(b, r, [st.min_score[s] for _, s in tied])
        best = iter([(s, *_best_of(b[k], is_peak[k], 1)) for k, (_, s) in enumerate(tied)])
        peaks = [next(best) if p is None else p for p in peaks]
    st.live = [s for s, _, _ in peaks]
    if not peaks:
        return torch.zeros(0, 2, dtype=torch.long), torch.zeros(0)
    return torch.cat([cell for _, cell, _ in peaks]), torch.cat([score for _, _, score in peaks])


def _refine_candidates(st: _Search, cells: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, list[bool]]:
    """The live classes' candidate centres (one per class, at the accumulator ``cells`` (L, 2)), each
    refined ``refine_iterations`` times with its class's free pixels: ((M,) those pixels, (M,) the
    candidate each is an inlier of or -1, (L, 2) the centres, (L,) whether each reached a fixed point, all
    True without rounds).
    Once a round keeps a candidate's inliers, its further rounds would repeat it (the intersection is a
    function of the inliers): the candidate leaves the rounds (a fixed point), and the rounds go on over
    the pixels of the others only (a class's free pixels are one stretch of ``idx``), or over all where
    the others hold most of them (cheaper than copying them out; the fixed points repeat themselves)."""
    cfg, classes = st.cfg, st.classes
    kernels = _kernels(cells.device)
    if kernels is not None:  # the live classes' free pixels: a pass over their stretches
        idx, mine = kernels.candidate_pixels(np.cumsum([0] + classes.sizes), np.array(st.live, dtype=np.int64),
                                             st.free.numpy())
        idx = torch.from_numpy(idx)
        return (idx, *_candidate_rounds(kernels, classes.rays, idx, torch.from_numpy(mine),
                                        _cell_centres(cells, cfg, classes.rays.u.dtype), cfg))
    cand_of = torch.full((len(classes.ids),), -1, dtype=torch.long, device=cells.device)
    cand_of[st.live] = torch.arange(len(st.live), device=cells.device)
    cand_at = _at(cand_of, classes.slot)
    idx = _where(st.free & (cand_at >= 0))
    if idx.numel() == classes.slot.numel():  # every pixel (the first round): no copies
        sub, mine = classes.rays, cand_at
    else:
        sub, mine = classes.rays.take(idx), _at(cand_at, idx)

    def owners(rays: _Rays, cand: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        cx, cy = (_at(x.contiguous(), cand) for x in c.T)
        return _assign(rays, [(cand.numel(), cx, cy, cand)], cfg.inlier_cos)

    c = _cell_centres(cells, cfg, sub.u.dtype)
    owner = owners(sub, mine, c)
    moving = torch.ones(len(st.live), dtype=torch.bool, device=cells.device)
    at = rays = cand = None  # the pixels of the moving candidates (None: all the pixels)
    for _ in range(cfg.refine_iterations):
        if at is None:
            rays, cand, before = sub, mine, owner
        else:
            rays, cand, before = sub.take(at), _at(mine, at), _at(owner, at)
        c = _ray_intersection(c, before, rays)  # the others: no rays here, or at their fixed point
        after = owners(rays, cand, c)
        changed = _where(after != before)
        if at is None:
            owner = after
        else:
            owner.index_copy_(0, at, after)
        moving = torch.zeros_like(moving)
        moving[_at(cand, changed)] = True
        if changed.numel() == 0:
            break
        at = _where(_at(moving, mine))
        at = None if 2 * at.numel() > idx.numel() else at
    return idx, owner, c, (~moving).tolist() if cfg.refine_iterations else [True] * len(st.live)


def _candidate_rounds(kernels: ModuleType, rays: _Rays, idx: torch.Tensor, mine: torch.Tensor, c: torch.Tensor,
                      cfg: HoughConfig) -> tuple[torch.Tensor, torch.Tensor, list[bool]]:
    """``_refine_candidates``' rounds, compiled, for the (M,) pixels ``idx`` of the rays, each with its
    candidate ``mine`` ((M,) int64 0..L-1) of the (L, 2) centres ``c``: ((M,) owners, (L, 2) centres, (L,)
    fixed points), the torch rounds' answers. Each round only the candidates still moving are tested and
    moved (a fixed point's round would give it again); each pass one kernel."""
    f32, L = rays.u.numpy().dtype.type, c.shape[0]
    at, cand = idx.numpy(), mine.numpy()
    cols = [x.numpy() for x in (rays.u, rays.v, rays.nx, rays.ny)]
    if at.shape[0] < cols[0].shape[0]:  # (else idx is every pixel, in order)
        cols = kernels.rays_at(at, *cols)  # the pixels' own, gathered once
    lines = rays.lines.numpy()
    owner = np.full(at.shape[0], -1, dtype=np.int32)  # the kernels' (their loops vectorise)
    thresholds = f32(cfg.inlier_cos), f32(0.5), f32(1e-6)
    cx, cy = (x.contiguous().numpy().copy() for x in c.T)

    def one_pass(moving: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return kernels.candidate_owners(at, cand, moving, *cols, cx, cy, *thresholds, owner, lines)

    moving = np.ones(L, dtype=np.bool_)
    _, S, n = one_pass(moving)
    for _ in range(cfg.refine_iterations):
        kernels.solve_lines(S, n, cx, cy, moving, f32(1e-3))
        moving, S, n = one_pass(moving)
        if not moving.any():
            break
    c = torch.stack([torch.from_numpy(cx), torch.from_numpy(cy)], dim=1)
    return torch.from_numpy(owner.astype(np.int64)), c, (~moving).tolist() if cfg.refine_iterations else [True] * L


def _apart(st: _Search, c: torch.Tensor) -> list[bool]:
    """Per live class: its candidate (of the (L, 2) ``c``) lies ``min_separation`` or more from the
    class's instances found before."""
    placed = [(s, o) for s in st.live for o, _ in st.found[s]]
    if not placed:
        return [True] * len(st.live)
    dist = (c[:, None] - torch.stack([o for _, o in placed])[None]).norm(dim=2).tolist()
    return [all(d >= st.cfg.min_separation for d, (s, _) in zip(dist[i], placed) if s == live)
            for i, live in enumerate(st.live)]


def _agreements(st: _Search, idx: torch.Tensor, owner: torch.Tensor, ask: list[int]) -> dict[int, tuple[float, float]]:
    """For the candidates ``ask`` (indices into the live classes), each with inliers: (the median, the
    least) over its inliers of the share of the free pixels in their windows that are its inliers too
    (the median high for an object, not lowered by a few stray inliers far from it). ``idx``, ``owner``:
    ``_refine_candidates``'."""
    dev = idx.device
    tile_of = torch.full((len(st.live),), -1, dtype=torch.long, device=dev)
    tile_of[ask] = torch.arange(len(ask), device=dev)
    kernels = _kernels(dev)
    if kernels is not None:  # the inliers picked, their windows counted and their shares ordered in one call
        canvas = st.classes.canvas
        shares = kernels.agreements(idx.numpy(), owner.numpy(), tile_of.numpy(), len(ask), canvas.pos.numpy(),
                                    st.free_counts.numpy(), canvas.window, canvas.full, canvas.zeros(2 * canvas.r + 1))
        return dict(zip(ask, zip(*(x.tolist() for x in shares))))
    inl = _where(owner >= 0)
    tile = _at(tile_of, _at(owner, inl))
    asked = _where(tile >= 0)
    on, tile = _at(idx, _at(inl, asked)), _at(tile, asked)
    mine = _window_counts(st.classes.canvas, on)  # one candidate per class
    shares = _lower_medians(mine, _at(st.free_counts, on), st.cfg.agreement_window ** 2, tile, len(ask))
    return dict(zip(ask, zip(*shares)))


def _claim(st: _Search, taken: list[int], claimed: torch.Tensor) -> None:
    """The instances just found of the classes ``taken`` claim their inliers (``claimed``: (P,) bool):
    they are no longer free, and their votes leave the accumulator (taken out, or the rest counted anew:
    the cheaper); a class with too few free voters left for another peak stops searching."""
    slot, C, dev = st.classes.slot, len(st.classes.ids), claimed.device
    st.free &= ~claimed
    kernels = _kernels(dev)
    if kernels is not None:
        return _claim_compiled(kernels, st, taken, claimed)
    left, n_claimed = (torch.bincount(torch.where(x & st.is_voter, slot, C), minlength=C + 1)[:C].tolist()
                       for x in (st.free, claimed))
    less, anew = _claim_plan(st, taken, left, n_claimed)
    if not less and not anew:
        return
    which = torch.zeros(C, dtype=torch.long, device=dev)
    which[less], which[anew] = 1, 2
    which_of = _at(which, slot)
    recount = st.is_voter & ((which_of == 2) & st.free | (which_of == 1) & claimed)
    _take_votes(st, less, anew, st.votes_of(_where(recount)))
    again = which_of > 0
    sel = _where(again & st.free)
    st.free_counts.masked_fill_(again, 0)
    st.free_counts.index_copy_(0, sel, _window_counts(st.classes.canvas, sel))


def _claim_plan(st: _Search, taken: list[int], left, n_claimed) -> tuple[list[int], list[int]]:
    """(less, anew): of the classes ``taken``, those whose claimed voters' votes are taken out of the
    accumulator (fewer than the free voters ``left``) and those whose free voters' votes are counted anew
    (``left``, ``n_claimed``: the counts per class slot). A class with too few free voters left for another
    peak leaves ``st.live`` and neither list."""
    done = [s for s in taken if left[s] < st.min_score[s]]
    st.live = [s for s in st.live if s not in done]
    taken = [s for s in taken if s not in done]
    return [s for s in taken if n_claimed[s] < left[s]], [s for s in taken if n_claimed[s] >= left[s]]


def _take_votes(st: _Search, less: list[int], anew: list[int], votes: torch.Tensor) -> None:
    """The accumulator after a claim (``_claim_plan``'s classes): ``votes`` (C, Hc, Wc) of the claimed voters
    taken out for ``less``, of the free voters put in place for ``anew``."""
    if st.acc.device.type == "cpu":  # in place, class by class (no gathered copies)
        acc, new = st.acc.numpy(), votes.numpy()
        for s in less:
            np.maximum(np.subtract(acc[s], new[s], out=acc[s]), 0, out=acc[s])
        for s in anew:
            acc[s] = new[s]
        return
    st.acc[less] = (st.acc[less] - votes[less]).clamp_min(0)
    st.acc[anew] = votes[anew]


def _claim_compiled(kernels: ModuleType, st: _Search, taken: list[int], claimed: torch.Tensor) -> None:
    """``_claim`` after the pixels ``claimed`` left ``st.free``, compiled: the tallies and the pixel sets over
    the classes ``taken`` only (each class's pixels are one stretch), and the free pixels' window counts
    updated around the pixels claimed (what counting them anew gives)."""
    starts = np.cumsum([0] + st.classes.sizes)
    free, gone, voter = st.free.numpy(), claimed.numpy(), st.is_voter.numpy()
    tallies = kernels.claim_tallies(starts, np.array(taken, dtype=np.int64), free, gone, voter)
    left, n_claimed = (dict(zip(taken, x.tolist())) for x in tallies)
    less, anew = _claim_plan(st, taken, left, n_claimed)
    taken = sorted(less + anew)  # the kernels walk the classes' stretches in order
    if not taken:
        return
    voters, lost = kernels.claim_sets(starts, np.array(taken, dtype=np.int64), np.array([s in anew for s in taken]),
                                      free, gone, voter)
    _take_votes(st, less, anew, st.votes_of(torch.from_numpy(voters)))
    canvas = st.classes.canvas
    kernels.unclaim(canvas.pos.numpy(), lost, canvas.window, canvas.full, st.free_cells,
                    st.free_counts.numpy())


def _search(classes: _Classes, all_counts: torch.Tensor, height: int, width: int,
            cfg: HoughConfig) -> tuple[list[list[tuple[torch.Tensor, torch.Tensor]]], dict[int, torch.Tensor]]:
    """The (centre (2,), votes) of each class's instances in the order found, all classes searched at once,
    and ``settled`` (see ``_Search``).

    Per class, instances are taken one at a time, best first: the accumulator's highest peak is refined
    with the class's pixels not yet claimed; it is an instance where it has ``min_inliers`` inliers, its
    inliers' neighbours agree with it (``_agreements`` >= ``min_agreement``), and it lies
    ``min_separation`` from the instances before it. An instance's inliers are claimed and their votes
    taken out of the accumulator (so its own rays make no second peak); a rejected peak's window is
    cleared. Each round takes the next peak of every class still searching, and refines, counts and
    checks them all in single array operations.
    """
    st, r = _start_search(classes, all_counts, height, width, cfg), cfg.nms_radius
    for _ in range(3 * cfg.max_instances):  # accepted plus rejected peaks
        cells, scores = _next_peaks(st)
        if not st.live:
            break
        idx, owner, c, fixed = _refine_candidates(st, cells)
        n_in, owned = _owned(idx, owner, len(st.live))
        far = _apart(st, c)
        ask = [i for i in range(len(st.live)) if far[i] and n_in[i] >= cfg.min_inliers and n_in[i] > 0]
        agree = _agreements(st, idx, owner, ask) if ask else {}  # (0, 0) without inliers
        good = [far[i] and n_in[i] >= cfg.min_inliers and agree.get(i, (0.0, 0.0))[0] >= cfg.min_agreement
                for i in range(len(st.live))]
        # each candidate's inliers, in order: its class's pixels are one stretch of idx
        inliers = owned.split(n_in)
        for i, s in enumerate(st.live):
            if good[i]:
                st.rejected[s] = 0
                if not st.found[s] and fixed[i] and agree[i][1] >= cfg.min_agreement:
                    st.settled[s] = inliers[i]
                st.found[s].append((c[i], scores[i]))
            else:
                ci, cj = cells[i].tolist()
                st.acc[s, max(ci - r, 0): ci + r + 1, max(cj - r, 0): cj + r + 1] = 0
                st.rejected[s] += 1
        if any(good):
            claimed = _claimed(st.free.numel(), idx, owner, good)
            _claim(st, [s for i, s in enumerate(st.live) if good[i]], claimed)
    return st.found, st.settled


def _row_tops(a: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """((L,) the largest of each row of the (L, N) float32 ``a`` (no NaN), (L,) int64 a place of it (the only
    one where it occurs once), (L,) int64 how many entries equal it)."""
    kernels = _kernels(a.device)
    if kernels is not None:
        return tuple(torch.from_numpy(x) for x in kernels.row_tops(a.contiguous().numpy()))
    top, at = a.max(dim=1)
    return top, at, (a == top[:, None]).sum(dim=1)


def _window_peaks(acc: torch.Tensor, r: int, least: list[float]) -> torch.Tensor:
    """(n, Hc, Wc) bool the peaks of the (n, Hc, Wc) float32 accumulators: the cells that are the largest of
    their window (``2 r + 1`` cells square), above 0 and at least ``least[k]`` (compared in float32) in
    accumulator k."""
    kernels = _kernels(acc.device)
    if kernels is not None:  # no pooled copy (max_pool2d of one channel: 0.3 ms a 60 x 80 grid)
        f32 = acc.numpy().dtype.type
        return torch.from_numpy(kernels.window_peaks(acc.contiguous().numpy(), r, np.array(least, dtype=f32)))
    is_peak = (acc >= torch.nn.functional.max_pool2d(acc[:, None], 2 * r + 1, stride=1, padding=r)[:, 0]) & (acc > 0)
    return torch.stack([is_peak[k] & (acc[k] >= x) for k, x in enumerate(least)])


def _claimed(n: int, idx: torch.Tensor, owner: torch.Tensor, good: list[bool]) -> torch.Tensor:
    """(n,) bool the pixels claimed: those of ``idx`` ((M,) indices) whose candidate ``owner`` ((M,), -1: none)
    is ``good`` ((L,) per candidate)."""
    kernels = _kernels(idx.device)
    if kernels is not None:
        return torch.from_numpy(kernels.claimed_pixels(n, idx.numpy(), owner.numpy(), np.array(good, dtype=np.bool_)))
    claims = _at(torch.tensor([False] + good, device=idx.device), owner + 1)  # -1: no one's
    if idx.numel() == n:
        return claims
    return torch.zeros(n, dtype=torch.bool, device=idx.device).index_copy_(0, idx, claims)


def _owned(idx: torch.Tensor, owner: torch.Tensor, k: int) -> tuple[list[int], torch.Tensor]:
    """((k,) the number of the (M,) pixels ``idx`` owned by each of the candidates 0..k-1 (``owner``: (M,), -1:
    none), (N,) those pixels in their order)."""
    kernels = _kernels(idx.device)
    if kernels is not None:
        counts, pixels = kernels.owned(idx.numpy(), owner.numpy(), k)
        return counts.tolist(), torch.from_numpy(pixels)
    return torch.bincount(owner + 1, minlength=k + 1)[1:].tolist(), _at(idx, _where(owner >= 0))


def _centre_stats(owner: torch.Tensor, found: "_Classes", k: int) -> tuple[torch.Tensor, ...]:
    """Of each of the k centres over the pixels it owns (``owner``: (P,), -1: none): ((k,) int64 their number,
    (k,) float32 their mean predicted depth, (k, 2) the least and (k, 2) the largest (u, v); inf and -inf
    without pixels)."""
    kernels = _kernels(owner.device)
    if kernels is not None:  # one pass (the depths summed in pixel order, as index_add_ sums them)
        stats = kernels.centre_stats(owner.numpy(), found.depth.numpy(), found.rays.u.numpy(), found.rays.v.numpy(), k)
        return tuple(torch.from_numpy(x) for x in stats)
    sel = _where(owner >= 0)
    mine = _at(owner, sel)
    n_in = torch.bincount(mine, minlength=k)
    depths = torch.zeros(k, device=owner.device).index_add_(0, mine, _at(found.depth, sel)) / n_in.clamp_min(1)
    return (n_in, depths, *_bounds(mine, [_at(found.rays.u, sel), _at(found.rays.v, sel)], k, float("inf")))


def _cell_centres(cells: torch.Tensor, cfg: HoughConfig, dtype: torch.dtype) -> torch.Tensor:
    """(K, 2) pixel (u, v) at the centres of the (K, 2) accumulator cells (i, j)."""
    return (cells.flip(1).to(dtype) + 0.5) * cfg.cell - 0.5 - cfg.margin


def _refine_jointly(classes: _Classes, all_counts: torch.Tensor, centers: torch.Tensor, center_slot: torch.Tensor,
                    settled: dict[int, torch.Tensor], cfg: HoughConfig) -> tuple[torch.Tensor, torch.Tensor]:
    """(R, 2) centres and (P,) owner (the centre of each pixel, -1 for none) of the R centres found
    (``center_slot``: (R,) their classes, in the order found), every class's refined together: every
    pixel goes to the nearest centre of its class it points at, less the strays (inliers where less than
    ``min_agreement`` of the class's pixels in their window are the centre's: pixels elsewhere whose rays
    happen to cross it), then the centres move to their inliers' ray intersection; one round for a class
    with one centre, 2 ``refine_iterations`` with several (rays of two instances in line with each other
    go to the first found until the second is placed), fewer where a round keeps its inliers (a fixed
    point). The classes still refining in each array operation. A class with one centre that the search
    ``settled`` keeps its centre and the search's inliers (what these rounds would give)."""
    C, slot, rays, dev = len(classes.ids), classes.slot, classes.rays, classes.slot.device
    k = torch.bincount(center_slot, minlength=C).tolist()
    choices = [[] for _ in range(C)]  # the ids of each class's centres
    for i, sl in enumerate(center_slot.tolist()):
        choices[sl].append(i)
    rank = torch.zeros(center_slot.shape[0], dtype=torch.long, device=dev)  # each centre's place in its class
    for ids in choices:
        rank[ids] = torch.arange(len(ids), device=dev)
    starts = np.cumsum([0] + classes.sizes)
    rounds = [0 if n == 0 else min(cfg.refine_iterations, 1) if n == 1 else 2 * cfg.refine_iterations for n in k]

    layouts: dict[tuple[int, ...], tuple] = {}

    def layout(which: list[int]) -> tuple:
        """The pixels of the classes ``which``, their rays, and per rank j the ids of the j-th centre
        they may take. The classes go by their number of centres, most first, so that the pixels that
        may take a j-th centre are a prefix."""
        key = tuple(which)
        if key not in layouts:
            which = sorted(which, key=lambda sl: -k[sl])
            pix = torch.cat([torch.arange(int(starts[sl]), int(starts[sl + 1]), device=dev) for sl in which])
            ids = []
            for j in range(k[which[0]]):
                have = [sl for sl in which if k[sl] > j]
                ids.append(torch.repeat_interleave(torch.tensor([choices[sl][j] for sl in have], device=dev),
                                                   torch.tensor([classes.sizes[sl] for sl in have], device=dev)))
            layouts[key] = pix, rays.take(pix), ids
        return layouts[key]

    def owners(which: list[int], c: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(the pixels of the classes ``which``, their owners among the (R, 2) centres ``c``)."""
        pix, sub, ids = layout(which)
        cx, cy = (x.contiguous() for x in c.T)
        owner = _assign(sub, [(i.numel(), _at(cx, i), _at(cy, i), i) for i in ids], cfg.inlier_cos)
        m = _where(owner >= 0)
        on = _at(pix, m)
        share = _window_counts(classes.canvas, on, _at(rank, _at(owner, m))).float() / _at(all_counts, on).float()
        return pix, owner.index_fill_(0, _at(m, _where(share < cfg.min_agreement)), -1)

    owner = torch.full_like(slot, -1)
    for sl in range(C):
        if k[sl] == 1 and sl in settled:
            owner[settled[sl]] = choices[sl][0]
    busy = [sl for sl in range(C) if k[sl] > 1 or k[sl] == 1 and sl not in settled]
    if not busy:
        return centers, owner
    kernels = _kernels(dev)
    if kernels is not None:
        return _joint_rounds(kernels, classes, all_counts, centers, center_slot, choices, rank, rounds, busy, owner,
                             cfg)
    pix, first = owners(busy, centers)
    owner.index_copy_(0, pix, first)
    for step in range(max(rounds)):
        busy = [sl for sl in busy if rounds[sl] > step]
        if not busy:
            break
        on = torch.zeros(C, dtype=torch.bool, device=dev)
        on[busy] = True
        pix, sub, _ = layout(busy)
        moved = _ray_intersection(centers, _at(owner, pix), sub)  # the others' centres have no rays here: kept
        centers = torch.where(on[center_slot][:, None], moved, centers)
        pix, after = owners(busy, centers)
        changed = torch.bincount(_at(slot, _at(pix, _where(after != _at(owner, pix)))), minlength=C).tolist()
        owner.index_copy_(0, pix, after)
        busy = [sl for sl in busy if changed[sl]]  # a fixed point stays one
    return centers, owner


def _joint_rounds(kernels: ModuleType, classes: _Classes, all_counts: torch.Tensor, centers: torch.Tensor,
                  center_slot: torch.Tensor, choices: list[list[int]], rank: torch.Tensor, rounds: list[int],
                  busy: list[int], owner: torch.Tensor, cfg: HoughConfig) -> tuple[torch.Tensor, torch.Tensor]:
    """``_refine_jointly``'s rounds for the classes ``busy``, compiled: each pass over their pixels one kernel
    (see posecnn._hough_kernels), the inlier test, the strays and the next round's line sums in one; the
    same centres and owners as the torch rounds. ``choices``: each class's centre ids; ``rank``: (R,) each
    centre's place in its class; ``owner``: (P,) filled in."""
    C, canvas = len(classes.ids), classes.canvas
    starts = np.cumsum([0] + classes.sizes).astype(np.int64)
    count = np.array([len(c) for c in choices], dtype=np.int64)
    first = (np.cumsum(count) - count).astype(np.int64)
    centre_ids = np.array([i for c in choices for i in c], dtype=np.int64)
    rays, f32 = classes.rays, classes.rays.u.numpy().dtype.type
    cols = [x.numpy() for x in (rays.u, rays.v, rays.nx, rays.ny)]
    full, grid = canvas.full, canvas.zeros(int(count.max()))
    rank_, pos, counts = rank.numpy(), canvas.pos.numpy(), all_counts.numpy()
    thresholds = f32(cfg.inlier_cos), f32(0.5), f32(1e-6)

    cx, cy = (x.contiguous().numpy().copy() for x in centers.T)
    centre_slot = center_slot.numpy()
    P = int(starts[-1])
    scratch = np.empty(P, np.int32), np.empty(P, f32), np.empty(P, np.bool_)

    def one_pass(which: list[int]) -> tuple[list[int], np.ndarray, np.ndarray]:
        """The owners of the classes ``which``'s pixels with the centres (cx, cy), into ``owner``: ((C,)
        pixels changed per class, (R, 5) line sums, (R,) inliers)."""
        at = np.array(which, dtype=np.int64)
        changed, S, n = kernels.class_owners(at, starts, first, count, centre_ids, rank_, *cols, cx, cy, *thresholds,
                                             pos, counts, canvas.window, full, grid, f32(cfg.min_agreement),
                                             owner.numpy(), rays.lines.numpy(), scratch)
        return changed.tolist(), S, n

    _, S, n = one_pass(busy)
    for step in range(max(rounds)):
        busy = [sl for sl in busy if rounds[sl] > step]
        if not busy:
            break
        on = np.zeros(C, dtype=np.bool_)
        on[busy] = True
        kernels.solve_lines(S, n, cx, cy, on[centre_slot], f32(1e-3))
        changed, S, n = one_pass(busy)
        busy = [sl for sl in busy if changed[sl]]  # a fixed point stays one
    return torch.stack([torch.from_numpy(cx), torch.from_numpy(cy)], dim=1), owner


def hough_voting(label: torch.Tensor, center: torch.Tensor, K: torch.Tensor | np.ndarray,
                 config: HoughConfig | None = None, classes: list[int] | None = None,
                 center_ids: list[int] | None = None) -> HoughDetections:
    """Object instances of one image from its semantic labels and centre predictions.

    Args:
        label: (H, W) int class id per pixel (0 = background), e.g. the argmax of the semantic scores.
        center: (3n, H, W) float per class (nx, ny, Tz); directions need not be normalised.
        K: 3x3 intrinsics of this image (at this resolution).
        config: thresholds; HoughConfig() where None.
        classes: the class ids to look for; every non-zero id in ``label`` where None.
        center_ids: the ids whose channels ``center`` holds, 3 each in this order (positive, distinct);
            None: every id, class c at channels 3c..3c+2. Ids without channels are not searched.
    Returns:
        HoughDetections (batch_index all 0), sorted by class, then in the order found (best peak first).
    """
    cfg = config or HoughConfig()
    if label.ndim != 2 or center.ndim != 3 or center.shape[1:] != label.shape or center.shape[0] % 3:
        raise BadInputError("hough_voting", f"label must be H x W and center 3n x H x W; got label "
                            f"{tuple(label.shape)}, center {tuple(center.shape)}")
    _check_center_ids(center, center_ids)
    device = center.device
    K = torch.as_tensor(np.asarray(K) if not torch.is_tensor(K) else K, dtype=torch.float32, device=device)
    H, W = label.shape
    with torch.no_grad(), _one_thread(device):
        found = _labelled_classes(label, center.float(), classes, cfg, center_ids)
        if found is None:
            return HoughDetections.empty(device)
        all_counts = _window_counts(found.canvas, None)
        instances, settled = _search(found, all_counts, H, W, cfg)
        if not any(instances):
            return HoughDetections.empty(device)
        centers = torch.stack([c for part in instances for c, _ in part])
        votes = torch.stack([v for part in instances for _, v in part])
        center_slot = torch.tensor([s for s, part in enumerate(instances) for _ in part], device=device)
        centers, owner = _refine_jointly(found, all_counts, centers, center_slot, settled, cfg)
        n_in, depths, lo, hi = _centre_stats(owner, found, centers.shape[0])
        good = n_in > 0
        ids = torch.tensor(found.ids, dtype=torch.long, device=device)
        return HoughDetections(
            batch_index=torch.zeros(int(good.sum()), dtype=torch.long, device=device),
            class_ids=ids[center_slot][good], centers=centers[good], depths=depths[good],
            translations=translation_from_center(centers[good], depths[good], K),
            boxes=torch.cat([lo, hi], dim=1)[good], inliers=n_in[good], votes=votes[good])


def _flat_maps(center: torch.Tensor) -> tuple[torch.Tensor, int, int]:
    """(maps, k_step, i_step): the (3n, H, W) ``center`` as one (3n H W,) tensor in which channel k of
    pixel i (raster order) is at ``k * k_step + i * i_step``: a view of a map laid out channels last
    (pixel after pixel, the network's inference layout), else of the channel-after-channel layout
    (copied into it where the map is neither)."""
    n, hw = center.shape[0], center.shape[1] * center.shape[2]
    pixel_major = center.permute(1, 2, 0)
    if n > 1 and pixel_major.is_contiguous():
        return pixel_major.view(-1), 1, n
    return center.reshape(-1), hw, 1


def _check_center_ids(center: torch.Tensor, center_ids: list[int] | None) -> None:
    """BadInputError unless ``center_ids`` (where given) are distinct positive ids, 3 channels of ``center``
    (3k, H, W) each."""
    if center_ids is None:
        return
    ids = [int(c) for c in center_ids]
    if len(set(ids)) != len(ids) or any(c < 1 for c in ids) or 3 * len(ids) != center.shape[0]:
        raise BadInputError("hough_voting center_ids", f"must be distinct positive ids, one per 3 channels of the "
                            f"{center.shape[0]}-channel centre map; got {list(center_ids)}")


def _first_channels(n_channels: int, center_ids: list[int] | None, n_ids: int) -> np.ndarray:
    """(n_ids,) int64 the first of the 3 channels of each id 0..n_ids-1 in a centre map of ``n_channels``
    channels holding ``center_ids`` in order (None: every id, 3c), -1 where it holds none."""
    first = np.full(n_ids, -1, dtype=np.int64)
    if center_ids is None:
        have = np.arange(min(n_ids, n_channels // 3))
        first[have] = 3 * have
    else:
        for k, c in enumerate(center_ids):
            if int(c) < n_ids:
                first[int(c)] = 3 * k
    return first


def _labelled_classes(label: torch.Tensor, center: torch.Tensor, classes: list[int] | None,
                      cfg: HoughConfig, center_ids: list[int] | None = None) -> _Classes | None:
    """The pixels of the classes to search (those of ``classes``, or all, with centre channels and at least
    ``min_pixels`` pixels whose direction has a length), or None for none; directions normalised."""
    kernels = _kernels(center.device) if label.device == center.device else None
    if kernels is not None:
        return _labelled_compiled(kernels, label, center, classes, cfg, center_ids)
    # the labelled pixels grouped by class with one sort (not one full-image comparison per class); which
    # ids to search, their pixel counts and slots as tables indexed by the id (no isin, unique, searchsorted)
    flat = _where(label.reshape(-1) > 0)
    if flat.numel() == 0:
        return None
    cls = _at(label.reshape(-1), flat).long()
    n_ids, dev = int(cls.max()) + 1, cls.device
    sizes = torch.bincount(cls, minlength=n_ids)
    # too few labelled pixels: too few with a direction too
    first = torch.from_numpy(_first_channels(center.shape[0], center_ids, n_ids)).to(dev)
    wanted = (first >= 0) & (sizes >= max(cfg.min_pixels, 1))
    if classes is not None:
        wanted &= torch.isin(torch.arange(n_ids, device=dev), torch.as_tensor(list(classes), dtype=torch.long, device=dev))
    cls, order = _stable_sort(torch.where(_at(wanted, cls), cls, -1))
    unwanted = int(sizes[~wanted].sum())  # sorted first: cut off
    cls, flat = cls[unwanted:], _at(flat, order[unwanted:])
    maps, k_step, i_step = _flat_maps(center)  # channel k of pixel i at k * k_step + i * i_step
    at_x = _at(first, cls) * k_step + flat * i_step
    nx, ny = _at(maps, at_x), _at(maps, at_x + k_step)
    # the length as torch's norm over a gathered (M, 2) map computes it: float32 squares and sum, and a
    # correctly rounded root (24x faster than that norm, and the same values)
    norm = _rounded_root(nx * nx + ny * ny)
    ok = norm > 1e-3
    if not bool(ok.all()):  # pixels without a direction: counted again, then dropped
        sizes = torch.bincount(torch.where(ok, cls, n_ids), minlength=n_ids + 1)[:n_ids]
        wanted &= sizes >= max(cfg.min_pixels, 1)
        pick = _where(ok & _at(wanted, cls))
        flat, cls, nx, ny, norm, at_x = (_at(x, pick) for x in (flat, cls, nx, ny, norm, at_x))
    ids = _where(wanted)
    if ids.numel() == 0:
        return None
    slot_of = torch.full((n_ids,), -1, dtype=torch.long, device=dev)
    slot_of[ids] = torch.arange(ids.numel(), device=dev)
    slot, counts = _at(slot_of, cls), _at(sizes, ids).tolist()
    v = flat // label.shape[1]
    u = flat - v * label.shape[1]
    rays = _Rays(u.float(), v.float(), nx / norm, ny / norm).with_lines()
    return _Classes(ids.tolist(), counts, rays, _Canvas.of(u, v, slot, counts, cfg.agreement_window // 2), slot,
                    _at(maps, at_x + 2 * k_step))


def _labelled_compiled(kernels: ModuleType, label: torch.Tensor, center: torch.Tensor, classes: list[int] | None,
                       cfg: HoughConfig, center_ids: list[int] | None = None) -> _Classes | None:
    """``_labelled_classes`` compiled: two passes over the image (the ids' sizes, then their pixels with a
    direction, bucketed by id), the same pixels, directions and depths."""
    lab = label.reshape(-1).numpy()
    sizes = kernels.label_sizes(lab)
    n_ids = sizes.shape[0]
    first = _first_channels(center.shape[0], center_ids, n_ids)
    wanted = (first >= 0) & (sizes >= max(cfg.min_pixels, 1))
    if classes is not None:
        wanted &= np.isin(np.arange(n_ids), list(classes))
    if not wanted.any():
        return None
    maps, k_step, i_step = _flat_maps(center)  # channel k of pixel i at k * k_step + i * i_step
    f32 = maps.numpy().dtype.type
    keep, flat, nx, ny, depth, slot, counts = kernels.class_pixels(lab, wanted, first, maps.numpy(), k_step, i_step,
                                                                   max(cfg.min_pixels, 1), f32(1e-3))
    if not keep.any():
        return None
    slot, counts = torch.from_numpy(slot), counts.tolist()
    u, v, uf, vf, lines = (torch.from_numpy(x) for x in kernels.pixel_rays(flat, label.shape[1], nx, ny))
    rays = _Rays(uf, vf, torch.from_numpy(nx), torch.from_numpy(ny), lines)
    return _Classes(np.flatnonzero(keep).tolist(), counts, rays,
                    _Canvas.of(u, v, slot, counts, cfg.agreement_window // 2), slot, torch.from_numpy(depth))


def hough_voting_batch(labels: torch.Tensor, centers: torch.Tensor, Ks: torch.Tensor | np.ndarray,
                       config: HoughConfig | None = None, classes: list[int] | None = None,
                       center_ids: list[int] | None = None) -> HoughDetections:
    """``hough_voting`` for (B, H, W) labels, (B, 3n, H, W) centre maps and (B, 3, 3) or one 3x3 K;
    detections of all images concatenated, ``batch_index`` naming the image; ``classes`` and ``center_ids``
    as there."""
    Ks = torch.as_tensor(np.asarray(Ks) if not torch.is_tensor(Ks) else Ks)
    parts = []
    for b in range(labels.shape[0]):
        det = hough_voting(labels[b], centers[b], Ks if Ks.ndim == 2 else Ks[b], config, classes, center_ids)
        det.batch_index = torch.full_like(det.batch_index, b)
        parts.append(det)
    return HoughDetections.cat(parts, centers.device)


def instance_masks(label: torch.Tensor, center: torch.Tensor, det: HoughDetections, min_cos: float = 0.9,
                   center_ids: list[int] | None = None) -> torch.Tensor:
    """(H, W) int64: which of the detections ``det`` (of this image) each pixel belongs to, -1 for none.

    A pixel of class c belongs to the nearest detection of class c its predicted direction points at
    within ``min_cos`` (looser than Hough voting's inlier test, so that the mask covers the object and
    not only its best rays); two instances of one class get disjoint masks. Used to crop each
    instance's depth for ICP.

    Args:
        label: (H, W) class ids; center: (3n, H, W) (nx, ny, Tz) per class; det: detections with
            ``class_ids`` (R,) and ``centers`` (R, 2) at this resolution; center_ids: as ``hough_voting``'s.
    """
    _check_center_ids(center, center_ids)
    out = torch.full(label.shape, -1, dtype=torch.long, device=label.device)
    with torch.no_grad():
        ids = torch.unique(det.class_ids).tolist()
        first = _first_channels(center.shape[0], center_ids, max(ids, default=0) + 1)
        for c in ids:
            which = torch.nonzero(det.class_ids == c)[:, 0]
            v, u = torch.nonzero(label == c, as_tuple=True)
            if v.numel() == 0 or first[c] < 0:
                continue
            dirs = center[first[c]: first[c] + 2, v, u].T.float()
            dirs = dirs / dirs.norm(dim=1, keepdim=True).clamp_min(1e-6)
            pixels = torch.stack([u, v], dim=1).float()
            c = det.centers[which].float()
            options = [(v.numel(), c[j, 0], c[j, 1], torch.tensor(j, device=label.device)) for j in range(len(which))]
            owner = _assign(_Rays.of(pixels, dirs), options, min_cos)
            ok = owner >= 0
            out[v[ok], u[ok]] = which[owner[ok]]
    return out
