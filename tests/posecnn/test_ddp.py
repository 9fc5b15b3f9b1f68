"""Data-parallel training: ``ycbv train`` under torchrun with two gloo processes on the CPU computes the
losses of one process on the same global batch, writes each log line and checkpoint once, and its
checkpoint continues in a single process on the same trajectory; a rank whose slice has no RoI (and so
leaves the rotation head unused) does not stop the run.

The network has no batch norm (nothing per-rank but dropout), so with ``fc_dropout`` 0 the two runs
compute the same gradients: each rank's loss is its share of the global batch's means and the box jitter
is drawn for the global batch; they differ only by float summation order (all-reduce of the gradients).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
import torch

from posecnn.network import NetworkConfig, PoseCNN
from posecnn.train import Distributed, global_batch_losses, launch_env, train
from ycbvideo.errors import BadInputError

from tests.helpers.posecnn_tiny import TINY_NET, write_tiny_root

LOSSES = ("semantic", "center", "rotation", "total")


def torchrun(nproc: int, *args: str) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("WORLD_SIZE", "RANK", "LOCAL_RANK", "MASTER_ADDR", "MASTER_PORT")}
    env["OMP_NUM_THREADS"] = "1"
    return subprocess.run([sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", str(nproc),
                           "-m", "cli.main", *args], capture_output=True, text=True, env=env, timeout=300)


def run_two(tiny_config, root, out, **changes) -> list[dict]:
    """``ycbv train`` on two gloo processes with the config of ``tiny_config(root, out, **changes)``: the
    rows of its losses.jsonl."""
    config = out.parent / f"{out.name}.json"
    config.write_text(json.dumps(tiny_config(root, out, **changes).to_dict()))
    res = torchrun(2, "train", "--data", str(root), "--out", str(out), "--config", str(config), "--quiet")
    assert res.returncode == 0, res.stderr[-3000:]
    assert res.stdout.count(f"step {changes['steps']}: total loss") == 1 and "(2 processes)" in res.stdout, res.stdout
    return [json.loads(x) for x in (out / "losses.jsonl").read_text().splitlines()]


def assert_same_losses(one: list[dict], two: list[dict]) -> None:
    assert [r["step"] for r in one] == [r["step"] for r in two]
    for a, b in zip(one, two, strict=True):
        assert a["rois"] == b["rois"] and a["lr"] == b["lr"]
        for k in LOSSES:
            assert b[k] == pytest.approx(a[k], rel=1e-5, abs=1e-7), (a["step"], k)


def test_two_gloo_processes_train_like_one(tiny_root, tiny_config, tmp_path):
    common = dict(network_overrides={**TINY_NET, "fc_dropout": 0.0}, batch_size=4, lr_milestones=(), checkpoint_every=2,
                  keep_checkpoints=0)
    one = train(tiny_config(tiny_root, tmp_path / "one", steps=6, **common))
    two = tmp_path / "two"
    rows = run_two(tiny_config, tiny_root, two, steps=4, **common)

    # rank 0 alone logs: one line a step, the global batch's losses and RoIs
    assert [r["step"] for r in rows] == [1, 2, 3, 4] and all(r["rois"] > 0 for r in rows)
    assert_same_losses(one.losses[:4], rows)
    vals = [json.loads(x) for x in (two / "val.jsonl").read_text().splitlines()]
    assert [v["step"] for v in vals] == [0, 4]
    assert vals[0]["seg_iou"] == pytest.approx(one.validations[0]["seg_iou"])  # the same initial weights
    assert json.loads((two / "config.json").read_text())["world_size"] == 2

    # checkpoints once, of the unwrapped model (no "module." prefix), with every rank's random state
    assert sorted(p.name for p in (two / "checkpoints").iterdir()) == ["best.pt", "latest.pt", "step_0000002.pt",
                                                                        "step_0000004.pt"]
    state = torch.load(two / "checkpoints" / "latest.pt", weights_only=False)
    assert state["step"] == 4 and state["world_size"] == 2 and len(state["rng_ranks"]) == 2
    model = PoseCNN(NetworkConfig.from_dict(state["network"]))
    model.load_state_dict(state["model"])  # strict
    ref = torch.load(tmp_path / "one" / "checkpoints" / "step_0000004.pt", weights_only=False)["model"]
    for k, v in state["model"].items():
        assert torch.allclose(v, ref[k], rtol=1e-4, atol=1e-6), k

    # the DDP checkpoint continues in a single process, on the single process's trajectory
    resumed = train(tiny_config(tiny_root, two, steps=6, **common), resume=True)
    assert [r["step"] for r in resumed.losses] == [1, 2, 3, 4, 5, 6] and resumed.world == 1
    assert_same_losses(one.losses[4:], resumed.losses[4:])


def test_a_rank_without_rois(tiny_config, tmp_path):
    """Frames 0-2 have no objects: in most steps one of the two ranks (one image each) has no RoI and
    does not use the rotation head; the run still matches a single process."""
    import imageio.v2 as iio

    root = write_tiny_root(tmp_path / "root")
    for i in range(3):
        path = root / "data_syn" / f"{i:06d}-label.png"
        iio.imwrite(path, np.zeros_like(iio.imread(path)))
    common = dict(network_overrides={**TINY_NET, "fc_dropout": 0.0}, batch_size=2, steps=4, lr_milestones=(),
                  checkpoint_every=4, val_frames=0)
    one = train(tiny_config(root, tmp_path / "one", **common))
    rows = run_two(tiny_config, root, tmp_path / "two", **common)
    assert any(r["rois"] == 2 for r in rows)  # one image of the two with objects
    assert_same_losses(one.losses, rows)


def test_global_batch_losses_sum_to_the_global_means():
    # two ranks: 100 and 100 pixels, centre weights 10 and 30, 1 and 3 RoIs
    counts = torch.tensor([[100.0, 10.0, 1.0], [100.0, 30.0, 3.0]], dtype=torch.float64)
    per_rank = [{"semantic": torch.tensor(2.0), "center": torch.tensor(1.0), "rotation": torch.tensor(0.4)},
                {"semantic": torch.tensor(4.0), "center": torch.tensor(3.0), "rotation": torch.tensor(0.2)}]
    from posecnn.losses import LossConfig

    cfg = LossConfig(rotation_weight=2.0)
    shares = [global_batch_losses({**x, "total": x["semantic"]}, counts, r, cfg) for r, x in enumerate(per_rank)]
    total = {k: float(sum(s[k] for s in shares)) for k in LOSSES}
    assert total["semantic"] == pytest.approx(3.0)  # equal pixel counts: the mean of the means
    assert total["center"] == pytest.approx((1.0 * 10 + 3.0 * 30) / 40)  # weighted by the centre weights
    assert total["rotation"] == pytest.approx((0.4 * 1 + 0.2 * 3) / 4)  # by the RoIs
    assert total["total"] == pytest.approx(total["semantic"] + total["center"] + 2.0 * total["rotation"])


def test_launch_env():
    assert launch_env({}) == (1, 0, 0)
    assert launch_env({"WORLD_SIZE": "4", "RANK": "3", "LOCAL_RANK": "1"}) == (4, 3, 1)
    with pytest.raises(BadInputError, match="inconsistent"):
        launch_env({"WORLD_SIZE": "2", "RANK": "2"})
    with pytest.raises(BadInputError, match="not integers"):
        launch_env({"WORLD_SIZE": "two"})
    assert not Distributed().active and Distributed().main and Distributed(world=2, rank=1).active


def test_batch_must_split_over_the_processes(tiny_root, tiny_config, tmp_path, monkeypatch):
    monkeypatch.setenv("WORLD_SIZE", "2")
    monkeypatch.setenv("RANK", "0")
    with pytest.raises(BadInputError, match="does not split over 2 processes"):
        train(tiny_config(tiny_root, tmp_path / "odd", batch_size=3))
