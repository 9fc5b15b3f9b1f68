"""Object models, the dataset index, image sets, and that `import ycbvideo` stays light."""

import subprocess
import sys

import numpy as np
import pytest

from ycbvideo.errors import BadInputError, MissingFileError, UnknownObjectError
from ycbvideo.formats.image_sets import make_key, parse_key, read_classes, read_frame_list, write_frame_list
from ycbvideo.formats.index import DatasetIndex
from ycbvideo.models.classes import CLASS_NAMES, SYMMETRIC_CLASSES, class_id, class_name, is_symmetric
from ycbvideo.models.model_set import ModelSet


def test_class_ids_follow_classes_txt(sample_root):
    assert read_classes(sample_root / "image_sets" / "classes.txt") == list(CLASS_NAMES)
    assert class_id("002_master_chef_can") == 1 and class_id("061_foam_brick") == 21
    assert class_name(14) == "025_mug"
    with pytest.raises(UnknownObjectError):
        class_name(0)
    with pytest.raises(UnknownObjectError):
        class_name(22)


def test_two_symmetry_conventions():
    assert SYMMETRIC_CLASSES["ycbv"] < SYMMETRIC_CLASSES["bop"]
    assert SYMMETRIC_CLASSES["bop"] - SYMMETRIC_CLASSES["ycbv"] == {"002_master_chef_can", "025_mug", "040_large_marker"}
    assert is_symmetric("036_wood_block") and not is_symmetric("025_mug", "ycbv") and is_symmetric("025_mug", "bop")


def test_real_models_points_extents_diameter(sample_root):
    models = ModelSet.load(sample_root / "models")
    assert models.names == ["009_gelatin_box", "025_mug", "061_foam_brick"]
    box = models["009_gelatin_box"]
    assert box.points.shape == (2621, 3) and box.class_id == 8
    np.testing.assert_allclose(box.extents, [0.088946, 0.100787, 0.029985], atol=1e-6)
    # brute-force diameter agrees with the hull-based one
    p = box.points
    brute = max(np.linalg.norm(p[i] - p, axis=1).max() for i in range(len(p)))
    assert box.diameter == pytest.approx(brute, abs=1e-12)
    assert models["061_foam_brick"].is_symmetric("ycbv")
    with pytest.raises(MissingFileError, match="003_cracker_box"):
        models["003_cracker_box"]
    with pytest.raises(UnknownObjectError):
        models["999_duck"]


def test_real_meshes_load_lazily_with_offsets(sample_root, shared_data, mesh_offsets):
    models = ModelSet.load(sample_root / "models", mesh_root=shared_data / "ycb_meshes", mesh_translations=mesh_offsets)
    mug = models["025_mug"]
    assert "mesh" not in mug.__dict__  # not loaded yet
    mesh = mug.mesh
    # the shifted scan lies on the dataset's points: median distance from points to vertices ~1 mm
    from scipy.spatial import cKDTree

    d, _ = cKDTree(mesh.vertices).query(mug.points)
    assert np.median(d) < 0.002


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


def test_points_of_a_model_without_points_xyz_are_the_same_every_run(tmp_path):
    """The fallback samples the mesh with a fixed seed: two loads (as two runs of eval) give the same
    2,620 points, all on the surface of the mesh."""
    import trimesh

    folder = tmp_path / "models" / "003_cracker_box"
    folder.mkdir(parents=True)
    trimesh.creation.box(extents=(0.16, 0.21, 0.07)).export(folder / "textured.obj")
    runs = [ModelSet.load(tmp_path / "models")["003_cracker_box"].points for _ in range(2)]
    assert runs[0].shape == (2620, 3)
    np.testing.assert_array_equal(runs[0], runs[1])
    half = np.array([0.08, 0.105, 0.035])
    on_a_face = np.isclose(np.abs(runs[0]), half, atol=1e-9).any(axis=1) & np.all(np.abs(runs[0]) <= half + 1e-9, axis=1)
    assert on_a_face.all()
