"""PoseCNN's training losses (Sec. III-B to III-D).

- Semantic labelling: softmax cross-entropy over the n classes (background included) per pixel.
- Centre regression: smooth L1 (Fast R-CNN) on (nx, ny, Tz) of the class of each pixel, inside the
  object masks only (the targets' weights say where).
- Rotation: PoseLoss ``PLoss = 1/(2m) sum_x |R(q~) x - R(q) x|^2`` and ShapeMatch-Loss
  ``SLoss = 1/(2m) sum_x1 min_x2 |R(q~) x1 - R(q) x2|^2`` on m model points (metres); each RoI takes
  SLoss where its class is an ADD-S object of the dataset's object set (``ObjectSet.symmetric_mask``),
  PLoss otherwise.

Quaternions are (w, x, y, z); they are normalised before use.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F

from ycbvideo.errors import BadInputError
from ycbvideo.models.objects import ObjectSet, SymmetryConvention

from .network import CenterFeatures


def quaternion_to_matrix(q: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) rotation matrices of (..., 4) quaternions (w, x, y, z), normalised first; differentiable."""
    q = q / q.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    w, x, y, z = q.unbind(-1)
    R = torch.stack([
        1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
    ], dim=-1)
    return R.view(*q.shape[:-1], 3, 3)


def balanced_class_weights(label: torch.Tensor, num_classes: int) -> torch.Tensor:
    """(n,) weights ``N / (k n_c)`` of the k classes present in ``label`` (n_c pixels of class c, N in
    all), 0 for absent classes: with them every present class weighs the same in the mean."""
    counts = torch.bincount(label.reshape(-1).long(), minlength=num_classes).to(torch.float32)
    present = counts > 0
    return torch.where(present, counts.sum() / (present.sum() * counts.clamp_min(1)), torch.zeros_like(counts))


def _channels_last(x: torch.Tensor) -> bool:
    """Whether (B, C, H, W) ``x`` is laid out channels-last (and not also plain contiguous): its permute to
    (B, H, W, C) is then contiguous, and a gradient made in that order needs no copy into ``x``'s layout."""
    return x.dim() == 4 and not x.is_contiguous() and x.is_contiguous(memory_format=torch.channels_last)


def semantic_loss(logits: torch.Tensor, label: torch.Tensor, class_weights: torch.Tensor | None = None) -> torch.Tensor:
    """Mean softmax cross-entropy of (B, n, H, W) logits against (B, H, W) int64 class ids (weighted
    mean with ``class_weights`` (n,)). Channels-last logits are taken as (B H W, n) rows in place."""
    if _channels_last(logits):
        rows = logits.permute(0, 2, 3, 1).reshape(-1, logits.shape[1])
        return F.cross_entropy(rows, label.long().reshape(-1), weight=class_weights)
    return F.cross_entropy(logits, label.long(), weight=class_weights)


def label_entries(label: torch.Tensor) -> tuple[torch.Tensor, ...]:
    """(b, channel, y, x) indices of the centre entries a (B, H, W) label image weighs: the 3 channels
    ``3c .. 3c+2`` of each pixel of class c > 0 (what ``targets.center_weights`` sets to 1)."""
    b, y, x = (label > 0).nonzero(as_tuple=True)
    c = 3 * label[b, y, x].long()[:, None] + torch.arange(3, device=label.device)
    return b.repeat_interleave(3), c.reshape(-1), y.repeat_interleave(3), x.repeat_interleave(3)


def center_loss(pred: "torch.Tensor | CenterFeatures", target: torch.Tensor, weight: torch.Tensor | None = None,
                beta: float = 1.0, label: torch.Tensor | None = None) -> torch.Tensor:
    """Smooth L1 on the centre targets where ``weight`` > 0, averaged over the weighted entries.

    Args:
        pred, target: (B, 3n, H, W); ``pred`` may be the branch before its last convolution
            (``network.CenterFeatures``, the trainer's): with ``label``, only each labelled pixel's 3 channels
            are computed, the same loss to float32 rounding.
        weight: (B, 3n, H, W), e.g. 1 on the 3 channels of a pixel's class inside its object, 0 elsewhere;
            or None with ``label`` (B, H, W) class ids: weight 1 on those 3 channels of each labelled
            pixel (``label_entries``), without a dense weight tensor.
        beta: where the smooth L1 turns from quadratic to linear.
    Returns:
        scalar (0 where no weight is set). Only the entries with a weight are computed (the gradient is
        0 elsewhere): the same value as the dense weighted mean up to float summation order.
    """
    if weight is None:
        if label is None:
            raise BadInputError("center_loss", "needs the weights or the label image")
        at, w = label_entries(label), None  # weight 1 on each
    else:
        if isinstance(pred, CenterFeatures):
            pred = pred.dense()
        at = weight.nonzero(as_tuple=True)  # the weighted entries only: a pixel's 3 of the 3n channels
        w = weight[at]
    if isinstance(pred, CenterFeatures):  # each labelled pixel's 3 entries, in label_entries' order
        b, c, y, x = (i[::3] for i in at)
        picked = pred.at_pixels(b, y, x, c // 3).reshape(-1)
    elif _channels_last(pred):  # picked from the (B, H, W, 3n) view: the gradient comes back channels-last
        b, c, y, x = at
        picked = pred.permute(0, 2, 3, 1)[b, y, x, c]
    else:
        picked = pred[at]
    per = F.smooth_l1_loss(picked, target[at], reduction="none", beta=beta)
    w = torch.ones_like(per) if w is None else w
    return (per * w).sum() / w.sum().clamp_min(1.0)


def pose_loss(q_pred: torch.Tensor, q_true: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
    """(R,) PoseLoss of each RoI: ``1/(2m) sum_x |R(q~) x - R(q) x|^2`` over its (m, 3) model points.

    Args:
        q_pred, q_true: (R, 4) quaternions (w, x, y, z); points: (R, m, 3) metres.
    """
    d = points @ (quaternion_to_matrix(q_pred) - quaternion_to_matrix(q_true)).transpose(1, 2)
    return 0.5 * (d * d).sum(dim=2).mean(dim=1)


def shape_match_loss(q_pred: torch.Tensor, q_true: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
    """(R,) ShapeMatch-Loss: ``1/(2m) sum_x1 min_x2 |R(q~) x1 - R(q) x2|^2`` (closest point, as ADD-S).

    Computed in the true model frame: ``|R^T R~ x1 - x2|``, with squared distances expanded as
    ``|a|^2 + |b|^2 - 2 a.b`` (an (R, m, m) matrix).
    """
    A = quaternion_to_matrix(q_true).transpose(1, 2) @ quaternion_to_matrix(q_pred)
    moved = points @ A.transpose(1, 2)  # (R, m, 3): R^T R~ x1
    sq = (moved * moved).sum(-1)[:, :, None] + (points * points).sum(-1)[:, None, :] - 2 * moved @ points.transpose(1, 2)
    return 0.5 * sq.clamp_min(0.0).min(dim=2).values.mean(dim=1)


def symmetric_classes(objects: ObjectSet, num_classes: int | None = None) -> torch.Tensor:
    """(num_classes,) bool: index c is True where id c is an ADD-S object of ``objects`` (0, the
    background, and ids the set does not use are False). ``num_classes`` defaults to the set's
    (max id + 1); a larger one pads with False, a smaller one is an error."""
    mask = objects.symmetric_mask()
    n = mask.size if num_classes is None else int(num_classes)
    if n < mask.size:
        raise BadInputError("num_classes", f"{n} outputs cannot hold the object set's ids up to {objects.max_id}")
    out = torch.zeros(n, dtype=torch.bool)
    out[: mask.size] = torch.from_numpy(mask)
    return out


def rotation_loss(q_pred: torch.Tensor, q_true: torch.Tensor, points: torch.Tensor, symmetric: torch.Tensor) -> torch.Tensor:
    """Mean over R RoIs of SLoss where ``symmetric`` (R,) bool is set, else PLoss; 0 for no RoI."""
    if q_pred.shape[0] == 0:
        return q_pred.sum() * 0.0
    if symmetric.shape != (q_pred.shape[0],):
        raise BadInputError("symmetric", f"expected ({q_pred.shape[0]},) flags, got {tuple(symmetric.shape)}")
    per_roi = pose_loss(q_pred, q_true, points)
    s = symmetric.to(q_pred.device)
    if bool(s.any()):
        sloss = torch.zeros_like(per_roi).index_put((s.nonzero()[:, 0],), shape_match_loss(q_pred[s], q_true[s], points[s]))
        per_roi = torch.where(s, sloss, per_roi)
    return per_roi.mean()


@dataclass(frozen=True)
class LossConfig:
    """How the three losses combine.

    Attributes:
        semantic_weight, center_weight, rotation_weight: factors of the three terms in the total.
        smooth_l1_beta: smooth L1 transition of the centre loss.
        symmetry: for a dataset of the YCB-Video set, which published convention marks its ADD-S objects
            ("ycbv": PoseCNN's five; "bop": BOP's eight); other sets carry their own flags. The objects
            that get SLoss are those the set marks (``symmetric_classes``).
        balance_classes: weight the cross-entropy so that each class present in the batch counts the
            same (``balanced_class_weights``; not in the paper: it speeds up learning the objects against
            a background that covers most pixels).
    """

    semantic_weight: float = 1.0
    center_weight: float = 1.0
    rotation_weight: float = 1.0
    smooth_l1_beta: float = 1.0
    symmetry: SymmetryConvention = "ycbv"
    balance_classes: bool = False


def posecnn_losses(outputs: dict[str, torch.Tensor], targets: dict[str, torch.Tensor],
                   roi_class_ids: torch.Tensor, roi_quaternions: torch.Tensor, roi_points: torch.Tensor,
                   config: LossConfig | None = None, symmetric: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
    """The loss terms and their weighted total.

    Args:
        outputs: the network's ``semantic`` (B, n, H, W), ``center`` (B, 3n, H, W) or its ``CenterFeatures``,
            ``quaternion`` (R, 4).
        targets: ``label`` (B, H, W), ``center_target`` (B, 3n, H, W) and optionally ``center_weight``
            (B, 3n, H, W; without it the label says where: ``center_loss``).
        roi_class_ids: (R,) class of each RoI; roi_quaternions: (R, 4) true quaternions;
        roi_points: (R, m, 3) model points of each RoI's object.
        symmetric: (n,) bool per class id, True where the class takes SLoss (``symmetric_classes`` of
            the dataset's object set); None: no class does (PLoss for every RoI).
    Returns:
        {"semantic", "center", "rotation", "total"} scalars.
    """
    cfg = config or LossConfig()
    n = outputs["semantic"].shape[1]
    if symmetric is None:
        symmetric = torch.zeros(n, dtype=torch.bool)
    if symmetric.shape != (n,):
        raise BadInputError("symmetric", f"expected ({n},) flags, one per class output, got {tuple(symmetric.shape)}")
    sym = symmetric.to(roi_class_ids.device)[roi_class_ids.long()]
    out = {
        "semantic": semantic_loss(outputs["semantic"], targets["label"],
                                  balanced_class_weights(targets["label"], n) if cfg.balance_classes else None),
        "center": center_loss(outputs["center"], targets["center_target"], targets.get("center_weight"),
                              cfg.smooth_l1_beta, label=targets["label"]),
        "rotation": rotation_loss(outputs["quaternion"], roi_quaternions, roi_points, sym),
    }
    out["total"] = (cfg.semantic_weight * out["semantic"] + cfg.center_weight * out["center"]
                    + cfg.rotation_weight * out["rotation"])
    return out
