"""A run's data: the dataset and its object set (checked against a resumed checkpoint's), the models, the
training / validation split, the deterministic stream of training samples, each rank's loader of it, and
the RoIs of a batch. See ``posecnn.training`` for which sample a step holds."""

from __future__ import annotations

import queue
import threading
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

import numpy as np
import torch

from ycbvideo.errors import BadInputError, MissingFileError
from ycbvideo.formats.open import FrameIndex, open_dataset
from ycbvideo.models.model_set import ModelSet
from ycbvideo.models.objects import ObjectSet

from ..dataset import PoseCNNDataset, mixed_keys
from ..losses import symmetric_classes
from ..network import NetworkConfig
from ..objectsets import checkpoint_objects, data_objects, require_same
from .config import TrainConfig
from .distributed import Distributed
from .run_state import Start

_Item = TypeVar("_Item")


@dataclass(frozen=True)
class Split:
    """Training and validation keys of a dataset root."""

    train_real: list[str]
    train_syn: list[str]
    val: list[str]


def split_keys(index: FrameIndex, val_frames: int) -> Split:
    """Real training frames: image_sets/train.txt where it exists, else every real frame; validation:
    the first ``val_frames`` of image_sets/val.txt where it exists, else the last ``val_frames``
    synthetic frames (or real ones where there are none), held out of training."""
    real = index.image_set("train") if "train" in index.image_sets else index.keys(real=True, syn=False)
    syn = index.syn_frames()
    if "val" in index.image_sets:
        val = index.image_set("val")[:val_frames]
    elif val_frames and len(syn) > val_frames:
        val, syn = syn[-val_frames:], syn[:-val_frames]
    elif val_frames and len(real) > val_frames:
        val, real = real[-val_frames:], real[:-val_frames]
    else:
        val = []
    held = set(val)
    return Split([k for k in real if k not in held], [k for k in syn if k not in held], val)


class SampleStream(torch.utils.data.Dataset):
    """Sample j of the run's stream (see the module docstring): item j mod L of epoch j div L."""

    def __init__(self, index: FrameIndex, split: Split, models: ModelSet, cfg: TrainConfig, net: NetworkConfig) -> None:
        self.length = len(split.train_real) + len(split.train_syn)
        if self.length == 0:
            raise BadInputError(cfg.data, "no training frames")
        self.split, self.cfg = split, cfg
        self.frames = PoseCNNDataset(index, [], models, net, cfg.data_config, cfg.seed)
        self._epoch_keys: dict[int, list[str]] = {}

    def __len__(self) -> int:
        return self.cfg.steps * self.cfg.batch_size

    def __getitem__(self, j: int) -> dict:
        epoch, item = divmod(int(j), self.length)
        if epoch not in self._epoch_keys:
            self._epoch_keys = {epoch: mixed_keys(self.split.train_real, self.split.train_syn,
                                                  self.cfg.synthetic_ratio, self.length, self.cfg.seed, epoch)}
        rng = np.random.default_rng([self.cfg.seed, epoch, item])
        frame = self.frames.index.read(self._epoch_keys[epoch][item])
        return self.frames.sample(frame, rng, index=int(j))


def batch_rois(batch: dict, rng: np.random.Generator, jitter: float, first: int = 0,
               total: int | None = None) -> tuple[torch.Tensor, ...]:
    """(batch_index, boxes, class_ids, quaternions, points) of the visible objects with models, boxes
    jittered by up to ``jitter`` of their size per side.

    ``rng`` draws the jitter of ``total`` RoIs (default: this batch's) of which this batch's are rows
    ``first ..``: a rank's slice of a global batch gets the rows a single process would give it.
    """
    use = batch["visible"] & batch["has_model"]
    b, k = torch.nonzero(use, as_tuple=True)
    boxes = batch["boxes"][b, k].clone()
    if jitter > 0 and len(boxes):
        size = torch.stack([boxes[:, 2] - boxes[:, 0], boxes[:, 3] - boxes[:, 1]] * 2, dim=1) + 1
        draws = rng.uniform(-jitter, jitter, (len(boxes) if total is None else total, 4))[first:first + len(boxes)]
        boxes += torch.from_numpy(draws.astype(np.float32)) * size
    return b, boxes, batch["class_ids"][b, k], batch["quaternions"][b, k], batch["points"][b, k]


@dataclass(frozen=True)
class RunData:
    """A run's data: the dataset, its object set, models, the training / validation split, and the
    network configuration and SLoss classes (``losses.symmetric_classes``) the set gives."""

    index: FrameIndex
    objects: ObjectSet
    models: ModelSet
    split: Split
    net: NetworkConfig
    symmetric: torch.Tensor


def open_data(start: Start) -> RunData:
    """The dataset of ``start.cfg``, its object set checked against a resumed checkpoint's."""
    cfg = start.cfg
    if not Path(cfg.data).exists():
        raise MissingFileError(cfg.data, "dataset root does not exist")
    index = open_dataset(cfg.data)
    objects = data_objects(index, cfg.loss.symmetry)
    if start.state is not None:
        require_same(checkpoint_objects(start.state, str(start.checkpoint)), str(start.checkpoint), objects, cfg.data)
    if not index.models_dir.is_dir():
        raise MissingFileError(index.models_dir, "training needs the object models (models/<name>/points.xyz)")
    models = ModelSet.load(index.models_dir, objects=objects)
    split = split_keys(index, cfg.val_frames)
    for key in split.train_real[:1] + split.train_syn[:1] + split.val[:1]:
        index.read(key)  # a corrupt dataset fails here, before anything is written into the run folder
    net = cfg.network_config(objects)
    return RunData(index, objects, models, split, net, symmetric_classes(objects, net.num_classes))


def loader(start: Start, data: RunData, ddp: Distributed, end: int) -> Iterator[dict]:
    """This rank's samples of steps ``start.step`` .. ``end`` - 1, in order (its slice of each step's batch).
    Without worker processes (``num_workers`` 0) the next batch is read in a background thread
    (``prefetched``) while the network runs on this one: the same batches in the same order. Close the
    iterator where the caller stops early (``contextlib.closing``)."""
    cfg = start.cfg
    share = cfg.batch_size // ddp.world
    lo, hi = ddp.rank * share, (ddp.rank + 1) * share
    sampler = [s * cfg.batch_size + i for s in range(start.step, end) for i in range(lo, hi)]
    batches = torch.utils.data.DataLoader(SampleStream(data.index, data.split, data.models, cfg, data.net),
                                          batch_size=share, sampler=sampler, num_workers=cfg.num_workers,
                                          persistent_workers=False,
                                          generator=torch.Generator().manual_seed(cfg.seed))  # not the global RNG
    return prefetched(batches) if cfg.num_workers == 0 else (batch for batch in batches)


_END = object()  # what the reading thread puts after the last item


def prefetched(items: Iterable[_Item], ahead: int = 1) -> Iterator[_Item]:
    """``items`` in their order, read in a background thread ahead of the caller (at most ``ahead`` items
    waiting and one being read: decoding and augmenting, in cv2 and numpy, which release the GIL, run
    beside the caller's torch work). An exception raised reading an item is raised here, at that item. Closing the generator (the
    caller's loop ends early or fails) stops the thread after the item it is reading."""
    ready: queue.Queue = queue.Queue(maxsize=max(1, ahead))
    stop = threading.Event()

    def offer(item: object) -> bool:
        """Put ``item`` in ``ready`` unless the caller has gone; True where it was put."""
        while not stop.is_set():
            try:
                ready.put(item, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def read() -> None:
        try:
            for item in items:
                if not offer((item, None)):
                    return
        except BaseException as e:  # handed to the caller, raised there
            offer((None, e))
            return
        offer((_END, None))

    reader = threading.Thread(target=read, name="ycbv-prefetch", daemon=True)
    reader.start()
    try:
        while True:
            item, error = ready.get()
            if error is not None:
                raise error
            if item is _END:
                return
            yield item
    finally:
        stop.set()
        reader.join()
