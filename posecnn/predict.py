"""PoseCNN inference: frames -> predicted poses in ycbvideo.eval.predictions' format, optionally ICP-refined.

Per image: the semantic scores' argmax over the background and the object set's classes gives the labels,
Hough voting (posecnn.hough) gives every instance it finds (several per class where the votes support
them) with its centre, Tz, translation and box, the rotation branch gives its quaternion on that box, and
the pose is ``T_cam_from_obj = [R(q) | T]``. The network runs at its input size; boxes are mapped back to
the frame's pixels (half-pixel convention). With ``refine="icp"`` each instance is refined on its own with
the frame's depth inside its instance mask (``hough.instance_masks``: the pixels of its class whose rays
point at it), within its box grown by ``icp_box_margin``.

Object sets: a checkpoint records the set it was trained on (``posecnn.objectsets``); predictions carry
that set's ids and names, and ``run_predict`` refuses a dataset whose set differs.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Container
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
import torch

from ycbvideo.compiled import kernels_module
from ycbvideo.errors import BadInputError, MissingFileError
from ycbvideo.eval.predictions import PredictedObject, Predictions, write_predictions
from ycbvideo.formats.frame import Frame
from ycbvideo.formats.open import FrameIndex, open_dataset
from ycbvideo.geometry import make_pose, quat_to_matrix
from ycbvideo.models.model_set import ModelSet
from ycbvideo.models.objects import ObjectSet

from .dataset import network_image
from .hough import HoughConfig, HoughDetections, hough_voting_batch, instance_masks
from .icp import ICPConfig, MeshRaycaster
from .icp_workers import ICPWorkers, RefineJob, refine_job
from .network import NetworkConfig, PoseCNN
from .objectsets import checkpoint_objects, require_same
from .targets import resize_intrinsics, resize_nearest


@dataclass(frozen=True)
class PredictConfig:
    """Inference settings.

    Attributes:
        hough: Hough voting thresholds.
        refine: "none", or "icp" (needs depth and object meshes).
        icp: ICP settings.
        icp_box_margin: pixels added around a detection's box to crop its instance mask for ICP.
        icp_mask_cos: a pixel of the class belongs to an instance's ICP mask where its predicted ray
            points at the instance's centre within this cosine (0.9 ~ 26 degrees).
        batch_size: frames per forward pass.
        icp_workers: processes refining a batch's objects at once (``posecnn.icp_workers``); 0: one per
            core; 1: in this process. The results are the same either way.
    """

    hough: HoughConfig = field(default_factory=HoughConfig)
    refine: Literal["none", "icp"] = "none"
    icp: ICPConfig = field(default_factory=ICPConfig)
    icp_box_margin: int = 8
    icp_mask_cos: float = 0.9
    batch_size: int = 4
    icp_workers: int = 0


@dataclass
class NetworkPrediction:
    """What the network and Hough voting give for a batch (network resolution).

    Attributes:
        labels: (B, H, W) int64 argmax labels; detections: HoughDetections; quaternions: (R, 4).
        instances: (B, H, W) int64 instance masks, or None where not asked for: at each pixel, the
            number (0, 1, ...) of the detection of that image it belongs to, in ``poses_of`` order; -1 none.
    """

    labels: torch.Tensor
    detections: HoughDetections
    quaternions: torch.Tensor
    instances: torch.Tensor | None = None


def allowed_labels(semantic: torch.Tensor, classes: list[int] | None) -> torch.Tensor:
    """(B, H, W) argmax of (B, n, H, W) class scores over the background and ``classes`` only (all n
    where None): outputs of ids the object set does not use never win. The first of equal scores wins,
    and a NaN over any number (torch's argmax)."""
    allowed = torch.ones(semantic.shape[1], dtype=torch.bool, device=semantic.device)
    if classes is not None:
        ids = torch.as_tensor([int(c) for c in classes], dtype=torch.long, device=semantic.device)
        if ids.numel() and (int(ids.min()) < 1 or int(ids.max()) >= semantic.shape[1]):
            raise BadInputError("classes", f"ids {classes} do not fit a network of {semantic.shape[1]} class outputs")
        allowed[:] = False
        allowed[0] = True
        allowed[ids] = True
    # over the class scores of each pixel as the last dimension: contiguous where the scores are laid out
    # channels last (run_network's)
    pixels = semantic.permute(0, 2, 3, 1)
    kernels = kernels_module("._label_kernels", __package__)
    if (kernels is not None and semantic.device.type == "cpu" and semantic.dtype in (torch.float32, torch.float64)
            and pixels.is_contiguous() and not (semantic.requires_grad and torch.is_grad_enabled())):
        B, H, W, n = pixels.shape
        flat = pixels.detach().reshape(B * H * W, n).numpy()
        return torch.from_numpy(kernels.allowed_argmax(flat, allowed.numpy())).view(B, H, W)
    if classes is None:
        return pixels.argmax(dim=-1)
    return pixels.masked_fill(~allowed, float("-inf")).argmax(dim=-1)


def labelled_ids(labels: torch.Tensor, min_pixels: int) -> list[int]:
    """The class ids (ascending, background left out) that label at least ``min_pixels`` (at least one) pixels
    of some image of the (B, H, W) integer ``labels``."""
    n = int(labels.max()) + 1 if labels.numel() else 0
    if n < 2:
        return []
    counts = torch.stack([torch.bincount(x.reshape(-1), minlength=n) for x in labels.long()])
    enough = (counts[:, 1:] >= max(int(min_pixels), 1)).any(dim=0)
    return (torch.nonzero(enough)[:, 0] + 1).tolist()


@torch.no_grad()
def run_network(model: PoseCNN, images: torch.Tensor, Ks: torch.Tensor, hough: HoughConfig | None = None,
                classes: list[int] | None = None, masks_cos: float | None = None) -> NetworkPrediction:
    """Labels, Hough detections and quaternions of (B, 3, H, W) normalised images with (B, 3, 3) K at
    the network resolution. The model is used as given (call ``model.eval()`` first).

    Args:
        classes: the object set's ids: labels are chosen among them and the background, and only they
            are voted for; None: every class output.
        masks_cos: where given, also each detection's instance mask (``hough.instance_masks`` at this
            cosine) in ``instances``.
    """
    # channels last (pixel after pixel): the convolutions and poolings run faster on a CPU, the labels'
    # argmax reduces contiguous scores, and Hough voting gathers each pixel's centre channels from one place
    f8, f16 = model.padded_backbone(images.contiguous(memory_format=torch.channels_last))
    size = tuple(images.shape[-2:])
    labels = allowed_labels(model.semantic(f8, f16)[..., :size[0], :size[1]], classes)
    # the centre channels of the classes Hough voting may search only: those labelled in enough pixels
    ids = labelled_ids(labels, (hough or HoughConfig()).min_pixels)
    center = model.centers_of(f8, f16, ids, size)
    det = hough_voting_batch(labels, center, Ks, hough, classes, center_ids=ids)
    if len(det):
        quats = model.rotation(f8, f16, det.batch_index, det.boxes, det.class_ids)
    else:
        quats = images.new_zeros((0, 4))
    instances = None
    if masks_cos is not None:
        instances = torch.full_like(labels, -1)
        for b in range(labels.shape[0]):
            sel = torch.nonzero(det.batch_index == b)[:, 0]
            if sel.numel():
                part = HoughDetections(*(getattr(det, f)[sel] for f in HoughDetections.__dataclass_fields__))
                instances[b] = instance_masks(labels[b], center[b], part, masks_cos, center_ids=ids)
    return NetworkPrediction(labels, det, quats, instances)


def _box_to_frame(box: np.ndarray, sx: float, sy: float) -> tuple[float, float, float, float]:
    """A box at network resolution -> frame pixels (inverse of the half-pixel resize)."""
    x1, y1, x2, y2 = box
    return ((x1 + 0.5) / sx - 0.5, (y1 + 0.5) / sy - 0.5, (x2 + 0.5) / sx - 0.5, (y2 + 0.5) / sy - 0.5)


def poses_of(pred: NetworkPrediction, b: int, sx: float, sy: float,
             objects: ObjectSet | None = None) -> list[PredictedObject]:
    """The predicted objects of image ``b``, one per detection (boxes in frame pixels, scale (sx, sy) =
    network / frame), named by ``objects`` (default: the YCB-Video set). Score: the number of inlier
    pixels of the detection."""
    det = pred.detections
    sel = torch.nonzero(det.batch_index == b)[:, 0].tolist()
    out = []
    for k in sel:
        R = quat_to_matrix(pred.quaternions[k].double().cpu().numpy())
        T = make_pose(R, det.translations[k].double().cpu().numpy())
        cid = int(det.class_ids[k])
        out.append(PredictedObject(cid, float(det.inliers[k]), T, _box_to_frame(det.boxes[k].cpu().numpy(), sx, sy),
                                   object_name=None if objects is None else objects.name_of(cid)))
    return out


def icp_jobs(objects: list[PredictedObject], frame: Frame, instances_net: np.ndarray, classes: Container[int],
             config: PredictConfig) -> list[tuple[int, RefineJob]]:
    """(index in ``objects``, job) of each object whose class has a mesh (``classes``): the frame's depth inside
    its instance mask (upsampled to the frame) and its box grown by ``icp_box_margin`` (the job holds that
    box's crop of the depth and the mask); object i's starts are drawn with seed i. No jobs for a frame
    without depth.

    Args:
        objects: the image's predicted objects, in ``poses_of`` order; instances_net: (h, w) int64 at the
            network resolution, object i's pixels = i (``NetworkPrediction.instances``).
    """
    if frame.depth is None:
        return []
    inst = resize_nearest(instances_net, width=frame.width, height=frame.height)
    jobs = []
    m = config.icp_box_margin
    for i, o in enumerate(objects):
        if o.class_id not in classes:
            continue
        x1, y1, x2, y2 = o.box
        rows = slice(max(int(y1) - m, 0), max(int(y2) + m + 1, 0))
        cols = slice(max(int(x1) - m, 0), max(int(x2) + m + 1, 0))
        jobs.append((i, RefineJob(o.class_id, frame.depth[rows, cols], inst[rows, cols] == i, frame.K,
                                  o.T_cam_from_obj, i, origin=(cols.start, rows.start))))
    return jobs


def refine_objects(objects: list[PredictedObject], frame: Frame, instances_net: np.ndarray,
                   raycasters: dict[int, MeshRaycaster], config: PredictConfig,
                   workers: ICPWorkers | None = None) -> list[PredictedObject]:
    """ICP-refine each object on its own (``icp_jobs``), in this process with ``raycasters`` (class id ->
    mesh) or by ``workers`` (which hold the meshes); objects without a mesh or frames without depth are left
    as they are."""
    return refine_frames([objects], [frame], [instances_net], raycasters, config, workers)[0]


def refine_frames(objects: list[list[PredictedObject]], frames: list[Frame], instances_net: list[np.ndarray],
                  raycasters: dict[int, MeshRaycaster], config: PredictConfig,
                  workers: ICPWorkers | None = None) -> list[list[PredictedObject]]:
    """``refine_objects`` of several frames (their objects, frames and instance masks in order), every
    frame's jobs handed to the ``workers`` at once (so that they stay busy from one frame to the next); the
    same poses as frame after frame."""
    classes = raycasters if workers is None else workers.classes
    jobs = [(b, i, job) for b, (objs, frame, inst) in enumerate(zip(objects, frames, instances_net))
            for i, job in icp_jobs(objs, frame, inst, classes, config)]
    if workers is None:
        results = [refine_job(job, raycasters, config.icp) for _, _, job in jobs]
    else:
        results = workers.refine([job for _, _, job in jobs])
    out = [list(objs) for objs in objects]
    for (b, i, _), res in zip(jobs, results):
        o = objects[b][i]
        out[b][i] = PredictedObject(o.class_id, o.score, res.T_cam_from_obj, o.box, o.object_name)
    return out


def predict_frames(model: PoseCNN, frames: list[Frame], config: PredictConfig | None = None,
                   raycasters: dict[int, MeshRaycaster] | None = None,
                   objects: ObjectSet | None = None, icp_workers: ICPWorkers | None = None) -> list[list[PredictedObject]]:
    """Predicted objects of each frame (one forward pass for all ``frames``): every instance Hough voting
    finds, of the classes of ``objects`` (the checkpoint's set; None: every class output, YCB-Video
    names), ICP-refined one by one where the config says so (``raycasters``: class id -> mesh; or
    ``icp_workers``, which hold the meshes)."""
    cfg = config or PredictConfig()
    net: NetworkConfig = model.config
    device = next(model.parameters()).device
    images, Ks, scales = [], [], []
    for f in frames:
        sx, sy = net.input_width / f.width, net.input_height / f.height
        images.append(network_image(f.rgb, net))
        Ks.append(torch.from_numpy(resize_intrinsics(f.K, sx, sy)).float())
        scales.append((sx, sy))
    icp = cfg.refine == "icp"
    pred = run_network(model, torch.stack(images).to(device), torch.stack(Ks).to(device), cfg.hough,
                       None if objects is None else objects.ids, cfg.icp_mask_cos if icp else None)
    out = [poses_of(pred, b, *scales[b], objects=objects) for b in range(len(frames))]
    if icp:
        out = refine_frames(out, frames, [x.cpu().numpy() for x in pred.instances], raycasters or {}, cfg, icp_workers)
    return out


def predict_dataset(model: PoseCNN, index: FrameIndex, keys: list[str], config: PredictConfig | None = None,
                    models: ModelSet | None = None, progress: bool = False,
                    objects: ObjectSet | None = None) -> Predictions:
    """Predictions for the frames ``keys`` of ``index`` (ICP meshes from ``models`` where refining),
    of the classes of ``objects`` (the checkpoint's set; None: ``index``'s)."""
    cfg = config or PredictConfig()
    if cfg.refine not in ("none", "icp"):
        raise BadInputError("refine", f"must be 'none' or 'icp', got {cfg.refine!r}")
    objects = objects if objects is not None else index.objects
    raycasters: dict[int, MeshRaycaster] = {}
    workers = None
    if cfg.refine == "icp":
        if models is None:
            raise BadInputError("refine icp", "needs the object models (meshes)")
        meshes = {objects.id_of(m.name): (np.asarray(m.mesh.vertices), np.asarray(m.mesh.faces))
                  for m in models if m.name in objects}
        n_workers = (cfg.icp_workers or os.cpu_count() or 1) if len(keys) > 1 else 1
        if n_workers > 1:
            workers = ICPWorkers(meshes, cfg.icp, n_workers)  # starting while the first batch runs
        else:
            raycasters = {c: MeshRaycaster(v, f) for c, (v, f) in meshes.items()}
    with workers if workers is not None else contextlib.nullcontext():
        return _predict_batches(model, index, keys, cfg, raycasters, workers, progress, objects)


def _predict_batches(model: PoseCNN, index: FrameIndex, keys: list[str], cfg: PredictConfig,
                     raycasters: dict[int, MeshRaycaster], workers: ICPWorkers | None, progress: bool,
                     objects: ObjectSet) -> Predictions:
    """``predict_dataset``'s loop: ``cfg.batch_size`` frames a forward pass, then their ICP."""
    model.eval()
    preds: Predictions = {}
    steps = range(0, len(keys), max(cfg.batch_size, 1))
    if progress:
        from ycbvideo.progress import progress_bar

        steps = progress_bar(steps, desc="predict: network + ICP" if cfg.refine == "icp" else "predict: network", unit="batch")
    for s in steps:
        batch = keys[s: s + cfg.batch_size]
        frames = [index.read(k, vertmap=False) for k in batch]
        for k, objs in zip(batch, predict_frames(model, frames, cfg, raycasters, objects, workers)):
            preds[k] = objs
    return preds


def read_checkpoint_state(path: str | Path, device: str | torch.device = "cpu") -> dict:
    """The saved dict of a checkpoint file. MissingFileError where it does not exist; BadInputError naming
    the file where it cannot be read as one (truncated, another kind of file: torch.load raises many types)."""
    path = Path(path)
    if not path.is_file():
        raise MissingFileError(path, "checkpoint does not exist")
    try:
        state = torch.load(path, map_location=device, weights_only=False)
    except OSError:
        raise  # the CLI names the path and the reason (permission, disk)
    except Exception as e:  # zip/pickle/EOF/Runtime errors of a corrupt or truncated file
        reason = (str(e).strip().splitlines() or [""])[0][:200]
        raise BadInputError(path, f"not a readable checkpoint, truncated or corrupt ({type(e).__name__}: {reason})") from None
    if not isinstance(state, dict):
        raise BadInputError(path, f"not a PoseCNN checkpoint (holds a {type(state).__name__}, not a dict)")
    return state


def load_checkpoint(checkpoint: str | Path, device: str | torch.device = "cpu") -> tuple[PoseCNN, ObjectSet]:
    """The network of a training checkpoint (its own configuration, its weights), in eval mode, and the
    object set it was trained on (a checkpoint without one: the YCB-Video set, with a log line)."""
    path = Path(checkpoint)
    state = read_checkpoint_state(path, device)
    try:
        net = NetworkConfig.from_dict(state["network"])
        model = PoseCNN(net).to(device)
        model.load_state_dict(state["model"])
    except (KeyError, RuntimeError, TypeError, EOFError, ValueError, AttributeError) as e:
        raise BadInputError(path, f"not a PoseCNN checkpoint ({type(e).__name__}: {e})") from None
    objects = checkpoint_objects(state, str(path))
    if objects.num_classes > net.num_classes:
        raise BadInputError(path, f"its object set has ids up to {objects.max_id} but the network only "
                                  f"{net.num_classes} class outputs")
    return model.eval(), objects


def load_model(checkpoint: str | Path, device: str | torch.device = "cpu") -> PoseCNN:
    """The network of a training checkpoint, in eval mode (``load_checkpoint`` without the set)."""
    return load_checkpoint(checkpoint, device)[0]


def run_predict(checkpoint: str | Path, dataset: str | Path, out: str | Path, keys: list[str] | None = None,
                image_set: str | None = None, config: PredictConfig | None = None, device: str = "cpu",
                progress: bool = False) -> Path:
    """Predict the frames of ``dataset`` (a YCB-Video root or a pack; ``keys``, or an image set, or every
    frame) and write the predictions file ``out`` (.jsonl or .csv). Returns its path.

    Raises BadInputError naming the checkpoint and the dataset where their object sets differ.
    """
    cfg = config or PredictConfig()
    if not Path(dataset).exists():
        raise MissingFileError(dataset, "dataset root does not exist")
    index = open_dataset(dataset)
    model, objects = load_checkpoint(checkpoint, device)
    require_same(objects, str(checkpoint), index.objects, str(dataset))
    if keys is None:
        keys = index.image_set(image_set) if image_set else index.keys()
    if not keys:
        raise BadInputError(str(dataset), "no frames to predict")
    models = ModelSet.load(index.models_dir, objects=index.objects) if cfg.refine == "icp" else None
    preds = predict_dataset(model, index, keys, cfg, models, progress, objects)
    return write_predictions(out, preds)

