"""BOP export/import: the files and fields bop_toolkit reads, gt info recomputed independently (open3d ray
casting), YCB-Video -> BOP -> YCB-Video round trips on the real sample frame and on a synthetic split."""

import json
from pathlib import Path

import cv2
import numpy as np
import pytest


from ycbvideo.errors import BadInputError
from ycbvideo.formats.bop.dataset import bop_scene_image, export_bop, import_bop
from ycbvideo.formats.bop.info import depth_to_distance
from ycbvideo.formats.index import DatasetIndex
from ycbvideo.geometry.symmetry import find_symmetries

from tests.helpers import bop_scenes
from tests.helpers.frames import assert_frames_match

PLY_TYPES = {"float": "<f4", "double": "<f8", "int": "<i4", "uint": "<u4", "uchar": "u1"}  # bop_toolkit load_ply's


def load_bop_json(path: Path):
    """As bop_toolkit's inout.load_json(keys_to_int=True): digit keys become ints."""
    return json.loads(path.read_text(), object_hook=lambda d: {int(k) if k.lstrip("-").isdigit() else k: v for k, v in d.items()})


def check_scene_types(sdir: Path) -> tuple[dict, dict, dict]:
    """scene_camera / scene_gt / scene_gt_info as bop_toolkit's load_scene_camera / load_scene_gt read them."""
    cams, gts, infos = (load_bop_json(sdir / f) for f in ("scene_camera.json", "scene_gt.json", "scene_gt_info.json"))
    assert set(cams) == set(gts) == set(infos) and all(isinstance(k, int) for k in gts)
    for im, cam in cams.items():
        assert np.asarray(cam["cam_K"], np.float64).reshape(3, 3)[2, 2] == 1.0
        assert isinstance(cam["depth_scale"], float)
        if "cam_R_w2c" in cam:
            np.asarray(cam["cam_R_w2c"], np.float64).reshape(3, 3), np.asarray(cam["cam_t_w2c"], np.float64).reshape(3, 1)
        assert len(gts[im]) == len(infos[im])
        for g, i in zip(gts[im], infos[im]):
            R = np.asarray(g["cam_R_m2c"], np.float64).reshape(3, 3)
            np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-5)  # the dataset's own poses: float32-exact
            np.asarray(g["cam_t_m2c"], np.float64).reshape(3, 1)
            assert type(g["obj_id"]) is int
            assert set(i) == {"bbox_obj", "bbox_visib", "px_count_all", "px_count_valid", "px_count_visib", "visib_fract"}
            assert all(type(i[k]) is int for k in ("px_count_all", "px_count_valid", "px_count_visib"))
            assert type(i["visib_fract"]) is float and 0.0 <= i["visib_fract"] <= 1.0
            assert all(len(i[k]) == 4 and all(type(v) is int for v in i[k]) for k in ("bbox_obj", "bbox_visib"))
    return cams, gts, infos


def read_ply(path: Path) -> tuple[np.ndarray, np.ndarray | None]:
    """Vertices (mm) and faces of a PLY, accepting only what bop_toolkit's load_ply reads."""
    data = path.read_bytes()
    head, body = data.split(b"end_header\n", 1)
    lines = head.decode("ascii").splitlines()
    assert lines[:2] == ["ply", "format binary_little_endian 1.0"]
    n_v = n_f = 0
    props, section = [], None
    for line in lines[2:]:
        w = line.split()
        if w[0] == "element":
            section = w[1]
            n_v, n_f = (int(w[2]), n_f) if section == "vertex" else (n_v, int(w[2]))
        elif w[0] == "property" and section == "vertex":
            props.append((w[2], PLY_TYPES[w[1]]))
        elif w[0] == "property" and section == "face":
            assert w[1:] == ["list", "uchar", "int", "vertex_indices"]
    verts = np.frombuffer(body, dtype=props, count=n_v)
    faces = None
    if n_f:
        rec = np.frombuffer(body, dtype=[("n", "u1"), ("i", "<i4", (3,))], count=n_f, offset=verts.nbytes)
        assert np.all(rec["n"] == 3)
        faces = rec["i"]
    return np.stack([verts["x"], verts["y"], verts["z"]], 1).astype(np.float64), faces


def reference_infos(meshes: dict, placed, depth_m: np.ndarray | None, K, w, h, delta=0.015):
    """Independent scene_gt_info: open3d distances of each object alone, the measured (or ray-cast scene)
    depth as distances, BOP'19 visibility. px_count_all ignores truncation (objects inside the image)."""
    dist, nearest = bop_scenes.ray_cast(meshes, placed, K, w, h)
    if depth_m is None:
        d_img = np.where(nearest > 0, np.min(dist, axis=0), 0.0)
    else:
        d_img = depth_to_distance(depth_m.astype(np.float64), K)
    out = []
    for i in range(len(placed)):
        d = np.where(np.isfinite(dist[i]), dist[i], 0.0)
        full = d > 0
        visib = full & ((d - d_img <= delta) | (d_img == 0))
        out.append((full, visib))
    return out


def iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / max((a | b).sum(), 1))


# ----------------------------------------------------------------------------- the real sample frame


@pytest.fixture(scope="module")
def sample_export(sample_root, real_models, tmp_path_factory):
    out = tmp_path_factory.mktemp("bop") / "bop"
    return export_bop(sample_root, out, models=real_models), out


def test_real_frame_export_reads_as_bop_toolkit_reads_it(sample_export, sample_root, real_models):
    res, out = sample_export
    assert (res.n_images, res.n_instances, res.frame) == (1, 3, "ycbv")
    sdir = out / "test" / "000000"
    cams, gts, infos = check_scene_types(sdir)
    frame = DatasetIndex(sample_root).read("0000/000001", vertmap=False)
    assert [g["obj_id"] for g in gts[1]] == [8, 14, 21]
    for g, o in zip(gts[1], frame.objects):
        np.testing.assert_allclose(g["cam_t_m2c"], o.T_cam_from_obj[:3, 3] * 1000)
        np.testing.assert_allclose(np.reshape(g["cam_R_m2c"], (3, 3)), o.T_cam_from_obj[:3, :3])
    assert cams[1]["depth_scale"] == pytest.approx(0.1)
    np.testing.assert_allclose(np.reshape(cams[1]["cam_K"], (3, 3)), frame.K)
    raw = cv2.imread(str(sdir / "depth" / "000001.png"), cv2.IMREAD_UNCHANGED)
    np.testing.assert_allclose(raw * cams[1]["depth_scale"] / 1000, frame.depth, atol=1e-6)
    # visib_fract etc. recomputed independently: open3d ray casting against the measured depth
    meshes = {m.name: m.mesh for m in real_models}
    refs = reference_infos(meshes, [(o.name, o.T_cam_from_obj) for o in frame.objects], frame.depth, frame.K, 640, 480)
    for gt_id, (info, (full, visib)) in enumerate(zip(infos[1], refs)):
        mask = cv2.imread(str(sdir / "mask" / f"000001_{gt_id:06d}.png"), cv2.IMREAD_UNCHANGED)
        mask_visib = cv2.imread(str(sdir / "mask_visib" / f"000001_{gt_id:06d}.png"), cv2.IMREAD_UNCHANGED)
        assert set(np.unique(mask)) <= {0, 255} and mask.dtype == np.uint8
        assert info["px_count_all"] == int((mask > 0).sum())  # no object leaves the image here
        assert info["px_count_visib"] == int((mask_visib > 0).sum())
        assert info["px_count_valid"] == int(((mask > 0) & (frame.depth > 0)).sum())
        assert info["visib_fract"] == pytest.approx(info["px_count_visib"] / info["px_count_all"], abs=1e-12)
        assert iou(mask > 0, full) > 0.985 and iou(mask_visib > 0, visib) > 0.98
        assert info["visib_fract"] == pytest.approx(visib.sum() / full.sum(), abs=0.01)
        x, y, w, h = info["bbox_visib"]
        v, u = np.nonzero(mask_visib)
        assert [x, y, x + w, y + h] == [u.min(), v.min(), u.max(), v.max()]
        # the dataset's own label agrees with the visible mask (its annotation, not ours)
        assert iou(mask_visib > 0, frame.label == frame.objects[gt_id].class_id) > 0.9
    x, y, w, h = infos[1][0]["bbox_obj"]
    assert np.allclose([x, y, x + w, y + h], frame.objects[0].box, atol=2.0)


def test_real_frame_models_camera_targets(sample_export, real_models):
    _, out = sample_export
    info = load_bop_json(out / "models" / "models_info.json")
    assert set(info) == {8, 14, 21}
    for m in real_models:
        e = info[m.class_id]
        assert e["diameter"] == pytest.approx(m.diameter * 1000, rel=1e-9)
        lo = m.points.min(0) * 1000
        np.testing.assert_allclose([e["min_x"], e["min_y"], e["min_z"]], lo, atol=1e-6)
        np.testing.assert_allclose([e["size_x"], e["size_y"], e["size_z"]], m.extents * 1000, atol=1e-6)
        verts, faces = read_ply(out / "models" / f"obj_{m.class_id:06d}.ply")
        assert faces is not None and len(faces) == len(m.mesh.faces)
        np.testing.assert_allclose(verts, m.mesh.vertices * 1000, atol=1e-3)
    assert "symmetries_discrete" in info[21] or "symmetries_continuous" in info[21]  # foam brick: ADD-S object
    assert not any(k.startswith("symmetries") for k in info[8])
    objects = json.loads((out / "models" / "objects.json").read_text())
    assert {o["id"]: o["name"] for o in objects["objects"]}[14] == "025_mug"
    cam = json.loads((out / "camera.json").read_text())
    assert set(cam) == {"cx", "cy", "depth_scale", "fx", "fy", "height", "width"} and (cam["width"], cam["height"]) == (640, 480)
    targets = json.loads((out / "test_targets_bop19.json").read_text())
    assert [(t["scene_id"], t["im_id"], t["obj_id"], t["inst_count"]) for t in targets] == [(0, 1, 8, 1), (0, 1, 14, 1), (0, 1, 21, 1)]
    meta = json.loads((out / "ycbv_bop.json").read_text())
    assert meta["model_frame"] == "ycbv" and meta["units"] == "mm" and meta["masks_from_points_hull"] == []


def test_points_only_models_render_their_hull_and_say_so(sample_root, tmp_path):
    res = export_bop(sample_root, tmp_path / "bop")  # the sample's models/ hold points.xyz only
    assert res.hull_masks == ["009_gelatin_box", "025_mug", "061_foam_brick"]
    assert json.loads((tmp_path / "bop" / "ycbv_bop.json").read_text())["masks_from_points_hull"] == res.hull_masks
    info = load_bop_json(tmp_path / "bop" / "test" / "000000" / "scene_gt_info.json")[1]
    label = cv2.imread(str(sample_root / "data" / "0000" / "000001-label.png"), cv2.IMREAD_UNCHANGED)
    box = cv2.imread(str(tmp_path / "bop" / "test" / "000000" / "mask_visib" / "000001_000000.png"), cv2.IMREAD_UNCHANGED)
    assert iou(box > 0, label == 8) > 0.95  # a box is its own hull
    assert info[1]["px_count_all"] > (label == 14).sum()  # the mug's hull closes its handle


def test_real_frame_round_trip(sample_export, sample_root, tmp_path):
    _, out = sample_export
    res = import_bop(out / "test", tmp_path / "back")
    assert res.keys == ["0000/000001"] and res.frame == "ycbv"
    a = DatasetIndex(sample_root).read("0000/000001", vertmap=False)
    b = DatasetIndex(tmp_path / "back").read("0000/000001", vertmap=False)
    assert_frames_match(a, b, pose_atol=1e-6, depth_atol=1e-7, world_atol=1e-9)
    assert iou(b.label == 14, a.label == 14) > 0.9  # labels now come from BOP's visibility masks
    assert (tmp_path / "back" / "image_sets" / "keyframe.txt").read_text() == "0000/000001\n"
    assert json.loads((tmp_path / "back" / "bop_import.json").read_text())["model_frame"] == "ycbv"


def test_bop_export_of_data_syn_needs_models(sample_root, real_models, tmp_path):
    assert bop_scene_image("data_syn/001234") == (1, 234) and bop_scene_image("0048/000007") == (48, 7)
    with pytest.raises(BadInputError, match="has no model"):  # 6 objects, the sample has models of 3
        export_bop(sample_root, tmp_path / "bop", keys=["data_syn/000000"], split="train_synt", models=real_models)
    with pytest.raises(BadInputError, match="data_syn/7"):
        export_bop(sample_root, tmp_path / "bop2", keys=["data_syn/7"], models=real_models)


# ----------------------------------------------------------------------------- a synthetic split


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    root = tmp_path_factory.mktemp("syn") / "root"
    objects, keys = bop_scenes.write_root(root)
    return root, objects, keys


def test_synthetic_export_fields_and_independent_visibility(synthetic, tmp_path):
    root, objects, keys = synthetic
    res = export_bop(root, tmp_path / "bop", split="train_synt")
    assert (res.n_images, res.n_instances, res.targets) == (2, 6, 0)
    cams, gts, infos = check_scene_types(tmp_path / "bop" / "train_synt" / "000001")
    meshes = bop_scenes.meshes()
    for im, placed in zip((1, 2), bop_scenes.scene_poses()):
        fr = DatasetIndex(root).read(f"0001/{im:06d}", vertmap=False)
        refs = reference_infos(meshes, placed, fr.depth, bop_scenes.K, bop_scenes.W, bop_scenes.H)
        for gt_id, (info, (full, visib)) in enumerate(zip(infos[im], refs)):
            sdir = tmp_path / "bop" / "train_synt" / "000001"
            mask_visib = cv2.imread(str(sdir / "mask_visib" / f"{im:06d}_{gt_id:06d}.png"), cv2.IMREAD_UNCHANGED) > 0
            assert iou(mask_visib, visib) > 0.97
            assert abs(info["px_count_visib"] - int(visib.sum())) <= 0.03 * visib.sum()
            assert gts[im][gt_id]["obj_id"] == objects.id_of(placed[gt_id][0])
    can = infos[2][1]  # the can leaves the image on the right: px_count_all counts the outside part too
    assert can["bbox_obj"][0] + can["bbox_obj"][2] >= bop_scenes.W and can["px_count_all"] > can["px_count_valid"]
    assert can["visib_fract"] == pytest.approx(can["px_count_visib"] / can["px_count_all"])
    assert infos[1][2]["visib_fract"] < 0.9  # the bracket is partly hidden


def test_synthetic_split_round_trips_through_import(synthetic, tmp_path):
    root, objects, keys = synthetic
    export_bop(root, tmp_path / "bop", split="test")
    res = import_bop(tmp_path / "bop" / "test", tmp_path / "back")
    assert res.keys == keys and res.objects.names == objects.names and res.objects.ids == objects.ids
    a_idx, b_idx = DatasetIndex(root), DatasetIndex(tmp_path / "back")
    assert b_idx.objects.names == objects.names
    assert [b_idx.objects.is_symmetric(n) for n in objects.names] == [True, True, False]
    for k in keys:
        a, b = a_idx.read(k, vertmap=False), b_idx.read(k, vertmap=False)
        assert_frames_match(a, b, pose_atol=1e-6, depth_atol=1e-7, world_atol=1e-9)
        assert (a.label == b.label).mean() > 0.995 and (a.instance_label == b.instance_label).mean() > 0.995
    pts = np.loadtxt(tmp_path / "back" / "models" / "tin_can" / "points.xyz")
    assert pts.min(0) == pytest.approx([-0.03, -0.03, 0.0], abs=1e-4)  # metres, the model files' frame


def test_ground_truth_only_split_imports_for_evaluation(synthetic, tmp_path):
    import shutil

    root, objects, keys = synthetic
    export_bop(root, tmp_path / "bop")
    for sub in ("rgb", "depth", "mask", "mask_visib"):
        shutil.rmtree(tmp_path / "bop" / "test" / "000001" / sub)
    res = import_bop(tmp_path / "bop" / "test", tmp_path / "back")
    assert res.gt_only == 2 and res.keys == keys
    idx = DatasetIndex(tmp_path / "back")
    assert idx.keys() == keys and not (tmp_path / "back" / "data" / "0001" / "000001-color.png").exists()
    meta = idx.read_meta(keys[1])
    np.testing.assert_allclose(meta["poses"][1], bop_scenes.scene_poses()[1][1][1], atol=1e-6)


def test_symmetries_of_a_box_and_a_cylinder():
    rng = np.random.default_rng(0)
    box = rng.uniform(-1, 1, size=(3000, 3)) * [0.05, 0.03, 0.02] + [0.01, 0, 0]
    discrete, continuous = find_symmetries(box, tolerance=0.003)
    assert len(discrete) == 3 and not continuous
    for T in discrete:  # each is a half turn about an axis through the box centre
        assert np.trace(T[:3, :3]) == pytest.approx(-1, abs=1e-6)
        np.testing.assert_allclose(T[:3, :3] @ [0.01, 0, 0] + T[:3, 3], [0.01, 0, 0], atol=2e-3)
    ang = rng.uniform(0, 2 * np.pi, 4000)
    cyl = np.stack([0.03 * np.cos(ang), 0.03 * np.sin(ang), rng.uniform(-0.06, 0.06, 4000)], axis=1)
    discrete, continuous = find_symmetries(cyl, tolerance=0.002)
    assert len(continuous) == 1 and abs(continuous[0]["axis"][2]) == pytest.approx(1, abs=1e-3)
