"""Validation of a network during training: segmentation IoU, ADD-S AUC and ADD(-S) AUC on held-out frames,
and the score ``best.pt`` ranks validations by."""

from __future__ import annotations

import math
from dataclasses import asdict

import numpy as np
import torch

from ycbvideo.eval.matching import matched_poses
from ycbvideo.eval.metrics import auc, instance_errors
from ycbvideo.formats.open import FrameIndex
from ycbvideo.models.model_set import ModelSet
from ycbvideo.models.objects import ObjectSet

from ..dataset import DataConfig, PoseCNNDataset
from ..network import PoseCNN
from ..objectsets import data_objects
from ..predict import poses_of, run_network
from .config import TrainConfig


def segmentation_iou(pred: np.ndarray, gt: np.ndarray, num_classes: int) -> float:
    """Mean IoU (percent) over the object classes present in ``gt`` or ``pred`` (label arrays of any
    shape); NaN where neither holds an object."""
    p, g = pred.reshape(-1).astype(np.int64), gt.reshape(-1).astype(np.int64)
    inter = np.bincount(g[p == g], minlength=num_classes)
    union = np.bincount(p, minlength=num_classes) + np.bincount(g, minlength=num_classes) - inter
    cls = np.flatnonzero(union[1:] > 0) + 1
    return float(np.mean(inter[cls] / union[cls]) * 100.0) if cls.size else float("nan")


@torch.no_grad()
def validate(model: PoseCNN, index: FrameIndex, keys: list[str], models: ModelSet, cfg: TrainConfig,
             objects: ObjectSet | None = None) -> dict:
    """Segmentation IoU, ADD-S AUC and ADD(-S) AUC (percent, max 0.1 m) of ``model`` on ``keys``.

    ``objects``: the dataset's object set (default: ``index``'s): which classes Hough voting looks
    for and which take ADD-S. Objects whose class has no model are left out of the pose metrics.
    """
    objects = objects if objects is not None else data_objects(index, cfg.loss.symmetry)
    net = model.config
    ds = PoseCNNDataset(index, keys, models, net, DataConfig(**{**asdict(cfg.data_config), "augment": False}))
    was_training = model.training
    model.eval()
    device = next(model.parameters()).device
    preds, gts, cls_all, T_gt_all, T_est_all = [], [], [], [], []
    for s in range(0, len(keys), cfg.batch_size):
        samples = [ds[i] for i in range(s, min(s + cfg.batch_size, len(keys)))]
        images = torch.stack([x["image"] for x in samples]).to(device)
        Ks = torch.stack([x["K"] for x in samples]).to(device)
        out = run_network(model, images, Ks, cfg.hough, objects.ids)
        for b, x in enumerate(samples):
            preds.append(out.labels[b].cpu().numpy())
            gts.append(x["label"].numpy())
            n = int(x["n_objects"])
            keep = x["has_model"][:n].numpy()
            cls = x["class_ids"][:n].numpy()[keep]
            T_gt = x["poses"][:n].double().numpy()[keep]
            cls_all.append(cls)
            T_gt_all.append(T_gt)
            T_est_all.append(matched_poses(cls, T_gt, poses_of(out, b, 1.0, 1.0, objects)))
    model.train(was_training)
    cls = np.concatenate(cls_all) if cls_all else np.zeros(0, np.int64)
    result = {"frames": len(keys), "seg_iou": segmentation_iou(np.stack(preds), np.stack(gts), net.num_classes),
              "instances": int(cls.size)}
    if cls.size:
        points = {int(c): models.by_id(int(c)).points for c in np.unique(cls)}
        err = instance_errors(cls, np.concatenate(T_est_all), np.concatenate(T_gt_all), points, objects)
        result.update(adds_auc=auc(err.adds), add_or_adds_auc=auc(err.add_or_adds),
                      detected=int(np.isfinite(err.adds).sum()))
    return result


def validation_score(row: dict) -> float:
    """What ``best.pt`` ranks validations by: ADD-S AUC (percent) where poses were scored, else the
    segmentation IoU minus 100 (so that any pose score ranks above a run's IoU-only rows); NaN ranks last."""
    adds = row.get("adds_auc")
    if adds is not None and math.isfinite(adds):
        return float(adds)
    iou = row.get("seg_iou", float("nan"))
    return float(iou) - 100.0 if math.isfinite(iou) else -math.inf
