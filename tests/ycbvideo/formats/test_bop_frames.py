"""BOP's model frame (each model re-centred on its bounding box) against the model files' frame, BOP results
CSVs keyed by obj_id, and a plain BOP dataset (models_info.json in mm, obj_ids 1, 2, 5) made here."""

import json
from pathlib import Path

import cv2
import numpy as np
import pytest


from ycbvideo.errors import BadInputError, UnknownObjectError
from ycbvideo.eval.evaluate import evaluate, load_ground_truth, load_model_points
from ycbvideo.eval.predictions import PredictedObject, read_bop_csv, read_predictions, write_bop_csv
from ycbvideo.formats.bop.dataset import export_bop, import_bop
from ycbvideo.formats.bop.models import bbox_centres, model_set_geometry
from ycbvideo.formats.index import DatasetIndex
from ycbvideo.geometry import axis_angle_to_matrix, make_pose
from ycbvideo.models.model_set import ModelSet

from tests.helpers import bop_scenes


def perturbed(T: np.ndarray, rng: np.random.Generator, deg: float = 4.0, mm: float = 6.0) -> np.ndarray:
    axis = rng.normal(size=3)
    dR = axis_angle_to_matrix(axis / np.linalg.norm(axis) * np.deg2rad(deg))
    return make_pose(dR @ T[:3, :3], T[:3, 3] + rng.normal(size=3) * mm / 1000)


def brute_force(T_est, T_gt, pts):
    """(ADD, ADD-S as the toolbox: for each ground-truth point the nearest estimated point), metres."""
    a = pts @ T_est[:3, :3].T + T_est[:3, 3]
    g = pts @ T_gt[:3, :3].T + T_gt[:3, 3]
    add = np.linalg.norm(a - g, axis=1).mean()
    adds = np.min(np.linalg.norm(g[:, None, :] - a[None, :, :], axis=2), axis=1).mean()
    return add, adds


def test_bop_frame_results_give_the_same_table(sample_root, tmp_path):
    models = ModelSet.load(sample_root / "models")
    geometry = model_set_geometry(models)
    centres = bbox_centres(geometry)
    index = DatasetIndex(sample_root)
    keys = ["0000/000001"]
    gt = load_ground_truth(index, keys)
    rng = np.random.default_rng(3)
    preds = {keys[0]: [PredictedObject(int(c), 1.0, perturbed(T, rng)) for c, T in zip(gt.class_ids, gt.poses)]}
    # the BOP-frame copy, made by hand: p_bop = p - c, so T_cam_from_bop = T [I | c]
    recentred = {c: models.by_id(c).points - centres[c] for c in gt.class_ids}
    bop_preds = {keys[0]: [PredictedObject(o.class_id, 1.0, make_pose(o.T_cam_from_obj[:3, :3],
                                                                      o.T_cam_from_obj[:3, 3] + o.T_cam_from_obj[:3, :3] @ centres[o.class_id]))
                           for o in preds[keys[0]]]}
    write_bop_csv(tmp_path / "ycbv.csv", preds)
    write_bop_csv(tmp_path / "bop.csv", bop_preds)
    for o, b in zip(preds[keys[0]], bop_preds[keys[0]]):  # same physical pose: ADD on the re-centred model agrees
        T_gt = gt.poses[list(gt.class_ids).index(o.class_id)]
        T_gt_bop = make_pose(T_gt[:3, :3], T_gt[:3, 3] + T_gt[:3, :3] @ centres[o.class_id])
        assert brute_force(b.T_cam_from_obj, T_gt_bop, recentred[o.class_id])[0] == pytest.approx(
            brute_force(o.T_cam_from_obj, T_gt, models.by_id(o.class_id).points)[0], abs=1e-9)
    points = load_model_points(index.models_dir, gt.class_ids)
    objects = index.objects.with_info({o.name: o for o in geometry})
    _, table_a = evaluate(gt, read_bop_csv(tmp_path / "ycbv.csv"), points)
    _, table_b = evaluate(gt, read_predictions(tmp_path / "bop.csv", objects=objects, bop_frame="bop"), points)
    _, table_wrong = evaluate(gt, read_bop_csv(tmp_path / "bop.csv"), points)
    rows = lambda t: [(r.name, round(r.auc_add, 4), round(r.auc_adds, 4), r.instances) for r in t]  # noqa: E731  (table.csv: 4 decimals)
    assert rows(table_a) == rows(table_b)
    assert rows(table_a) != rows(table_wrong)  # read in the wrong frame, the scores move
    # the writer converts too, and a set without boxes is refused for a BOP-frame file
    write_bop_csv(tmp_path / "bop2.csv", preds, frame="bop", objects=objects)
    a, b = read_bop_csv(tmp_path / "bop.csv")[keys[0]], read_bop_csv(tmp_path / "bop2.csv")[keys[0]]
    assert max(np.abs(x.T_cam_from_obj - y.T_cam_from_obj).max() for x, y in zip(a, b)) < 1e-9
    with pytest.raises(BadInputError, match="bounding box"):
        read_bop_csv(tmp_path / "bop.csv", objects=index.objects, frame="bop")
    with pytest.raises(BadInputError, match="frame"):
        read_bop_csv(tmp_path / "bop.csv", frame="opengl")


def test_export_in_the_bop_frame_and_back(sample_root, real_models, tmp_path):
    res = export_bop(sample_root, tmp_path / "bop", models=real_models, frame="bop")
    assert res.frame == "bop"
    info = json.loads((tmp_path / "bop" / "models" / "models_info.json").read_text())
    meta = json.loads((tmp_path / "bop" / "ycbv_bop.json").read_text())
    centres = bbox_centres(model_set_geometry(real_models))
    for oid, e in info.items():  # models re-centred on their boxes: min = -size / 2
        np.testing.assert_allclose([e["min_x"], e["min_y"], e["min_z"]], [-e["size_x"] / 2, -e["size_y"] / 2, -e["size_z"] / 2], atol=1e-6)
        np.testing.assert_allclose(meta["frame_offsets_mm"][oid], centres[int(oid)] * 1000, atol=1e-9)
    gt = json.loads((tmp_path / "bop" / "test" / "000000" / "scene_gt.json").read_text())["1"]
    frame = DatasetIndex(sample_root).read("0000/000001", vertmap=False)
    for g, o in zip(gt, frame.objects):
        T = o.T_cam_from_obj
        np.testing.assert_allclose(g["cam_t_m2c"], (T[:3, 3] + T[:3, :3] @ centres[o.class_id]) * 1000, atol=1e-9)
    back = import_bop(tmp_path / "bop" / "test", tmp_path / "back")
    assert back.frame == "ycbv"  # the recorded offsets undo the re-centring
    b = DatasetIndex(tmp_path / "back").read("0000/000001", vertmap=False)
    for oa, ob in zip(frame.objects, b.objects):
        assert np.abs(oa.T_cam_from_obj - ob.T_cam_from_obj).max() < 1e-6
    pts = np.loadtxt(tmp_path / "back" / "models" / "025_mug" / "points.xyz")
    lo, hi = real_models["025_mug"].mesh.vertices.min(0), real_models["025_mug"].mesh.vertices.max(0)
    np.testing.assert_allclose([pts.min(0), pts.max(0)], [lo, hi], atol=2e-3)  # back in the model files' frame
    # a BOP-frame dataset without the record (BOP's own YCB-V) is moved with --ycbv-models
    (tmp_path / "bop" / "ycbv_bop.json").unlink()
    (tmp_path / "bop" / "models" / "objects.json").unlink()
    plain = import_bop(tmp_path / "bop" / "test", tmp_path / "plain", objects=DatasetIndex(sample_root).objects)
    assert plain.frame == "bop"
    moved = import_bop(tmp_path / "bop" / "test", tmp_path / "moved", objects=DatasetIndex(sample_root).objects,
                       ycbv_models=sample_root / "models")
    assert moved.frame == "ycbv"
    m = DatasetIndex(tmp_path / "moved").read("0000/000001", vertmap=False)
    for oa, om in zip(frame.objects, m.objects):
        assert np.abs(oa.T_cam_from_obj - om.T_cam_from_obj).max() < 1e-6


# ----------------------------------------------------------------------------- a plain BOP dataset


IDS = bop_scenes.PLAIN_IDS
write_plain_bop = bop_scenes.write_plain_bop


def test_plain_bop_dataset_imports_renders_and_evaluates(tmp_path):
    from ycbvideo.render import Renderer

    poses = write_plain_bop(tmp_path / "ds")
    res = import_bop(tmp_path / "ds" / "test", tmp_path / "root")
    assert res.objects.names == ["obj_000001", "obj_000002", "obj_000005"] and res.objects.ids == [1, 2, 5]
    assert res.frame == "bop" and res.keys == ["0003/000000", "0003/000001"]
    index = DatasetIndex(tmp_path / "root")
    objects = index.objects
    assert [objects.is_symmetric(i) for i in (1, 2, 5)] == [True, True, False]
    assert objects.info(1).diameter == pytest.approx(np.linalg.norm([0.06, 0.04, 0.10]), rel=1e-6)
    models = ModelSet.load(index.models_dir)
    with Renderer(models) as r:
        for key, placed in zip(res.keys, poses):
            fr = index.read(key, vertmap=False)
            assert fr.depth[fr.label > 0].max() < 1.0 and fr.depth.max() > 0.4  # mm -> m
            rendered = r.render(fr.camera, fr.objects, label=True).label
            assert (rendered == fr.label).mean() > 0.995
            for o in fr.objects:
                a, b = rendered == o.class_id, fr.label == o.class_id
                assert (a & b).sum() / (a | b).sum() > 0.97
    # a BOP results CSV keyed by obj_id, evaluated with the set's symmetries
    rng = np.random.default_rng(1)
    gt = load_ground_truth(index, res.keys)
    est = [perturbed(T, rng, deg=8.0, mm=5.0) for T in gt.poses]
    lines = ["scene_id,im_id,obj_id,score,R,t,time"]
    for key, c, T in zip(gt.keys, gt.class_ids, est):
        scene, im = (int(p) for p in key.split("/"))
        lines.append(f"{scene},{im},{c},0.9,{' '.join(str(float(v)) for v in T[:3, :3].reshape(-1))},{' '.join(str(float(v)) for v in T[:3, 3] * 1000)},-1")
    (tmp_path / "res_ds-test.csv").write_text("\n".join(lines) + "\n")
    preds = read_predictions(tmp_path / "res_ds-test.csv", objects=objects)
    points = load_model_points(index.models_dir, gt.class_ids, objects)
    errors, table = evaluate(gt, preds, points, objects)
    for i, (c, T_gt, T_est) in enumerate(zip(gt.class_ids, gt.poses, est)):
        add, adds = brute_force(T_est, T_gt, points[int(c)])
        assert errors.add[i] == pytest.approx(add, abs=1e-6) and errors.adds[i] == pytest.approx(adds, abs=1e-6)
        assert errors.add_or_adds[i] == (errors.adds[i] if c in (1, 2) else errors.add[i])
    assert [r.name for r in table] == ["obj_000001", "obj_000002", "obj_000005", "ALL"]
    # obj_ids 3 and 4 are BOP's (classes.txt keeps their lines: obj_000003, obj_000004); 9 is no object of it
    (tmp_path / "bad.csv").write_text("scene_id,im_id,obj_id,score,R,t,time\n3,0,9,1,1 0 0 0 1 0 0 0 1,0 0 500,-1\n")
    with pytest.raises(UnknownObjectError, match="bad.csv:2"):
        read_predictions(tmp_path / "bad.csv", objects=objects)

