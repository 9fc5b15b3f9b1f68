"""Training PoseCNN: SGD with momentum, a step learning-rate schedule, full-state checkpoints, resume,
a log of every loss, and periodic validation (segmentation IoU and ADD-S AUC on held-out frames).

Determinism: sample j of the run (step s holds samples s B .. s B + B - 1) is item ``j mod L`` of epoch
``j div L`` (L = training frames), whose key comes from ``mixed_keys(real, synthetic, ratio, L, seed,
epoch)`` and whose augmentation from ``default_rng([seed, epoch, item])``; box jitter of step s from
``default_rng([seed, s, 17])``; dropout from torch's generator, saved in every checkpoint. So a run
resumed from a checkpoint computes the same losses as one that was never interrupted (same device).

Several processes (``torchrun --nproc_per_node N``, one per GPU, or gloo processes on a CPU): the
environment's WORLD_SIZE, RANK and LOCAL_RANK start a process group (nccl for ``cuda``, each rank on
``cuda:LOCAL_RANK``; gloo for ``cpu``) and the model is wrapped in DistributedDataParallel. The global batch
of step s is the same B samples whatever the world size; rank r takes the disjoint slice
``s B + r B/N .. s B + (r + 1) B/N - 1`` (B must be a multiple of N). Each rank's loss is its share of the
global batch's loss (the means use the global denominators: pixels, centre weights, RoIs), and the box
jitter of step s is drawn for the global batch's RoIs, each rank taking its own rows; so the gradients are
those of a single process on the global batch (up to float summation order, where the network has no
dropout: dropout masks are each rank's own draws; with ``loss.balance_classes`` each rank balances its own
slice's classes). Rank 0 alone writes the logs, the checkpoints (the unwrapped model's state dict, so a
checkpoint loads in either kind of run; every rank's random state is saved, for an exact resume with the
same world size) and runs the validations, while the others wait.

Object set: the network's outputs (segmentation classes, 3 centre channels and 4 quaternion outputs per
class) are sized by the dataset's object set (``open_dataset(data).objects``; ids may leave gaps, n =
max id + 1), the RoIs of its ADD-S objects take ShapeMatch-Loss, and the set is stored in config.json
and every checkpoint; a resumed run refuses a dataset whose set numbers its objects differently.

Run folder (``out``): ``config.json`` (resolved config, network, object set, seed, split sizes, versions),
``losses.jsonl`` (one line per step), ``val.jsonl`` (one line per validation, step 0 = untrained),
``checkpoints/step_NNNNNNN.pt`` every ``checkpoint_every`` steps and ``checkpoints/latest.pt``.
Rotation training uses the ground-truth visible boxes of the objects (jittered); Hough voting has no
gradient and is used for validation and inference.
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import torch
import torch.distributed as dist

from ycbvideo.atomic import atomic_path, write_text_atomic
from ycbvideo.errors import BadInputError, MissingFileError
from ycbvideo.eval.matching import matched_poses
from ycbvideo.eval.metrics import auc, instance_errors
from ycbvideo.formats.open import FrameIndex, open_dataset
from ycbvideo.models.model_set import ModelSet
from ycbvideo.models.objects import ObjectSet
from ycbvideo.provenance import versions
from ycbvideo.validate import check_known_fields, read_json_file

from .dataset import DataConfig, PoseCNNDataset, mixed_keys
from .hough import HoughConfig
from .losses import LossConfig, posecnn_losses, symmetric_classes
from .network import NetworkConfig, PoseCNN, load_vgg16_weights
from .objectsets import checkpoint_fields, checkpoint_objects, data_objects, require_same
from .predict import poses_of, read_checkpoint_state, run_network

CHECKPOINT_FORMAT = 1


@dataclass(frozen=True)
class TrainConfig:
    """Everything a training run depends on (saved in config.json and in every checkpoint).

    Attributes:
        data: YCB-Video root (data/ and/or data_syn/, models/) or a packed dataset (``ycbv pack``).
        out: run folder.
        network: "cpu" or "paper" (NetworkConfig.named), changed by ``network_overrides``; its
            ``num_classes`` comes from the dataset's object set.
        network_overrides: NetworkConfig fields to change, e.g. {"input_width": 160} (a
            ``num_classes`` here must equal the set's).
        steps: total optimisation steps.
        batch_size: images per step.
        lr: base learning rate; momentum, weight_decay: SGD's.
        lr_milestones: fractions of ``steps`` at which the learning rate is multiplied by ``lr_gamma``.
        warmup_steps: linear learning-rate warm-up from 0 over the first steps.
        checkpoint_every: steps between checkpoints (each updates ``latest.pt``); keep_checkpoints: which
            checkpoints stay: -1 ``latest.pt`` and ``best.pt`` only (the default: no ``step_NNNNNNN.pt``
            written), 0 every ``step_NNNNNNN.pt`` as well, N > 0 the newest N of them. ``best.pt`` is the
            checkpoint of the validation with the highest ADD-S AUC so far (segmentation IoU where no pose
            was scored), written at each validation that improves it.
        val_every: steps between validations (0 = only at the start and the end); val_frames: how many
            held-out frames (image_sets/val.txt where it exists, else the last synthetic or real frames,
            which are then not trained on).
        synthetic_ratio: fraction of training samples from data_syn.
        box_jitter: RoI boxes shifted per side by up to this fraction of the box size in training.
        vgg_weights: local ImageNet VGG16 weights (torchvision naming), or None.
        seed: of everything random.
        device: torch device.
        num_workers: DataLoader worker processes.
        data_config, loss, hough: the DataConfig, LossConfig and (validation) HoughConfig.
    """

    data: str
    out: str
    network: str = "cpu"
    network_overrides: dict = field(default_factory=dict)
    steps: int = 1000
    batch_size: int = 2
    lr: float = 0.001
    momentum: float = 0.9
    weight_decay: float = 1e-4
    lr_milestones: tuple[float, ...] = (0.7, 0.9)
    lr_gamma: float = 0.1
    warmup_steps: int = 0
    checkpoint_every: int = 100
    keep_checkpoints: int = -1
    val_every: int = 0
    val_frames: int = 20
    synthetic_ratio: float = 0.5
    box_jitter: float = 0.05
    vgg_weights: str | None = None
    seed: int = 0
    device: str = "cpu"
    num_workers: int = 0
    data_config: DataConfig = field(default_factory=DataConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    hough: HoughConfig = field(default_factory=HoughConfig)

    def __post_init__(self) -> None:
        for name in ("steps", "batch_size", "checkpoint_every"):
            if getattr(self, name) < 1:
                raise BadInputError(f"train config {name}", f"must be >= 1, got {getattr(self, name)}")
        if self.keep_checkpoints < -1:
            raise BadInputError("train config keep_checkpoints", f"must be -1 (latest and best), 0 (all) or N > 0, got {self.keep_checkpoints}")
        if self.lr <= 0 or not 0 <= self.momentum < 1:
            raise BadInputError("train config", f"need lr > 0 and momentum in [0, 1), got {self.lr}, {self.momentum}")
        NetworkConfig.named(self.network, **self.network_overrides)

    def network_config(self, objects: ObjectSet | None = None) -> NetworkConfig:
        """The network's configuration; with ``objects``, its ``num_classes`` that set's (max id + 1)."""
        if objects is None:
            return NetworkConfig.named(self.network, **self.network_overrides)
        given = self.network_overrides.get("num_classes")
        if given is not None and given != objects.num_classes:
            raise BadInputError("train config network_overrides.num_classes",
                                f"{given}, but the dataset's object set needs {objects.num_classes} (largest id "
                                f"{objects.max_id} + the background); leave it out")
        return NetworkConfig.named(self.network, **{**self.network_overrides, "num_classes": objects.num_classes})

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "TrainConfig":
        """From a plain dict (config.json, a checkpoint); nested configs as dicts; unknown keys are errors."""
        check_known_fields(cls, d, "train config")
        d = dict(d)
        nested = {"data_config": DataConfig, "loss": LossConfig, "hough": HoughConfig}
        for name, typ in nested.items():
            if isinstance(d.get(name), dict):
                check_known_fields(typ, d[name], f"train config {name}")
                d[name] = typ(**d[name])
        if "lr_milestones" in d:
            d["lr_milestones"] = tuple(d["lr_milestones"])
        try:
            return cls(**d)
        except TypeError as e:
            raise BadInputError("train config", str(e)) from None


def load_train_config(path: str | Path, **overrides: Any) -> TrainConfig:
    """A TrainConfig from a JSON file, with ``overrides`` (those not None) on top."""
    path = Path(path)
    d = read_json_file(path, "training config file")
    if not isinstance(d, dict):
        raise BadInputError(path, "expected a JSON object of training settings")
    d.update({k: v for k, v in overrides.items() if v is not None})
    return TrainConfig.from_dict(d)


# ----------------------------------------------------------------------------- data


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


# ----------------------------------------------------------------------------- validation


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


# ----------------------------------------------------------------------------- several processes


@dataclass(frozen=True)
class Distributed:
    """This process's place in a torchrun launch (world 1: a plain single-process run).

    Attributes:
        world: number of processes; rank: this one's (0 writes the files); local_rank: its GPU on this host.
        owns_group: this run started the process group (and ends it).
    """

    world: int = 1
    rank: int = 0
    local_rank: int = 0
    owns_group: bool = False

    @property
    def active(self) -> bool:
        return self.world > 1

    @property
    def main(self) -> bool:
        return self.rank == 0


def launch_env(env: dict | None = None) -> tuple[int, int, int]:
    """(WORLD_SIZE, RANK, LOCAL_RANK) as torchrun sets them; (1, 0, 0) where it did not."""
    env = os.environ if env is None else env
    try:
        world, rank = int(env.get("WORLD_SIZE", 1)), int(env.get("RANK", 0))
        local = int(env.get("LOCAL_RANK", rank))
    except ValueError:
        raise BadInputError("WORLD_SIZE / RANK / LOCAL_RANK", f"not integers: {env.get('WORLD_SIZE')!r}, "
                            f"{env.get('RANK')!r}, {env.get('LOCAL_RANK')!r}") from None
    if world < 1 or not 0 <= rank < world or local < 0:
        raise BadInputError("WORLD_SIZE / RANK / LOCAL_RANK", f"inconsistent: {world}, {rank}, {local}")
    return world, rank, local


def start_distributed(cfg: TrainConfig) -> tuple[Distributed, str]:
    """(the process group of this launch, this rank's torch device): nothing for a single process; else
    nccl with ``cuda:LOCAL_RANK`` where ``cfg.device`` is a CUDA device, gloo otherwise. A process group
    that is already running (the caller's) is used as it is."""
    world, rank, local = launch_env()
    if world == 1:
        return Distributed(), cfg.device
    if cfg.batch_size % world:
        raise BadInputError("train config batch_size", f"{cfg.batch_size} does not split over {world} processes "
                                                       "(each takes an equal slice of every step's batch)")
    device, backend = cfg.device, "gloo"
    if torch.device(cfg.device).type == "cuda":
        if not torch.cuda.is_available() or local >= torch.cuda.device_count():
            raise BadInputError("--device", f"rank {rank} needs GPU {local} (LOCAL_RANK) but torch sees "
                                            f"{torch.cuda.device_count() if torch.cuda.is_available() else 0}")
        device, backend = f"cuda:{local}", "nccl"
        torch.cuda.set_device(local)
    owns = not dist.is_initialized()
    if owns:
        dist.init_process_group(backend)
    return Distributed(world, rank, local, owns), device


def global_batch_losses(losses: dict[str, torch.Tensor], counts: torch.Tensor, rank: int,
                        cfg: LossConfig) -> dict[str, torch.Tensor]:
    """This rank's share of the global batch's losses: its means times its denominators over the global
    ones, so that the shares of all ranks sum to the loss of the global batch.

    Args:
        losses: posecnn_losses of this rank's slice.
        counts: (world, 3) per rank: label pixels, sum of the centre weights, RoIs.
        rank: this rank.
    """
    own, glob = counts[rank], counts.sum(0)
    share = {
        "semantic": losses["semantic"] * float(own[0] / glob[0]),
        "center": losses["center"] * float(own[1].clamp_min(1.0) / glob[1].clamp_min(1.0)),
        "rotation": losses["rotation"] * float(own[2] / glob[2].clamp_min(1.0)),
    }
    share["total"] = (cfg.semantic_weight * share["semantic"] + cfg.center_weight * share["center"]
                      + cfg.rotation_weight * share["rotation"])
    return share


def _gather_rng(ddp: Distributed) -> list[dict] | None:
    """Every rank's random state (a collective: all ranks call it), or None for a single process."""
    if not ddp.active:
        return None
    mine = {"torch": torch.get_rng_state(),
            "cuda": torch.cuda.get_rng_state() if torch.cuda.is_available() and torch.cuda.is_initialized() else None}
    states: list = [None] * ddp.world
    dist.all_gather_object(states, mine)
    return states


def _restore_rng(state: dict | None, ddp: Distributed, seed: int) -> None:
    """The random state of this rank: from the checkpoint (its own where it was saved with this world
    size; rank 0 takes the single-process state), else each rank > 0 from its own seed."""
    rank_seed = seed + 1_000_003 * ddp.rank
    if state is None:
        if ddp.rank > 0:
            torch.manual_seed(rank_seed)
        return
    ranks = state.get("rng_ranks")
    if ddp.active and ranks and len(ranks) == ddp.world:
        torch.set_rng_state(ranks[ddp.rank]["torch"])
        if ranks[ddp.rank]["cuda"] is not None and torch.cuda.is_available():
            torch.cuda.set_rng_state(ranks[ddp.rank]["cuda"])
    elif ddp.rank == 0:
        torch.set_rng_state(state["torch_rng"])
        if "cuda_rng" in state and torch.cuda.is_available() and not ddp.active:
            torch.cuda.set_rng_state_all(state["cuda_rng"])
    else:
        torch.manual_seed(rank_seed)


# ----------------------------------------------------------------------------- checkpoints


def lr_factor(step: int, cfg: TrainConfig) -> float:
    """Learning-rate multiplier at ``step``: linear warm-up, then x lr_gamma at each milestone."""
    warm = min(1.0, (step + 1) / cfg.warmup_steps) if cfg.warmup_steps > 0 else 1.0
    passed = sum(step >= int(round(m * cfg.steps)) for m in cfg.lr_milestones)
    return warm * cfg.lr_gamma**passed


@dataclass(frozen=True)
class TrainingParts:
    """What a run optimises: the network (unwrapped, no DistributedDataParallel), its optimiser and
    learning-rate schedule, and the object set its outputs are indexed by (None: not stored)."""

    model: PoseCNN
    opt: torch.optim.Optimizer
    sched: torch.optim.lr_scheduler.LRScheduler
    objects: ObjectSet | None = None


def save_checkpoint(path: Path, parts: TrainingParts, step: int, cfg: TrainConfig,
                    rng_ranks: list[dict] | None = None) -> None:
    """Write the full training state after ``step`` steps (atomically); ``rng_ranks`` every rank's random
    state in a run of several processes; the object set as ``objectsets.checkpoint_fields``."""
    state = {
        "format": CHECKPOINT_FORMAT, "step": step, "config": cfg.to_dict(), "network": parts.model.config.to_dict(),
        **(checkpoint_fields(parts.objects) if parts.objects is not None else {}),
        "model": parts.model.state_dict(), "optimizer": parts.opt.state_dict(), "scheduler": parts.sched.state_dict(),
        "torch_rng": torch.get_rng_state(), "versions": versions(),
    }
    if torch.cuda.is_available():
        state["cuda_rng"] = torch.cuda.get_rng_state_all()
    if rng_ranks is not None:
        state["rng_ranks"] = rng_ranks
        state["world_size"] = len(rng_ranks)
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        sink = _KeptErrors(f)
        try:
            torch.save(state, sink)
        except RuntimeError:
            if sink.error is None:
                raise
            raise sink.error from None  # the disk's own error (a full disk: ENOSPC), not torch's "unexpected pos"


class _KeptErrors:
    """A binary file whose write errors are kept: torch.save turns an OSError of its writer (a full disk)
    into a RuntimeError that names neither the file nor the cause."""

    def __init__(self, f: Any) -> None:
        self.f, self.error = f, None

    def write(self, data: bytes) -> int:
        try:
            return self.f.write(data)
        except OSError as e:
            self.error = e
            raise

    def flush(self) -> None:
        self.f.flush()


def _read_jsonl(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()] if path.is_file() else []


def _truncate_log(path: Path, step: int) -> None:
    """Keep the lines of a JSONL log with ``step`` <= ``step`` (a resumed run rewrites what follows)."""
    if path.is_file():
        rows = [r for r in _read_jsonl(path) if r.get("step", 0) <= step]
        write_text_atomic(path, "".join(json.dumps(r) + "\n" for r in rows))


def _append(path: Path, row: dict) -> None:
    with open(path, "a") as f:
        f.write(json.dumps(row) + "\n")


# ----------------------------------------------------------------------------- the loop


@dataclass
class TrainResult:
    """What a run did: the run folder, the last step, the losses logged and the validations; ``rank`` and
    ``world``: this process's place in a run of several processes (0 and 1 for a single one); ``objects``:
    the object set it trained on."""

    out: Path
    step: int
    losses: list[dict]
    validations: list[dict]
    rank: int = 0
    world: int = 1
    objects: ObjectSet | None = None


def train(cfg: TrainConfig, resume: bool | str | Path = False, stop_after: int | None = None,
          progress: bool = False, given: Mapping[str, Any] | None = None) -> TrainResult:
    """Train (or resume training) PoseCNN as ``cfg`` says; under torchrun, one rank of a data-parallel run
    (see the module docstring).

    Args:
        resume: False: start fresh (the run folder must hold no checkpoint); True: continue from
            ``out/checkpoints/latest.pt``; a path: continue from that checkpoint. A resumed run keeps
            the checkpoint's configuration except ``steps``.
        stop_after: stop after this many steps in this call (for tests and time-boxed runs); the run can
            be resumed.
        given: the TrainConfig fields the user set explicitly (name -> value; the loss's symmetry as
            "symmetry"). Resuming, those of ``RESUME_CAN_CHANGE`` are applied (and logged); any other that
            differs from the checkpoint's is refused (BadInputError naming the option), since the resumed run
            continues the checkpoint's run exactly.
    Returns:
        TrainResult (on every rank, read from rank 0's logs).
    """
    import contextlib

    from ycbvideo.resume import output_lock

    ddp, device = start_distributed(cfg)
    try:
        # one run per run folder: rank 0 holds its lock (a second `ycbv train` on it stops naming the PID)
        with output_lock(cfg.out, "ycbv train") if ddp.main else contextlib.nullcontext():
            return _train(cfg, ddp, device, resume=resume, stop_after=stop_after, progress=progress,
                          given=given or {})
    finally:
        if ddp.owns_group:
            dist.destroy_process_group()


@dataclass(frozen=True)
class _Start:
    """Where a run starts: its configuration (a resumed run's is the checkpoint's, with this call's
    ``steps``, ``out``, ``data``, ``device`` and ``num_workers``), the checkpoint resumed from (its path
    and state; None for a fresh run) and the steps already done."""

    cfg: TrainConfig
    checkpoint: Path | None = None
    state: dict | None = None
    step: int = 0


#: What a resumed run takes from this call rather than from its checkpoint (where given): where and how
#: long it runs, and how often it saves and validates. Every other setting is the checkpoint's.
RESUME_CAN_CHANGE = ("steps", "out", "data", "device", "num_workers", "checkpoint_every", "val_every", "keep_checkpoints")


def _resume_point(cfg: TrainConfig, ddp: Distributed, device: str, resume: bool | str | Path,
                  given: Mapping[str, Any] | None = None) -> _Start:
    """What to resume from (``train``'s ``resume``): the checkpoint read and checked (format, that its
    batch splits over the processes, that ``given`` asks nothing it cannot honour); a fresh run's folder
    must hold no run."""
    out = Path(cfg.out)
    latest = out / "checkpoints" / "latest.pt"
    if not resume:
        if latest.is_file():
            raise BadInputError(latest, "the run folder already holds a run: resume it or choose another --out")
        return _Start(cfg)
    path = latest if resume is True else Path(resume)
    if not path.is_file():
        raise MissingFileError(path, "no checkpoint to resume from")
    state = read_checkpoint_state(path, device)
    if state.get("format") != CHECKPOINT_FORMAT:
        raise BadInputError(path, f"checkpoint format {state.get('format')} is not {CHECKPOINT_FORMAT}")
    saved = TrainConfig.from_dict(state["config"])
    changes = _resume_changes(saved, cfg, given or {}, path)
    cfg = TrainConfig.from_dict({**saved.to_dict(), "steps": cfg.steps, "out": str(out), "data": cfg.data,
                                 "device": cfg.device, "num_workers": cfg.num_workers, **changes})
    if cfg.batch_size % ddp.world:
        raise BadInputError(path, f"the run's batch size {cfg.batch_size} does not split over {ddp.world} processes")
    if changes and ddp.main:
        import logging

        logging.getLogger(__name__).warning(
            "resuming %s at step %d with its settings, except: %s", path, int(state["step"]),
            ", ".join(f"{k} {getattr(saved, k)} -> {v}" for k, v in changes.items()))
    return _Start(cfg, path, state, int(state["step"]))


def _resume_changes(saved: TrainConfig, cfg: TrainConfig, given: Mapping[str, Any], path: Path) -> dict[str, Any]:
    """The settings of RESUME_CAN_CHANGE that ``given`` changes (name -> new value; steps, out, data, device
    and workers are always this call's); a BadInputError naming the option (``--lr``) for any other given
    setting that differs from the checkpoint's."""
    saved_d = {**saved.to_dict(), "symmetry": saved.loss.symmetry}
    fields = {k: v for k, v in given.items() if k != "symmetry"}
    asked_d = {**TrainConfig.from_dict({**saved.to_dict(), **fields}).to_dict(),  # nested settings resolved
               "symmetry": given.get("symmetry", saved.loss.symmetry)}
    refused = [k for k in given if k not in RESUME_CAN_CHANGE and asked_d[k] != saved_d[k]]
    if refused:
        asked = "; ".join(f"--{k.replace('_', '-')} {asked_d[k]} (the run's: {saved_d[k]})" for k in refused)
        raise BadInputError(f"--{refused[0].replace('_', '-')}", f"a resumed run continues {path} with its own settings, "
                                                                 f"so it cannot take {asked}; leave the option out, or "
                                                                 "start a new run in another --out")
    return {k: asked_d[k] for k in ("checkpoint_every", "val_every", "keep_checkpoints")
            if k in given and asked_d[k] != saved_d[k]}


@dataclass(frozen=True)
class _Data:
    """A run's data: the dataset, its object set, models, the training / validation split, and the
    network configuration and SLoss classes (``losses.symmetric_classes``) the set gives."""

    index: FrameIndex
    objects: ObjectSet
    models: ModelSet
    split: Split
    net: NetworkConfig
    symmetric: torch.Tensor


def _open_data(start: _Start) -> _Data:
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
    return _Data(index, objects, models, split, net, symmetric_classes(objects, net.num_classes))


def _training_parts(start: _Start, data: _Data, ddp: Distributed, device: str) -> tuple[TrainingParts, torch.nn.Module]:
    """(the network, optimiser and schedule, restored from the checkpoint where resuming, with every
    rank's random state; what the steps run: the network, or its DistributedDataParallel wrapper)."""
    cfg = start.cfg
    model = PoseCNN(data.net)
    if cfg.vgg_weights and start.state is None:
        load_vgg16_weights(model, cfg.vgg_weights, fc=data.net.fc_width == 4096)
    model.to(device)
    opt = torch.optim.SGD(model.parameters(), lr=cfg.lr, momentum=cfg.momentum, weight_decay=cfg.weight_decay)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda s: lr_factor(s, cfg))
    if start.state is not None:
        model.load_state_dict(start.state["model"])
        opt.load_state_dict(start.state["optimizer"])
        sched.load_state_dict(start.state["scheduler"])
    _restore_rng(start.state, ddp, cfg.seed)
    stepped = model
    if ddp.active:
        # the rotation head is unused on a rank whose slice has no RoIs: find_unused_parameters
        stepped = torch.nn.parallel.DistributedDataParallel(
            model, device_ids=[ddp.local_rank] if device.startswith("cuda") else None, find_unused_parameters=True)
    return TrainingParts(model, opt, sched, data.objects), stepped


@dataclass(frozen=True)
class _RunFolder:
    """The files of a run folder: ``checkpoints/``, ``losses.jsonl``, ``val.jsonl`` (``config.json`` beside them)."""

    out: Path

    @property
    def checkpoints(self) -> Path:
        return self.out / "checkpoints"

    @property
    def losses(self) -> Path:
        return self.out / "losses.jsonl"

    @property
    def validations(self) -> Path:
        return self.out / "val.jsonl"


def _prepare_run_folder(start: _Start, data: _Data, ddp: Distributed) -> _RunFolder:
    """The run folder, set up by rank 0: made, its logs emptied (fresh run) or cut at the resumed step,
    and config.json written (resolved config, network, object set, seed, versions, split sizes)."""
    cfg, folder = start.cfg, _RunFolder(Path(start.cfg.out))
    if not ddp.main:
        return folder
    folder.out.mkdir(parents=True, exist_ok=True)
    for log in (folder.losses, folder.validations):
        if start.state is None:
            log.unlink(missing_ok=True)
        else:
            _truncate_log(log, start.step)
    split = data.split
    write_text_atomic(folder.out / "config.json", json.dumps({
        "config": cfg.to_dict(), "network": data.net.to_dict(), "objects": data.objects.to_json(),
        "objects_identity": data.objects.identity(), "seed": cfg.seed, "versions": versions(),
        "split": {"train_real": len(split.train_real), "train_syn": len(split.train_syn), "val": len(split.val)},
        "resumed_from_step": start.step, "world_size": ddp.world}, indent=2) + "\n")
    return folder


@dataclass(frozen=True)
class _Run:
    """One rank's run once set up: its configuration, data, what it optimises and what the steps run (the
    network or its DistributedDataParallel wrapper), the run folder, its place among the processes and
    its device."""

    cfg: TrainConfig
    data: _Data
    parts: TrainingParts
    stepped: torch.nn.Module
    folder: _RunFolder
    ddp: Distributed
    device: str


def _barrier(ddp: Distributed) -> None:
    if ddp.active:
        dist.barrier()


def _validate_into_log(run: _Run, step: int) -> None:
    """Rank 0 appends the validation after ``step`` steps to val.jsonl (where there are validation
    frames) and keeps ``best.pt`` (after a step); the other ranks wait for it."""
    data = run.data
    if data.split.val and run.ddp.main:
        _append(run.folder.validations, {"step": step, **validate(run.parts.model, data.index, data.split.val,
                                                                    data.models, run.cfg, data.objects)})
    _barrier(run.ddp)
    if step > 0 and data.split.val:
        _save_best(run, step)


def _loader(start: _Start, data: _Data, ddp: Distributed, end: int) -> torch.utils.data.DataLoader:
    """This rank's samples of steps ``start.step`` .. ``end`` - 1, in order (its slice of each step's batch)."""
    cfg = start.cfg
    share = cfg.batch_size // ddp.world
    lo, hi = ddp.rank * share, (ddp.rank + 1) * share
    sampler = [s * cfg.batch_size + i for s in range(start.step, end) for i in range(lo, hi)]
    return torch.utils.data.DataLoader(SampleStream(data.index, data.split, data.models, cfg, data.net),
                                       batch_size=share, sampler=sampler, num_workers=cfg.num_workers,
                                       persistent_workers=False,
                                       generator=torch.Generator().manual_seed(cfg.seed))  # not the global RNG


def _rank_counts(batch: dict, targets: dict[str, torch.Tensor], ddp: Distributed, device: str) -> torch.Tensor:
    """(world, 3) float64 every rank's label pixels, sum of centre weights and RoIs of this step (a
    collective: all ranks call it)."""
    mine = torch.tensor([targets["label"].numel(), float(targets["center_weight"].sum()),
                         int((batch["visible"] & batch["has_model"]).sum())], dtype=torch.float64, device=device)
    every = [torch.zeros_like(mine) for _ in range(ddp.world)]
    dist.all_gather(every, mine)
    return torch.stack(every).cpu()


@dataclass(frozen=True)
class _Stepped:
    """One optimisation step's record: the global batch's losses, its RoIs and the learning rate used."""

    losses: dict[str, float]
    rois: int
    lr: float


def _train_step(run: _Run, batch: dict, step: int) -> _Stepped:
    """Step ``step`` + 1 on this rank's ``batch``: RoIs (box jitter of step ``step``), forward, losses,
    backward, SGD and schedule steps. With several ranks each takes its share of the global batch's loss
    (``global_batch_losses``) and the losses logged are the global batch's. A loss that is not finite is
    an error."""
    cfg, ddp, device, parts = run.cfg, run.ddp, run.device, run.parts
    rng = np.random.default_rng([cfg.seed, step, 17])
    targets = {k: batch[k].to(device) for k in ("label", "center_target", "center_weight")}
    first, total, counts = 0, None, None
    if ddp.active:
        counts = _rank_counts(batch, targets, ddp, device)
        first, total = int(counts[:ddp.rank, 2].sum()), int(counts[:, 2].sum())
    b, boxes, cls, quats, points = batch_rois(batch, rng, cfg.box_jitter, first, total)
    outputs = run.stepped(batch["image"].to(device), b.to(device), boxes.to(device), cls.to(device))
    losses = posecnn_losses(outputs, targets, cls.to(device), quats.to(device), points.to(device), cfg.loss,
                            run.data.symmetric)
    rois = len(cls)
    if ddp.active:
        losses = global_batch_losses(losses, counts, ddp.rank, cfg.loss)
        logged = torch.stack([losses[k].detach() for k in losses])
        dist.all_reduce(logged)  # the shares sum to the global batch's losses
        logged_losses = dict(zip(losses, logged.tolist()))
        backward = losses["total"] * ddp.world  # DistributedDataParallel averages the ranks' gradients
        rois = total
    else:
        logged_losses = {k: float(v.detach()) for k, v in losses.items()}
        backward = losses["total"]
    if not math.isfinite(logged_losses["total"]):
        raise BadInputError(f"step {step + 1}", f"loss is not finite ({logged_losses['total']}); lower --lr")
    parts.opt.zero_grad(set_to_none=True)
    backward.backward()
    lr = parts.opt.param_groups[0]["lr"]
    parts.opt.step()
    parts.sched.step()
    return _Stepped(logged_losses, int(rois), lr)


def _save_checkpoints(run: _Run, step: int) -> None:
    """``latest.pt`` after ``step`` steps and, where ``keep_checkpoints`` >= 0, ``step_NNNNNNN.pt`` (rank 0;
    every rank's random state gathered first), the oldest step checkpoints beyond ``keep_checkpoints`` removed."""
    rng_ranks = _gather_rng(run.ddp)
    if not run.ddp.main:
        return
    folder = run.folder.checkpoints
    if run.cfg.keep_checkpoints >= 0:
        save_checkpoint(folder / f"step_{step:07d}.pt", run.parts, step, run.cfg, rng_ranks)
    save_checkpoint(folder / "latest.pt", run.parts, step, run.cfg, rng_ranks)
    if run.cfg.keep_checkpoints > 0:
        for old in sorted(folder.glob("step_*.pt"))[: -run.cfg.keep_checkpoints]:
            old.unlink()


def validation_score(row: dict) -> float:
    """What ``best.pt`` ranks validations by: ADD-S AUC (percent) where poses were scored, else the
    segmentation IoU minus 100 (so that any pose score ranks above a run's IoU-only rows); NaN ranks last."""
    adds = row.get("adds_auc")
    if adds is not None and math.isfinite(adds):
        return float(adds)
    iou = row.get("seg_iou", float("nan"))
    return float(iou) - 100.0 if math.isfinite(iou) else -math.inf


def _save_best(run: _Run, step: int) -> None:
    """``best.pt`` := the state after ``step`` steps where its validation (the last line of val.jsonl)
    scores higher than every earlier one after a step (validation_score; the first is the best so far, a
    tie keeps the earlier); a collective like _save_checkpoints."""
    rng_ranks = _gather_rng(run.ddp)
    if not run.ddp.main:
        return
    rows = _read_jsonl(run.folder.validations)
    if not rows or rows[-1].get("step") != step:
        return
    scores = [validation_score(r) for r in rows if r.get("step", 0) > 0]  # not the untrained network's
    if len(scores) == 1 or scores[-1] > max(scores[:-1]):
        save_checkpoint(run.folder.checkpoints / "best.pt", run.parts, step, run.cfg, rng_ranks)


def _train(cfg: TrainConfig, ddp: Distributed, device: str, *, resume: bool | str | Path, stop_after: int | None,
           progress: bool, given: Mapping[str, Any]) -> TrainResult:
    """``train`` on this rank, inside the run folder's lock: resume point, data, network, run folder, then
    the steps, each logged, with checkpoints and validations on their schedules."""
    start = _resume_point(cfg, ddp, device, resume, given)
    cfg = start.cfg
    _barrier(ddp)  # every rank has looked at the run folder before rank 0 writes to it
    torch.manual_seed(cfg.seed)
    data = _open_data(start)
    parts, stepped = _training_parts(start, data, ddp, device)
    run = _Run(cfg, data, parts, stepped, _prepare_run_folder(start, data, ddp), ddp, device)
    if start.step == 0 and start.state is None:
        _validate_into_log(run, 0)  # the untrained model's scores
    end = cfg.steps if stop_after is None else min(cfg.steps, start.step + stop_after)
    loader = _loader(start, data, ddp, end)
    parts.model.train()
    step = start.step
    t0 = time.perf_counter()
    bar = None
    if progress and ddp.main:
        from ycbvideo.progress import progress_bar

        bar = progress_bar(total=end - start.step, initial=0, unit="step")
    for batch in loader:
        done = _train_step(run, batch, step)
        step += 1
        if ddp.main:
            _append(run.folder.losses, {"step": step, "lr": done.lr, "rois": done.rois, **done.losses,
                                    "time_s": round(time.perf_counter() - t0, 3)})
        if bar is not None:
            bar.update(1)
            bar.set_postfix(loss=f"{done.losses['total']:.4f}")
        if step % cfg.checkpoint_every == 0 or step == end:
            _save_checkpoints(run, step)
        if (cfg.val_every and step % cfg.val_every == 0) or step == cfg.steps:
            _validate_into_log(run, step)
    if bar is not None:
        bar.close()
    _barrier(ddp)  # rank 0's logs and checkpoints are complete
    return TrainResult(run.folder.out, step, _read_jsonl(run.folder.losses), _read_jsonl(run.folder.validations),
                       ddp.rank, ddp.world, data.objects)
