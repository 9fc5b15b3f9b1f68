"""Training: a resumed run reproduces the uninterrupted run's losses; checkpoints hold the full state;
the loss falls on a tiny set; validation metrics; the learning-rate schedule."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch


from posecnn.dataset import DataConfig
from posecnn.train import TrainConfig, load_train_config, lr_factor, segmentation_iou, split_keys, train
from ycbvideo.errors import BadInputError, MissingFileError
from ycbvideo.formats.index import DatasetIndex

from tests.helpers.posecnn_tiny import TINY_NET, own_objects

def test_resume_reproduces_the_uninterrupted_losses(tiny_root, tiny_config, tmp_path):
    full = train(tiny_config(tiny_root, tmp_path / "full", keep_checkpoints=0))
    assert [r["step"] for r in full.losses] == [1, 2, 3, 4, 5, 6]
    part = train(tiny_config(tiny_root, tmp_path / "part"), stop_after=3)
    assert part.step == 3
    with pytest.raises(BadInputError, match="already holds a run"):
        train(tiny_config(tiny_root, tmp_path / "part"))
    resumed = train(tiny_config(tiny_root, tmp_path / "part"), resume=True)
    assert resumed.step == 6
    for a, b in zip(full.losses, resumed.losses, strict=True):
        assert a["step"] == b["step"] and a["lr"] == b["lr"]
        for k in ("semantic", "center", "rotation", "total"):
            assert a[k] == pytest.approx(b[k], rel=1e-6, abs=1e-9), (a["step"], k)
    assert a["rotation"] > 0 and a["rois"] > 0
    # validations at 0 (untrained) and at the end, the same in both runs
    assert [v["step"] for v in full.validations] == [0, 6] == [v["step"] for v in resumed.validations]
    assert full.validations[-1]["seg_iou"] == pytest.approx(resumed.validations[-1]["seg_iou"])
    # the checkpoints: every 3 steps (kept: all), a rolling latest and the best validation's, with the full
    # state; by default (the part run) latest and best only
    ckpts = sorted(p.name for p in (tmp_path / "full" / "checkpoints").iterdir())
    assert ckpts == ["best.pt", "latest.pt", "step_0000003.pt", "step_0000006.pt"]
    assert sorted(p.name for p in (tmp_path / "part" / "checkpoints").iterdir()) == ["best.pt", "latest.pt"]
    assert torch.load(tmp_path / "part" / "checkpoints" / "best.pt", weights_only=False)["step"] == 6
    # the best state is the one latest.pt was just written with: one file under two names, not 2 x 20 MB
    for run in ("full", "part"):
        best, latest = (tmp_path / run / "checkpoints" / n for n in ("best.pt", "latest.pt"))
        assert best.stat().st_ino == latest.stat().st_ino, run
    state = torch.load(tmp_path / "full" / "checkpoints" / "latest.pt", weights_only=False)
    assert state["step"] == 6 and {"model", "optimizer", "scheduler", "torch_rng", "config", "network"} <= set(state)
    assert state["optimizer"]["state"]  # momentum buffers
    saved = json.loads((tmp_path / "full" / "config.json").read_text())
    assert saved["seed"] == 0 and saved["split"] == {"train_real": 0, "train_syn": 6, "val": 2}
    assert saved["versions"]["torch"] == torch.__version__
    with pytest.raises(MissingFileError):
        train(tiny_config(tiny_root, tmp_path / "nothing"), resume=True)


def test_best_between_checkpoints_is_written_whole(tiny_root, tiny_config, tmp_path):
    """A validation at a step where no latest.pt was written (step 2; latest at 3) saves best.pt as its own
    full checkpoint of that step, which the later latest.pt does not touch."""
    train(tiny_config(tiny_root, tmp_path / "run", val_every=2), stop_after=3)
    best, latest = (tmp_path / "run" / "checkpoints" / n for n in ("best.pt", "latest.pt"))
    assert best.stat().st_ino != latest.stat().st_ino
    state = torch.load(best, weights_only=False)
    assert state["step"] == 2 and state["optimizer"]["state"]
    assert torch.load(latest, weights_only=False)["step"] == 3


def test_loss_falls_on_a_tiny_set(tiny_root, tiny_config, tmp_path):
    res = train(tiny_config(tiny_root, tmp_path / "run", steps=40, checkpoint_every=40, lr=0.02, val_frames=0,
                            box_jitter=0.0))
    total = [r["total"] for r in res.losses]
    sem = [r["semantic"] for r in res.losses]
    assert np.mean(total[-5:]) < 0.7 * np.mean(total[:5]), total
    assert np.mean(sem[-5:]) < 0.7 * np.mean(sem[:5])


def test_split_keys_holds_out_validation_frames(tiny_root):
    split = split_keys(DatasetIndex(tiny_root), 3)
    assert split.val == ["data_syn/000005", "data_syn/000006", "data_syn/000007"]
    assert len(split.train_syn) == 5 and not set(split.val) & set(split.train_syn) and split.train_real == []


def test_segmentation_iou_hand_worked():
    gt = np.array([0, 1, 1, 1, 2, 2])
    pred = np.array([0, 1, 1, 2, 2, 3])
    # class 1: 2 / 3; class 2: 1 / 3 (gt {4,5}, pred {3,4}); class 3: 0 / 1
    assert segmentation_iou(pred, gt, 4) == pytest.approx(100 * (2 / 3 + 1 / 3 + 0) / 3)
    assert np.isnan(segmentation_iou(np.zeros(3), np.zeros(3), 4))


def test_lr_schedule_and_config_files(tmp_path):
    cfg = TrainConfig(data="d", out="o", steps=100, lr_milestones=(0.5, 0.8), lr_gamma=0.1, warmup_steps=4)
    assert [lr_factor(s, cfg) for s in (0, 3, 49, 50, 79, 80)] == pytest.approx([0.25, 1.0, 1.0, 0.1, 0.1, 0.01])
    assert TrainConfig.from_dict(cfg.to_dict()) == cfg
    path = tmp_path / "c.json"
    path.write_text(json.dumps({"data": "x", "out": "y", "network": "paper", "loss": {"symmetry": "bop"}}))
    c = load_train_config(path, steps=7, seed=None)
    assert c.steps == 7 and c.network_config().fc_width == 4096 and c.loss.symmetry == "bop"
    path.write_text(json.dumps({"data": "x", "out": "y", "learning_rate": 1}))
    with pytest.raises(BadInputError, match="learning_rate"):
        load_train_config(path)
    with pytest.raises(BadInputError, match="unknown configuration"):
        TrainConfig(data="x", out="y", network="huge")


def test_a_set_of_other_objects_sizes_the_network_and_is_recorded(own_root, tiny_root, tiny_config, tmp_path):
    """Six objects that are not YCB-Video classes, ids 1, 2, 3, 5, 7, 9: 10 class outputs, 30 centre
    channels, 40 quaternion outputs; the set in config.json and the checkpoint; a resume on a dataset of
    another set is refused, naming both."""

    from posecnn.objectsets import checkpoint_objects
    from posecnn.predict import load_checkpoint

    res = train(tiny_config(own_root, tmp_path / "own", steps=2, checkpoint_every=2, val_frames=2,
                            data_config=DataConfig(model_points=32, max_objects=4)))
    assert res.losses[-1]["rois"] > 0 and all(np.isfinite(r["total"]) for r in res.losses)
    ckpt = tmp_path / "own" / "checkpoints" / "latest.pt"
    state = torch.load(ckpt, weights_only=False)
    assert state["network"]["num_classes"] == 10
    model = state["model"]
    assert model["semantic.score.weight"].shape[0] == 10 and model["center.score.weight"].shape[0] == 30
    assert model["rotation.fc_quat.weight"].shape[0] == 40
    own = own_objects()
    assert state["objects_identity"] == own.identity() == [[1, "ring", True], [2, "plate_b", False], [3, "tube", True],
                                                           [5, "wedge", False], [7, "peg", False], [9, "bolt", False]]
    assert checkpoint_objects(state, "ckpt").identity() == own.identity()
    assert state["objects_digest"] == own.digest()
    saved = json.loads((tmp_path / "own" / "config.json").read_text())
    assert saved["objects_identity"] == own.identity() and saved["network"]["num_classes"] == 10
    net, objects = load_checkpoint(ckpt)
    assert net.config.num_classes == 10 and objects.identity() == own.identity()
    # validation ran on the own set's frames: two wedges and a tube in each
    assert res.validations[-1]["instances"] == 2 * 3
    # resume on a dataset of another set (the YCB-Video tiny root)
    with pytest.raises(BadInputError) as e:
        train(tiny_config(tiny_root, tmp_path / "own", steps=4), resume=True)
    msg = str(e.value)
    assert str(ckpt) in msg and str(tiny_root) in msg and "wedge" in msg and "005_tomato_soup_can" in msg
    # a num_classes override that disagrees with the set
    with pytest.raises(BadInputError, match="needs 10"):
        train(tiny_config(own_root, tmp_path / "bad", network_overrides={**TINY_NET, "num_classes": 6}))


def test_symmetric_objects_of_the_set_take_shape_match_loss(own_root, tiny_config, tmp_path, monkeypatch):
    """The RoIs of the set's ADD-S objects (tube, id 3) get SLoss, the wedges (id 5) PLoss: the flags
    come from the data's set, not from YCB-Video names (id 3 would be 004_sugar_box there, not symmetric)."""
    import posecnn.training.loop as train_mod  # where the step calls posecnn_losses

    seen = []
    real = train_mod.posecnn_losses

    def spy(outputs, targets, cls, quats, points, cfg, symmetric=None):
        seen.append((cls.tolist(), symmetric.clone()))
        return real(outputs, targets, cls, quats, points, cfg, symmetric)

    monkeypatch.setattr(train_mod, "posecnn_losses", spy)
    train(tiny_config(own_root, tmp_path / "sym", steps=1, val_frames=0))
    cls, symmetric = seen[0]
    assert symmetric.tolist() == [False, True, False, True, False, False, False, False, False, False]
    assert set(cls) == {3, 5} and cls.count(5) == 2 * cls.count(3)


def test_a_second_run_on_the_same_run_folder_is_refused_naming_the_holder(tiny_root, tiny_config, tmp_path):
    import os

    from ycbvideo.errors import ResourceError
    from ycbvideo.resume import LOCK_NAME, output_lock

    out = tmp_path / "run"
    with output_lock(out):  # as a running `ycbv train --out RUN` holds it
        with pytest.raises(ResourceError, match=rf"{out}: process {os.getpid()} is writing this folder \(ycbv train\)"):
            train(tiny_config(tiny_root, out))
    assert sorted(p.name for p in out.iterdir()) == [LOCK_NAME]  # nothing written
