"""``ycbv train`` when things go wrong (issue 24): a checkpoint that does not fit on the disk, a resume
asked to change what it cannot honour, a corrupt dataset; each one line with its exit code, nothing
half-written left behind."""

from __future__ import annotations

import errno
import io
import json

import pytest

from tests.helpers.cli_runs import run
from tests.helpers.posecnn_tiny import TINY_NET


def tiny_args(data, out, *more):
    return ["train", "--data", str(data), "--out", str(out), "--config", str(out.parent / "tiny.json"), "--quiet", *more]


@pytest.fixture()
def tiny_json(tmp_path):
    (tmp_path / "tiny.json").write_text(json.dumps({"network_overrides": TINY_NET, "batch_size": 2, "val_frames": 2,
                                                    "data_config": {"model_points": 16, "max_objects": 4}}))


class _FullDisk(io.FileIO):
    """A file on a disk with 1,000 bytes free (a fake ENOSPC writer)."""

    def write(self, data):
        if self.tell() + len(data) > 1000:
            raise OSError(errno.ENOSPC, "No space left on device")
        return super().write(data)


def test_a_checkpoint_that_does_not_fit_is_one_line_and_a_rerun_resumes(tiny_root, tiny_json, tmp_path, capsys, monkeypatch):
    import posecnn.training.checkpoints as train_mod  # where save_checkpoint opens its file

    out = tmp_path / "run"
    assert run(tiny_args(tiny_root, out, "--steps", "2", "--checkpoint-every", "2"), capsys)[0] == 0
    before = (out / "checkpoints" / "latest.pt").read_bytes()
    import builtins

    monkeypatch.setattr(train_mod, "open", lambda path, mode="r", **kw: _FullDisk(path, "w") if mode == "wb"
                        else builtins.open(path, mode, **kw), raising=False)  # the checkpoints' writes
    code, _, err = run(tiny_args(tiny_root, out, "--steps", "4", "--resume"), capsys)
    lines = err.strip().splitlines()
    assert code == 5 and len(lines) == 1 and "Traceback" not in err, err
    assert f"{out / 'checkpoints' / 'latest.pt'}: no space left on the device (" in lines[0] and " free" in lines[0]
    # nothing truncated: the previous latest.pt whole, no temporary file
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == ["best.pt", "latest.pt"]
    assert (out / "checkpoints" / "latest.pt").read_bytes() == before
    monkeypatch.undo()  # space freed: the rerun completes
    code, stdout, err = run(tiny_args(tiny_root, out, "--steps", "4", "--resume"), capsys)
    assert code == 0 and "step 4: total loss" in stdout, err
    assert [json.loads(x)["step"] for x in (out / "losses.jsonl").read_text().splitlines()] == [1, 2, 3, 4]


def test_a_resume_refuses_settings_it_cannot_honour_and_says_what_it_applies(tiny_root, tiny_json, tmp_path, capsys):
    out = tmp_path / "run"
    assert run(tiny_args(tiny_root, out, "--steps", "2", "--lr", "0.01"), capsys)[0] == 0
    config = (out / "config.json").read_bytes()
    code, _, err = run(tiny_args(tiny_root, out, "--steps", "3", "--resume", "--lr", "0.5"), capsys)
    assert code == 2 and err.strip().splitlines() == [err.strip()] and err.startswith("ycbv: error: --lr: "), err
    assert "--lr 0.5 (the run's: 0.01)" in err and "another --out" in err
    assert (out / "config.json").read_bytes() == config  # nothing rewritten
    # the same value as the run's is no change; scheduling options are applied and said
    code, _, err = run(tiny_args(tiny_root, out, "--steps", "3", "--resume", "--lr", "0.01", "--checkpoint-every", "1",
                                 "--keep-checkpoints", "all"), capsys)
    assert code == 0, err
    assert "except: checkpoint_every 100 -> 1, keep_checkpoints -1 -> 0" in err
    saved = json.loads((out / "config.json").read_text())["config"]
    assert saved["lr"] == 0.01 and saved["checkpoint_every"] == 1
    assert (out / "checkpoints" / "step_0000003.pt").is_file()
    code, _, err = run(tiny_args(tiny_root, out, "--keep-checkpoints", "some"), capsys)
    assert code == 2 and "--keep-checkpoints: expected all, last or a number" in err


def test_a_corrupt_dataset_fails_before_the_run_folder_is_written(tiny_root, tiny_json, tmp_path, capsys):
    import shutil

    from ycbvideo.formats.index import DatasetIndex

    data = tmp_path / "data"
    shutil.copytree(tiny_root, data)
    first = DatasetIndex(data).syn_frames()[0]
    png = data / f"{first}-color.png"
    png.write_bytes(png.read_bytes()[:100])  # truncated: its header reads, its pixels do not
    out = tmp_path / "run"
    code, _, err = run(tiny_args(data, out, "--steps", "2"), capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1 and str(png) in err, err
    assert not out.exists() or [p.name for p in out.iterdir()] == [".ycbv.lock"]  # no config.json, logs, checkpoints
