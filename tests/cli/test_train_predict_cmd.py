"""``ycbv train`` and ``ycbv predict`` end to end on the tiny root; errors are one line with an exit code."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from ycbvideo.eval.predictions import read_predictions

from tests.helpers.posecnn_tiny import TINY_NET, own_root_fixture, tiny_root_fixture


tiny_root = pytest.fixture(scope="module", name="tiny_root")(tiny_root_fixture)
own_root = pytest.fixture(scope="module", name="own_root")(own_root_fixture)


def run_ycbv(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "cli.main", *args], capture_output=True, text=True)


def test_train_then_predict(tiny_root, tmp_path):
    config = tmp_path / "tiny.json"
    config.write_text(json.dumps({"network_overrides": TINY_NET, "batch_size": 2, "checkpoint_every": 2,
                                  "val_frames": 2, "data_config": {"model_points": 16, "max_objects": 4}}))
    out = tmp_path / "run"
    res = run_ycbv("train", "--data", str(tiny_root), "--out", str(out), "--config", str(config), "--steps", "2", "--quiet")
    assert res.returncode == 0, res.stderr
    assert "step 2: total loss" in res.stdout and "validation at step 2" in res.stdout
    assert len((out / "losses.jsonl").read_text().splitlines()) == 2
    res = run_ycbv("train", "--data", str(tiny_root), "--out", str(out), "--config", str(config), "--steps", "3",
                   "--resume", "--quiet")
    assert res.returncode == 0, res.stderr
    assert [json.loads(x)["step"] for x in (out / "losses.jsonl").read_text().splitlines()] == [1, 2, 3]
    keys = tmp_path / "keys.txt"
    keys.write_text("data_syn/000006\ndata_syn/000007\n")
    res = run_ycbv("predict", "--checkpoint", str(out / "checkpoints" / "latest.pt"), "--data", str(tiny_root),
                   "--out", str(tmp_path / "p.csv"), "--keys", str(keys), "--quiet")
    assert res.returncode == 0, res.stderr
    assert set(read_predictions(tmp_path / "p.csv")) <= {"data_syn/000006", "data_syn/000007"}


def test_errors_are_one_line(tmp_path):
    res = run_ycbv("train", "--data", str(tmp_path / "absent"), "--out", str(tmp_path / "o"), "--steps", "1")
    assert res.returncode == 3 and res.stderr.strip().splitlines() == [
        f"ycbv: error: {tmp_path / 'absent'}: dataset root does not exist"]
    res = run_ycbv("predict", "--checkpoint", str(tmp_path / "none.pt"), "--data", str(tmp_path), "--out", "x.jsonl")
    assert res.returncode in (2, 3) and "Traceback" not in res.stderr and res.stderr.startswith("ycbv: error:")


def test_a_set_of_other_objects_through_the_commands(own_root, tiny_root, tmp_path):
    """train on the six-object own set says its set; predict on data of another set is refused (exit 2,
    one line naming both). (Predictions on its own data: test_posecnn_predict, in-process.)"""
    out = tmp_path / "own"
    config = tmp_path / "tiny.json"
    config.write_text(json.dumps({"network_overrides": TINY_NET, "batch_size": 2, "val_frames": 0,
                                  "data_config": {"model_points": 16, "max_objects": 4}}))
    res = run_ycbv("train", "--data", str(own_root), "--out", str(out), "--config", str(config), "--steps", "1", "--quiet")
    assert res.returncode == 0, res.stderr
    assert "object set: 6 objects (1 ring, 2 plate_b, 3 tube, 5 wedge, 7 peg, 9 bolt); 10 class outputs" in res.stdout
    ckpt = out / "checkpoints" / "latest.pt"
    res = run_ycbv("predict", "--checkpoint", str(ckpt), "--data", str(tiny_root), "--out", str(tmp_path / "p.jsonl"))
    assert res.returncode == 2
    [line] = res.stderr.strip().splitlines()
    assert line.startswith(f"ycbv: error: checkpoint {ckpt} vs dataset {tiny_root}: the object sets differ")
    assert "9 bolt" in line and "21 061_foam_brick" not in line and "1 002_master_chef_can" in line
