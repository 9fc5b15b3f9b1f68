"""Matching predictions to ground truth: same class only, best score wins, no candidate is a miss."""

from __future__ import annotations

import numpy as np

from ycbvideo.eval.matching import match_frame, matched_poses
from ycbvideo.eval.predictions import PredictedObject
from ycbvideo.geometry import make_pose


def at(x: float) -> np.ndarray:
    return make_pose(np.eye(3), [x, 0.0, 1.0])


def test_same_class_best_score_and_misses():
    gt_ids = [14, 21, 2]
    gt = np.stack([at(0.0), at(0.1), at(0.2)])
    low, high = PredictedObject(14, 0.2, at(0.0)), PredictedObject(14, 0.9, at(0.05))
    other = PredictedObject(5, 1.0, at(0.2))  # a class not in the frame counts for nothing
    brick = PredictedObject(21, 0.1, at(0.1))
    m = match_frame(gt_ids, gt, [low, other, high, brick])
    assert m[0] is high and m[1] is brick and m[2] is None
    est = matched_poses(gt_ids, gt, [low, other, high, brick])
    assert np.allclose(est[0], at(0.05)) and np.all(np.isnan(est[2]))
    assert all(p is None for p in match_frame(gt_ids, gt, []))


def test_repeated_class_shares_best_predictions_by_distance():
    gt = np.stack([at(0.0), at(0.3)])
    preds = [PredictedObject(3, 0.9, at(0.31)), PredictedObject(3, 0.8, at(0.01)), PredictedObject(3, 0.1, at(0.0))]
    m = match_frame([3, 3], gt, preds)
    assert m[0] is preds[1] and m[1] is preds[0]  # the two best-scoring, each used once, nearest pairing
