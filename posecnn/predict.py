"""PoseCNN inference: frames -> predicted poses in ycbvideo.predictions' format, optionally ICP-refined.

Per image: the semantic scores' argmax gives the labels, Hough voting (posecnn.hough) gives each instance's
centre, Tz, translation and box, the rotation branch gives its quaternion on that box, and the pose is
``T_cam_from_obj = [R(q) | T]``. The network runs at its input size; boxes are mapped back to the frame's
pixels (half-pixel convention). With ``refine="icp"`` each pose is refined with the frame's depth inside
the predicted label of its class (within its box, grown by ``icp_box_margin``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
import torch

from ycbvideo.dataset_index import DatasetIndex
from ycbvideo.errors import BadInputError, MissingFileError
from ycbvideo.frame import Frame
from ycbvideo.geometry import make_pose, quat_to_matrix
from ycbvideo.models import ModelSet
from ycbvideo.predictions import PredictedObject, Predictions, write_predictions

from .dataset import network_image
from .hough import HoughConfig, HoughDetections, hough_voting_batch
from .icp import ICPConfig, MeshRaycaster, refine_pose
from .network import NetworkConfig, PoseCNN
from .targets import resize_intrinsics, resize_nearest


@dataclass(frozen=True)
class PredictConfig:
    """Inference settings.

    Attributes:
        hough: Hough voting thresholds.
        refine: "none", or "icp" (needs depth and object meshes).
        icp: ICP settings.
        icp_box_margin: pixels added around a detection's box to crop its label for ICP.
        batch_size: frames per forward pass.
    """

    hough: HoughConfig = field(default_factory=HoughConfig)
    refine: Literal["none", "icp"] = "none"
    icp: ICPConfig = field(default_factory=ICPConfig)
    icp_box_margin: int = 8
    batch_size: int = 4


@dataclass
class NetworkPrediction:
    """What the network and Hough voting give for a batch (network resolution).

    Attributes:
        labels: (B, H, W) int64 argmax labels; detections: HoughDetections; quaternions: (R, 4).
    """

    labels: torch.Tensor
    detections: HoughDetections
    quaternions: torch.Tensor


@torch.no_grad()
def run_network(model: PoseCNN, images: torch.Tensor, Ks: torch.Tensor, hough: HoughConfig | None = None) -> NetworkPrediction:
    """Labels, Hough detections and quaternions of (B, 3, H, W) normalised images with (B, 3, 3) K at
    the network resolution. The model is used as given (call ``model.eval()`` first)."""
    semantic, center, f8, f16 = model.dense(images)
    labels = semantic.argmax(dim=1)
    det = hough_voting_batch(labels, center, Ks, hough)
    if len(det):
        quats = model.rotation(f8, f16, det.batch_index, det.boxes, det.class_ids)
    else:
        quats = images.new_zeros((0, 4))
    return NetworkPrediction(labels, det, quats)


def _box_to_frame(box: np.ndarray, sx: float, sy: float) -> tuple[float, float, float, float]:
    """A box at network resolution -> frame pixels (inverse of the half-pixel resize)."""
    x1, y1, x2, y2 = box
    return ((x1 + 0.5) / sx - 0.5, (y1 + 0.5) / sy - 0.5, (x2 + 0.5) / sx - 0.5, (y2 + 0.5) / sy - 0.5)


def poses_of(pred: NetworkPrediction, b: int, sx: float, sy: float) -> list[PredictedObject]:
    """The predicted objects of image ``b`` (boxes in frame pixels, scale (sx, sy) = network / frame).
    Score: the number of inlier pixels of the detection."""
    det = pred.detections
    sel = torch.nonzero(det.batch_index == b)[:, 0].tolist()
    out = []
    for k in sel:
        R = quat_to_matrix(pred.quaternions[k].double().cpu().numpy())
        T = make_pose(R, det.translations[k].double().cpu().numpy())
        out.append(PredictedObject(int(det.class_ids[k]), float(det.inliers[k]), T,
                                   _box_to_frame(det.boxes[k].cpu().numpy(), sx, sy)))
    return out


def refine_objects(objects: list[PredictedObject], frame: Frame, label_net: np.ndarray,
                   raycasters: dict[str, MeshRaycaster], config: PredictConfig) -> list[PredictedObject]:
    """ICP-refine each object with the frame's depth inside its class's predicted label (upsampled to the
    frame) and its box; objects without a mesh or frames without depth are left as they are."""
    if frame.depth is None:
        return objects
    label = resize_nearest(label_net, frame.height, frame.width)
    out = []
    for i, o in enumerate(objects):
        rc = raycasters.get(o.name)
        if rc is None:
            out.append(o)
            continue
        m = config.icp_box_margin
        x1, y1, x2, y2 = o.box
        box = np.zeros_like(label, dtype=bool)
        box[max(int(y1) - m, 0): int(y2) + m + 1, max(int(x1) - m, 0): int(x2) + m + 1] = True
        res = refine_pose(frame.depth, (label == o.class_id) & box, frame.K, rc, o.T_cam_from_obj, config.icp,
                          rng=np.random.default_rng(i))
        out.append(PredictedObject(o.class_id, o.score, res.T_cam_from_obj, o.box))
    return out


def predict_frames(model: PoseCNN, frames: list[Frame], config: PredictConfig | None = None,
                   raycasters: dict[str, MeshRaycaster] | None = None) -> list[list[PredictedObject]]:
    """Predicted objects of each frame (one forward pass for all ``frames``)."""
    cfg = config or PredictConfig()
    net: NetworkConfig = model.config
    device = next(model.parameters()).device
    images, Ks, scales = [], [], []
    for f in frames:
        sx, sy = net.input_width / f.width, net.input_height / f.height
        images.append(network_image(f.rgb, net))
        Ks.append(torch.from_numpy(resize_intrinsics(f.K, sx, sy)).float())
        scales.append((sx, sy))
    pred = run_network(model, torch.stack(images).to(device), torch.stack(Ks).to(device), cfg.hough)
    out = []
    for b, f in enumerate(frames):
        objs = poses_of(pred, b, *scales[b])
        if cfg.refine == "icp":
            objs = refine_objects(objs, f, pred.labels[b].cpu().numpy(), raycasters or {}, cfg)
        out.append(objs)
    return out


def predict_dataset(model: PoseCNN, index: DatasetIndex, keys: list[str], config: PredictConfig | None = None,
                    models: ModelSet | None = None, progress: bool = False) -> Predictions:
    """Predictions for the frames ``keys`` of ``index`` (ICP meshes from ``models`` where refining)."""
    cfg = config or PredictConfig()
    if cfg.refine not in ("none", "icp"):
        raise BadInputError("refine", f"must be 'none' or 'icp', got {cfg.refine!r}")
    raycasters: dict[str, MeshRaycaster] = {}
    if cfg.refine == "icp":
        if models is None:
            raise BadInputError("refine icp", "needs the object models (meshes)")
        raycasters = {m.name: MeshRaycaster.from_trimesh(m.mesh) for m in models}
    model.eval()
    preds: Predictions = {}
    steps = range(0, len(keys), max(cfg.batch_size, 1))
    if progress:
        from ycbvideo.progress import progress_bar

        steps = progress_bar(steps, unit="batch")
    for s in steps:
        batch = keys[s: s + cfg.batch_size]
        frames = [index.read(k, vertmap=False) for k in batch]
        for k, objs in zip(batch, predict_frames(model, frames, cfg, raycasters)):
            preds[k] = objs
    return preds


def load_model(checkpoint: str | Path, device: str | torch.device = "cpu") -> PoseCNN:
    """The network of a training checkpoint (its own configuration, its weights), in eval mode."""
    path = Path(checkpoint)
    if not path.is_file():
        raise MissingFileError(path, "checkpoint does not exist")
    try:
        state = torch.load(path, map_location=device, weights_only=False)
        net = NetworkConfig.from_dict(state["network"])
        model = PoseCNN(net).to(device)
        model.load_state_dict(state["model"])
    except (KeyError, RuntimeError, TypeError, EOFError, ValueError) as e:
        raise BadInputError(path, f"not a PoseCNN checkpoint ({type(e).__name__}: {e})") from None
    return model.eval()


def run_predict(checkpoint: str | Path, dataset: str | Path, out: str | Path, keys: list[str] | None = None,
                image_set: str | None = None, config: PredictConfig | None = None, device: str = "cpu",
                progress: bool = False) -> Path:
    """Predict the frames of ``dataset`` (``keys``, or an image set, or every frame) and write the
    predictions file ``out`` (.jsonl or .csv). Returns its path."""
    cfg = config or PredictConfig()
    index = DatasetIndex(dataset)
    if keys is None:
        keys = index.image_set(image_set) if image_set else index.keys()
    if not keys:
        raise BadInputError(str(dataset), "no frames to predict")
    model = load_model(checkpoint, device)
    models = ModelSet.load(index.models_dir) if cfg.refine == "icp" else None
    preds = predict_dataset(model, index, keys, cfg, models, progress)
    return write_predictions(out, preds)

