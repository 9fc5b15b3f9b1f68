"""Where a run starts: a fresh run, or a resumed one's checkpoint read and checked, with the settings a
resume may change (``RESUME_CAN_CHANGE``) applied and every other one the checkpoint's."""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

from ycbvideo.errors import BadInputError, MissingFileError

from ..predict import read_checkpoint_state
from .checkpoints import CHECKPOINT_FORMAT
from .config import TrainConfig
from .distributed import Distributed


@dataclass(frozen=True)
class Start:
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


def resume_point(cfg: TrainConfig, ddp: Distributed, device: str, resume: bool | str | Path,
                  given: Mapping[str, Any] | None = None) -> Start:
    """What to resume from (``train``'s ``resume``): the checkpoint read and checked (format, that its
    batch splits over the processes, that ``given`` asks nothing it cannot honour); a fresh run's folder
    must hold no run."""
    out = Path(cfg.out)
    latest = out / "checkpoints" / "latest.pt"
    if not resume:
        if latest.is_file():
            raise BadInputError(latest, "the run folder already holds a run: resume it or choose another --out")
        return Start(cfg)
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
        logging.getLogger("posecnn.train").warning(  # the logger's name as before the package
            "resuming %s at step %d with its settings, except: %s", path, int(state["step"]),
            ", ".join(f"{k} {getattr(saved, k)} -> {v}" for k, v in changes.items()))
    return Start(cfg, path, state, int(state["step"]))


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
