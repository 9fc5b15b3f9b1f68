"""``ycbv export-keyframes`` end to end: choose by camera motion, export (and as BOP), then ``ycbv eval`` on it."""

from __future__ import annotations

import json


from ycbvideo.eval.predictions import write_predictions
from ycbvideo.formats.image_sets import read_frame_list

from tests.helpers.cli_runs import ground_truth_predictions, run
from tests.helpers.tiny_roots import make_root


def test_export_by_motion_then_evaluate(tmp_path, capsys):
    made = make_root(tmp_path / "src")
    out = tmp_path / "kf"
    code, stdout, err = run(["export-keyframes", str(tmp_path / "src"), str(out), "--motion-cm", "1.5", "--bop"], capsys)
    assert code == 0, err
    assert "4 keyframes (10 objects; 4 frames copied, 0 already there)" in stdout
    assert read_frame_list(out / "image_sets" / "keyframe.txt") == made["keyframe"]
    assert len(json.loads((out / "bop" / "test_targets_bop19.json").read_text())) == 10
    write_predictions(tmp_path / "p.jsonl", ground_truth_predictions(out, made["keyframe"]))
    code, stdout, err = run(["eval", "--dataset", str(out), "--predictions", str(tmp_path / "p.jsonl")], capsys)
    assert code == 0, err
    assert "| **ALL** | **100.0** | **100.0** | **100.0** |" in stdout


def test_densefusion_lists_of_the_source_root(tmp_path, capsys):
    """--densefusion-lists: test_data_list.txt = the keyframes, train_data_list.txt = the frames of the
    videos without a keyframe and the data_syn frames, as DenseFusion writes them (data/NNNN/FFFFFF,
    paths under the source root); both are read back by --list and by eval's --keyframes."""
    import shutil

    import numpy as np
    from tests.helpers.tiny_roots import camera, write_video
    from ycbvideo.geometry import make_pose

    src = tmp_path / "src"
    made = make_root(src)
    spare = write_video(src, 50, [camera([0.0, 0.0, -0.8]), camera([0.01, 0.0, -0.8])], {14: make_pose(np.eye(3), np.zeros(3))})
    (src / "data_syn").mkdir()
    for f in (src / "data" / "0050").glob("000001-*"):
        shutil.copy(f, src / "data_syn" / f.name.replace("000001-", "000000-"))
    lists = src / "dataset_config"
    code, stdout, err = run(["export-keyframes", str(src), str(tmp_path / "kf"), "--list",
                             str(src / "image_sets" / "keyframe.txt"), "--densefusion-lists", str(lists)], capsys)
    assert code == 0, err
    assert f"DenseFusion lists in {lists}: 3 training frames, 4 test frames" in stdout
    assert (lists / "test_data_list.txt").read_text().splitlines() == [f"data/{k}" for k in made["keyframe"]]
    assert (lists / "train_data_list.txt").read_text().splitlines() == [f"data/{k}" for k in spare] + ["data_syn/000000"]
    assert (lists / "classes.txt").read_text() == (src / "image_sets" / "classes.txt").read_text()
    assert read_frame_list(lists / "train_data_list.txt") == spare + ["data_syn/000000"]
    assert json.loads((tmp_path / "kf" / "export_keyframes.json").read_text())["densefusion_lists"] == str(lists.resolve())
    # the DenseFusion test list is a keyframe list for eval and for another export
    write_predictions(tmp_path / "p.jsonl", ground_truth_predictions(src, made["keyframe"]))
    code, stdout, err = run(["eval", "--dataset", str(src), "--predictions", str(tmp_path / "p.jsonl"),
                             "--keyframes", str(lists / "test_data_list.txt")], capsys)
    assert code == 0, err
    assert "4 frames, 10 objects" in stdout and "| **ALL** | **100.0** | **100.0** | **100.0** |" in stdout
    code, stdout, err = run(["export-keyframes", str(src), str(tmp_path / "kf2"), "--list", str(lists / "test_data_list.txt")], capsys)
    assert code == 0, err
    assert read_frame_list(tmp_path / "kf2" / "image_sets" / "keyframe.txt") == made["keyframe"]
    assert (tmp_path / "kf2" / "image_sets" / "keyframe.txt").read_text().splitlines()[0] == made["keyframe"][0]


def test_selection_must_be_exactly_one(tmp_path, capsys):
    make_root(tmp_path / "src")
    code, _, err = run(["export-keyframes", str(tmp_path / "src"), str(tmp_path / "kf")], capsys)
    assert code == 2 and "choose exactly one" in err
    code, _, err = run(["export-keyframes", str(tmp_path / "src"), str(tmp_path / "kf"), "--every", "2", "--motion-deg", "5"], capsys)
    assert code == 2 and "choose exactly one" in err


def test_a_second_export_into_a_used_out_keeps_only_its_frames(tmp_path, capsys):
    """Issue 24, item 4: --every 2 into an OUT made with --every 1 removes the frames keyframe.txt no longer
    lists (data/ held the old ones beside a shorter list)."""
    make_root(tmp_path / "src")
    out = tmp_path / "kf"
    code, _, err = run(["export-keyframes", str(tmp_path / "src"), str(out), "--every", "1"], capsys)
    assert code == 0, err
    first = len(list((out / "data").glob("*/*-meta.mat")))
    code, _, err = run(["export-keyframes", str(tmp_path / "src"), str(out), "--every", "2"], capsys)
    assert code == 0, err
    keys = read_frame_list(out / "image_sets" / "keyframe.txt")
    on_disk = sorted({f"{p.parent.name}/{p.name.split('-')[0]}" for p in (out / "data").glob("*/*-meta.mat")})
    assert on_disk == sorted(keys) and 0 < len(keys) < first
