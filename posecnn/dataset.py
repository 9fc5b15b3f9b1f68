"""A torch Dataset mapping YCB-Video frames (ycbvideo records) to PoseCNN training targets.

Item ``i`` reads ``keys[i]`` through the index's ``read`` (``ycbvideo.formats.open.open_dataset``: a YCB-Video
root or a packed dataset), resizes it to the
network's input size (half-pixel convention: K is scaled with it), and builds the targets
(``posecnn.targets``). With ``augment``, colours are jittered and the background of synthetic frames
(their RGBA alpha) is replaced by a random smooth colour field; the random numbers of item ``i`` come
from ``numpy.random.default_rng([seed, epoch, i])``, so an item is the same whenever it is read.

``mixed_keys`` draws an epoch's keys from real and synthetic frames at a synthetic ratio.

Class ids are those of the dataset's object set (1-based, gaps allowed); the network has n = max id + 1
class outputs. Several instances of one class are kept apart by the frame's instance mask
(``-instance.png``) where it has one, else by ``targets.instance_map``.

A sample (dict; M = ``max_objects``, m = ``model_points``, n classes, H x W the network input):
    image (3, H, W) float32 ImageNet-normalised RGB; label (H, W) int64; center_target (3n, H, W) float32
    (the loss weighs the 3 channels of each labelled pixel's class: the label says where); depth (H, W)
    float32 metres (0 = none); K (3, 3) float32 at H x W;
    n_objects int; class_ids (M,) int64 (0 = padding); poses (M, 4, 4) float32 T_cam_from_obj;
    quaternions (M, 4) float32 (w, x, y, z); boxes (M, 4) float32 visible boxes (x1, y1, x2, y2);
    visible (M,) bool; has_model (M,) bool; points (M, m, 3) float32 model points (metres, model frame);
    index int.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import cv2
import numpy as np
import torch

from ycbvideo.errors import BadInputError
from ycbvideo.formats.frame import Frame
from ycbvideo.formats.open import FrameIndex
from ycbvideo.geometry import matrix_to_quat, project
from ycbvideo.models.model_set import ModelSet

from .network import IMAGENET_MEAN, IMAGENET_STD, NetworkConfig, normalize_image
from .targets import center_targets, instance_map, resize_intrinsics, resize_nearest, visible_boxes


@dataclass(frozen=True)
class DataConfig:
    """How frames become samples.

    Attributes:
        synthetic_ratio: fraction of an epoch's samples drawn from data_syn (``mixed_keys``).
        augment: colour jitter and random synthetic backgrounds (training); off for evaluation.
        brightness: brightness factor drawn from [1 - b, 1 + b].
        contrast: contrast factor drawn from [1 - c, 1 + c].
        saturation: saturation factor drawn from [1 - s, 1 + s].
        channel_gain: per-channel gains drawn from [1 - g, 1 + g].
        noise_std: Gaussian pixel noise with a standard deviation drawn from [0, noise_std] (0..255 units).
        max_objects: M, object slots per sample (a frame with more objects is an error).
        model_points: m, model points per object for the rotation losses (a fixed subsample per class).
        min_visible_pixels: objects with fewer visible pixels at the network resolution get no RoI.
    """

    synthetic_ratio: float = 0.5
    augment: bool = True
    brightness: float = 0.2
    contrast: float = 0.2
    saturation: float = 0.2
    channel_gain: float = 0.05
    noise_std: float = 4.0
    max_objects: int = 16
    model_points: int = 500
    min_visible_pixels: int = 10

    def __post_init__(self) -> None:
        if not 0.0 <= self.synthetic_ratio <= 1.0:
            raise BadInputError("data config synthetic_ratio", f"must be in [0, 1], got {self.synthetic_ratio}")
        if self.max_objects < 1 or self.model_points < 1:
            raise BadInputError("data config", "max_objects and model_points must be >= 1")

    def to_dict(self) -> dict:
        return asdict(self)


def mixed_keys(real: list[str], synthetic: list[str], ratio: float, n: int, seed: int, epoch: int = 0) -> list[str]:
    """``n`` keys for one epoch: each is synthetic with probability ``ratio`` (if both lists are
    non-empty; otherwise from the one that is), drawn uniformly with replacement; deterministic in
    (seed, epoch)."""
    if not real and not synthetic:
        raise BadInputError("keys", "no real and no synthetic frames to train on")
    rng = np.random.default_rng([seed, epoch, 7919])
    out = []
    for syn in rng.random(n) < ratio:
        pool = synthetic if (syn and synthetic) or not real else real
        out.append(pool[int(rng.integers(len(pool)))])
    return out


def colour_jitter(rgb: np.ndarray, rng: np.random.Generator, cfg: DataConfig) -> np.ndarray:
    """(H, W, 3) uint8 with random brightness, contrast, saturation, channel gains and noise."""
    x = rgb.astype(np.float32)
    x *= rng.uniform(1 - cfg.brightness, 1 + cfg.brightness)
    x = (x - x.mean()) * rng.uniform(1 - cfg.contrast, 1 + cfg.contrast) + x.mean()
    grey = x @ np.array([0.299, 0.587, 0.114], dtype=np.float32)
    x = (x - grey[..., None]) * rng.uniform(1 - cfg.saturation, 1 + cfg.saturation) + grey[..., None]
    x *= rng.uniform(1 - cfg.channel_gain, 1 + cfg.channel_gain, size=3).astype(np.float32)
    x += rng.normal(0.0, rng.uniform(0.0, cfg.noise_std), size=x.shape).astype(np.float32)
    return np.clip(x, 0, 255).astype(np.uint8)


def random_background(shape: tuple[int, int], rng: np.random.Generator) -> np.ndarray:
    """(H, W, 3) uint8 smooth random colour field (a 4 x 4 grid of random colours, bilinearly upsampled)."""
    grid = rng.uniform(0, 255, size=(4, 4, 3)).astype(np.float32)
    return np.clip(cv2.resize(grid, (shape[1], shape[0]), interpolation=cv2.INTER_LINEAR), 0, 255).astype(np.uint8)


def network_image(rgb: np.ndarray, network: NetworkConfig) -> torch.Tensor:
    """(3, H, W) float32 network input of an (h, w, 3) uint8 RGB image: resized to the network's input
    size (area averaging when shrinking) and ImageNet-normalised. Its K is ``resize_intrinsics(K, W / w,
    H / h)``."""
    H, W = network.input_height, network.input_width
    if rgb.shape[:2] != (H, W):
        rgb = cv2.resize(rgb, (W, H), interpolation=cv2.INTER_AREA if W < rgb.shape[1] else cv2.INTER_LINEAR)
    if rgb.dtype != np.uint8:
        return normalize_image(torch.from_numpy(np.ascontiguousarray(rgb)).permute(2, 0, 1))
    # normalize_image's float32 operations in numpy on the (h, w, 3) array: the same values, without
    # torch's passes over a strided uint8 view (25 ms an image in the training loader)
    x = (rgb.astype(np.float32) / np.float32(255.0) - np.float32(IMAGENET_MEAN)) / np.float32(IMAGENET_STD)
    return torch.from_numpy(np.ascontiguousarray(x.transpose(2, 0, 1)))


def frame_instances(frame: Frame, poses: np.ndarray) -> np.ndarray:
    """(H, W) int64 index of the object (meta order) each pixel shows, -1 for none: from the frame's
    instance mask where it has one (pixels whose instance's class disagrees with the label are -1),
    else split from the class label (``targets.instance_map``)."""
    class_ids = frame.class_ids
    if frame.instance_label is None or not len(class_ids):
        return instance_map(frame.label, class_ids, poses, frame.K, frame.vertmap)
    inst = frame.instance_label.astype(np.int64) - 1
    if inst.shape != frame.label.shape or int(inst.max(initial=-1)) >= len(class_ids):
        raise BadInputError(frame.key or "frame", f"instance mask {inst.shape} with index up to {int(inst.max()) + 1} "
                                                  f"does not fit the label {frame.label.shape} and {len(class_ids)} objects")
    ok = (inst >= 0) & (class_ids[np.maximum(inst, 0)] == frame.label)
    return np.where(ok, inst, -1)


class PoseCNNDataset(torch.utils.data.Dataset):
    """Training/evaluation samples of PoseCNN from frames of a YCB-Video root.

    Args:
        index: the dataset's index (``open_dataset``: DatasetIndex or PackedIndex).
        keys: the frames, item i = keys[i] (e.g. from ``mixed_keys``, or an image set).
        models: object models (their ``points``); objects of classes without a model get
            ``has_model`` False and zero points.
        network: the network configuration (input size, number of classes).
        config: DataConfig.
        seed, epoch: of the augmentation random numbers (``set_epoch`` changes the epoch).
    """

    def __init__(self, index: FrameIndex, keys: list[str], models: ModelSet | None, network: NetworkConfig,
                 config: DataConfig | None = None, seed: int = 0, epoch: int = 0) -> None:
        self.index = index
        self.keys = list(keys)
        self.models = models
        self.network = network
        self.config = config or DataConfig()
        self.seed = int(seed)
        self.epoch = int(epoch)
        self._points: dict[str, np.ndarray] = {}

    def __len__(self) -> int:
        return len(self.keys)

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def model_points(self, name: str) -> np.ndarray | None:
        """(m, 3) fixed subsample of the model points of class ``name`` (None without a model)."""
        if self.models is None or name not in self.models:
            return None
        if name not in self._points:
            pts = self.models[name].points
            m = self.config.model_points
            pick = np.random.default_rng(len(pts)).choice(len(pts), m, replace=len(pts) < m)
            self._points[name] = pts[pick].astype(np.float32)
        return self._points[name]

    def __getitem__(self, i: int) -> dict:
        rng = np.random.default_rng([self.seed, self.epoch, int(i)])
        frame = self.index.read(self.keys[i])
        return self.sample(frame, rng, index=int(i))

    def sample(self, frame: Frame, rng: np.random.Generator | None = None, index: int = 0) -> dict:
        """The sample of one frame (augmented with ``rng`` when the config says so)."""
        cfg, net = self.config, self.network
        where = frame.key or "frame"
        if frame.label is None:
            raise BadInputError(where, "frame has no label image: cannot build training targets")
        N = len(frame.objects)
        if N > cfg.max_objects:
            raise BadInputError(where, f"{N} objects, more than max_objects={cfg.max_objects}")
        H, W = net.input_height, net.input_width
        class_ids = frame.class_ids
        poses = np.stack([o.T_cam_from_obj for o in frame.objects]) if N else np.zeros((0, 4, 4))
        inst_full = frame_instances(frame, poses)
        inst = resize_nearest(inst_full, width=W, height=H)
        K = resize_intrinsics(frame.K, W / frame.width, H / frame.height)
        label = np.where(inst >= 0, class_ids[np.maximum(inst, 0)] if N else 0, 0)

        rgb = frame.rgb
        if cfg.augment and rng is not None:
            if frame.background_mask is not None:
                rgb = np.where(frame.background_mask[..., None], random_background(rgb.shape[:2], rng), rgb)
            rgb = colour_jitter(rgb, rng, cfg)
        depth = np.zeros((H, W), np.float32) if frame.depth is None else resize_nearest(frame.depth, width=W, height=H)

        centres = project(K, poses[:, :3, 3]) if N else np.zeros((0, 2))
        target = center_targets(inst, class_ids, centres, poses[:, 2, 3], net.num_classes)
        boxes = visible_boxes(inst, N)
        counts = np.bincount(inst[inst >= 0], minlength=N) if N else np.zeros(0, np.int64)

        M, m = cfg.max_objects, cfg.model_points
        out_cls = np.zeros(M, np.int64)
        out_poses = np.tile(np.eye(4, dtype=np.float32), (M, 1, 1))
        out_q = np.tile(np.array([1, 0, 0, 0], np.float32), (M, 1))
        out_boxes = np.zeros((M, 4), np.float32)
        visible = np.zeros(M, bool)
        has_model = np.zeros(M, bool)
        points = np.zeros((M, m, 3), np.float32)
        for k, obj in enumerate(frame.objects):
            out_cls[k] = obj.class_id
            out_poses[k] = obj.T_cam_from_obj
            out_q[k] = matrix_to_quat(obj.T_cam_from_obj[:3, :3])
            visible[k] = counts[k] >= cfg.min_visible_pixels
            out_boxes[k] = np.nan_to_num(boxes[k])
            pts = self.model_points(obj.name)
            if pts is not None:
                points[k], has_model[k] = pts, True
        return {
            "image": network_image(rgb, net),
            "label": torch.from_numpy(label.astype(np.int64)),
            "center_target": torch.from_numpy(target),
            "depth": torch.from_numpy(np.ascontiguousarray(depth, dtype=np.float32)),
            "K": torch.from_numpy(K.astype(np.float32)),
            "n_objects": N,
            "class_ids": torch.from_numpy(out_cls),
            "poses": torch.from_numpy(out_poses),
            "quaternions": torch.from_numpy(out_q),
            "boxes": torch.from_numpy(out_boxes),
            "visible": torch.from_numpy(visible),
            "has_model": torch.from_numpy(has_model),
            "points": torch.from_numpy(points),
            "index": index,
        }
