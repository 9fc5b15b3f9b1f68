"""Match predictions to the ground-truth objects of one frame.

Rule (as the YCB-Video toolbox, which takes the result row whose class equals the ground-truth class):
a prediction counts only for a ground-truth object of the same class; among several candidates the
best-scoring one is taken; an object without a candidate is a miss. Where a frame holds k instances of
one class, the k best-scoring predictions of that class are shared among them, each used once, paired
to minimise the total translation distance.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from ycbvideo.eval.predictions import PredictedObject


def match_frame(
    gt_class_ids: Sequence[int], gt_poses: np.ndarray, predictions: Sequence[PredictedObject]
) -> list[PredictedObject | None]:
    """For each ground-truth object (in order), its matched prediction or None (a miss).

    Args:
        gt_class_ids: (n,) 1-based class ids of the ground-truth objects.
        gt_poses: n x 4 x 4 ground-truth ``T_cam_from_obj`` (used only to pair repeated classes).
        predictions: the frame's predicted objects.
    """
    ids = np.asarray(gt_class_ids, dtype=np.int64).reshape(-1)
    out: list[PredictedObject | None] = [None] * ids.size
    for c in np.unique(ids):
        gt_idx = np.flatnonzero(ids == c)
        cands = sorted((p for p in predictions if p.class_id == int(c)), key=lambda p: -p.score)[: gt_idx.size]
        if not cands:
            continue
        if gt_idx.size == 1:
            out[gt_idx[0]] = cands[0]
            continue
        from scipy.optimize import linear_sum_assignment  # here: importing scipy.optimize costs 0.3 s, and
        # the YCB-Video frames never hold one class twice

        t_gt = np.asarray(gt_poses)[gt_idx, :3, 3]
        t_pr = np.stack([p.T_cam_from_obj[:3, 3] for p in cands])
        rows, cols = linear_sum_assignment(np.linalg.norm(t_gt[:, None] - t_pr[None], axis=-1))
        for r, k in zip(rows, cols):
            out[gt_idx[r]] = cands[k]
    return out


def matched_poses(
    gt_class_ids: Sequence[int], gt_poses: np.ndarray, predictions: Sequence[PredictedObject]
) -> np.ndarray:
    """n x 4 x 4 matched predicted poses, NaN-filled for misses (the form metrics.instance_errors takes)."""
    n = len(gt_class_ids)
    est = np.full((n, 4, 4), np.nan)
    for i, p in enumerate(match_frame(gt_class_ids, gt_poses, predictions)):
        if p is not None:
            est[i] = p.T_cam_from_obj
    return est
