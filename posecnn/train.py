"""Training PoseCNN: the face of the package ``posecnn.training`` (its docstring says how a run is
determined, split over processes, checkpointed and resumed, and which module holds what), re-exporting
the names the CLI, the benchmarks and the tests use."""

from __future__ import annotations

from .training.checkpoints import CHECKPOINT_FORMAT, TrainingParts, save_checkpoint
from .training.config import TrainConfig, load_train_config, lr_factor
from .training.data import SampleStream, Split, batch_rois, split_keys
from .training.distributed import Distributed, global_batch_losses, launch_env, start_distributed
from .training.loop import TrainResult, train
from .training.run_state import RESUME_CAN_CHANGE
from .training.validation import segmentation_iou, validate, validation_score

__all__ = [
    "CHECKPOINT_FORMAT", "RESUME_CAN_CHANGE", "Distributed", "SampleStream", "Split", "TrainConfig", "TrainResult",
    "TrainingParts", "batch_rois", "global_batch_losses", "launch_env", "load_train_config", "lr_factor",
    "save_checkpoint", "segmentation_iou", "split_keys", "start_distributed", "train", "validate",
    "validation_score",
]
