"""Several processes (``torchrun``): this process's place in the launch, the process group, each rank's
share of the global batch's losses and the collectives the loop and the checkpoints call (random states,
barriers, per-rank counts). See ``posecnn.training`` for how a global batch is split over the ranks."""

from __future__ import annotations

import os
from dataclasses import dataclass

import torch
import torch.distributed as dist

from ycbvideo.errors import BadInputError

from ..losses import LossConfig
from .config import TrainConfig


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


def gather_rng(ddp: Distributed) -> list[dict] | None:
    """Every rank's random state (a collective: all ranks call it), or None for a single process."""
    if not ddp.active:
        return None
    mine = {"torch": torch.get_rng_state(),
            "cuda": torch.cuda.get_rng_state() if torch.cuda.is_available() and torch.cuda.is_initialized() else None}
    states: list = [None] * ddp.world
    dist.all_gather_object(states, mine)
    return states


def restore_rng(state: dict | None, ddp: Distributed, seed: int) -> None:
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


def barrier(ddp: Distributed) -> None:
    """Wait for every rank (nothing for a single process)."""
    if ddp.active:
        dist.barrier()


def rank_counts(batch: dict, targets: dict[str, torch.Tensor], ddp: Distributed, device: str) -> torch.Tensor:
    """(world, 3) float64 every rank's label pixels, sum of centre weights and RoIs of this step (a
    collective: all ranks call it)."""
    weights = targets["center_weight"].sum() if "center_weight" in targets else 3 * (targets["label"] > 0).sum()
    mine = torch.tensor([targets["label"].numel(), float(weights),
                         int((batch["visible"] & batch["has_model"]).sum())], dtype=torch.float64, device=device)
    every = [torch.zeros_like(mine) for _ in range(ddp.world)]
    dist.all_gather(every, mine)
    return torch.stack(every).cpu()
