"""`ycbv annotate` on objects that are not YCB-Video classes, with two copies of one object: meshes in mm ->
models import -> synth-video -> annotate (init 2 cm / 10 degrees off); instances kept apart end to end."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from ycbvideo.formats.index import DatasetIndex
from ycbvideo.geometry.camera import Camera

from tests.helpers.annotate_videos import annotate_simulated, simulated_video

OBJECTS = ("my_box", "my_can", "my_can", "my_block", "my_tube")


@pytest.fixture(scope="module")
def annotated(tmp_path_factory):
    from ycbvideo.formats.model_import import ImportConfig, import_models
    from ycbvideo.models.model_set import ModelSet

    root = tmp_path_factory.mktemp("own")
    (root / "meshes").mkdir()
    shapes = {"my_box": trimesh.creation.box(extents=[60, 40, 90]),
              "my_can": trimesh.creation.cylinder(radius=33, height=100, sections=48),
              "my_block": trimesh.creation.box(extents=[70, 50, 30]),
              "my_tube": trimesh.creation.cylinder(radius=15, height=120, sections=32)}
    for name, mesh in shapes.items():
        mesh.export(root / "meshes" / f"{name}.ply")
    import_models(ImportConfig(str(root / "meshes"), str(root / "models"), units="mm", preview=False, detect_symmetry=True),
                  log=lambda *a: None)
    cam = Camera(400.0, 400.0, 159.5, 119.5, 320, 240, "small")
    sim = simulated_video(root, ModelSet.load(root / "models"), OBJECTS, cam, frames=10, seed=5, offsets=(0.02, 10.0),
                          init_seed=1)
    return root, sim.init, annotate_simulated(sim)[1]


def test_init_json_names_the_instances(annotated):
    _, init, _ = annotated
    objs = json.loads(init.read_text())["objects"]
    assert sorted((o["name"], o.get("instance", 0)) for o in objs) == [("my_block", 0), ("my_box", 0), ("my_can", 0),
                                                                       ("my_can", 1), ("my_tube", 0)]


def test_every_instance_is_annotated_below_2_mm(annotated):
    _, _, res = annotated
    assert sorted(res.names) == ["my_block", "my_box", "my_can", "my_can#1", "my_tube"]  # in the scene's order
    per = res.errors["global"]["per_object"]
    for k in res.names:
        assert (per[k]["adds_mm"] if per[k]["symmetric"] else per[k]["add_mm"]) < 2.0, (k, per[k])
    assert res.flagged == {}


def test_labels_and_instance_masks_keep_the_copies_apart(annotated):
    root, _, res = annotated
    index = DatasetIndex(root / "out")
    objects = index.objects
    assert objects.names == ["my_block", "my_box", "my_can", "my_tube"]  # the models folder's set, ids 1..4
    f = index.read("0000/000005")
    names = [k.split("#")[0] for k in res.names]
    assert [o.name for o in f.objects] == names  # meta order = init.json order, the can twice
    assert [o.class_id for o in f.objects] == [objects.id_of(n) for n in names]
    can = objects.id_of("my_can")
    a, b = res.names.index("my_can") + 1, res.names.index("my_can#1") + 1
    assert {a, b} <= set(np.unique(f.instance_label))  # both cans visible, each its own instance
    assert np.all(f.label[(f.instance_label == a) | (f.instance_label == b)] == can)
    T_a, T_b = f.objects[a - 1].T_cam_from_obj, f.objects[b - 1].T_cam_from_obj
    assert np.linalg.norm(T_a[:3, 3] - T_b[:3, 3]) > 0.05  # two copies, two places


def test_the_cans_unobservable_spin_stays_at_the_manual_pose(annotated):
    """Issue 12: a body of revolution's spin about its axis is not observable, so the final pose keeps the
    manual pose's spin (the fits moved only what the depth supports); its surface still fits (ADD-S < 2 mm)."""
    from annotate.correspondences import read_init_json
    from ycbvideo.geometry import matrix_to_quat
    from ycbvideo.models.model_set import ModelSet

    root, init_path, res = annotated
    objects = ModelSet.load(root / "models").objects
    axis = np.asarray(objects.info("my_can").symmetry.continuous[0].axis)
    init = {o.key: o.T_cam_from_obj for o in read_init_json(init_path, objects).objects}
    for key in ("my_can", "my_can#1"):
        T_final = res.T_world_from_obj[res.names.index(key)]  # world = the init frame's camera
        q = matrix_to_quat(init[key][:3, :3].T @ T_final[:3, :3])
        twist = 2 * np.arctan2(q[1:] @ axis, q[0])
        assert abs(np.rad2deg(twist)) < 0.01, key
        assert res.errors["global"]["per_object"][key]["adds_mm"] < 2.0
