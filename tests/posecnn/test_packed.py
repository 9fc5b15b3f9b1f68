"""Packed shards in every command (issue 13): ``ycbv pack`` output trained on, predicted on and evaluated
gives the same results as the PNG root it was packed from (same seed, same losses, same poses, same table)."""

import json

import numpy as np

from ycbvideo.eval.evaluate import EvalConfig, run_evaluation
from ycbvideo.formats.image_sets import write_frame_list
from ycbvideo.formats.packed.writer import PackConfig, pack_dataset


def test_train_predict_eval_on_shards_equal_the_png_root(tiny_root, tiny_config, tmp_path):
    from posecnn.predict import run_predict
    from posecnn.train import train

    pack = tmp_path / "pack"
    pack_dataset(PackConfig(tiny_root, pack, frames_per_shard=3, vertmap=True), progress=False)
    # training: the same seed over the same frames gives the same losses step by step
    a = train(tiny_config(tiny_root, tmp_path / "run_png", steps=3, checkpoint_every=3, val_frames=0))
    b = train(tiny_config(pack, tmp_path / "run_pack", steps=3, checkpoint_every=3, val_frames=0))
    assert [r["step"] for r in a.losses] == [1, 2, 3]
    np.testing.assert_allclose([r["total"] for r in a.losses], [r["total"] for r in b.losses], rtol=1e-6)
    # prediction with one checkpoint on both forms: the same objects and poses
    ckpt = tmp_path / "run_png" / "checkpoints" / "latest.pt"
    keys_png = run_predict(ckpt, tiny_root, tmp_path / "png.jsonl")
    keys_pack = run_predict(ckpt, pack, tmp_path / "pack.jsonl")
    rows_png = [json.loads(line) for line in keys_png.read_text().splitlines()]
    rows_pack = [json.loads(line) for line in keys_pack.read_text().splitlines()]
    assert [r["key"] for r in rows_png] == [r["key"] for r in rows_pack] and rows_png
    for p, q in zip(rows_png, rows_pack):
        assert [o["class"] for o in p["objects"]] == [o["class"] for o in q["objects"]]
        for o, r in zip(p["objects"], q["objects"]):
            np.testing.assert_allclose(o["pose"], r["pose"], atol=1e-6)
    # evaluation of one predictions file against both: identical tables (the pack keeps its frame lists)
    keys = [r["key"] for r in rows_png]
    write_frame_list(tmp_path / "keys.txt", keys)
    t_png = run_evaluation(EvalConfig(str(tiny_root), str(tmp_path / "png.jsonl"), keyframes=str(tmp_path / "keys.txt"))).table
    t_pack = run_evaluation(EvalConfig(str(pack), str(tmp_path / "png.jsonl"), keyframes=str(tmp_path / "keys.txt"))).table
    assert [r.name for r in t_png] == [r.name for r in t_pack] and t_png[-1].instances > 0
    for r, s in zip(t_png, t_pack):
        assert (r.instances, r.misses) == (s.instances, s.misses)
        np.testing.assert_allclose([r.auc_add, r.auc_adds, r.add_or_adds_under], [s.auc_add, s.auc_adds, s.add_or_adds_under])
