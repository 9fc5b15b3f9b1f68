"""``ycbv pack``: packed shards read back as exactly the records of their PNG source; resumable packing;
clear errors for a missing root, an unfinished pack and damaged shards."""

from __future__ import annotations

import json
import os
import pickle
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from ycbvideo.errors import BadInputError, MissingFileError, ResourceError
from ycbvideo.formats.frame import Frame, ObjectAnnotation
from ycbvideo.formats.image_sets import write_classes, write_frame_list
from ycbvideo.formats.index import DatasetIndex
from ycbvideo.formats.native import write_frame
from ycbvideo.formats.open import open_dataset
from ycbvideo.formats.packed.reader import PackedIndex
from ycbvideo.formats.packed.writer import PackConfig, pack_dataset, shard_name
from ycbvideo.geometry import axis_angle_to_matrix, make_pose
from ycbvideo.models.classes import class_name
from ycbvideo.resume import DIGESTS_NAME, LOCK_NAME, output_lock

from tests.helpers.frames import assert_same_frame

K = np.array([[1066.778, 0.0, 312.9869], [0.0, 1067.487, 241.3109], [0.0, 0.0, 1.0]])


def assert_same_meta(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for k in a:
        if a[k] is None or b[k] is None:
            assert a[k] is None and b[k] is None, k
        else:
            assert np.asarray(a[k]).dtype == np.asarray(b[k]).dtype, k
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def assert_pack_equals_source(source: DatasetIndex, packed: PackedIndex, vertmap: bool) -> None:
    assert packed.keys() == source.keys()
    assert packed.keys(real=False) == source.syn_frames() == packed.syn_frames()
    assert packed.keys(syn=False) == source.keys(syn=False)
    assert packed.videos == source.videos
    for v in source.videos:
        assert packed.frames(v) == source.frames(v)
    assert packed.image_sets == source.image_sets
    for name in source.image_sets:
        assert packed.image_set(name) == source.image_set(name)
    for key in source.keys():
        assert_same_frame(source.read(key, vertmap=vertmap), packed.read(key, vertmap=vertmap))
        assert_same_meta(source.read_meta(key), packed.read_meta(key))
        assert_same_meta(source.read_meta(key, vertmap=vertmap), packed.read_meta(key, vertmap=vertmap))


def pose(rotvec, t) -> np.ndarray:
    return make_pose(axis_angle_to_matrix(np.asarray(rotvec, float)), np.asarray(t, float))


def small_frame(key: str, shape: tuple[int, int], class_ids: list[int], seed: int, **kw) -> Frame:
    """A frame of random images with objects of ``class_ids`` (the first without a box)."""
    rng = np.random.default_rng(seed)
    H, W = shape
    objects = [ObjectAnnotation(class_name(c), pose(rng.normal(size=3), [rng.normal() * 0.1, 0.0, 0.5 + i * 0.1]),
                                box=None if i == 0 else tuple(float(x) for x in np.round(rng.uniform(0, 7, 4), 2)))
               for i, c in enumerate(class_ids)]
    fields = {"rgb": rng.integers(0, 256, (H, W, 3), dtype=np.uint8),
              "depth": (rng.integers(0, 65535, (H, W)) / 10000.0).astype(np.float32),
              "label": rng.integers(0, 22, (H, W), dtype=np.uint8), "K": K, "objects": objects,
              "T_cam_from_world": pose(rng.normal(size=3), rng.normal(size=3)), "key": key}
    fields.update(kw)
    return Frame(**fields)


@pytest.fixture
def small_root(tmp_path) -> Path:
    """Three videos and data_syn: N = 0, 1, 2, 3 objects (a class twice), two image sizes (also within one
    video), a frame without depth and label, one without camera pose, RGBA data_syn frames without camera."""
    root = tmp_path / "root"
    frames = [
        small_frame("0000/000001", (8, 8), [14, 21], 1),
        small_frame("0000/000002", (8, 8), [], 2),
        small_frame("0000/000003", (6, 10), [2], 3, vertmap=np.random.default_rng(3).normal(size=(6, 10, 3)).astype(np.float32)),
        small_frame("0003/000001", (8, 8), [5, 5, 9], 4, T_cam_from_world=None),
        small_frame("0003/000002", (8, 8), [1], 5, depth=None, label=None),
        small_frame("0010/000007", (6, 10), [21], 6),
    ]
    for f in frames:
        write_frame(root / "data" / f.key, f)
    for i, n in enumerate([3, 0]):
        bg = np.random.default_rng(10 + i).random((8, 8)) < 0.5
        f = small_frame(f"data_syn/{i:06d}", (8, 8), [3, 7, 11][:n], 10 + i, background_mask=bg, T_cam_from_world=None)
        write_frame(root / f.key, f)
    write_frame_list(root / "image_sets" / "train.txt", ["0000/000001", "0003/000002", "0010/000007"])
    write_frame_list(root / "image_sets" / "keyframe.txt", ["0000/000003", "0042/000001"])
    write_classes(root / "image_sets" / "classes.txt")  # the object set, not a frame list
    (root / "models" / "025_mug").mkdir(parents=True)
    (root / "models" / "025_mug" / "points.xyz").write_text("0 0 0\n")
    return root


def test_sample_pack_gives_identical_records_vertmap_included(sample_root, tmp_path):
    summary = pack_dataset(PackConfig(sample_root, tmp_path / "pack", vertmap=True), progress=False)
    assert (summary.frames, summary.shards, summary.shards_written) == (2, 1, 1)
    packed = open_dataset(tmp_path / "pack")
    assert isinstance(packed, PackedIndex)
    source = DatasetIndex(sample_root)
    assert packed.keys() == ["0000/000001", "data_syn/000000"]
    assert_pack_equals_source(source, packed, vertmap=True)
    frame = packed.read("data_syn/000000")
    assert frame.background_mask is not None and frame.background_mask.any() and frame.T_cam_from_world is None
    assert [o.name for o in packed.read("0000/000001").objects] == ["009_gelatin_box", "025_mug", "061_foam_brick"]
    assert len(packed.image_set("keyframe")) == 2949
    assert sorted(p.name for p in packed.models_dir.iterdir()) == ["009_gelatin_box", "025_mug", "061_foam_brick"]


def test_sample_stored_depth_is_the_png_and_images_are_one_chunk_per_frame(sample_root, tmp_path):
    import h5py

    pack_dataset(PackConfig(sample_root, tmp_path / "pack"), progress=False)
    with h5py.File(tmp_path / "pack" / shard_name(0), "r") as h5:
        assert list(h5["frames/key"].asstr()[()]) == ["0000/000001", "data_syn/000000"]
        g = h5["images/480x640"]
        png = cv2.imread(str(sample_root / "data" / "0000" / "000001-depth.png"), cv2.IMREAD_UNCHANGED)
        np.testing.assert_array_equal(g["depth"][0], png)
        assert g["depth"].dtype == np.uint16
        assert g["rgb"].chunks == (1, 480, 640, 3) and g["depth"].chunks == (1, 480, 640)
        assert g["rgb"].compression == "gzip" and g["rgb"].fletcher32
        assert "vertmap" not in g  # off by default
        assert list(h5["frames/has_background"][()]) == [False, True]
        np.testing.assert_array_equal(h5["frames/factor_depth"][()], [10000.0, 10000.0])
    assert PackedIndex(tmp_path / "pack").read("0000/000001").vertmap is None


def test_small_root_pack_gives_identical_records(small_root, tmp_path):
    for compression in ("gzip", "lzf", "none"):
        out = tmp_path / compression
        summary = pack_dataset(PackConfig(small_root, out, frames_per_shard=3, compression=compression, vertmap=True),
                               progress=False)
        assert (summary.frames, summary.shards) == (8, 3)
        packed = open_dataset(out)
        assert_pack_equals_source(DatasetIndex(small_root), packed, vertmap=True)
    assert packed.videos == ["0000", "0003", "0010"]
    assert packed.image_set("keyframe") == ["0000/000003", "0042/000001"]
    f = packed.read("0000/000003")
    assert f.rgb.shape == (6, 10, 3) and f.vertmap.shape == (6, 10, 3)
    assert packed.read("0003/000002").depth is None and packed.read("0003/000002").label is None
    assert [o.name for o in packed.read("0003/000001").objects] == ["006_mustard_bottle"] * 2 + ["010_potted_meat_can"]
    assert packed.read("0000/000002").objects == [] and packed.read_meta("0000/000002")["poses"].shape == (0, 4, 4)


def test_at_most_max_open_shards_stay_open(small_root, tmp_path):
    pack_dataset(PackConfig(small_root, tmp_path / "pack", frames_per_shard=2), progress=False)
    source, packed = DatasetIndex(small_root), PackedIndex(tmp_path / "pack", max_open=2)
    first = None
    for key in reversed(source.keys() * 2):  # 4 shards, visited back and forth
        assert_same_frame(source.read(key, vertmap=False), packed.read(key))
        assert len(packed._open) <= 2
        if first is None:
            first = next(iter(packed._open.values())).h5
    assert not first.id.valid  # the least recently used shard was closed
    with pytest.raises(BadInputError, match="max_open"):
        PackedIndex(tmp_path / "pack", max_open=0)


def test_pickled_index_and_forked_dataloader_workers_read_the_same_frames(small_root, tmp_path):
    import torch

    pack_dataset(PackConfig(small_root, tmp_path / "pack"), progress=False)
    packed = PackedIndex(tmp_path / "pack")
    keys = packed.keys()
    expected = [packed.read(k).rgb for k in keys]  # handles now open in this process
    clone = pickle.loads(pickle.dumps(packed))
    assert clone._open == {}
    np.testing.assert_array_equal(clone.read(keys[3]).rgb, expected[3])

    class Rgb(torch.utils.data.Dataset):
        def __len__(self):
            return len(keys)

        def __getitem__(self, i):
            return torch.from_numpy(packed.read(keys[i]).rgb).flatten(), os.getpid()

    loader = torch.utils.data.DataLoader(Rgb(), batch_size=None, num_workers=2,
                                         multiprocessing_context="fork")
    got = list(loader)
    assert {pid for _, pid in got} - {os.getpid()}  # read in the workers
    for (rgb, _), want in zip(got, expected):
        np.testing.assert_array_equal(rgb.numpy(), want.ravel())


def test_resume_packs_only_missing_or_changed_shards(small_root, tmp_path, monkeypatch):
    out = tmp_path / "pack"
    cfg = PackConfig(small_root, out, frames_per_shard=2)
    assert pack_dataset(cfg, progress=False).shards_written == 4
    stamps = {p.name: p.stat().st_mtime_ns for p in out.glob("shard_*.h5")}
    (out / shard_name(2)).unlink()
    (out / ".shard_00002.abc.tmp.h5").write_bytes(b"left by a killed run")
    s = pack_dataset(cfg, progress=False)
    assert (s.shards_written, s.shards_kept) == (1, 3)
    assert not list(out.glob(".shard_*"))
    for name in (shard_name(0), shard_name(1), shard_name(3)):
        assert (out / name).stat().st_mtime_ns == stamps[name]
    assert_pack_equals_source(DatasetIndex(small_root), PackedIndex(out), vertmap=False)

    # a run killed inside shard 1 leaves shard 0 final, nothing partial under a final name, and no index
    real_read, calls = DatasetIndex.read, []

    def failing_read(self, key, vertmap=True):
        calls.append(key)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real_read(self, key, vertmap)

    other = tmp_path / "killed"
    monkeypatch.setattr(DatasetIndex, "read", failing_read)
    with pytest.raises(KeyboardInterrupt):
        pack_dataset(cfg.__class__(small_root, other, frames_per_shard=2), progress=False)
    monkeypatch.setattr(DatasetIndex, "read", real_read)
    assert sorted(p.name for p in other.iterdir() if p.name not in (LOCK_NAME, DIGESTS_NAME)) == [shard_name(0)]
    with pytest.raises(BadInputError, match="unfinished pack"):
        open_dataset(other)
    with pytest.raises(BadInputError, match="unfinished pack"):
        PackedIndex(other)
    s = pack_dataset(PackConfig(small_root, other, frames_per_shard=2), progress=False)
    assert (s.shards_written, s.shards_kept) == (3, 1)

    # other settings or a grown source rewrite what differs, and the index appears only at the end
    assert pack_dataset(PackConfig(small_root, out, frames_per_shard=2, compression="lzf"), progress=False).shards_written == 4
    write_frame(small_root / "data_syn" / "000002", small_frame("data_syn/000002", (8, 8), [4], 20, T_cam_from_world=None))
    s = pack_dataset(PackConfig(small_root, out, frames_per_shard=2, compression="lzf"), progress=False)
    assert (s.frames, s.shards_written, s.shards_kept) == (9, 1, 4)
    assert_pack_equals_source(DatasetIndex(small_root), PackedIndex(out), vertmap=False)
    # fewer shards: the ones beyond the plan are removed
    assert pack_dataset(PackConfig(small_root, out, frames_per_shard=9, compression="lzf"), progress=False).shards == 1
    assert sorted(p.name for p in out.glob("shard_*.h5")) == [shard_name(0)]


def test_a_pose_changed_in_root_repacks_that_shard_and_the_new_pose_is_used(small_root, tmp_path):
    out = tmp_path / "pack"
    cfg = PackConfig(small_root, out, frames_per_shard=2)
    pack_dataset(cfg, progress=False)
    stamps = {p.name: p.stat().st_mtime_ns for p in out.glob("shard_*.h5")}
    frame = DatasetIndex(small_root).read("0003/000001")  # the 2nd frame of shard 1
    moved = frame.objects[0].T_cam_from_obj.copy()
    moved[2, 3] += 0.1
    frame.objects[0] = ObjectAnnotation(frame.objects[0].name, moved, box=frame.objects[0].box,
                                        center=frame.objects[0].center, class_id=frame.objects[0].class_id)
    write_frame(small_root / "data" / "0003" / "000001", frame)
    s = pack_dataset(cfg, progress=False)
    assert (s.shards_written, s.shards_kept) == (1, 3)
    np.testing.assert_allclose(PackedIndex(out).read("0003/000001").objects[0].T_cam_from_obj, moved)
    assert {p.name for p in out.glob("shard_*.h5") if p.stat().st_mtime_ns != stamps[p.name]} == {shard_name(1)}
    assert_pack_equals_source(DatasetIndex(small_root), PackedIndex(out), vertmap=False)


def test_a_pose_rewritten_with_its_size_and_mtime_restored_is_packed_fresh(small_root, tmp_path):
    """Issue 24 item 4: a meta.mat is keyed on its content, not only its size and mtime (images still are)."""
    import scipy.io

    meta = small_root / "data" / "0003" / "000001-meta.mat"
    m = {k: v for k, v in scipy.io.loadmat(meta).items() if not k.startswith("__")}
    scipy.io.savemat(meta, m, do_compression=False)  # uncompressed: a changed number keeps the size
    out = tmp_path / "pack"
    cfg = PackConfig(small_root, out, frames_per_shard=2)
    pack_dataset(cfg, progress=False)
    before = os.stat(meta)
    m["poses"][2, 3, 0] += 0.1  # 3 x 4 x N: the first object 10 cm further
    scipy.io.savemat(meta, m, do_compression=False)
    os.utime(meta, ns=(before.st_atime_ns, before.st_mtime_ns))
    assert [os.stat(meta).st_size, os.stat(meta).st_mtime_ns] == [before.st_size, before.st_mtime_ns]
    s = pack_dataset(cfg, progress=False)
    assert (s.shards_written, s.shards_kept) == (1, 3)
    np.testing.assert_allclose(PackedIndex(out).read("0003/000001").objects[0].T_cam_from_obj[:3], m["poses"][:, :, 0])
    assert pack_dataset(cfg, progress=False).shards_written == 0  # and the rerun after it keeps every shard


def test_another_root_packed_into_the_same_out_keeps_no_old_shard(small_root, tmp_path):
    import shutil

    out = tmp_path / "pack"
    pack_dataset(PackConfig(small_root, out, frames_per_shard=2), progress=False)
    other = tmp_path / "other"
    shutil.copytree(small_root, other)  # same keys, same file times (copy2); one frame's colour differs
    frame = DatasetIndex(other).read("data_syn/000001")
    frame.rgb = 255 - frame.rgb
    write_frame(other / "data_syn" / "000001", frame)
    s = pack_dataset(PackConfig(other, out, frames_per_shard=2), progress=False)
    assert (s.shards_written, s.shards_kept) == (4, 0)
    assert json.loads((out / "index.json").read_text())["source"] == str(other.resolve())
    assert_pack_equals_source(DatasetIndex(other), PackedIndex(out), vertmap=False)


def test_a_second_packer_on_the_same_out_is_refused_and_writes_nothing(small_root, tmp_path):
    out = tmp_path / "pack"
    with output_lock(out):  # this process holds OUT, as a running packer would
        with pytest.raises(ResourceError, match=rf"{out}: process {os.getpid()} is writing this folder"):
            pack_dataset(PackConfig(small_root, out), progress=False)
        assert sorted(p.name for p in out.iterdir()) == [LOCK_NAME]
    s = pack_dataset(PackConfig(small_root, out), progress=False)  # released: the lock file left is harmless
    assert s.shards_written == 1


def test_damaged_shards_are_clear_errors_and_a_rerun_replaces_a_truncated_one(small_root, tmp_path):
    import h5py

    out = tmp_path / "pack"
    cfg = PackConfig(small_root, out, frames_per_shard=4)
    pack_dataset(cfg, progress=False)
    # flip bytes inside the stored colour chunk of the first frame of shard 1
    with h5py.File(out / shard_name(1), "r") as h5:
        info = h5["images/8x8/rgb"].id.get_chunk_info(0)
    with open(out / shard_name(1), "r+b") as f:
        f.seek(info.byte_offset + 4)
        flipped = bytes(b ^ 0xFF for b in f.read(8))
        f.seek(info.byte_offset + 4)
        f.write(flipped)
    key = PackedIndex(out).keys()[4]
    with pytest.raises(BadInputError, match=rf"{shard_name(1)}: cannot read rgb of {key}"):
        PackedIndex(out).read(key)

    # truncated shard: clear error naming it; the rerun sees it as missing and rewrites it
    data = (out / shard_name(0)).read_bytes()
    (out / shard_name(0)).write_bytes(data[: len(data) // 2])
    with pytest.raises(BadInputError, match=rf"{shard_name(0)}: corrupt or incomplete HDF5 shard"):
        PackedIndex(out).read("0000/000001")
    assert pack_dataset(cfg, progress=False).shards_written == 1
    assert_same_frame(DatasetIndex(small_root).read("0000/000001"), PackedIndex(out).read("0000/000001"))

    (out / shard_name(1)).unlink()
    with pytest.raises(MissingFileError, match="shard listed in index.json does not exist"):
        PackedIndex(out)
    (out / "index.json").write_text("{not json")
    with pytest.raises(BadInputError, match="index.json: not valid JSON"):
        PackedIndex(out)
    (out / "index.json").write_text(json.dumps({"format": "something-else"}))
    with pytest.raises(BadInputError, match="not a ycbv-pack index"):
        open_dataset(out)


def test_bad_input_and_lookups_are_clear_errors(small_root, tmp_path):
    with pytest.raises(MissingFileError, match="does not exist"):
        pack_dataset(PackConfig(tmp_path / "absent", tmp_path / "out"), progress=False)
    (tmp_path / "empty").mkdir()
    with pytest.raises(BadInputError, match="not a YCB-Video root"):
        pack_dataset(PackConfig(tmp_path / "empty", tmp_path / "out"), progress=False)
    with pytest.raises(BadInputError, match="neither a YCB-Video root"):
        open_dataset(tmp_path / "empty")
    with pytest.raises(MissingFileError):
        open_dataset(tmp_path / "absent")
    with pytest.raises(BadInputError, match="frames_per_shard"):
        PackConfig(small_root, tmp_path / "out", frames_per_shard=0)
    with pytest.raises(BadInputError, match="compression"):
        PackConfig(small_root, tmp_path / "out", compression="zip")
    (small_root / "image_sets" / "val.txt").write_text("0000/1\n")
    with pytest.raises(BadInputError, match="val.txt:1"):
        pack_dataset(PackConfig(small_root, tmp_path / "out"), progress=False)
    assert not (tmp_path / "out").exists()  # the bad list failed before anything was written
    (small_root / "image_sets" / "val.txt").unlink()

    pack_dataset(PackConfig(small_root, tmp_path / "out", models="record"), progress=False)
    packed = open_dataset(tmp_path / "out")
    assert packed.models_dir == (small_root / "models").resolve() and not (tmp_path / "out" / "models").exists()
    with pytest.raises(MissingFileError, match="key '0000/000009'"):
        packed.read("0000/000009")
    with pytest.raises(MissingFileError, match="video 0042"):
        packed.frames("0042")
    with pytest.raises(MissingFileError, match="image set 'val'"):
        packed.image_set("val")
    assert isinstance(open_dataset(small_root), DatasetIndex)


def test_models_copy_and_cli(small_root, tmp_path):
    pack_dataset(PackConfig(small_root, tmp_path / "copy", models="copy"), progress=False)
    models = PackedIndex(tmp_path / "copy").models_dir
    assert not models.is_symlink() and (models / "025_mug" / "points.xyz").read_text() == "0 0 0\n"

    def ycbv(*args):
        return subprocess.run([sys.executable, "-m", "cli.main", *args], capture_output=True, text=True,
                              cwd=Path(__file__).resolve().parents[3])

    res = ycbv("pack", str(small_root), str(tmp_path / "cli"), "--frames-per-shard", "3", "--compression", "lzf",
               "--vertmap", "--workers", "2", "--quiet")
    assert res.returncode == 0, res.stderr
    assert "packed 8 frames into 3 shards (3 written, 0 kept)" in res.stdout
    packed = PackedIndex(tmp_path / "cli")
    assert packed.config["compression"] == "lzf" and packed.config["workers"] == 2
    assert_pack_equals_source(DatasetIndex(small_root), packed, vertmap=True)
    assert (tmp_path / "cli" / "models").is_symlink()
    (small_root / "data" / "0003" / "000002-color.png").write_bytes(b"\x89PNG\r\n\x1a\n broken")
    res = ycbv("pack", str(small_root), str(tmp_path / "bad"), "--frames-per-shard", "3", "--workers", "2", "--quiet")
    assert res.returncode == 2
    assert res.stderr.strip().splitlines() == [f"ycbv: error: {small_root / 'data/0003/000002-color.png'}: "
                                               "truncated PNG (no IEND chunk at the end)"]
    res = ycbv("pack", str(tmp_path / "absent"), str(tmp_path / "x"))
    assert res.returncode == 3
    assert res.stderr.strip().splitlines() == [f"ycbv: error: {tmp_path / 'absent'}: dataset root does not exist"]
