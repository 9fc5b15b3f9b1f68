"""The run folder: its files (``config.json``, ``losses.jsonl``, ``val.jsonl``, ``checkpoints/``), set up by
rank 0 for a fresh or a resumed run, and the JSON-lines logs read, cut and appended to."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from ycbvideo.atomic import write_text_atomic
from ycbvideo.provenance import versions

from .data import RunData
from .distributed import Distributed
from .run_state import Start


@dataclass(frozen=True)
class RunFolder:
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


def prepare_run_folder(start: Start, data: RunData, ddp: Distributed) -> RunFolder:
    """The run folder, set up by rank 0: made, its logs emptied (fresh run) or cut at the resumed step,
    and config.json written (resolved config, network, object set, seed, versions, split sizes)."""
    cfg, folder = start.cfg, RunFolder(Path(start.cfg.out))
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


def read_jsonl(path: Path) -> list[dict]:
    """The rows of a JSON-lines log (none where the file does not exist)."""
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()] if path.is_file() else []


def _truncate_log(path: Path, step: int) -> None:
    """Keep the lines of a JSONL log with ``step`` <= ``step`` (a resumed run rewrites what follows)."""
    if path.is_file():
        rows = [r for r in read_jsonl(path) if r.get("step", 0) <= step]
        write_text_atomic(path, "".join(json.dumps(r) + "\n" for r in rows))


def append_row(path: Path, row: dict) -> None:
    """Append one row to a JSON-lines log."""
    with open(path, "a") as f:
        f.write(json.dumps(row) + "\n")
