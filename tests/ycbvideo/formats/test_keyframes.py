"""Keyframe choice (list, every k-th, camera motion) and export with ground truth (YCB-Video root, BOP)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ycbvideo.errors import BadInputError, MissingFileError
from ycbvideo.formats.image_sets import read_frame_list
from ycbvideo.formats.index import DatasetIndex
from ycbvideo.geometry import inverse
from ycbvideo.formats.keyframes import (
    KeyframeSelection,
    camera_motion,
    choose_keyframes,
    every_kth,
    export_keyframes,
    select_by_motion,
)

from tests.helpers.frames import assert_frames_match
from tests.helpers.tiny_roots import camera, make_root


def test_camera_motion_is_centre_distance_and_turn_angle():
    a = camera([0.0, 0.0, 0.0])
    b = camera([0.03, 0.04, 0.0], [0.0, np.radians(20.0), 0.0])
    dist, ang = camera_motion(a, b)
    assert dist == pytest.approx(0.05, abs=1e-12) and ang == pytest.approx(20.0, abs=1e-6)


def test_select_by_motion_counts_from_the_last_keyframe():
    slide = np.stack([camera([0.01 * i, 0.0, 0.0]) for i in range(10)])
    assert select_by_motion(slide, min_distance_m=0.025).tolist() == [0, 3, 6, 9]
    turn = np.stack([camera([0.0, 0.0, 0.0], [0.0, np.radians(4.0 * i), 0.0]) for i in range(10)])
    assert select_by_motion(turn, min_angle_deg=10.0).tolist() == [0, 3, 6, 9]
    assert select_by_motion(turn, min_distance_m=0.01).tolist() == [0]  # turning in place moves no centre
    both = np.stack([camera([0.01 * i, 0.0, 0.0], [np.radians(6.0 * i), 0.0, 0.0]) for i in range(10)])
    assert select_by_motion(both, 0.025, 10.0).tolist() == [0, 2, 4, 6, 8]  # the turn triggers first
    jitter = np.stack([camera([0.004 * (-1) ** i, 0.0, 0.0]) for i in range(10)])
    assert select_by_motion(jitter, min_distance_m=0.01).tolist() == [0]
    with pytest.raises(BadInputError, match="distance and/or an angle"):
        select_by_motion(slide)
    with pytest.raises(BadInputError, match="min_angle_deg"):
        select_by_motion(slide, min_angle_deg=0.0)


def test_camera_pose_direction_on_the_real_frame(sample_root):
    """meta rotation_translation_matrix is T_cam_from_world: the camera centre -R^T t is well above the
    table the objects stand on (world z up), which is what motion selection relies on."""
    meta = DatasetIndex(sample_root).read_meta("0000/000001")
    T_cw = meta["rotation_translation_matrix"]
    centre = -T_cw[:3, :3].T @ T_cw[:3, 3]
    heights = [(inverse(T_cw) @ T_co)[2, 3] for T_co in meta["poses"]]
    assert np.all(np.abs(np.array(heights) - 0.033) < 0.01)
    assert centre[2] > 0.3  # looking down at the table from above
    dist, ang = camera_motion(T_cw, T_cw)
    assert dist == pytest.approx(0.0, abs=1e-9) and ang < 0.1  # R is stored to 6 decimals: acos noise


def test_every_kth_is_per_video():
    keys = [f"0048/{i:06d}" for i in range(1, 6)] + [f"0049/{i:06d}" for i in (3, 1, 2)]
    assert every_kth(keys, 2) == ["0048/000001", "0048/000003", "0048/000005", "0049/000001", "0049/000003"]
    assert every_kth(keys, 1)[-3:] == ["0049/000001", "0049/000002", "0049/000003"]
    with pytest.raises(BadInputError, match="every"):
        every_kth(keys, 0)


def test_choose_on_a_root(tmp_path):
    made = make_root(tmp_path / "src")
    index = DatasetIndex(tmp_path / "src")
    assert choose_keyframes(index, KeyframeSelection(every=3)) == ["0048/000001", "0048/000004", "0049/000001"]
    # the camera slides 1 cm per frame: more than 1.5 cm -> every second frame
    assert choose_keyframes(index, KeyframeSelection(motion_cm=1.5)) == made["keyframe"]
    assert choose_keyframes(index, KeyframeSelection(motion_deg=1.0)) == ["0048/000001", "0049/000001"]
    kf = str(tmp_path / "src" / "image_sets" / "keyframe.txt")
    assert choose_keyframes(index, KeyframeSelection(list_path=kf)) == made["keyframe"]
    (tmp_path / "bad.txt").write_text("0048/000009\n")
    with pytest.raises(MissingFileError, match="0048/000009"):
        choose_keyframes(index, KeyframeSelection(list_path=str(tmp_path / "bad.txt")))
    with pytest.raises(BadInputError, match="exactly one"):
        KeyframeSelection(every=2, motion_cm=1.0)
    with pytest.raises(BadInputError, match="exactly one"):
        KeyframeSelection()


def test_export_copies_frames_ground_truth_and_list(tmp_path):
    make_root(tmp_path / "src")
    res = export_keyframes(tmp_path / "src", tmp_path / "out", KeyframeSelection(every=2))
    keys = ["0048/000001", "0048/000003", "0049/000001", "0049/000003"]
    assert res.keys == keys and res.n_copied == 4 and res.n_objects == 2 + 2 + 3 + 3
    out, src = DatasetIndex(tmp_path / "out"), DatasetIndex(tmp_path / "src")
    assert out.keys() == keys
    assert read_frame_list(tmp_path / "out" / "image_sets" / "keyframe.txt") == keys
    for k in keys:
        names = sorted(p.name for p in out.prefix(k).parent.glob(out.prefix(k).name + "-*"))
        assert len(names) == 5  # color, depth, label, box, meta
        for name in names:
            assert (out.prefix(k).parent / name).read_bytes() == (src.prefix(k).parent / name).read_bytes()
    assert sorted(p.name for p in (tmp_path / "out" / "models").iterdir()) == [
        "003_cracker_box", "025_mug", "061_foam_brick"]
    assert (tmp_path / "out" / "image_sets" / "classes.txt").is_file()
    record = json.loads((tmp_path / "out" / "export_keyframes.json").read_text())
    assert record["method"] == "every" and record["selection"]["every"] == 2 and record["frames"] == 4
    again = export_keyframes(tmp_path / "src", tmp_path / "out", KeyframeSelection(every=2))
    assert again.n_copied == 0  # a rerun skips the complete frames
    with pytest.raises(BadInputError, match="must differ"):
        export_keyframes(tmp_path / "src", tmp_path / "src", KeyframeSelection(every=2))


def test_a_frame_changed_in_the_root_is_copied_again_and_leftovers_removed(tmp_path):
    import shutil

    make_root(tmp_path / "src")
    export_keyframes(tmp_path / "src", tmp_path / "out", KeyframeSelection(every=2))
    box = tmp_path / "src" / "data" / "0049" / "000003-box.txt"
    box.write_text(box.read_text().replace(" ", "  ", 1))  # the box list rewritten in the source
    leftover = tmp_path / "out" / "data" / "0048" / ".000003-meta.zz9_ab12.tmp.mat"  # a killed run's 0-byte meta
    leftover.write_bytes(b"")
    again = export_keyframes(tmp_path / "src", tmp_path / "out", KeyframeSelection(every=2))
    assert again.n_copied == 1 and not leftover.exists()
    assert (tmp_path / "out" / "data" / "0049" / "000003-box.txt").read_bytes() == box.read_bytes()
    # another root with the same keys exported into the same folder: every frame is the new root's
    shutil.copytree(tmp_path / "src", tmp_path / "src2", copy_function=shutil.copyfile)  # new file times
    assert export_keyframes(tmp_path / "src2", tmp_path / "out", KeyframeSelection(every=2)).n_copied == 4


def test_a_pose_rewritten_with_its_size_and_mtime_restored_is_copied_again(tmp_path):
    """Issue 24 item 4: a copied meta.mat is compared by content, not only by size and mtime."""
    import os

    import scipy.io

    make_root(tmp_path / "src")
    meta = tmp_path / "src" / "data" / "0049" / "000003-meta.mat"
    m = {k: v for k, v in scipy.io.loadmat(meta).items() if not k.startswith("__")}
    scipy.io.savemat(meta, m, do_compression=False)  # uncompressed: a changed number keeps the size
    export_keyframes(tmp_path / "src", tmp_path / "out", KeyframeSelection(every=2))
    before = os.stat(meta)
    m["poses"][2, 3] += 0.1
    scipy.io.savemat(meta, m, do_compression=False)
    os.utime(meta, ns=(before.st_atime_ns, before.st_mtime_ns))
    assert [os.stat(meta).st_size, os.stat(meta).st_mtime_ns] == [before.st_size, before.st_mtime_ns]
    again = export_keyframes(tmp_path / "src", tmp_path / "out", KeyframeSelection(every=2))
    assert again.n_copied == 1
    assert (tmp_path / "out" / "data" / "0049" / "000003-meta.mat").read_bytes() == meta.read_bytes()
    assert export_keyframes(tmp_path / "src", tmp_path / "out", KeyframeSelection(every=2)).n_copied == 0


def test_export_as_bop_test_split_with_targets(tmp_path):
    made = make_root(tmp_path / "src")
    kf = tmp_path / "src" / "image_sets" / "keyframe.txt"
    res = export_keyframes(tmp_path / "src", tmp_path / "out", KeyframeSelection(list_path=str(kf)), bop=True)
    assert res.keys == made["keyframe"]
    targets = json.loads((tmp_path / "out" / "bop" / "test_targets_bop19.json").read_text())
    assert targets[:2] == [{"im_id": 1, "inst_count": 1, "obj_id": 14, "scene_id": 48},
                           {"im_id": 1, "inst_count": 1, "obj_id": 21, "scene_id": 48}]
    assert len(targets) == 2 + 2 + 3 + 3
    assert {(t["scene_id"], t["im_id"]) for t in targets} == {(48, 1), (48, 3), (49, 1), (49, 3)}
    gt = json.loads((tmp_path / "out" / "bop" / "test" / "000049" / "scene_gt.json").read_text())
    assert sorted(gt) == ["1", "3"] and sorted(o["obj_id"] for o in gt["3"]) == [2, 14, 21]


def test_export_from_a_pack_equals_the_export_from_its_root(tmp_path):
    """export-keyframes takes a pack (issue 13): the same keyframes, the same frames, the same BOP targets."""
    from ycbvideo.formats.packed.writer import PackConfig, pack_dataset

    made = make_root(tmp_path / "src")
    pack_dataset(PackConfig(tmp_path / "src", tmp_path / "pack", frames_per_shard=3, models="copy"), progress=False)
    a = export_keyframes(tmp_path / "src", tmp_path / "a", KeyframeSelection(motion_cm=1.5), bop=True)
    b = export_keyframes(tmp_path / "pack", tmp_path / "b", KeyframeSelection(motion_cm=1.5), bop=True)
    assert a.keys == b.keys == made["keyframe"] and (a.n_objects, b.n_copied) == (b.n_objects, len(b.keys))
    ra, rb = DatasetIndex(tmp_path / "a"), DatasetIndex(tmp_path / "b")
    for key in a.keys:
        fa, fb = ra.read(key), rb.read(key)
        assert_frames_match(fa, fb, pose_atol=1e-9, images=("rgb", "depth"))
    targets = [json.loads((tmp_path / d / "bop" / "test_targets_bop19.json").read_text()) for d in "ab"]
    assert targets[0] == targets[1] and len(targets[0]) == 10
    with pytest.raises(BadInputError, match="DenseFusion lists"):
        export_keyframes(tmp_path / "pack", tmp_path / "c", KeyframeSelection(every=2), densefusion_lists=tmp_path / "df")
