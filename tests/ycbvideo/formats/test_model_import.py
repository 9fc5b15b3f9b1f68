"""ycbv models import: meshes of any format and unit become a models folder; units decided or refused;
symmetries proposed for a cylinder, a box and a mug-like shape."""

import json
import subprocess
import sys

import numpy as np
import pytest
import trimesh

from ycbvideo.errors import BadInputError
from ycbvideo.formats.model_import import ImportConfig, decide_units, find_meshes, import_models
from ycbvideo.models.model_set import ModelSet, read_points_xyz
from ycbvideo.models.objects import load_object_set


def mug_like() -> trimesh.Trimesh:
    """An open cup (wall, bottom) with a handle on one side, in millimetres: no proper symmetry."""
    wall = trimesh.creation.annulus(r_min=36, r_max=40, height=100, sections=64)
    bottom = trimesh.creation.cylinder(radius=40, height=6, sections=64)
    bottom.apply_translation([0, 0, -47])
    handle = trimesh.creation.box(extents=[30, 10, 50])
    handle.apply_translation([52, 0, 15])
    return trimesh.util.concatenate([wall, bottom, handle])


@pytest.fixture
def mesh_folder(tmp_path):
    d = tmp_path / "meshes"
    d.mkdir()
    trimesh.creation.cylinder(radius=40, height=120, sections=64).export(d / "can.ply")  # mm
    trimesh.creation.box(extents=[60, 100, 30]).export(d / "block.stl")  # mm
    mug_like().export(d / "mug.obj")  # mm
    coloured = trimesh.creation.icosphere(subdivisions=2, radius=0.03)  # metres, vertex colours
    coloured.visual.vertex_colors = np.tile([200, 30, 30, 255], (len(coloured.vertices), 1))
    (d / "ball").mkdir()
    coloured.export(d / "ball" / "ball.glb")
    return d


def test_import_units_points_info_and_symmetries(mesh_folder, tmp_path):
    out = tmp_path / "models"
    notes = []
    imported = import_models(ImportConfig(str(mesh_folder), str(out), detect_symmetry=True, preview=False), log=notes.append)
    assert [o.info.name for o in imported] == ["ball", "block", "can", "mug"]
    assert {o.info.name: o.units for o in imported} == {"ball": "m", "block": "mm", "can": "mm", "mug": "mm"}
    assert any("can" in n and "plausible only in millimetres" in n for n in notes)
    objects = load_object_set(out)
    assert objects.names == ["ball", "block", "can", "mug"] and objects.ids == [1, 2, 3, 4]
    models = ModelSet.load(out)
    can = models["can"]
    assert can.mesh.extents == pytest.approx([0.08, 0.08, 0.12], abs=1e-3)  # metres now
    pts = read_points_xyz(out / "can" / "points.xyz")
    assert pts.shape == (2620, 3) and np.abs(pts).max() < 0.07
    # a fixed-seed sample: a second import writes the same points
    import_models(ImportConfig(str(mesh_folder), str(tmp_path / "again"), preview=False), log=lambda s: None)
    assert np.array_equal(read_points_xyz(tmp_path / "again" / "can" / "points.xyz"), pts)
    assert objects.info("can").diameter == pytest.approx(np.hypot(0.08, 0.12), rel=1e-3)
    # symmetry: the cylinder turns about z and flips; the box has three 180-degree turns; the mug none
    can_sym = objects.info("can").symmetry
    assert len(can_sym.continuous) == 1 and can_sym.continuous[0].axis == pytest.approx((0, 0, 1), abs=1e-6)
    assert len(can_sym.discrete) == 1
    block_sym = objects.info("block").symmetry
    assert not block_sym.continuous and len(block_sym.discrete) == 3
    for T in block_sym.discrete_matrices():
        assert np.allclose(np.abs(np.diag(T[:3, :3])).round(), 1) and np.isclose(np.trace(T[:3, :3]), -1)
    assert not objects.info("mug").symmetry and not objects.is_symmetric("mug") and objects.is_symmetric("can")
    # BOP's models_info in mm, with the same symmetries
    info = json.loads((out / "models_info.json").read_text())
    assert info["3"]["diameter"] == pytest.approx(objects.info("can").diameter * 1000)
    assert len(info["2"]["symmetries_discrete"]) == 3 and "symmetries_continuous" in info["3"]
    assert models["ball"].mesh_path.name == "textured.ply"  # vertex colours kept


def test_ambiguous_and_implausible_sizes_are_refused(tmp_path):
    d = tmp_path / "m"
    d.mkdir()
    trimesh.creation.box(extents=[5, 5, 5]).export(d / "cube.ply")  # 5 m or 5 mm?
    with pytest.raises(BadInputError, match=r"cube.ply: largest extent 5 .*give --units"):
        import_models(ImportConfig(str(d), str(tmp_path / "out"), preview=False), log=lambda s: None)
    assert not (tmp_path / "out").exists()  # nothing written
    units, note = decide_units("cube", d / "cube.ply", 5.0, "mm")
    assert units == "mm" and "as given" in note
    with pytest.raises(BadInputError, match="is 120 m: implausible"):
        decide_units("can", d / "can.ply", 120.0, "m")  # a can modelled in mm, declared metres


def test_find_meshes_errors(tmp_path):
    with pytest.raises(BadInputError, match="no mesh files"):
        (tmp_path / "empty").mkdir()
        find_meshes(tmp_path / "empty")
    d = tmp_path / "two"
    (d / "thing").mkdir(parents=True)
    trimesh.creation.box().export(d / "thing" / "a.ply")
    trimesh.creation.box().export(d / "thing" / "b.ply")
    with pytest.raises(BadInputError, match="keep one per object folder"):
        find_meshes(d)


def test_cli_import_writes_preview_and_reports_units(mesh_folder, tmp_path):
    out = tmp_path / "models"
    r = subprocess.run([sys.executable, "-m", "cli.main", "models", "import", str(mesh_folder), str(out), "--units", "mm"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "ball" in r.stderr and "implausible" in r.stderr  # the ball is in metres
    r = subprocess.run([sys.executable, "-m", "cli.main", "models", "import", str(mesh_folder), str(out)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "wrote 4 models" in r.stdout and "read as mm" in r.stdout
    from PIL import Image

    img = np.asarray(Image.open(out / "mug" / "preview.png"))
    assert img.shape[:2] == (256, 256) and (img.reshape(-1, img.shape[2])[:, :3].max(axis=1) > 20).mean() > 0.1
