"""Full-state checkpoints (network, optimiser, schedule, step, config, object set, every rank's random
state), written atomically, a full disk reported as the disk's own error; the schedule of ``latest.pt``,
``step_NNNNNNN.pt`` and ``best.pt``."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from ycbvideo.atomic import atomic_path, link_or_copy_atomic
from ycbvideo.models.objects import ObjectSet
from ycbvideo.provenance import versions

from ..network import PoseCNN
from ..objectsets import checkpoint_fields
from .config import TrainConfig
from .distributed import Distributed, gather_rng
from .validation import validation_score

CHECKPOINT_FORMAT = 1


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


def save_checkpoints(folder: Path, parts: TrainingParts, step: int, cfg: TrainConfig, ddp: Distributed) -> None:
    """``latest.pt`` in ``folder`` after ``step`` steps and, where ``keep_checkpoints`` >= 0,
    ``step_NNNNNNN.pt`` (rank 0; every rank's random state gathered first, a collective: all ranks call it),
    the oldest step checkpoints beyond ``keep_checkpoints`` removed."""
    rng_ranks = gather_rng(ddp)
    if not ddp.main:
        return
    if cfg.keep_checkpoints >= 0:
        save_checkpoint(folder / f"step_{step:07d}.pt", parts, step, cfg, rng_ranks)
    save_checkpoint(folder / "latest.pt", parts, step, cfg, rng_ranks)
    if cfg.keep_checkpoints > 0:
        for old in sorted(folder.glob("step_*.pt"))[: -cfg.keep_checkpoints]:
            old.unlink()


def save_best(folder: Path, validations: list[dict], parts: TrainingParts, step: int, cfg: TrainConfig,
              ddp: Distributed, latest_step: int | None = None) -> None:
    """``folder/best.pt`` := the state after ``step`` steps where its validation (the last of
    ``validations``, val.jsonl's rows as rank 0 read them) scores higher than every earlier one after a step
    (validation_score; the first is the best so far, a tie keeps the earlier); a collective like
    save_checkpoints. Where ``latest_step`` == ``step`` (``latest.pt`` holds this very state: the
    validation changes nothing) ``best.pt`` is a hard link of it (``link_or_copy_atomic``: no second
    20 MB written; the next ``latest.pt`` replaces its own name only)."""
    rng_ranks = gather_rng(ddp)
    if not ddp.main:
        return
    if not validations or validations[-1].get("step") != step:
        return
    scores = [validation_score(r) for r in validations if r.get("step", 0) > 0]  # not the untrained network's
    if len(scores) == 1 or scores[-1] > max(scores[:-1]):
        latest = folder / "latest.pt"
        if latest_step == step and latest.is_file():
            link_or_copy_atomic(latest, folder / "best.pt")
        else:
            save_checkpoint(folder / "best.pt", parts, step, cfg, rng_ranks)
