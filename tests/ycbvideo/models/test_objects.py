"""The object set as data: YCB-Video default and conventions, sets read from classes.txt, objects.json,
BOP models_info.json (mm) and model folders; look-ups and mismatches."""

import json

import numpy as np
import pytest

from ycbvideo.errors import BadInputError, UnknownObjectError
from ycbvideo.models.objects import (ContinuousSymmetry, ObjectInfo, ObjectSet, Symmetry, load_object_set, load_root_set,
                              read_models_info, write_models_info)


def test_ycbv_set_ids_and_both_conventions():
    ycbv, bop = ObjectSet.ycbv("ycbv"), ObjectSet.ycbv("bop")
    assert len(ycbv) == 21 and ycbv.id_of("002_master_chef_can") == 1 and ycbv.name_of(21) == "061_foam_brick"
    assert ycbv.num_classes == 22 and ycbv.is_ycbv
    assert {o.name for o in ycbv if o.symmetric} == {"024_bowl", "036_wood_block", "051_large_clamp",
                                                      "052_extra_large_clamp", "061_foam_brick"}
    assert {o.name for o in bop if o.symmetric} - {o.name for o in ycbv if o.symmetric} == {
        "002_master_chef_can", "025_mug", "040_large_marker"}
    assert ycbv.symmetric_mask()[13] and not ycbv.symmetric_mask()[0]  # 024_bowl is id 13
    with pytest.raises(UnknownObjectError, match="my_cup"):
        ycbv.id_of("my_cup")
    with pytest.raises(UnknownObjectError, match="not in 1..21"):
        ycbv.name_of(40)
    with pytest.raises(BadInputError, match="symmetric"):
        ObjectSet.ycbv("linemod")


def test_set_rejects_duplicates_bad_ids_and_names():
    with pytest.raises(BadInputError, match="appears twice"):
        ObjectSet([ObjectInfo(1, "a"), ObjectInfo(2, "a")])
    with pytest.raises(BadInputError, match="id 1 is also"):
        ObjectSet([ObjectInfo(1, "a"), ObjectInfo(1, "b")])
    with pytest.raises(BadInputError, match="1..255"):
        ObjectSet([ObjectInfo(256, "a")])
    with pytest.raises(BadInputError, match="spaces or slashes"):
        ObjectSet([ObjectInfo(1, "my cup")])


def test_non_contiguous_bop_ids_and_mismatch_names_both_sides():
    lmo = ObjectSet([ObjectInfo(i, f"obj_{i:06d}") for i in (1, 5, 6, 8)], "lmo")
    assert lmo.num_classes == 9 and lmo.ids == [1, 5, 6, 8]
    with pytest.raises(UnknownObjectError, match="not an id of the set"):
        lmo.name_of(2)
    other = ObjectSet([ObjectInfo(1, "obj_000001"), ObjectInfo(2, "obj_000005")], "other")
    with pytest.raises(BadInputError, match=r"checkpoint vs data.*obj_000005: 5 vs 2"):
        lmo.require_same_ids(other, "checkpoint", "data")
    lmo.require_same_ids(ObjectSet(list(lmo), "copy"), "a", "b")


def test_objects_json_round_trip_keeps_symmetry_geometry(tmp_path):
    flip = np.diag([1.0, -1.0, -1.0, 1.0])
    flip[:3, 3] = [0.0, 0.01, 0.0]
    cup = ObjectInfo(1, "my_cup", Symmetry((tuple(flip.reshape(-1)),), (ContinuousSymmetry((0.0, 0.0, 1.0), (0.0, 0.0, 0.02)),)),
                     True, 0.12, (0.08, 0.08, 0.1), (-0.04, -0.04, 0.0))
    box = ObjectInfo(2, "my_box", diameter=0.2)
    objects = ObjectSet([cup, box], "test")
    objects.save(tmp_path / "objects.json")
    back = load_object_set(tmp_path / "objects.json")
    assert back.identity() == objects.identity() and back.digest() == objects.digest()
    assert np.allclose(back.info("my_cup").symmetry.discrete_matrices()[0], flip)
    assert back.info("my_cup").symmetry.continuous[0].offset == pytest.approx((0.0, 0.0, 0.02))
    assert back.info("my_box").diameter == pytest.approx(0.2) and not back.is_symmetric("my_box")


def test_models_info_in_mm_reads_metres_and_symmetries(tmp_path):
    info = {"1": {"diameter": 120.0, "min_x": -40, "min_y": -40, "min_z": 0, "size_x": 80, "size_y": 80, "size_z": 100,
                  "symmetries_continuous": [{"axis": [0, 0, 2], "offset": [0, 0, 50]}]},
            "5": {"diameter": 200.0, "symmetries_discrete": [[-1, 0, 0, 10, 0, -1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]]},
            "7": {"diameter": 90.0}}
    (tmp_path / "models_info.json").write_text(json.dumps(info))
    objects = read_models_info(tmp_path / "models_info.json")
    assert objects.ids == [1, 5, 7] and objects.names == ["obj_000001", "obj_000005", "obj_000007"]
    can = objects.info(1)
    assert can.diameter == pytest.approx(0.12) and can.extents == pytest.approx((0.08, 0.08, 0.1))
    assert can.symmetry.continuous[0].axis == pytest.approx((0, 0, 1)) and can.symmetry.continuous[0].offset[2] == pytest.approx(0.05)
    assert objects.info(5).symmetry.discrete_matrices()[0][0, 3] == pytest.approx(0.01) and objects.is_symmetric(5)
    assert not objects.is_symmetric(7)
    write_models_info(tmp_path / "again.json", objects)
    again = read_models_info(tmp_path / "again.json")
    assert again.identity() == objects.identity()
    assert again.info(1).bbox_min == pytest.approx((-0.04, -0.04, 0.0))


def test_bad_models_info_names_field(tmp_path):
    (tmp_path / "models_info.json").write_text(json.dumps({"1": {"symmetries_discrete": [[1, 0, 0]]}}))
    with pytest.raises(BadInputError, match=r"symmetries_discrete\[0\]"):
        read_models_info(tmp_path / "models_info.json")
    (tmp_path / "models_info.json").write_text("{not json")
    with pytest.raises(BadInputError, match="not valid JSON"):
        read_models_info(tmp_path / "models_info.json")


def test_root_set_from_classes_txt_and_model_folders(tmp_path):
    root = tmp_path / "root"
    (root / "image_sets").mkdir(parents=True)
    (root / "image_sets" / "classes.txt").write_text("my_cup\nmy_box\nmy_drill\n")
    objects = load_root_set(root)
    assert objects.names == ["my_cup", "my_box", "my_drill"] and objects.ids == [1, 2, 3] and not objects.is_ycbv
    # no classes.txt: YCB-Video default; model folders of other names: ids in sorted order
    assert load_root_set(tmp_path / "empty").is_ycbv
    for n in ("zeta", "alpha"):
        (tmp_path / "models" / n).mkdir(parents=True)
        (tmp_path / "models" / n / "points.xyz").write_text("0 0 0\n")
    assert load_object_set(tmp_path / "models").names == ["alpha", "zeta"]
    (tmp_path / "ycb" / "025_mug").mkdir(parents=True)
    (tmp_path / "ycb" / "025_mug" / "points.xyz").write_text("0 0 0\n")
    assert load_object_set(tmp_path / "ycb").id_of("025_mug") == 14


def test_legacy_classes_module_is_the_default_set():
    from ycbvideo.models.classes import CLASS_NAMES, class_id, class_name, is_symmetric

    assert len(CLASS_NAMES) == 21 and class_id("025_mug") == 14 and class_name(14) == "025_mug"
    assert is_symmetric("025_mug", "bop") and not is_symmetric("025_mug", "ycbv")


def test_root_whose_models_number_objects_differently_is_refused(tmp_path):
    root = tmp_path / "root"
    (root / "image_sets").mkdir(parents=True)
    (root / "image_sets" / "classes.txt").write_text("my_cup\nmy_box\n")
    (root / "models").mkdir()
    ObjectSet([ObjectInfo(1, "my_cup", diameter=0.1)], "m").save(root / "models" / "objects.json")
    assert load_root_set(root).info("my_cup").diameter == pytest.approx(0.1)  # a subset with the same ids: its geometry
    ObjectSet([ObjectInfo(1, "my_box"), ObjectInfo(2, "my_cup")], "m").save(root / "models" / "objects.json")
    with pytest.raises(BadInputError, match=r"classes.txt vs .*objects.json"):
        load_root_set(root)


def test_a_corrupt_objects_json_is_an_error_not_the_default_set(tmp_path):
    (tmp_path / "root" / "models").mkdir(parents=True)
    (tmp_path / "root" / "data_syn").mkdir()
    assert load_root_set(tmp_path / "root").is_ycbv  # nothing there: the default
    (tmp_path / "root" / "models" / "objects.json").write_text('{"objects": [{"id": 1}]}')
    with pytest.raises(BadInputError, match=r"objects\[0\]"):
        load_root_set(tmp_path / "root")
