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
        a = r.render(bop_scenes.K, bop_scenes.W, bop_scenes.H, [("obj_000001", T_stored)], depth=True).depth
        b = r.render(bop_scenes.K, bop_scenes.W, bop_scenes.H, [("obj_000001", T_near)], depth=True).depth
        np.testing.assert_array_equal(a, b)
        assert (a > 0).sum() > 500
        T_bad = T_stored.copy()
        T_bad[:3, :3] *= 1.1  # a scaled matrix: no rounding explains it
        with pytest.raises(BadInputError, match=r"objects\[0\] T_cam_from_obj.*not a rotation"):
            r.render(bop_scenes.K, bop_scenes.W, bop_scenes.H, [("obj_000001", T_bad)], depth=True)
    # beyond rounding: the error names the file, the image and the gt
    stored["1"][2]["cam_R_m2c"] = (np.reshape(stored["1"][2]["cam_R_m2c"], (3, 3)) * 1.2).reshape(-1).tolist()
    (tmp_path / "ds" / "test" / "000003" / "scene_gt.json").write_text(json.dumps(stored))
    with pytest.raises(BadInputError, match=r"scene_gt.json: image 1, gt 2: cam_R_m2c.*not a rotation.*more than rounding"):
        import_bop(tmp_path / "ds" / "test", tmp_path / "root2")
