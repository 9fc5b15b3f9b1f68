"""A training run's settings: ``TrainConfig`` (saved in config.json and in every checkpoint), reading one
from a JSON file, and the learning-rate schedule it sets."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from ycbvideo.errors import BadInputError
from ycbvideo.models.objects import ObjectSet
from ycbvideo.validate import check_known_fields, read_json_file

from ..dataset import DataConfig
from ..hough import HoughConfig
from ..losses import LossConfig
from ..network import NetworkConfig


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
        num_workers: DataLoader worker processes; 0: the batches are read in one background thread of the
            training process, a step ahead of the network (``data.prefetched``).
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


def lr_factor(step: int, cfg: TrainConfig) -> float:
    """Learning-rate multiplier at ``step``: linear warm-up, then x lr_gamma at each milestone."""
    warm = min(1.0, (step + 1) / cfg.warmup_steps) if cfg.warmup_steps > 0 else 1.0
    passed = sum(step >= int(round(m * cfg.steps)) for m in cfg.lr_milestones)
    return warm * cfg.lr_gamma**passed
