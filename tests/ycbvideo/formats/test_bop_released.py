"""BOP data as released: rotations rounded as BOP stores them (projected, counted, refused beyond rounding),
classes.txt keeping obj_ids with gaps, a BOP models folder keeping its obj_ids and models_info.json's
symmetries and diameters, and disagreements between object records named with both files."""

import json

import numpy as np
import pytest

from ycbvideo.errors import BadInputError
from ycbvideo.formats.bop.dataset import import_bop
from ycbvideo.formats.index import DatasetIndex
from ycbvideo.models.model_set import ModelSet

from tests.helpers import bop_scenes
from tests.helpers.bop_scenes import write_plain_bop


def test_rounded_ground_truth_imports_as_released(tmp_path):
    from ycbvideo.geometry import nearest_rotation
    from ycbvideo.models.objects import read_classes_txt
    from ycbvideo.render import Renderer

    poses = write_plain_bop(tmp_path / "ds", decimals=2)
    stored = json.loads((tmp_path / "ds" / "test" / "000003" / "scene_gt.json").read_text())
    off = [np.abs(np.reshape(g["cam_R_m2c"], (3, 3)) @ np.reshape(g["cam_R_m2c"], (3, 3)).T - np.eye(3)).max()
           for im in stored.values() for g in im]
    assert 2e-3 < max(off) < 0.05  # as LM-O's: far beyond 1e-4, within rounding
    res = import_bop(tmp_path / "ds" / "test", tmp_path / "root")
    index = DatasetIndex(tmp_path / "root")
    corrections = []
    for key, im in zip(res.keys, ("0", "1")):
        fr = index.read(key, vertmap=False)
        for o, g, (_, T_exact) in zip(fr.objects, stored[im], poses[int(im)]):
            R = o.T_cam_from_obj[:3, :3]
            np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-9)  # a rotation now
            R_stored = np.reshape(g["cam_R_m2c"], (3, 3))
            U, _, Vt = np.linalg.svd(R_stored)
            np.testing.assert_allclose(R, U @ Vt, atol=1e-9)  # the nearest one (Frobenius) to the stored values
            assert np.abs(R - T_exact[:3, :3]).max() < 0.01
            corrections.append(np.abs(U @ Vt - R_stored).max())
    rec = json.loads((tmp_path / "root" / "bop_import.json").read_text())["rotations"]
    assert rec["read"] == 6 and rec["projected"] == res.rotations.projected == sum(c > 1e-6 for c in corrections) >= 5
    assert rec["largest_correction"] == pytest.approx(max(corrections), rel=1e-9) and "scene_gt.json: image " in rec["largest_at"]
    assert res.rotations.summary().startswith(f"{rec['projected']} of 6 rotations projected")
    # classes.txt numbers by line: obj_ids 1, 2, 5 keep theirs, with placeholders for 3 and 4
    assert read_classes_txt(tmp_path / "root" / "image_sets" / "classes.txt") == [
        "obj_000001", "obj_000002", "obj_000003", "obj_000004", "obj_000005"]
    assert [index.objects.id_of(n) for n in ("obj_000001", "obj_000002", "obj_000005")] == [1, 2, 5]
    assert index.objects.info(5).diameter == pytest.approx(res.objects.info(5).diameter)
    # the Renderer takes the stored (rounded) pose as well, drawn as its nearest rotation
    models = ModelSet.load(index.models_dir)
    g = stored["0"][0]
    T_stored = np.eye(4)
    T_stored[:3, :3], T_stored[:3, 3] = np.reshape(g["cam_R_m2c"], (3, 3)), np.array(g["cam_t_m2c"]) / 1000
    T_near = T_stored.copy()
    T_near[:3, :3] = nearest_rotation(T_stored[:3, :3])[0]
    with Renderer(models) as r:
        a = r.render(bop_scenes.CAMERA, [("obj_000001", T_stored)], depth=True).depth
        b = r.render(bop_scenes.CAMERA, [("obj_000001", T_near)], depth=True).depth
        np.testing.assert_array_equal(a, b)
        assert (a > 0).sum() > 500
        T_bad = T_stored.copy()
        T_bad[:3, :3] *= 1.1  # a scaled matrix: no rounding explains it
        with pytest.raises(BadInputError, match=r"objects\[0\] T_cam_from_obj.*not a rotation"):
            r.render(bop_scenes.CAMERA, [("obj_000001", T_bad)], depth=True)
    # beyond rounding: the error names the file, the image and the gt
    stored["1"][2]["cam_R_m2c"] = (np.reshape(stored["1"][2]["cam_R_m2c"], (3, 3)) * 1.2).reshape(-1).tolist()
    (tmp_path / "ds" / "test" / "000003" / "scene_gt.json").write_text(json.dumps(stored))
    with pytest.raises(BadInputError, match=r"scene_gt.json: image 1, gt 2: cam_R_m2c.*not a rotation.*more than rounding"):
        import_bop(tmp_path / "ds" / "test", tmp_path / "root2")


def test_bop_models_folder_keeps_obj_ids_symmetries_and_diameters(tmp_path):
    from ycbvideo.formats.model_import import ImportConfig, import_models
    from ycbvideo.models.objects import load_object_set

    write_plain_bop(tmp_path / "ds")
    info = json.loads((tmp_path / "ds" / "models" / "models_info.json").read_text())
    info["5"]["diameter"] *= 1.005  # BOP's diameter is the one kept (the mesh's agrees to 0.5 %)
    (tmp_path / "ds" / "models" / "models_info.json").write_text(json.dumps(info))
    notes = []
    imported = import_models(ImportConfig(str(tmp_path / "ds" / "models"), str(tmp_path / "models"), detect_symmetry=True,
                                          preview=False), log=notes.append)
    assert [(o.info.id, o.info.name) for o in imported] == [(1, "obj_000001"), (2, "obj_000002"), (5, "obj_000005")]
    objects = load_object_set(tmp_path / "models")
    assert objects.ids == [1, 2, 5] and objects.name_of(5) == "obj_000005"
    box, can, bracket = (objects.info(i) for i in (1, 2, 5))
    assert bracket.diameter == pytest.approx(info["5"]["diameter"] / 1000, rel=1e-12)
    assert can.diameter == pytest.approx(info["2"]["diameter"] / 1000, rel=1e-12)
    # symmetries as models_info.json has them (mm -> m), not as detection would find them (the box has 3 half turns)
    np.testing.assert_allclose(box.symmetry.discrete_matrices()[:, :3, 3] * 1000,
                               np.reshape(info["1"]["symmetries_discrete"], (-1, 4, 4))[:, :3, 3], atol=1e-9)
    assert len(box.symmetry.discrete) == 2 and box.symmetric
    assert can.symmetry.continuous[0].axis == (0.0, 0.0, 1.0) and can.symmetry.continuous[0].offset == (0.0, 0.0, 0.0)
    assert not bracket.symmetry and not bracket.symmetric  # listed without symmetries: asymmetric, as BOP defines it
    assert any("obj_000005: obj_id 5" in n and "from models_info.json" in n for n in notes)
    written = json.loads((tmp_path / "models" / "models_info.json").read_text())
    assert sorted(written, key=int) == ["1", "2", "5"] and written["1"]["symmetries_discrete"] == info["1"]["symmetries_discrete"]
    # a mesh models_info.json does not list falls back on detection
    del info["2"]
    (tmp_path / "ds" / "models" / "models_info.json").write_text(json.dumps(info))
    again = import_models(ImportConfig(str(tmp_path / "ds" / "models"), str(tmp_path / "again"), detect_symmetry=True,
                                       preview=False), log=lambda s: None)
    assert again[1].info.id == 2 and again[1].info.symmetry.continuous  # the can, detected
    # a diameter that does not agree (another model, or other units) names both files
    info["5"]["diameter"] *= 1.5
    (tmp_path / "ds" / "models" / "models_info.json").write_text(json.dumps(info))
    with pytest.raises(BadInputError, match=r"models_info.json vs .*obj_000005.ply.*diameter"):
        import_models(ImportConfig(str(tmp_path / "ds" / "models"), str(tmp_path / "bad"), preview=False), log=lambda s: None)
    assert not (tmp_path / "bad").exists()


def test_object_records_that_disagree_are_errors_naming_both_files(tmp_path):
    from ycbvideo.models.objects import ObjectInfo, ObjectSet, load_object_set

    write_plain_bop(tmp_path / "ds")
    # what the earlier `models import` made of a BOP folder: obj_000005 numbered 3 in name order
    old = ObjectSet([ObjectInfo(1, "obj_000001"), ObjectInfo(2, "obj_000002"), ObjectInfo(3, "obj_000005")], "old")
    (tmp_path / "old").mkdir()
    old.save(tmp_path / "old" / "objects.json")
    with pytest.raises(BadInputError, match=r"old/objects.json vs .*obj_000005 has id 3"):
        load_object_set(tmp_path / "old")
    given = load_object_set(tmp_path / "old" / "objects.json")
    with pytest.raises(BadInputError, match=r"old/objects.json vs .*ds/models/models_info.json: obj_000005 has id 3"):
        import_bop(tmp_path / "ds" / "test", tmp_path / "root", objects=given)
    assert not (tmp_path / "root").exists()
    # names for the ids that agree with the dataset's own objects.json are taken; a swap is refused
    mine = ObjectSet([ObjectInfo(1, "box"), ObjectInfo(2, "can"), ObjectInfo(5, "bracket")], str(tmp_path / "mine.json"))
    mine.save(tmp_path / "ds" / "models" / "objects.json")
    swapped = ObjectSet([ObjectInfo(1, "box"), ObjectInfo(2, "bracket"), ObjectInfo(5, "can")], str(tmp_path / "swapped.json"))
    with pytest.raises(BadInputError, match=r"swapped.json vs .*ds/models/objects.json.*id 2: bracket vs can"):
        import_bop(tmp_path / "ds" / "test", tmp_path / "root", objects=swapped)
    res = import_bop(tmp_path / "ds" / "test", tmp_path / "root", objects=mine.subset(["box", "can"]))
    assert res.objects.names == ["box", "can", "bracket"] and res.objects.ids == [1, 2, 5]
    assert DatasetIndex(tmp_path / "root").read(res.keys[0], vertmap=False).objects[1].name == "can"
