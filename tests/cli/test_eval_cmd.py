"""``ycbv eval`` on tiny roots (tables worked out by hand) and on the real sample frame."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
import scipy.io

from ycbvideo.eval.predictions import PredictedObject, write_bop_csv, write_predictions
from ycbvideo.formats.image_sets import write_frame_list
from ycbvideo.geometry import axis_angle_to_matrix, make_pose, matrix_to_quat

from tests.helpers.cli_runs import ground_truth_predictions, run
from tests.helpers.tiny_roots import make_root

TURN_Z = make_pose(axis_angle_to_matrix([0.0, 0.0, np.pi]), np.zeros(3))


def table(path):
    with open(path) as f:
        return {row["object"]: row for row in csv.DictReader(f)}


@pytest.fixture()
def tiny(tmp_path):
    made = make_root(tmp_path / "root")
    return tmp_path / "root", made


def hand_worked_predictions(root, keys):
    """Exact poses except: the mug in 0048/000003 turned 180 degrees about its z (ADD 0.141 m > 0.1, ADD-S 0 on
    the cube), the brick in 0049/000001 shifted 3 cm, the cracker box in 0049/000003 missing; plus a
    wrong-class and a lower-scored bad prediction that must be ignored."""
    preds = ground_truth_predictions(root, keys)
    mug = next(p for p in preds["0048/000003"] if p.class_id == 14)
    preds["0048/000003"] = [p for p in preds["0048/000003"] if p.class_id != 14] + [
        PredictedObject(14, 0.9, mug.T_cam_from_obj @ TURN_Z)]
    brick = next(p for p in preds["0049/000001"] if p.class_id == 21)
    shifted = brick.T_cam_from_obj.copy()
    shifted[:3, 3] += [0.0, 0.03, 0.0]
    preds["0049/000001"] = [p for p in preds["0049/000001"] if p.class_id != 21] + [PredictedObject(21, 0.9, shifted)]
    preds["0049/000003"] = [p for p in preds["0049/000003"] if p.class_id != 2]
    preds["0048/000001"] += [PredictedObject(5, 1.0, np.eye(4)), PredictedObject(14, 0.1, make_pose(np.eye(3), [1, 1, 1]))]
    return preds


def test_perfect_predictions_score_100_and_report_is_written(tiny, tmp_path, capsys):
    root, made = tiny
    write_predictions(tmp_path / "p.jsonl", ground_truth_predictions(root, made["keyframe"]))
    code, out, err = run(["eval", "--dataset", str(root), "--predictions", str(tmp_path / "p.jsonl"),
                          "--out", str(tmp_path / "rep")], capsys)
    assert code == 0, err
    assert "4 frames, 10 objects, 0 without a prediction" in out and "| **ALL** | **100.0** | **100.0** |" in out
    rows = table(tmp_path / "rep" / "table.csv")
    assert list(rows) == ["003_cracker_box", "025_mug", "061_foam_brick", "ALL"]
    assert all(float(rows[n][c]) == 100.0 for n in rows for c in ("ADD", "ADD-S", "ADD(-S)", "ADD-S<2cm"))
    meta = json.loads((tmp_path / "rep" / "eval_config.json").read_text())
    assert meta["config"]["keyframes"] == str((root / "image_sets" / "keyframe.txt").resolve())
    assert meta["counts"]["instances"] == 10 and "numpy" in meta["versions"]
    assert (tmp_path / "rep" / "curves.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (tmp_path / "rep" / "table.md").read_text().startswith("| object | ADD | ADD-S |")


@pytest.mark.parametrize("convention, add_or_adds_all, add_or_adds_mug", [("ycbv", 80.0, 75.0), ("bop", 90.0, 100.0)])
def test_table_worked_by_hand(tiny, tmp_path, capsys, convention, add_or_adds_all, add_or_adds_mug):
    # ALL ADD: 7 zeros, 0.03, inf, inf -> mrec [0, 0 x7, .03, .1], mpre [0, .1 .. .7, .8, .8]: .03*.8 + .07*.8 = 80
    # ALL ADD-S: 8 zeros, 0.03, inf -> .03*.9 + .07*.9 = 90; mug ADD [0, inf, 0, 0] -> .1 * .75 = 75
    # cracker [0, inf] -> 50; ADD-S < 2 cm: 8 / 10 = 80, brick 3 / 4 = 75
    root, made = tiny
    write_predictions(tmp_path / "p.csv", hand_worked_predictions(root, made["keyframe"]))
    code, out, err = run(["eval", "--dataset", str(root), "--predictions", str(tmp_path / "p.csv"),
                          "--symmetric", convention, "--out", str(tmp_path / "rep")], capsys)
    assert code == 0, err
    rows = table(tmp_path / "rep" / "table.csv")
    expect = {"ALL": (80.0, 90.0, add_or_adds_all, 80.0), "025_mug": (75.0, 100.0, add_or_adds_mug, 100.0),
              "061_foam_brick": (100.0, 100.0, 100.0, 75.0), "003_cracker_box": (50.0, 50.0, 50.0, 50.0)}
    for name, values in expect.items():
        got = tuple(float(rows[name][c]) for c in ("ADD", "ADD-S", "ADD(-S)", "ADD-S<2cm"))
        assert got == pytest.approx(values, abs=1e-9), name
    assert rows["ALL"]["misses"] == "1" and rows["003_cracker_box"]["misses"] == "1"
    assert "1 without a prediction" in out


def pose7(T):
    return np.concatenate([matrix_to_quat(T[:3, :3]), T[:3, 3]])


def test_toolbox_folder_and_bop_csv_give_the_same_table(tiny, tmp_path, capsys):
    root, made = tiny
    keys = made["keyframe"]
    preds = hand_worked_predictions(root, keys)
    write_predictions(tmp_path / "p.jsonl", preds)
    write_bop_csv(tmp_path / "bop.csv", preds)
    folder = tmp_path / "results_PoseCNN_RSS2018"
    folder.mkdir()
    for i, k in enumerate(keys):  # file i <-> keyframe i, as the toolbox reads them
        rois = np.array([[0, p.class_id, 0, 0, 1, 1, p.score] for p in preds[k]])
        scipy.io.savemat(folder / f"{i:06d}.mat", {"rois": rois, "poses": np.stack([pose7(p.T_cam_from_obj) for p in preds[k]])})
    reports = {}
    for name, path in (("jsonl", tmp_path / "p.jsonl"), ("bop", tmp_path / "bop.csv"), ("mat", folder)):
        code, _, err = run(["eval", "--dataset", str(root), "--predictions", str(path), "--out", str(tmp_path / name)], capsys)
        assert code == 0, (name, err)
        reports[name] = table(tmp_path / name / "table.csv")
    for name in ("bop", "mat"):
        for obj, row in reports["jsonl"].items():
            for col in ("ADD", "ADD-S", "ADD(-S)", "ADD-S<2cm"):
                assert float(reports[name][obj][col]) == pytest.approx(float(row[col]), abs=1e-6), (name, obj, col)


def test_errors_are_one_line_with_exit_codes(tiny, tmp_path, capsys):
    root, made = tiny
    write_predictions(tmp_path / "other.jsonl", {"0050/000001": []})
    code, _, err = run(["eval", "--dataset", str(root), "--predictions", str(tmp_path / "other.jsonl")], capsys)
    assert code == 2 and "none of its 1 frames" in err and "Traceback" not in err
    (tmp_path / "bad.jsonl").write_text('{"key": "0048/000001", "objects": [{"class": "025_mug"}]}\n')
    code, _, err = run(["eval", "--dataset", str(root), "--predictions", str(tmp_path / "bad.jsonl")], capsys)
    assert code == 2 and f"{tmp_path / 'bad.jsonl'}:1" in err
    code, _, err = run(["eval", "--dataset", str(tmp_path / "absent"), "--predictions", str(tmp_path / "bad.jsonl")], capsys)
    assert code == 3
    code, _, err = run(["eval", "--dataset", str(root), "--predictions", "x.jsonl", "--symmetric", "all"], capsys)
    assert code == 2 and err == "ycbv: error: --symmetric: 'all' is not one of 'ycbv', 'bop'\n"


def test_real_frame_ground_truth_scores_100_and_a_miss_counts(sample_root, tmp_path, capsys):
    write_frame_list(tmp_path / "kf.txt", ["0000/000001"])
    preds = ground_truth_predictions(sample_root, ["0000/000001"])
    preds["0000/000001"] = preds["0000/000001"][:2]  # the foam brick is missed
    write_predictions(tmp_path / "p.jsonl", preds)
    code, out, err = run(["eval", "--dataset", str(sample_root), "--predictions", str(tmp_path / "p.jsonl"),
                          "--keyframes", str(tmp_path / "kf.txt"), "--out", str(tmp_path / "rep")], capsys)
    assert code == 0, err
    rows = table(tmp_path / "rep" / "table.csv")
    assert float(rows["025_mug"]["ADD"]) == 100.0 and float(rows["009_gelatin_box"]["ADD-S"]) == 100.0
    assert float(rows["061_foam_brick"]["ADD-S"]) == 0.0
    # ALL: [0, 0, inf] -> mrec [0, 0, 0, .1], mpre [0, 1/3, 2/3, 2/3] -> 66.67
    assert float(rows["ALL"]["ADD"]) == pytest.approx(200.0 / 3.0, abs=1e-3)


def test_bop19_scores_worked_by_hand(tiny, tmp_path, capsys):
    """The hand-worked predictions scored as BOP'19 does (cube of side 0.1: diameter sqrt(3) * 0.1 from its
    points; MSSD thresholds k * 0.00866 m): the turned mug's MSSD is 0.141 (no correct threshold), the brick
    shifted 3 cm is correct at k = 4..10 (7 of 10), the missing cracker box at none, the 7 exact poses at all.
    MSPD: the 8 x 8 frames scale pixel errors by 640 / 8, so only the 7 exact poses count. The models have no
    meshes: VSD is not computed and the table says so."""
    root, made = tiny
    write_predictions(tmp_path / "p.jsonl", hand_worked_predictions(root, made["keyframe"]))
    code, out, err = run(["eval", "--dataset", str(root), "--predictions", str(tmp_path / "p.jsonl"), "--bop",
                          "--out", str(tmp_path / "rep")], capsys)
    assert code == 0, err
    rows = table(tmp_path / "rep" / "table.csv")
    assert list(rows) == ["003_cracker_box", "025_mug", "061_foam_brick", "ALL (mean over objects)", "ALL"]
    assert list(rows["ALL"])[7:11] == ["AR_VSD", "AR_MSSD", "AR_MSPD", "AR"]
    expect = {"ALL": (77.0, 70.0), "025_mug": (75.0, 75.0), "061_foam_brick": (92.5, 75.0), "003_cracker_box": (50.0, 50.0),
              "ALL (mean over objects)": ((75.0 + 92.5 + 50.0) / 3, (75.0 + 75.0 + 50.0) / 3)}
    for name, (mssd, mspd) in expect.items():
        assert float(rows[name]["AR_MSSD"]) == pytest.approx(mssd, abs=1e-4), name
        assert float(rows[name]["AR_MSPD"]) == pytest.approx(mspd, abs=1e-4), name
        assert rows[name]["AR_VSD"] == "nan" and rows[name]["AR"] == "nan"
    assert "VSD not computed (no mesh for" in out and "| n/a |" in out
    with open(tmp_path / "rep" / "errors.csv") as f:
        errs = list(csv.DictReader(f))
    brick = next(r for r in errs if r["key"] == "0049/000001" and r["class"] == "061_foam_brick")
    assert float(brick["mssd_m"]) == pytest.approx(0.03, abs=1e-6) and float(brick["add_m"]) == pytest.approx(0.03, abs=1e-6)
    assert "vsd_tau0.05" not in errs[0]
    # without --bop (a plain YCB-Video root) the table is the toolbox's, as before
    code, out, _ = run(["eval", "--dataset", str(root), "--predictions", str(tmp_path / "p.jsonl")], capsys)
    assert code == 0 and "AR_MSSD" not in out and "mean over objects" not in out


def test_targets_file_scores_only_its_instances(tiny, tmp_path, capsys):
    root, made = tiny
    write_predictions(tmp_path / "p.jsonl", hand_worked_predictions(root, made["keyframe"]))
    targets = [{"scene_id": 48, "im_id": 1, "obj_id": 14, "inst_count": 1},
               {"scene_id": 49, "im_id": 3, "obj_id": 2, "inst_count": 1},
               {"scene_id": 49, "im_id": 3, "obj_id": 21, "inst_count": 1}]
    (tmp_path / "test_targets_bop19.json").write_text(json.dumps(targets))
    code, out, err = run(["eval", "--dataset", str(root), "--predictions", str(tmp_path / "p.jsonl"),
                          "--targets", str(tmp_path / "test_targets_bop19.json"), "--out", str(tmp_path / "rep")], capsys)
    assert code == 0, err
    assert "2 frames, 3 objects, 1 without a prediction" in out and "targets: 3 instances listed, 3 found" in out
    rows = table(tmp_path / "rep" / "table.csv")
    assert [rows[n]["instances"] for n in ("003_cracker_box", "025_mug", "061_foam_brick", "ALL")] == ["1", "1", "1", "3"]
    assert float(rows["ALL"]["AR_MSSD"]) == pytest.approx(200.0 / 3.0, abs=1e-4)
    (tmp_path / "bad.json").write_text(json.dumps([{"scene_id": 48, "im_id": 1, "obj_id": 14}]))
    code, _, err = run(["eval", "--dataset", str(root), "--predictions", str(tmp_path / "p.jsonl"),
                        "--targets", str(tmp_path / "bad.json")], capsys)
    assert code != 0 and "bad.json: entry 0" in err and "inst_count" in err


def test_a_full_disk_leaves_the_previous_report_whole(tiny, tmp_path, capsys, monkeypatch):
    """A report that cannot be finished (curves.png, the last file drawn, hits ENOSPC half written) renames
    nothing: the previous report stays byte for byte, no temporary file is left, and the error is one line
    naming curves.png with exit 5."""
    import errno

    from ycbvideo.eval import evaluate

    root, made = tiny
    write_predictions(tmp_path / "p.jsonl", ground_truth_predictions(root, made["keyframe"]))
    argv = ["eval", "--dataset", str(root), "--predictions", str(tmp_path / "p.jsonl"), "--out", str(tmp_path / "rep")]
    assert run(argv, capsys)[0] == 0
    before = {p.name: p.read_bytes() for p in (tmp_path / "rep").iterdir()}
    write_predictions(tmp_path / "p.jsonl", hand_worked_predictions(root, made["keyframe"]))  # a different table

    def full_disk(path, *args):
        path.write_bytes(b"\x89PNG half")
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(evaluate, "_save_curves", full_disk)
    code, _, err = run(argv, capsys)
    assert code == 5 and len(err.strip().splitlines()) == 1 and "curves.png" in err, err
    assert {p.name: p.read_bytes() for p in (tmp_path / "rep").iterdir()} == before
    monkeypatch.undo()
    assert run(argv, capsys)[0] == 0 and (tmp_path / "rep" / "table.csv").read_bytes() != before["table.csv"]
