"""Object models: class ids and names, the two symmetry conventions, the real sample's points, extents and
diameter, meshes loaded lazily with offsets, and the fixed-seed points of a model without points.xyz."""

import numpy as np
import pytest

from ycbvideo.errors import MissingFileError, UnknownObjectError
from ycbvideo.formats.image_sets import read_classes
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
