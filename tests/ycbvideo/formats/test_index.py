"""The dataset index, image sets, and that `import ycbvideo` stays light."""

import subprocess
import sys

import numpy as np
import pytest

from ycbvideo.errors import BadInputError, MissingFileError
from ycbvideo.formats.image_sets import make_key, parse_key, read_frame_list, write_frame_list
from ycbvideo.formats.index import DatasetIndex


def test_dataset_index(sample_root):
    index = DatasetIndex(sample_root)
    assert index.videos == ["0000"]
    assert index.keys() == ["0000/000001", "data_syn/000000"]
    assert index.prefix("0000/000001") == sample_root / "data" / "0000" / "000001"
    assert index.prefix("data_syn/000000") == sample_root / "data_syn" / "000000"
    keyframes = index.image_set("keyframe")
    assert len(keyframes) == 2949 and keyframes[0] == "0048/000001"
    assert index.read("0000/000001", vertmap=False).key == "0000/000001"
    np.testing.assert_array_equal(index.read_meta("0000/000001")["cls_indexes"], [8, 14, 21])


def test_index_errors(tmp_path):
    with pytest.raises(MissingFileError):
        DatasetIndex(tmp_path / "nope")
    with pytest.raises(BadInputError, match="neither data/ nor data_syn/"):
        DatasetIndex(tmp_path)


def test_incomplete_frames_are_not_listed(sample_root, tmp_path):
    import shutil

    video = tmp_path / "data" / "0003"
    video.mkdir(parents=True)
    for f in (sample_root / "data" / "0000").iterdir():
        shutil.copy(f, video / f.name)
    (video / "000002-color.png").write_bytes(b"partial")  # a frame whose meta was never written
    (video / ".000003-meta.abc.tmp.mat").write_bytes(b"")  # a temporary file of a killed writer
    assert DatasetIndex(tmp_path).frames("0003") == ["0003/000001"]


def test_frame_lists(tmp_path):
    assert parse_key("0048/000001") == (48, 1) and make_key(48, 1) == "0048/000001"
    write_frame_list(tmp_path / "keyframe.txt", ["0048/000001", "0091/000010", "data_syn/000007"])
    assert read_frame_list(tmp_path / "keyframe.txt") == ["0048/000001", "0091/000010", "data_syn/000007"]
    with pytest.raises(BadInputError, match="data_syn/7"):
        write_frame_list(tmp_path / "bad_syn.txt", ["data_syn/7"])
    (tmp_path / "bad.txt").write_text("0048/000001\n48/1\n")
    with pytest.raises(BadInputError, match="bad.txt:2"):
        read_frame_list(tmp_path / "bad.txt")


def test_densefusion_frame_lists(tmp_path):
    """DenseFusion / PVN3D / FFB6D lists (dataset_config/test_data_list.txt): data/NNNN/FFFFFF and
    data_syn/FFFFFF lines read as ycbv keys, and are written back in either form."""
    from ycbvideo.formats.image_sets import list_line

    (tmp_path / "test_data_list.txt").write_text("data/0048/000001\ndata/0059/001860\r\n\ndata_syn/000000\n0050/000002\n")
    keys = read_frame_list(tmp_path / "test_data_list.txt")
    assert keys == ["0048/000001", "0059/001860", "data_syn/000000", "0050/000002"]
    assert parse_key("data/0059/001860") == (59, 1860) and parse_key(" 0059/001860 ") == (59, 1860)
    write_frame_list(tmp_path / "df.txt", keys, style="densefusion")
    assert (tmp_path / "df.txt").read_text() == "data/0048/000001\ndata/0059/001860\ndata_syn/000000\ndata/0050/000002\n"
    write_frame_list(tmp_path / "ours.txt", read_frame_list(tmp_path / "df.txt"))
    assert (tmp_path / "ours.txt").read_text() == "0048/000001\n0059/001860\ndata_syn/000000\n0050/000002\n"
    assert list_line("data/0048/000001") == "0048/000001" and list_line("data_syn/000003", "densefusion") == "data_syn/000003"
    for bad in ("data/48/1", "data_syn/0048/000001", "data/data/0048/000001", "rgb/0048/000001", "data/0048/000001-color.png"):
        (tmp_path / "bad.txt").write_text(f"data/0048/000001\n{bad}\n")
        with pytest.raises(BadInputError, match="bad.txt:2: expected a key 'NNNN/FFFFFF', 'data/NNNN/FFFFFF' or 'data_syn/FFFFFF'"):
            read_frame_list(tmp_path / "bad.txt")
    with pytest.raises(BadInputError, match="expected a key 'NNNN/FFFFFF' \\(or 'data/NNNN/FFFFFF'\\)"):
        parse_key("data_syn/000000")
    with pytest.raises(BadInputError, match="style"):
        write_frame_list(tmp_path / "x.txt", keys, style="pvn3d")


def test_import_ycbvideo_is_light():
    code = (
        "import sys, ycbvideo, ycbvideo.models.model_set, ycbvideo.formats.native, ycbvideo.formats.index, ycbvideo.formats.bop.dataset, "
        "ycbvideo.geometry, ycbvideo.formats.describe\n"
        "heavy = [m for m in ('torch', 'pyrender', 'open3d', 'trimesh', 'matplotlib') if m in sys.modules]\n"
        "print(','.join(heavy))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == ""


def test_errors_survive_pickling():
    import pickle

    from ycbvideo.errors import MissingFileError, UnknownObjectError

    for err in (BadInputError("a.png", "truncated"), MissingFileError("b.mat"), UnknownObjectError("x", "unknown")):
        back = pickle.loads(pickle.dumps(err))
        assert type(back) is type(err) and str(back) == str(err) and back.where == err.where
        assert back.exit_code == err.exit_code
