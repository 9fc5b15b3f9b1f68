"""The training loop: ``train`` (one rank of a run; the lock of its run folder), the network and optimiser
set up or restored, one optimisation step, and the schedule of logs, checkpoints and validations."""

from __future__ import annotations

import contextlib
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import torch
import torch.distributed as dist

from ycbvideo.errors import BadInputError
from ycbvideo.models.objects import ObjectSet

from ..losses import posecnn_losses
from ..network import PoseCNN, load_vgg16_weights
from .checkpoints import TrainingParts, save_best, save_checkpoints
from .config import TrainConfig, lr_factor
from .data import RunData, batch_rois, loader, open_data
from .distributed import Distributed, barrier, global_batch_losses, rank_counts, restore_rng, start_distributed
from .run_folder import RunFolder, append_row, prepare_run_folder, read_jsonl
from .run_state import Start, resume_point
from .validation import validate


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
    (see ``posecnn.training``).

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


def conv_layout(device: str) -> torch.memory_format:
    """The memory format the training step's network weights and images take: channels-last on a CPU
    (oneDNN's convolutions and their backward run faster on it: the demo's step about 5 % shorter, steps
    interleaved on the loaded 2-core machine; the same losses to float rounding), torch's default
    elsewhere (not measured there)."""
    return torch.channels_last if torch.device(device).type == "cpu" else torch.contiguous_format


def _training_parts(start: Start, data: RunData, ddp: Distributed, device: str) -> tuple[TrainingParts, torch.nn.Module]:
    """(the network, optimiser and schedule, restored from the checkpoint where resuming, with every
    rank's random state; what the steps run: the network, or its DistributedDataParallel wrapper)."""
    cfg = start.cfg
    model = PoseCNN(data.net)
    if cfg.vgg_weights and start.state is None:
        load_vgg16_weights(model, cfg.vgg_weights, fc=data.net.fc_width == 4096)
    model.to(device, memory_format=conv_layout(device))
    opt = torch.optim.SGD(model.parameters(), lr=cfg.lr, momentum=cfg.momentum, weight_decay=cfg.weight_decay)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda s: lr_factor(s, cfg))
    if start.state is not None:
        model.load_state_dict(start.state["model"])
        opt.load_state_dict(start.state["optimizer"])
        sched.load_state_dict(start.state["scheduler"])
    restore_rng(start.state, ddp, cfg.seed)
    stepped = model
    if ddp.active:
        # the rotation head is unused on a rank whose slice has no RoIs: find_unused_parameters
        stepped = torch.nn.parallel.DistributedDataParallel(
            model, device_ids=[ddp.local_rank] if device.startswith("cuda") else None, find_unused_parameters=True)
    return TrainingParts(model, opt, sched, data.objects), stepped


@dataclass(frozen=True)
class _Run:
    """One rank's run once set up: its configuration, data, what it optimises and what the steps run (the
    network or its DistributedDataParallel wrapper), the run folder, its place among the processes and
    its device."""

    cfg: TrainConfig
    data: RunData
    parts: TrainingParts
    stepped: torch.nn.Module
    folder: RunFolder
    ddp: Distributed
    device: str


def _validate_into_log(run: _Run, step: int, latest_step: int | None = None) -> None:
    """Rank 0 appends the validation after ``step`` steps to val.jsonl (where there are validation
    frames) and keeps ``best.pt`` (after a step; a link of ``latest.pt`` where ``latest_step``, the step it
    holds, is ``step``); the other ranks wait for it."""
    data = run.data
    if data.split.val and run.ddp.main:
        append_row(run.folder.validations, {"step": step, **validate(run.parts.model, data.index, data.split.val,
                                                                     data.models, run.cfg, data.objects)})
    barrier(run.ddp)
    if step > 0 and data.split.val:
        validations = read_jsonl(run.folder.validations) if run.ddp.main else []
        save_best(run.folder.checkpoints, validations, run.parts, step, run.cfg, run.ddp, latest_step)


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
    targets = {k: batch[k].to(device) for k in ("label", "center_target", "center_weight") if k in batch}
    first, total, counts = 0, None, None
    if ddp.active:
        counts = rank_counts(batch, targets, ddp, device)
        first, total = int(counts[:ddp.rank, 2].sum()), int(counts[:, 2].sum())
    b, boxes, cls, quats, points = batch_rois(batch, rng, cfg.box_jitter, first, total)
    images = batch["image"].to(device).contiguous(memory_format=conv_layout(device))
    # one process: the centre loss computes only the channels it looks at (a DistributedDataParallel model
    # must use its parameters inside its forward, so there the branch gives its whole map)
    outputs = run.stepped(images, b.to(device), boxes.to(device), cls.to(device),
                          center_features=not ddp.active and "center_weight" not in targets)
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


def _train(cfg: TrainConfig, ddp: Distributed, device: str, *, resume: bool | str | Path, stop_after: int | None,
           progress: bool, given: Mapping[str, Any]) -> TrainResult:
    """``train`` on this rank, inside the run folder's lock: resume point, data, network, run folder, then
    the steps, each logged, with checkpoints and validations on their schedules."""
    start = resume_point(cfg, ddp, device, resume, given)
    cfg = start.cfg
    barrier(ddp)  # every rank has looked at the run folder before rank 0 writes to it
    torch.manual_seed(cfg.seed)
    data = open_data(start)
    parts, stepped = _training_parts(start, data, ddp, device)
    run = _Run(cfg, data, parts, stepped, prepare_run_folder(start, data, ddp), ddp, device)
    if start.step == 0 and start.state is None:
        _validate_into_log(run, 0)  # the untrained model's scores
    end = cfg.steps if stop_after is None else min(cfg.steps, start.step + stop_after)
    parts.model.train()
    step = start.step
    latest_step: int | None = None  # the step latest.pt was written at in this run
    t0 = time.perf_counter()
    bar = None
    if progress and ddp.main:
        from ycbvideo.progress import progress_bar

        bar = progress_bar(total=end - start.step, initial=0, desc="train", unit="step")
    with contextlib.closing(loader(start, data, ddp, end)) as batches:  # its reading thread ends with the loop
        for batch in batches:
            done = _train_step(run, batch, step)
            step += 1
            if ddp.main:
                append_row(run.folder.losses, {"step": step, "lr": done.lr, "rois": done.rois, **done.losses,
                                               "time_s": round(time.perf_counter() - t0, 3)})
            if bar is not None:
                bar.update(1)
                bar.set_postfix(loss=f"{done.losses['total']:.4f}")
            if step % cfg.checkpoint_every == 0 or step == end:
                save_checkpoints(run.folder.checkpoints, parts, step, cfg, ddp)
                latest_step = step
            if (cfg.val_every and step % cfg.val_every == 0) or step == cfg.steps:
                _validate_into_log(run, step, latest_step)
    if bar is not None:
        bar.close()
    barrier(ddp)  # rank 0's logs and checkpoints are complete
    return TrainResult(run.folder.out, step, read_jsonl(run.folder.losses), read_jsonl(run.folder.validations),
                       ddp.rank, ddp.world, data.objects)
