"""Issue 24, item 3: readers refuse non-finite poses, intrinsics and depth factors at read time, naming the
file and the field (packed shards here; meta.mat and camera files in test_fuzz_readers)."""

from __future__ import annotations

import numpy as np
import pytest

from ycbvideo.errors import BadInputError


@pytest.mark.parametrize("table, value", [("objects/pose", np.nan), ("frames/K", np.inf), ("frames/factor_depth", 0.0)])
def test_a_packed_shard_with_a_non_finite_value_names_shard_frame_and_field(tmp_path, sample_root, table, value):
    import h5py

    from ycbvideo.formats.packed.reader import PackedIndex
    from ycbvideo.formats.packed.writer import PackConfig, pack_dataset

    pack_dataset(PackConfig(root=str(sample_root), out=str(tmp_path / "p")), progress=False)
    shard = tmp_path / "p" / "shard_00000.h5"
    with h5py.File(shard, "r+") as h5:
        data = h5[table][()]
        data.reshape(-1)[0] = value
        h5[table][...] = data
    index = PackedIndex(tmp_path / "p")
    key = index.keys()[0]
    field = {"objects/pose": "poses", "frames/K": "intrinsic_matrix", "frames/factor_depth": "factor_depth"}[table]
    with pytest.raises(BadInputError) as e:
        index.read(key)
    assert e.value.where == f"{shard}: frame {key}: {field}"


def test_pack_refuses_a_nan_pose_in_a_meta_mat(tmp_path, sample_root):
    import shutil

    import scipy.io

    from ycbvideo.formats.packed.writer import PackConfig, pack_dataset

    root = tmp_path / "root"
    shutil.copytree(sample_root, root)
    meta = root / "data" / "0000" / "000001-meta.mat"
    m = {k: v for k, v in scipy.io.loadmat(meta).items() if not k.startswith("__")}
    m["poses"][0, 3, 1] = np.nan
    scipy.io.savemat(meta, m, do_compression=True)
    with pytest.raises(BadInputError, match="contains NaN or infinite values") as e:
        pack_dataset(PackConfig(root=str(root), out=str(tmp_path / "p")), progress=False)
    assert e.value.where == f"{meta}: poses"
    assert not list((tmp_path / "p").glob("shard_*.h5"))


def test_bop_export_into_a_used_out_keeps_only_this_exports_images_and_holds_a_lock(tmp_path, sample_root):
    """Issue 24, item 4: a second export's OUT holds only its own images (the first one's extra image and
    masks are gone), and an export while another holds OUT's lock stops at once (exit 5)."""
    from ycbvideo.errors import ResourceError
    from ycbvideo.formats.bop.dataset import export_bop
    from ycbvideo.resume import output_lock

    out = tmp_path / "bop"
    export_bop(sample_root, out, keys=["0000/000001"])
    scene = out / "test" / "000000"
    stale = {d: scene / d / name for d, name in (("rgb", "000099.png"), ("depth", "000099.png"),
                                                   ("mask", "000099_000000.png"), ("mask_visib", "000099_000000.png"))}
    for p in stale.values():
        p.write_bytes(b"from an earlier export")
    export_bop(sample_root, out, keys=["0000/000001"])
    assert not any(p.exists() for p in stale.values())
    assert sorted(p.name for p in (scene / "rgb").iterdir()) == ["000001.png"]
    with output_lock(out, "test"), pytest.raises(ResourceError, match="is writing this folder"):
        export_bop(sample_root, out, keys=["0000/000001"])



def test_a_second_bop_export_removes_the_scene_folders_of_the_first_that_it_does_not_list(tmp_path, sample_root):
    """Issue 24, item 4: a second export into a used OUT holds only its own scenes: the first export's
    extra scene folder (images, masks, scene JSON) is gone, while a user's file in it and a scene folder no
    record of ours names are kept."""
    import json
    import shutil

    from ycbvideo.formats.bop.dataset import export_bop

    root = tmp_path / "root"
    shutil.copytree(sample_root, root, ignore=shutil.ignore_patterns("data_syn"))
    shutil.copytree(root / "data" / "0000", root / "data" / "0001")
    out, split = tmp_path / "bop", tmp_path / "bop" / "test"
    export_bop(root, out, keys=["0000/000001", "0001/000001"], export_models=False)
    first = sorted(str(p.relative_to(split / "000001")) for p in (split / "000001").rglob("*"))
    assert "scene_gt.json" in first and "rgb/000001.png" in first and "mask_visib/000001_000000.png" in first
    (split / "000001" / "notes.txt").write_text("mine")
    (split / "000007" / "rgb").mkdir(parents=True)
    (split / "000007" / "rgb" / "000001.png").write_bytes(b"a scene of another tool")

    export_bop(root, out, keys=["0000/000001"], export_models=False)
    assert json.loads((out / "ycbv_bop.json").read_text())["splits"]["test"]["scenes"] == [0]
    assert [p.name for p in (split / "000001").iterdir()] == ["notes.txt"]  # ours removed, the user's kept
    assert (split / "000007" / "rgb" / "000001.png").read_bytes() == b"a scene of another tool"
    assert sorted(p.name for p in (split / "000000" / "rgb").iterdir()) == ["000001.png"]
    assert {t["scene_id"] for t in json.loads((out / "test_targets_bop19.json").read_text())} == {0}
