"""Predictions: our JSON-lines and CSV formats (round trips, errors naming file and line), the
YCB-Video toolbox / DenseFusion MAT result folders, and BOP results CSV (mm -> m)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.io

from ycbvideo.errors import BadInputError, MissingFileError, UnknownObjectError
from ycbvideo.eval import predictions as P
from ycbvideo.geometry import axis_angle_to_matrix, make_pose, matrix_to_quat


def sample_predictions() -> P.Predictions:
    T1 = make_pose(axis_angle_to_matrix([0.2, -0.4, 1.1]), [0.05, -0.02, 0.71])
    T2 = make_pose(axis_angle_to_matrix([2.9, 0.3, 0.1]), [-0.11, 0.08, 0.93])
    return {
        "0048/000001": [P.PredictedObject(14, 0.93, T1, (100.0, 120.5, 180.0, 200.0)),
                        P.PredictedObject(21, 0.5, T2, None)],
        "0049/000040": [P.PredictedObject(2, 0.7, T2, None)],
        "0050/000007": [],
    }


def assert_same(a: P.Predictions, b: P.Predictions, keys=None) -> None:
    assert list(a) == list(keys or b)
    for k in a:
        assert len(a[k]) == len(b[k])
        for x, y in zip(a[k], b[k]):
            assert x.class_id == y.class_id and x.score == pytest.approx(y.score, abs=1e-12)
            assert np.allclose(x.T_cam_from_obj, y.T_cam_from_obj, atol=1e-10)
            assert (x.box is None) == (y.box is None)
            if x.box is not None:
                assert np.allclose(x.box, y.box)


def test_jsonl_round_trip(tmp_path):
    preds = sample_predictions()
    path = P.write_predictions(tmp_path / "p.jsonl", preds)
    back = P.read_predictions(path)
    assert_same(back, preds)
    assert back["0050/000007"] == []  # a frame with no objects survives in JSON lines


def test_csv_round_trip_drops_only_empty_frames(tmp_path):
    preds = sample_predictions()
    path = P.write_predictions(tmp_path / "p.csv", preds)
    assert path.read_text().splitlines()[0] == ",".join(P.CSV_COLUMNS)
    back = P.read_predictions(path)
    assert_same(back, {k: v for k, v in preds.items() if v})


def test_jsonl_reads_documented_example_with_ids_and_defaults(tmp_path):
    q = matrix_to_quat(axis_angle_to_matrix([0.0, 0.0, np.pi / 2]))
    path = tmp_path / "p.jsonl"
    path.write_text(
        '{"key": "0048/000001", "objects": [{"class": 14, "pose": [%f, %f, %f, %f, 0.1, 0.2, 0.7]},'
        ' {"class": "061_foam_brick", "score": 0.25, "pose": [2, 0, 0, 0, 0, 0, 1], "box": [1, 2, 3, 4]}]}\n'
        % tuple(q))
    objs = P.read_jsonl(path)["0048/000001"]
    assert objs[0].name == "025_mug" and objs[0].score == 1.0 and objs[0].box is None
    assert np.allclose(objs[0].T_cam_from_obj[:3, :3], [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-6)
    assert np.allclose(objs[0].T_cam_from_obj[:3, 3], [0.1, 0.2, 0.7])
    assert np.allclose(objs[1].T_cam_from_obj, make_pose(np.eye(3), [0, 0, 1]))  # quaternion normalised
    assert objs[1].box == (1.0, 2.0, 3.0, 4.0)


@pytest.mark.parametrize(
    "line, message",
    [
        ("{not json", "not valid JSON"),
        ('{"objects": []}', "expected an object"),
        ('{"key": "0048/000002", "objects": [{"class": "025_mug", "pose": [1, 0, 0, 0, 0, 0]}]}', "7 numbers"),
        ('{"key": "0048/000002", "objects": [{"class": "999_thing", "pose": [1, 0, 0, 0, 0, 0, 1]}]}', "unknown object"),
        ('{"key": "0048/000002", "objects": [{"class": 22, "pose": [1, 0, 0, 0, 0, 0, 1]}]}', "not in 1..21"),
        ('{"key": "0048/000002", "objects": [{"class": 1, "pose": [0, 0, 0, 0, 0, 0, 1]}]}', "quaternion is zero"),
        ('{"key": "0048/000001", "objects": []}', "already given on line 1"),
    ],
)
def test_jsonl_errors_name_file_and_line(tmp_path, line, message):
    path = tmp_path / "bad.jsonl"
    path.write_text('{"key": "0048/000001", "objects": []}\n' + line + "\n")
    with pytest.raises(BadInputError, match=message) as e:
        P.read_jsonl(path)
    assert f"{path}:2" in str(e.value)


@pytest.mark.parametrize(
    "row, message",
    [
        ("0048/000001,025_mug,0.9,1,0,0,0,0,0", "expected 14 columns"),
        ("0048/000001,025_mug,0.9,1,0,0,0,0,0,x,,,,", "7 numbers"),
        ("0048/000001,025_mug,0.9,1,0,0,0,0,0,1,5,6,,", "all filled or all empty"),
        ("0048/000001,mug,0.9,1,0,0,0,0,0,1,,,,", "unknown object"),
    ],
)
def test_csv_errors_name_file_and_line(tmp_path, row, message):
    path = tmp_path / "bad.csv"
    path.write_text(",".join(P.CSV_COLUMNS) + "\n0048/000001,025_mug,0.9,1,0,0,0,0,0,1,,,,\n" + row + "\n")
    with pytest.raises(BadInputError, match=message) as e:
        P.read_csv(path)
    assert f"{path}:3" in str(e.value)


def test_csv_header_is_checked_and_may_omit_box_columns(tmp_path):
    path = tmp_path / "p.csv"
    path.write_text("key,cls,score\n")
    with pytest.raises(BadInputError, match="expected the header"):
        P.read_csv(path)
    path.write_text(",".join(P.CSV_COLUMNS[:10]) + "\n0048/000001,7,0.5,1,0,0,0,0.01,0.02,0.5\n")
    (obj,) = P.read_csv(path)["0048/000001"]
    assert obj.name == "008_pudding_box" and obj.box is None
    assert np.allclose(obj.T_cam_from_obj[:3, 3], [0.01, 0.02, 0.5])


def test_unknown_type_and_missing_file(tmp_path):
    with pytest.raises(MissingFileError):
        P.read_predictions(tmp_path / "none.jsonl")
    (tmp_path / "p.txt").write_text("x")
    with pytest.raises(BadInputError, match="unknown predictions type"):
        P.read_predictions(tmp_path / "p.txt")


# ----------------------------------------------------------------------------- toolbox / DenseFusion


def pose7(T):
    return np.concatenate([matrix_to_quat(T[:3, :3]), T[:3, 3]])


def test_posecnn_toolbox_folder(tmp_path):
    """PoseCNN's results_PoseCNN_RSS2018 layout: %06d.mat per keyframe index, rois N x 7, poses N x 7."""
    T1 = make_pose(axis_angle_to_matrix([0.1, 0.2, 0.3]), [0.02, 0.03, 0.8])
    T2 = make_pose(axis_angle_to_matrix([-1.0, 0.5, 0.0]), [-0.1, 0.0, 0.9])
    rois0 = np.array([[0, 14, 10, 20, 110, 220, 0.9], [0, 21, 300, 40, 350, 90, 0.6]])
    folder = tmp_path / "results_PoseCNN_RSS2018"
    folder.mkdir()
    scipy.io.savemat(folder / "000000.mat", {"rois": rois0, "poses": np.stack([pose7(T1), pose7(T2)]),
                                              "poses_icp": np.stack([pose7(T2), pose7(T1)])})
    scipy.io.savemat(folder / "000001.mat", {"rois": np.zeros((0, 7)), "poses": np.zeros((0, 7)), "poses_icp": []})
    keys = ["0048/000001", "0048/000036"]
    preds = P.read_predictions(folder, keys=keys)
    assert list(preds) == keys and preds["0048/000036"] == []
    a, b = preds["0048/000001"]
    assert (a.name, b.name) == ("025_mug", "061_foam_brick")
    assert (a.score, b.score) == (0.9, 0.6) and a.box == (10.0, 20.0, 110.0, 220.0)
    assert np.allclose(a.T_cam_from_obj, T1) and np.allclose(b.T_cam_from_obj, T2)
    icp = P.read_toolbox_results(folder, keys, poses_field="poses_icp")
    assert np.allclose(icp["0048/000001"][0].T_cam_from_obj, T2)
    with pytest.raises(BadInputError, match="2 result files but the keyframe list has 3"):
        P.read_toolbox_results(folder, keys + ["0048/000047"])
    with pytest.raises(BadInputError, match="needs the keyframe list"):
        P.read_predictions(folder)


def test_densefusion_folder_takes_classes_from_posecnn_rois(tmp_path):
    """DenseFusion's eval_ycb.py: %04d.mat with only 'poses' (rows in PoseCNN rois order; zeros = lost)."""
    T1 = make_pose(axis_angle_to_matrix([0.3, 0.0, 0.0]), [0.0, 0.05, 0.6])
    posecnn, dense = tmp_path / "posecnn", tmp_path / "dense"
    posecnn.mkdir()
    dense.mkdir()
    scipy.io.savemat(posecnn / "000000.mat", {"rois": np.array([[0, 8, 1, 2, 3, 4, 0.8], [0, 14, 5, 6, 7, 8, 0.7]]),
                                              "poses": np.zeros((2, 7)) + [1, 0, 0, 0, 0, 0, 1]})
    scipy.io.savemat(dense / "0000.mat", {"poses": [pose7(T1).tolist(), [0.0] * 7]})
    preds = P.read_toolbox_results(dense, ["0048/000001"], rois_folder=posecnn)
    (obj,) = preds["0048/000001"]  # the lost second detection is no prediction
    assert obj.name == "009_gelatin_box" and obj.score == pytest.approx(0.8)
    assert np.allclose(obj.T_cam_from_obj, T1)
    with pytest.raises(BadInputError, match="no 'rois' field"):
        P.read_toolbox_results(dense, ["0048/000001"])


def test_toolbox_bad_files_are_named(tmp_path):
    folder = tmp_path / "r"
    folder.mkdir()
    scipy.io.savemat(folder / "000000.mat", {"rois": np.zeros((1, 7)) + [0, 3, 0, 0, 1, 1, 1], "poses": np.ones((1, 6))})
    with pytest.raises(BadInputError, match="000000.mat: poses.*N x 7"):
        P.read_toolbox_results(folder, ["0048/000001"])
    scipy.io.savemat(folder / "000000.mat", {"rois": np.zeros((2, 7)), "poses": np.ones((1, 7))})
    with pytest.raises(BadInputError, match="1 poses but 2 rois"):
        P.read_toolbox_results(folder, ["0048/000001"])
    (folder / "000000.mat").write_bytes(b"not a mat file")
    with pytest.raises(BadInputError, match="cannot read MAT file"):
        P.read_toolbox_results(folder, ["0048/000001"])


# ----------------------------------------------------------------------------- BOP


def test_bop_csv_reader_converts_mm_to_m(tmp_path):
    path = tmp_path / "posecnn_ycbv-test.csv"
    path.write_text("scene_id,im_id,obj_id,score,R,t,time\n"
                    "48,1,14,0.75,0 -1 0 1 0 0 0 0 1,10 -20 650.5,0.12\n"
                    "59,1857,1,1,1 0 0 0 1 0 0 0 1,0 0 1000,-1\n")
    preds = P.read_predictions(path)
    assert list(preds) == ["0048/000001", "0059/001857"]
    (mug,) = preds["0048/000001"]
    assert mug.name == "025_mug" and mug.score == 0.75
    assert np.allclose(mug.T_cam_from_obj[:3, :3], [[0, -1, 0], [1, 0, 0], [0, 0, 1]])
    assert np.allclose(mug.T_cam_from_obj[:3, 3], [0.010, -0.020, 0.6505])
    assert preds["0059/001857"][0].name == "002_master_chef_can"
    assert np.allclose(preds["0059/001857"][0].T_cam_from_obj[:3, 3], [0, 0, 1.0])


def test_bop_csv_round_trip_and_errors(tmp_path):
    preds = {k: v for k, v in sample_predictions().items() if v}
    path = P.write_bop_csv(tmp_path / "r.csv", preds)
    back = P.read_bop_csv(path)
    for k in preds:
        for x, y in zip(back[k], preds[k]):
            assert x.class_id == y.class_id and np.allclose(x.T_cam_from_obj, y.T_cam_from_obj, atol=1e-9)
    bad = tmp_path / "bad.csv"
    bad.write_text("48,1,14,0.75,2 0 0 0 1 0 0 0 1,0 0 600,-1\n")  # no header; R not a rotation
    with pytest.raises(BadInputError, match="not a rotation") as e:
        P.read_bop_csv(bad)
    assert f"{bad}:1" in str(e.value)
    bad.write_text("48,1,14,0.75,1 0 0 0 1 0 0 0 1,0 0,-1\n")
    with pytest.raises(BadInputError, match="t \\(3 values, mm\\)"):
        P.read_bop_csv(bad)
    bad.write_text("48,1,0,0.75,1 0 0 0 1 0 0 0 1,0 0 1,-1\n")
    with pytest.raises(UnknownObjectError):
        P.read_bop_csv(bad)


def test_bop_csv_rotations_rounded_as_released_are_projected_and_counted(tmp_path):
    """BOP files round R (LM-O's ground truth: |R R^T - I| up to 0.0096): R rounded to 3 decimals is read as
    the nearest rotation and counted; a matrix 0.1 off orthonormal is refused naming the line and field."""
    R = axis_angle_to_matrix([0.3, -0.2, 0.5])
    rounded = np.round(R, 3)
    path = tmp_path / "r.csv"
    path.write_text("scene_id,im_id,obj_id,score,R,t,time\n"
                    f"48,1,14,0.9,{' '.join(f'{v:.3f}' for v in rounded.reshape(-1))},0 0 600,-1\n"
                    "48,1,21,0.8,1 0 0 0 1 0 0 0 1,10 0 600,-1\n")
    stats: dict = {}
    got = P.read_bop_csv(path, stats=stats)["0048/000001"][0].T_cam_from_obj[:3, :3]
    np.testing.assert_allclose(got @ got.T, np.eye(3), atol=1e-12)
    assert np.abs(got - R).max() < 1e-3 and np.linalg.det(got) == pytest.approx(1.0)
    assert stats["rotations_projected"] == 1 and 0 < stats["max_rotation_correction"] < 1e-3
    off = rounded.copy()
    off[0, 0] += 0.1
    path.write_text(f"48,1,14,0.9,{' '.join(str(v) for v in off.reshape(-1))},0 0 600,-1\n")
    with pytest.raises(BadInputError, match="more than rounding") as e:
        P.read_bop_csv(path)
    assert f"{path}:1: R" in str(e.value)


def test_readers_convert_rows_as_one_stack_identically_and_name_the_bad_row(tmp_path):
    """The CSV and MAT readers check and convert all rows at once: the poses equal, bit for bit, those of
    the quaternion alone (quat_to_matrix of one row), and a bad row is still named by its line / row."""
    from ycbvideo.geometry import quat_to_matrix

    rng = np.random.default_rng(3)
    rows = np.concatenate([rng.normal(size=(40, 4)), rng.uniform(-0.2, 0.9, size=(40, 3))], axis=1)
    T = P.poses_from_pose7(rows, [f"row {i}" for i in range(40)])
    for i in (0, 17, 39):
        assert np.array_equal(T[i, :3, :3], quat_to_matrix(rows[i, :4])) and np.array_equal(T[i, :3, 3], rows[i, 4:])
    lines = [",".join(P.CSV_COLUMNS)] + [f"0048/{i + 1:06d},{1 + i % 21},{0.5},{','.join(repr(float(v)) for v in r)},,,," for i, r in enumerate(rows)]
    path = tmp_path / "p.csv"
    path.write_text("\n".join(lines) + "\n")
    read = P.read_csv(path)
    assert np.array_equal(read["0048/000018"][0].T_cam_from_obj, T[17])
    lines[30] = lines[30].replace(repr(float(rows[29, 5])), "nan")
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(BadInputError, match=f"{path}:31: pose .*NaN"):
        P.read_csv(path)
    folder = tmp_path / "r"
    folder.mkdir()
    poses = rows[:3].copy()
    poses[2, :4] = 1e-9  # not the all-zero of a lost detection, but no rotation either
    scipy.io.savemat(folder / "000000.mat", {"rois": np.array([[0, 3, 0, 0, 1, 1, 0.5]] * 3), "poses": poses})
    with pytest.raises(BadInputError, match="000000.mat: poses row 3: pose quaternion is zero"):
        P.read_toolbox_results(folder, ["0048/000001"])
    scipy.io.savemat(folder / "000000.mat", {"rois": np.array([[0, 3, 0, 0, 1, 1, 0.5], [0, 99, 0, 0, 1, 1, 0.5]]),
                                              "poses": rows[:2]})
    with pytest.raises(UnknownObjectError, match="000000.mat: rois row 2"):
        P.read_toolbox_results(folder, ["0048/000001"])


@pytest.mark.parametrize("obj, message", [
    ('{"class": 1, "pose": [1, 0, 0, 0, 0, 0, 1], "score": [1]}', "score must be 1 numbers"),
    ('{"class": 1, "pose": [1, 0, 0, 0, 0, 0, 1], "box": 5}', "box .* must be 4 numbers, got 5"),
    ('{"class": 1, "pose": [1, 0, 0, 0, 0, 1]}', "pose .* must be 7 numbers"),
])
def test_jsonl_rows_checked_at_once_still_name_the_bad_object(tmp_path, obj, message):
    path = tmp_path / "p.jsonl"
    good = '{"class": 2, "pose": [1, 0, 0, 0, 0, 0, 1]}'
    path.write_text(f'{{"key": "0048/000001", "objects": [{good}]}}\n{{"key": "0048/000002", "objects": [{good}, {obj}]}}\n')
    with pytest.raises(BadInputError, match=message) as e:
        P.read_jsonl(path)
    assert f"{path}:2: objects[1]" in str(e.value)


BOP_ROW = "48,1,14,0.9,1 0 0 0 1 0 0 0 1,10 20 700,0.5"


@pytest.mark.parametrize("header", [True, False])
def test_bop_csv_errors_name_the_line_past_blank_lines(tmp_path, header):
    """Blank lines count in the line numbers of the messages; a header, where there is one, is line 1."""
    path = tmp_path / "bad.csv"
    first = ",".join(P.BOP_COLUMNS) + "\n" if header else ""
    path.write_text(first + BOP_ROW + "\n\n48,1,14,0.9\n")
    with pytest.raises(BadInputError) as e:
        P.read_bop_csv(path)
    assert str(e.value) == f"{path}:{4 if header else 3}: expected 7 columns ({','.join(P.BOP_COLUMNS)}), got 4"
    path.write_text(first + BOP_ROW + "\n   \n" + BOP_ROW.replace("0.9", "0.4") + "\n")
    with pytest.raises(BadInputError, match="twice") as e:
        P.read_bop_csv(path)
    lines = (2, 4) if header else (1, 3)
    assert f"{path}:{lines[0]}" in str(e.value) and f"{path}:{lines[1]}" in str(e.value)
    path.write_text(first + BOP_ROW + "\n\n" + BOP_ROW.replace("10 20 700", "15 20 700") + "\n")
    preds = P.read_bop_csv(path)
    assert list(preds) == ["0048/000001"] and [o.T_cam_from_obj[0, 3] for o in preds["0048/000001"]] == [0.01, 0.015]
