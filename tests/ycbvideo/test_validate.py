"""validate.existing_file, the one missing-file guard of the readers: each reader names the missing file,
with its role where it states one, and the CLI's exit code 3."""

from pathlib import Path

import pytest

from annotate.truth import read_truth
from annotate.video import png_header
from ycbvideo.errors import BadInputError, MissingFileError
from ycbvideo.eval.predictions import read_bop_csv, read_csv, read_jsonl
from ycbvideo.eval.targets import read_targets
from ycbvideo.formats.camera_files import load_camera
from ycbvideo.formats.image_sets import read_frame_list
from ycbvideo.formats.keyframes import copy_frame
from ycbvideo.formats.native import read_boxes, read_depth, read_meta
from ycbvideo.models.model_set import load_mesh, read_points_xyz
from ycbvideo.models.objects import read_classes_txt
from ycbvideo.validate import existing_file, float_array, read_json_file

READERS = [  # (reader, the missing file's suffix, the problem stated)
    (read_truth, ".npz", "ground truth file does not exist"), (png_header, ".png", "does not exist"),
    (read_jsonl, ".jsonl", "does not exist"), (read_csv, ".csv", "does not exist"),
    (read_bop_csv, ".csv", "does not exist"), (read_targets, ".json", "targets file does not exist"),
    (load_camera, ".json", "camera file does not exist"), (read_frame_list, ".txt", "does not exist"),
    (read_boxes, "-box.txt", "does not exist"), (read_meta, "-meta.mat", "does not exist"),
    (read_depth, "-depth.png", "does not exist"), (read_points_xyz, ".xyz", "does not exist"),
    (load_mesh, ".obj", "does not exist"), (read_classes_txt, ".txt", "does not exist"),
    (lambda p: read_json_file(p, "extrinsic file"), ".json", "extrinsic file does not exist"),
]


@pytest.mark.parametrize("reader, suffix, problem", READERS)
def test_readers_name_the_missing_file(tmp_path, reader, suffix, problem):
    path = tmp_path / f"absent{suffix}"
    with pytest.raises(MissingFileError) as e:
        reader(path)
    assert str(e.value) == f"{path}: {problem}" and e.value.exit_code == 3


def test_existing_file(tmp_path):
    f = tmp_path / "a.txt"
    f.write_text("x")
    assert existing_file(str(f)) == f and isinstance(existing_file(str(f)), Path)
    with pytest.raises(MissingFileError, match="a folder is no file"):
        existing_file(tmp_path, "a folder is no file")  # a folder is not a file
    with pytest.raises(MissingFileError):
        copy_frame(tmp_path / "000001", tmp_path / "out" / "000001")  # no -meta.mat


def test_float_array():
    assert float_array([[1, "2"], [3, 4.5]], "f", "p").tolist() == [[1.0, 2.0], [3.0, 4.5]]
    assert float_array(range(9), "f", "p", (3, 3))[2, 1] == 7.0
    for bad, shape in ((["a", 1], None), ([1, [2, 3]], None), ({"a": 1}, None), (list(range(8)), (3, 3))):
        with pytest.raises(BadInputError) as e:
            float_array(bad, "cam.json: K", "expected 9 numbers", shape)
        assert str(e.value) == "cam.json: K: expected 9 numbers"
