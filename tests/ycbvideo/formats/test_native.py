"""The YCB-Video native format: the real sample frame, exact round trips, and clear errors for bad files."""

from pathlib import Path

import cv2
import numpy as np
import pytest
import scipy.io

from ycbvideo.errors import BadInputError, MissingFileError, UnknownObjectError
from ycbvideo.formats.frame import Frame, ObjectAnnotation, boxes_from_label, projected_box
from ycbvideo.geometry import project, transform_points
from ycbvideo.models.classes import class_id
from ycbvideo.models.model_set import ModelSet, read_points_xyz
from ycbvideo.formats.native import (
    frame_file,
    read_boxes,
    read_depth,
    read_frame,
    read_label,
    read_meta,
    write_frame,
)

from tests.helpers.frames import assert_frames_match


def test_real_frame_objects_poses_and_K_as_scipy_reads_them(real_frame_prefix):
    frame = read_frame(real_frame_prefix)
    m = scipy.io.loadmat(frame_file(real_frame_prefix, "meta.mat"))
    assert [o.name for o in frame.objects] == ["009_gelatin_box", "025_mug", "061_foam_brick"]
    np.testing.assert_array_equal(frame.K, m["intrinsic_matrix"])
    for i, o in enumerate(frame.objects):
        np.testing.assert_array_equal(o.T_cam_from_obj[:3, :], m["poses"][:, :, i])
        np.testing.assert_array_equal(o.T_cam_from_obj[3], [0, 0, 0, 1])
    np.testing.assert_array_equal(frame.T_cam_from_world[:3], m["rotation_translation_matrix"])
    assert frame.rgb.shape == (480, 640, 3) and frame.rgb.dtype == np.uint8
    # colour is RGB: cv2 reads BGR
    np.testing.assert_array_equal(frame.rgb, cv2.imread(str(frame_file(real_frame_prefix, "color.png")))[:, :, ::-1])
    raw = cv2.imread(str(frame_file(real_frame_prefix, "depth.png")), cv2.IMREAD_UNCHANGED)
    np.testing.assert_allclose(frame.depth, raw / 10000.0, atol=1e-7)
    assert frame.depth.dtype == np.float32
    assert frame.objects[1].box == pytest.approx((334.73, 105.36, 503.28, 297.91))


def test_real_frame_camera_is_its_K_size_and_depth_factor(real_frame_prefix):
    """Frame.camera: the meta's intrinsics, the colour image's size and the depth factor, as one Camera (the
    video 0000 camera of the dataset, asus-uw)."""
    from ycbvideo.geometry.camera import YCBV_CAMERA_UW

    frame = read_frame(real_frame_prefix)
    cam = frame.camera
    np.testing.assert_array_equal(cam.K, frame.K)
    assert (cam.width, cam.height, cam.factor_depth) == (640, 480, 10000.0)
    np.testing.assert_allclose(cam.K, YCBV_CAMERA_UW.K, atol=1e-3)
    skewed = Frame(rgb=frame.rgb, depth=None, label=None, K=frame.K + [[0, 1.0, 0], [0, 0, 0], [0, 0, 0]])
    with pytest.raises(BadInputError, match="zero-skew"):
        skewed.camera


def test_real_frame_centres_are_projected_pose_origins(real_frame_prefix):
    frame = read_frame(real_frame_prefix, vertmap=False)
    for o in frame.objects:
        uv = project(frame.K, o.T_cam_from_obj[None, :3, 3])[0]
        np.testing.assert_allclose(uv, o.center, atol=0.01)


def test_real_frame_model_points_land_on_their_label(real_frame_prefix, sample_root):
    frame = read_frame(real_frame_prefix, vertmap=False)
    models = ModelSet.load(sample_root / "models")
    for o in frame.objects:
        pts = transform_points(o.T_cam_from_obj, models[o.name].points)
        uv = np.rint(project(frame.K, pts)).astype(int)
        inside = (uv[:, 0] >= 0) & (uv[:, 0] < 640) & (uv[:, 1] >= 0) & (uv[:, 1] < 480)
        hits = frame.label[uv[inside, 1], uv[inside, 0]] == o.class_id
        assert hits.sum() / len(pts) > 0.70, o.name


def test_real_box_txt_is_the_projected_model_box(real_frame_prefix, sample_root):
    frame = read_frame(real_frame_prefix, vertmap=False)
    models = ModelSet.load(sample_root / "models")
    for o in frame.objects:
        np.testing.assert_allclose(projected_box(frame.K, o.T_cam_from_obj, models[o.name].points), o.box, atol=3.5)


def test_model_box_is_the_projected_box_of_every_point(sample_root):
    """model_box (the points' hull vertices only) gives projected_box of all the points: the real models
    and a flat one (no hull: all points), at 200 random poses in front of the camera and one with points
    behind it (every point then), and the same box.txt text."""
    from ycbvideo.formats.frame import model_box
    from ycbvideo.geometry import make_pose
    from ycbvideo.models.model_set import ObjectModel
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(7)
    K = np.array([[1066.778, 0.0, 312.9869], [0.0, 1067.487, 241.3109], [0.0, 0.0, 1.0]])
    loaded = ModelSet.load(sample_root / "models")
    models = [loaded[n] for n in loaded.names]
    flat = ObjectModel("025_mug", sample_root / "models" / "absent", _points=np.c_[rng.random((50, 2)), np.zeros(50)])
    for model in [*models, flat]:
        assert len(model.hull_points) < len(model.points) or model is flat
        for R in Rotation.random(200, random_state=rng):
            T = make_pose(R.as_matrix(), np.r_[rng.uniform(-0.3, 0.3, 2), rng.uniform(0.4, 1.5)])
            fast, every = model_box(K, T, model), projected_box(K, T, model.points)
            np.testing.assert_allclose(fast, every, rtol=0, atol=1e-9)
            assert " ".join(f"{x:.2f}" for x in fast) == " ".join(f"{x:.2f}" for x in every)
    behind = make_pose(np.eye(3), np.array([0.0, 0.0, 0.01]))
    assert model_box(K, behind, models[0]) == projected_box(K, behind, models[0].points)


def test_data_syn_frame_reads(sample_root):
    frame = read_frame(sample_root / "data_syn" / "000000")
    assert len(frame.objects) == 6 and frame.T_cam_from_world is None
    assert frame.background_mask is not None
    # alpha marks the background: it agrees with label == 0 almost everywhere
    assert ((frame.label == 0) == frame.background_mask).mean() > 0.99
    for o in frame.objects:
        np.testing.assert_allclose(project(frame.K, o.T_cam_from_obj[None, :3, 3])[0], o.center, atol=0.01)


def _same_mat(a_path: Path, b_path: Path) -> None:
    a, b = scipy.io.loadmat(a_path), scipy.io.loadmat(b_path)
    assert {k for k in a if not k.startswith("__")} == {k for k in b if not k.startswith("__")}
    for k in a:
        if not k.startswith("__"):
            assert a[k].dtype == b[k].dtype and a[k].shape == b[k].shape, k
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def test_written_real_frame_reads_back_through_scipy_and_cv2_as_the_original(real_frame_prefix, tmp_path):
    out = tmp_path / "data" / "0000" / "000001"
    write_frame(out, read_frame(real_frame_prefix))
    _same_mat(frame_file(real_frame_prefix, "meta.mat"), frame_file(out, "meta.mat"))
    for s in ("color.png", "depth.png", "label.png"):
        a = cv2.imread(str(frame_file(real_frame_prefix, s)), cv2.IMREAD_UNCHANGED)
        b = cv2.imread(str(frame_file(out, s)), cv2.IMREAD_UNCHANGED)
        assert a.dtype == b.dtype and a.shape == b.shape, s
        np.testing.assert_array_equal(a, b, err_msg=s)
    assert frame_file(out, "box.txt").read_text() == frame_file(real_frame_prefix, "box.txt").read_text()
    assert not list(out.parent.glob(".*"))  # no temporary files left


def test_data_syn_is_written_in_the_real_video_form(sample_root, tmp_path):
    frame = read_frame(sample_root / "data_syn" / "000000")
    frame.T_cam_from_world = np.eye(4)
    write_frame(tmp_path / "000000", frame)
    m = scipy.io.loadmat(tmp_path / "000000-meta.mat")
    assert m["cls_indexes"].shape == (6, 1) and m["cls_indexes"].dtype == np.uint8
    assert m["poses"].dtype == np.float64 and m["factor_depth"].dtype == np.uint16
    back = read_frame(tmp_path / "000000")
    assert_frames_match(back, frame, pose_atol=1e-7, images=("background_mask", "rgb"))  # float32 source poses


def synthetic_frame(n_objects: int, rng: np.random.Generator) -> Frame:
    h, w = 48, 64
    depth = rng.uniform(0.3, 6.0, size=(h, w)).astype(np.float32)
    depth[rng.random((h, w)) < 0.1] = 0
    label = np.zeros((h, w), np.uint8)
    objects = []
    for i in range(n_objects):
        cid = 3 * i + 2
        label[5 * i : 5 * i + 4, 10:20] = cid
        T = np.eye(4)
        T[:3, 3] = rng.uniform([-0.1, -0.1, 0.5], [0.1, 0.1, 1.0])
        objects.append(ObjectAnnotation.from_class_id(cid, T))
    for o, box in zip(objects, boxes_from_label(label, [o.class_id for o in objects])):
        o.box = box
    K = np.array([[60.0, 0, 31.5], [0, 60.0, 23.5], [0, 0, 1]])
    return Frame(rng.integers(0, 256, (h, w, 3), dtype=np.uint8), depth, label, K, objects,
                 T_cam_from_world=np.eye(4), vertmap=rng.normal(size=(h, w, 3)).astype(np.float32))


@pytest.mark.parametrize("n", [0, 1, 3])
def test_write_read_round_trip_exact(tmp_path, n):
    rng = np.random.default_rng(n)
    frame = synthetic_frame(n, rng)
    write_frame(tmp_path / "000007", frame)
    back = read_frame(tmp_path / "000007")
    # depth in 0.1 mm steps, rounded; poses and boxes exact
    assert_frames_match(back, frame, images=("rgb", "label", "vertmap"), depth_atol=0.5e-4 + 1e-6, boxes=True)
    assert len(back.objects) == n
    m = scipy.io.loadmat(tmp_path / "000007-meta.mat")
    assert m["poses"].shape == ((3, 4) if n == 1 else (3, 4, n))  # the dataset's N = 1 form
    # a depth already on the 0.1 mm grid comes back exactly
    write_frame(tmp_path / "000008", back)
    np.testing.assert_array_equal(read_frame(tmp_path / "000008").depth, back.depth)


# ----------------------------------------------------------------------------- bad input


def test_truncated_png_names_the_file(real_frame_prefix, tmp_path):
    data = frame_file(real_frame_prefix, "depth.png").read_bytes()
    bad = tmp_path / "000001-depth.png"
    bad.write_bytes(data[: len(data) // 2])
    with pytest.raises(BadInputError, match="000001-depth.png.*truncated"):
        read_depth(bad)


def test_meta_without_poses(tmp_path):
    path = tmp_path / "000001-meta.mat"
    scipy.io.savemat(path, {"cls_indexes": np.array([[1]], np.uint8)})
    with pytest.raises(BadInputError, match=r"000001-meta.mat.*no 'poses'"):
        read_meta(path)


def test_corrupt_meta(tmp_path):
    path = tmp_path / "000001-meta.mat"
    path.write_bytes(b"MATLAB 5.0 MAT-file" + b"\x00" * 20)
    with pytest.raises(BadInputError, match="000001-meta.mat.*cannot read MAT"):
        read_meta(path)


def test_eight_bit_depth(tmp_path):
    path = tmp_path / "000001-depth.png"
    cv2.imwrite(str(path), np.full((4, 4), 100, np.uint8))
    with pytest.raises(BadInputError, match="000001-depth.png.*16-bit"):
        read_depth(path)


def test_label_with_class_id_above_21(tmp_path):
    path = tmp_path / "000001-label.png"
    img = np.zeros((4, 4), np.uint8)
    img[1, 1] = 22
    cv2.imwrite(str(path), img)
    with pytest.raises(BadInputError, match="000001-label.png.*22"):
        read_label(path)


def test_unknown_class_name_in_box_file(tmp_path):
    path = tmp_path / "000001-box.txt"
    path.write_text("003_cracker_box 1 2 3 4\n099_rubber_duck 1 2 3 4\n")
    with pytest.raises(UnknownObjectError, match="099_rubber_duck"):
        read_boxes(path)
    with pytest.raises(UnknownObjectError):
        class_id("099_rubber_duck")


def test_missing_model_folder(tmp_path):
    (tmp_path / "025_mug").mkdir()
    (tmp_path / "025_mug" / "points.xyz").write_text("0 0 0\n0.1 0 0\n")
    with pytest.raises(MissingFileError, match="003_cracker_box"):
        ModelSet.load(tmp_path, names=["025_mug", "003_cracker_box"])
    with pytest.raises(MissingFileError, match="models"):
        ModelSet.load(tmp_path / "models")


def test_points_in_millimetres_rejected(tmp_path):
    path = tmp_path / "points.xyz"
    path.write_text("10.0 20.0 30.0\n-15 2 3\n")
    with pytest.raises(BadInputError, match="millimetres"):
        read_points_xyz(path)


def test_missing_colour_file(tmp_path, real_frame_prefix):
    import shutil

    shutil.copy(frame_file(real_frame_prefix, "meta.mat"), tmp_path / "000001-meta.mat")
    with pytest.raises(MissingFileError, match="000001-color.png"):
        read_frame(tmp_path / "000001")


def test_depth_out_of_16_bit_range_is_refused_before_writing(tmp_path):
    frame = synthetic_frame(1, np.random.default_rng(0))
    frame.depth[0, 0] = 7.0  # 70000 at factor 10000
    with pytest.raises(BadInputError, match="16 bits"):
        write_frame(tmp_path / "000001", frame)
    assert not list(tmp_path.iterdir())  # nothing written
    assert not (tmp_path / "000001-meta.mat").exists()


@pytest.mark.parametrize("compressed", [True, False])
def test_meta_without_vertmap_reads_the_same_fields(real_frame_prefix, tmp_path, compressed):
    full = scipy.io.loadmat(frame_file(real_frame_prefix, "meta.mat"))
    path = tmp_path / "000001-meta.mat"
    scipy.io.savemat(path, {k: v for k, v in full.items() if not k.startswith("__")}, do_compression=compressed)
    fast, slow = read_meta(path, vertmap=False), read_meta(path, vertmap=True)
    assert fast["vertmap"] is None and slow["vertmap"].shape == (480, 640, 3)
    for k in ("poses", "cls_indexes", "center", "intrinsic_matrix", "rotation_translation_matrix"):
        np.testing.assert_array_equal(fast[k], slow[k], err_msg=k)
    assert fast["factor_depth"] == slow["factor_depth"] == 10000


@pytest.mark.parametrize("rel", ["data/0000/000001-meta.mat", "data_syn/000000-meta.mat"])
def test_skipping_the_vertmap_gives_what_scipy_gives_for_the_other_names(sample_root, rel):
    """read_mat_variables (the vertmap's element skipped unread), which read_meta(vertmap=False) reads
    through, against scipy's own selective reader, loadmat(variable_names=...), on the dataset's real files:
    the same variables, values and dtypes. (scipy's reader is not used: it inflates the first block of the
    compressed vertmap to skip it, 0.67 against 8.98 ms per read_meta here, 2 against 26 s for the 2,949
    keyframes of an eval.)"""
    from ycbvideo.formats.native import read_mat_variables

    path = sample_root / rel
    names = [n for n, _, _ in scipy.io.whosmat(path) if n != "vertmap"]
    assert "vertmap" in [n for n, _, _ in scipy.io.whosmat(path)] and "poses" in names
    ours = read_mat_variables(path, set(names))
    theirs = {k: v for k, v in scipy.io.loadmat(path, variable_names=names).items() if not k.startswith("__")}
    assert sorted(ours) == sorted(theirs) == sorted(names)
    for k in names:
        assert ours[k].dtype == theirs[k].dtype and ours[k].shape == theirs[k].shape, k
        np.testing.assert_array_equal(ours[k], theirs[k], err_msg=k)


def test_a_label_of_one_unknown_id_everywhere_is_refused(tmp_path):
    """Every value of a label is checked against the object set, also when no pixel is background."""
    import cv2

    from ycbvideo.formats.native import read_label
    from ycbvideo.models.objects import ObjectInfo, ObjectSet

    objects = ObjectSet([ObjectInfo(1, "a"), ObjectInfo(3, "b")], "test")
    cv2.imwrite(str(tmp_path / "full-label.png"), np.full((4, 5), 2, np.uint8))
    with pytest.raises(BadInputError, match="class id 2"):
        read_label(tmp_path / "full-label.png", objects)
    cv2.imwrite(str(tmp_path / "ok-label.png"), np.array([[1, 3], [3, 1]], np.uint8))
    assert read_label(tmp_path / "ok-label.png", objects).tolist() == [[1, 3], [3, 1]]


def test_label_and_instance_mask_must_be_one_channel_8_bit(tmp_path):
    import cv2

    from ycbvideo.formats.native import read_instance_label, read_label

    for name, img in (("rgb.png", np.zeros((4, 5, 3), np.uint8)), ("deep.png", np.zeros((4, 5), np.uint16))):
        cv2.imwrite(str(tmp_path / name), img)
        for reader, what in ((read_label, "label"), (lambda p: read_instance_label(p, 2), "instance mask")):
            with pytest.raises(BadInputError) as e:
                reader(tmp_path / name)
            assert str(e.value) == (f"{tmp_path / name}: {what} must be a one-channel 8-bit PNG, "
                                    f"got {img.dtype} shape {img.shape}")
    ok = np.array([[0, 1, 2]], np.uint8)
    cv2.imwrite(str(tmp_path / "ok.png"), ok)
    assert read_instance_label(tmp_path / "ok.png", 2).tolist() == [[0, 1, 2]]


def test_png_problem_checks_chunks_crc_and_the_image_stream(tmp_path):
    """A whole PNG passes; cut short, a flipped image byte (its CRC then fails) and a broken zlib stream under a
    recomputed CRC are each named, without libpng."""
    import zlib

    import cv2

    from ycbvideo.formats.native import png_problem

    ok, buf = cv2.imencode(".png", (np.arange(48 * 32, dtype=np.uint16).reshape(32, 48) * 7))
    data = buf.tobytes()
    assert ok and png_problem(data, inflate=True) is None
    assert png_problem(data[: len(data) // 2]) == "truncated PNG (no IEND chunk at the end)"
    assert png_problem(b"GIF89a" + data[6:]) == "not a PNG file"
    pos = data.index(b"IDAT") - 4
    length = int.from_bytes(data[pos:pos + 4], "big")
    body = bytearray(data[pos + 8:pos + 8 + length])
    body[len(body) // 2] ^= 0xFF
    flipped = data[:pos + 8] + bytes(body) + data[pos + 8 + length:]
    assert png_problem(flipped) == f"corrupt PNG (IDAT chunk at byte {pos} fails its CRC)"
    recrc = flipped[:pos + 8 + length] + zlib.crc32(b"IDAT" + bytes(body)).to_bytes(4, "big") + flipped[pos + 12 + length:]
    assert png_problem(recrc) is None  # the chunks are whole: only inflating the stream finds it
    assert png_problem(recrc, inflate=True).startswith("corrupt PNG (")


def test_depth_png_is_exact_and_smaller_than_level_one(tmp_path):
    """A sensor-like 16-bit depth image (a tilted plane, 0.5 mm noise, 2 mm quantisation steps as a
    structured-light sensor's disparity, holes) reads back bit for bit, and the writer's Sub filter makes it
    smaller than plain zlib level 1 (the former setting: 11.7 kB, now 8.0 kB)."""
    from ycbvideo.formats.native import write_depth

    rng = np.random.default_rng(0)
    v, u = np.mgrid[0:120, 0:160]
    depth = np.round((0.8 + 0.001 * u + 0.0005 * v + rng.normal(0, 0.0005, (120, 160))) / 0.002) * 0.002
    depth[rng.random((120, 160)) < 0.05] = 0.0
    path = tmp_path / "000001-depth.png"
    write_depth(path, depth, 10000.0)
    raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    np.testing.assert_array_equal(raw, np.rint(depth * 10000.0).astype(np.uint16))
    level_one = len(cv2.imencode(".png", raw, [cv2.IMWRITE_PNG_COMPRESSION, 1])[1])
    assert path.stat().st_size < 0.9 * level_one


def test_png_image_bytes_and_an_image_stream_of_the_wrong_size(tmp_path):
    """The inflated size IHDR implies (filter byte per row; Adam7's seven passes of an 8 x 8 image: 2 + 2 + 3
    + 6 + 10 + 20 + 36 bytes), and a stream longer than a (re-CRC'd) IHDR says is named."""
    import zlib

    import cv2

    from ycbvideo.formats.native import png_image_bytes, png_problem

    assert png_image_bytes(48, 32, 1, 16, False) == 32 * (1 + 96)
    assert png_image_bytes(8, 8, 1, 8, True) == 79
    assert png_image_bytes(3, 1, 1, 1, False) == 2
    ok, buf = cv2.imencode(".png", np.zeros((32, 48), np.uint16))
    data = bytearray(buf.tobytes())
    data[20:24] = (16).to_bytes(4, "big")  # IHDR height 32 -> 16, its CRC recomputed
    data[29:33] = zlib.crc32(bytes(data[12:29])).to_bytes(4, "big")
    assert png_problem(bytes(data)) is None
    assert png_problem(bytes(data), inflate=True) == "corrupt PNG (image data longer than the 1552 bytes 48 x 16 needs)"


def test_png_reads_from_threads_leave_descriptor_2_where_it_was(tmp_path):
    """Frames read from many threads at once (the pose tool's server does): stderr's descriptor still
    points at the same file afterwards, and every read gives the pixels written."""
    import os
    import threading

    from ycbvideo.formats import native

    img = (np.arange(48 * 64 * 3) % 251).astype(np.uint8).reshape(48, 64, 3)
    path = tmp_path / "000001-color.png"
    native._write_png(path, img, colour=True)
    before = os.fstat(2)
    results: list[bool] = []

    def read_many() -> None:
        for _ in range(20):
            results.append(bool(np.array_equal(native._read_png(path), native._read_png(path))))

    threads = [threading.Thread(target=read_many) for _ in range(4)]
    for t in threads:
        t.start()
    read_many()
    for t in threads:
        t.join()
    after = os.fstat(2)
    assert (after.st_dev, after.st_ino) == (before.st_dev, before.st_ino)
    assert len(results) == 100 and all(results)


# ----------------------------------------------------------------------------- read_meta_objects (what eval reads)


@pytest.mark.parametrize("rel", ["data/0000/000001-meta.mat", "data_syn/000000-meta.mat"])
def test_meta_objects_are_read_metas_poses_and_classes_on_the_dataset_files(sample_root, rel):
    """read_meta_objects on the dataset's real files (a real video's uint8 N x 1 cls_indexes, data_syn's
    float32 1 x N): read_meta's two fields, the same values and dtypes."""
    from ycbvideo.formats.native import read_meta_objects

    full, ours = read_meta(sample_root / rel), read_meta_objects(sample_root / rel)
    assert sorted(ours) == ["cls_indexes", "poses"] and len(ours["cls_indexes"]) >= 3
    for k in ours:
        assert ours[k].dtype == full[k].dtype, k
        np.testing.assert_array_equal(ours[k], full[k], err_msg=k)


@pytest.mark.parametrize("compressed", [True, False])
def test_plain_matrices_are_what_scipy_reads(tmp_path, compressed):
    """The MAT elements read from their bytes (_mat_kept + _plain_matrix) against scipy.io.loadmat: dtypes,
    shapes (Fortran order, 3-D) and values of numeric arrays of every size, small-element ones included."""
    from ycbvideo.formats.native import _mat_kept, _plain_matrix

    rng = np.random.default_rng(3)
    arrays = {"poses": rng.normal(size=(3, 4, 5)), "one": np.array([[7]], np.uint8), "row": rng.random((1, 6)).astype(np.float32),
              "ints": np.array([[-3, 4], [5, -6]], np.int16), "empty": np.zeros((3, 4, 0)), "big": np.arange(12, dtype=np.uint32).reshape(3, 4),
              "vertmap": rng.random((48, 64, 3)).astype(np.float32)}
    path = tmp_path / "m.mat"
    scipy.io.savemat(path, arrays, do_compression=compressed)
    header, endian, elements = _mat_kept(path, set(arrays) - {"vertmap"})
    ours = dict(_plain_matrix(e, endian) for e in elements)
    theirs = {k: v for k, v in scipy.io.loadmat(path).items() if not k.startswith("__")}
    assert sorted(ours) == sorted(set(arrays) - {"vertmap"}) and header[126:128] == b"IM"
    for k, v in ours.items():
        assert v.dtype == theirs[k].dtype and v.shape == theirs[k].shape, k
        np.testing.assert_array_equal(v, theirs[k], err_msg=k)


def test_mat_variables_are_scipys_selective_read(tmp_path):
    """read_mat_variables against scipy.io.loadmat(variable_names=...): numbers read from their bytes, text
    and a struct through scipy, a name the file lacks left out; a missing file is a MissingFileError."""
    from ycbvideo.formats.native import read_mat_variables

    path = tmp_path / "r.mat"
    scipy.io.savemat(path, {"poses": np.arange(14.0).reshape(2, 7), "rois": np.ones((2, 7), np.float32), "note": "text",
                            "info": {"a": 1.0}, "vertmap": np.zeros((30, 40, 3), np.float32)}, do_compression=True)
    for names in ({"poses", "rois"}, {"poses", "note", "absent"}, {"info", "rois"}):
        ours = read_mat_variables(path, names)
        theirs = {k: v for k, v in scipy.io.loadmat(path, variable_names=sorted(names)).items() if not k.startswith("__")}
        assert sorted(k for k in ours if not k.startswith("__")) == sorted(theirs), names
        for k in theirs:
            if theirs[k].dtype.names is None:
                assert ours[k].dtype == theirs[k].dtype and np.array_equal(ours[k], theirs[k]), (names, k)
            else:
                assert float(ours[k]["a"][0, 0][0, 0]) == 1.0, names
    with pytest.raises(MissingFileError, match="absent.mat"):
        read_mat_variables(tmp_path / "absent.mat", {"poses"})


def _broken_metas(sample_root: Path, tmp_path: Path) -> dict[str, Path]:
    """Meta files that read_meta refuses, one per problem in poses / cls_indexes or in the file."""
    good = {"cls_indexes": np.array([[1], [5]], np.uint8), "poses": np.zeros((3, 4, 2)), "intrinsic_matrix": np.eye(3)}
    broken = {"no poses": {"cls_indexes": good["cls_indexes"]},
              "nan pose": {**good, "poses": np.full((3, 4, 2), np.nan)},
              "pose shape": {**good, "poses": np.zeros((3, 3, 2))},
              "pose count": {**good, "poses": np.zeros((3, 4, 3))},
              "fractional class": {**good, "cls_indexes": np.array([[1.5], [2.0]])},
              "unknown class": {**good, "cls_indexes": np.array([[99], [1]], np.uint8)},
              "text poses": {**good, "poses": "not numbers"},
              "cell poses": {**good, "poses": np.array([np.zeros(3), "x"], dtype=object)}}
    paths = {}
    for name, content in broken.items():
        paths[name] = tmp_path / f"{name.replace(' ', '_')}-meta.mat"
        scipy.io.savemat(paths[name], content, do_compression=True)
    data = (sample_root / "data" / "0000" / "000001-meta.mat").read_bytes()
    paths["truncated"] = tmp_path / "truncated-meta.mat"
    paths["truncated"].write_bytes(data[: len(data) // 2])
    paths["not a MAT file"] = tmp_path / "junk-meta.mat"
    paths["not a MAT file"].write_bytes(b"MATLAB 5.0 MAT-file" + b"\x00" * 20)
    return paths


def test_meta_objects_refuse_what_read_meta_refuses_with_the_same_error(sample_root, tmp_path):
    """A broken poses or cls_indexes (missing, NaN, wrong shape, not integers, an unknown id, text, a cell
    array), a truncated file or junk: read_meta_objects raises read_meta's error, naming the file and field."""
    from ycbvideo.formats.native import read_meta_objects

    for name, path in _broken_metas(sample_root, tmp_path).items():
        with pytest.raises(BadInputError) as expected:
            read_meta(path, vertmap=False)
        with pytest.raises(BadInputError) as got:
            read_meta_objects(path)
        assert type(got.value) is type(expected.value), name
        if name == "not a MAT file":  # scipy's message for the file and for its bytes in memory
            assert "cannot read MAT" in str(got.value) and str(path) in str(got.value), name
        else:
            assert str(got.value) == str(expected.value), name
            assert str(path) in str(got.value), name


def test_damaged_metas_give_poses_or_a_clear_error(tmp_path):
    """read_meta_objects on 120 damaged copies of a meta (cut short anywhere; single bytes changed in the
    compressed variables' headers and data): each one read, or refused with a BadInputError naming the file,
    never another exception; damage in the variable it skips unread (the vertmap, here the last one) leaves
    the poses as they were. (Bytes changed in an uncompressed file: test_corrupt_uncompressed_metas_are_errors_not_crashes
    and test_a_complex_flag_on_a_real_array_is_refused, in child processes where scipy's reader crashed.)"""
    from ycbvideo.formats.native import read_meta_objects

    rng = np.random.default_rng(15)
    meta = {"cls_indexes": np.array([[1], [5]], np.uint8), "poses": rng.normal(size=(3, 4, 2)),
            "factor_depth": np.array([[10000]], np.uint16), "vertmap": rng.random((20, 30, 3)).astype(np.float32)}
    damaged = []
    for compressed in (True, False):
        good = tmp_path / f"good{compressed}-meta.mat"
        scipy.io.savemat(good, meta, do_compression=compressed)
        data = good.read_bytes()
        damaged += [data[:n] for n in rng.integers(0, len(data), 40)]
    for pos in range(128, 168):
        flipped = bytearray((tmp_path / "goodTrue-meta.mat").read_bytes())
        flipped[pos] ^= 0xFF
        damaged.append(bytes(flipped))
    for i, content in enumerate(damaged):
        path = tmp_path / f"d{i}-meta.mat"
        path.write_bytes(content)
        try:
            poses = read_meta_objects(path)["poses"]
        except BadInputError as e:
            assert str(path) in str(e), (i, e)
            continue
        assert poses.shape[1:] == (4, 4), i
    data = bytearray((tmp_path / "goodTrue-meta.mat").read_bytes())
    data[-3] ^= 0xFF
    (tmp_path / "v-meta.mat").write_bytes(bytes(data))
    assert np.array_equal(read_meta_objects(tmp_path / "v-meta.mat")["poses"], read_meta_objects(tmp_path / "goodTrue-meta.mat")["poses"])


_FUZZ_METAS = r"""
import sys
import numpy as np
from ycbvideo.errors import BadInputError
from ycbvideo.formats.native import read_meta

data = open(sys.argv[1], "rb").read()
rng = np.random.default_rng(int(sys.argv[2]))
outcomes = {"read": 0, "refused": 0}
for trial in range(int(sys.argv[3])):
    b = bytearray(data)
    for _ in range(int(rng.integers(1, 4))):  # 1-3 bytes of the variables' headers (the values change nothing)
        b[int(rng.integers(128, 1200))] = int(rng.integers(0, 256))
    path = sys.argv[1] + ".bad.mat"
    open(path, "wb").write(b)
    try:
        read_meta(path, vertmap=trial % 2 == 0)
        outcomes["read"] += 1
    except BadInputError as e:
        assert str(e).startswith(path), e
        outcomes["refused"] += 1
print(outcomes["read"], outcomes["refused"])
"""


def test_corrupt_uncompressed_metas_are_errors_not_crashes(tmp_path):
    """scipy's MAT reader crashes the process (SIGSEGV) on some corrupt uncompressed variables (a real case:
    intrinsic_matrix's name length 16 -> 93). read_meta reads the numeric variables from their bytes and checks
    their parts: 400 random corruptions of 1-3 header bytes of an uncompressed meta.mat, each read in a child
    process (a crash fails the test instead of ending it), are read or refused with a BadInputError naming
    the file; the corruption that crashed scipy is refused."""
    import subprocess
    import sys

    rng = np.random.default_rng(0)
    meta = {"poses": rng.normal(size=(3, 4, 3)), "cls_indexes": np.array([[1], [4], [9]], np.float64),
            "center": rng.random((3, 2)) * 300, "factor_depth": np.array([[10000.0]]),
            "intrinsic_matrix": np.array([[1066.8, 0, 313.0], [0, 1067.5, 241.3], [0, 0, 1]]),
            "rotation_translation_matrix": np.eye(4)[:3], "vertmap": rng.random((24, 32, 3)).astype(np.float32)}
    path = tmp_path / "000001-meta.mat"
    scipy.io.savemat(path, meta, do_compression=False)
    assert read_meta(path)["vertmap"].shape == (24, 32, 3)
    data = bytearray(path.read_bytes())
    at = data.index(b"intrinsic_matrix") - 4  # the name's length (its tag's second word)
    assert data[at] == 16
    data[at] = 93
    crashed = tmp_path / "crashed-meta.mat"
    crashed.write_bytes(bytes(data))
    with pytest.raises(BadInputError, match="crashed-meta.mat"):
        read_meta(crashed)
    child = subprocess.run([sys.executable, "-c", _FUZZ_METAS, str(path), "1", "400"], capture_output=True, text=True,
                           cwd=Path(__file__).resolve().parents[3], timeout=300)
    assert child.returncode == 0, (child.returncode, child.stderr[-2000:])
    read, refused = map(int, child.stdout.split())
    assert read + refused == 400 and refused > 50


def test_a_complex_flag_on_a_real_array_is_refused(tmp_path):
    """A numeric variable whose array flags say complex but which holds no imaginary part crashed scipy's
    reader (SIGSEGV, found by test_damaged_metas_give_poses_or_a_clear_error's search): read_meta refuses it
    naming the file (read in a child process, so that a crash fails the test). True complex and logical
    arrays, whose parts fit, are still read (through scipy) as scipy reads them."""
    import subprocess
    import sys

    from ycbvideo.formats.native import read_mat_variables

    path = tmp_path / "000001-meta.mat"
    scipy.io.savemat(path, {"poses": np.arange(12.0).reshape(3, 4, 1), "cls_indexes": np.array([[1.0]]),
                            "intrinsic_matrix": np.eye(3)}, do_compression=False)
    data = bytearray(path.read_bytes())
    flags_at = 128 + 8 + 8  # the first variable's array flags word (after its tag and the flags' tag)
    assert data[flags_at] == 6 and not data[flags_at + 1] & 0x08  # mxDOUBLE, real
    data[flags_at + 1] |= 0x08  # the complex flag
    bad = tmp_path / "complex-meta.mat"
    bad.write_bytes(bytes(data))
    code = ("import sys; from ycbvideo.errors import BadInputError; from ycbvideo.formats.native import read_meta\n"
            "try:\n    read_meta(sys.argv[1])\nexcept BadInputError as e:\n    print(e)")
    child = subprocess.run([sys.executable, "-c", code, str(bad)], capture_output=True, text=True,
                           cwd=Path(__file__).resolve().parents[3], timeout=120)
    assert child.returncode == 0, (child.returncode, child.stderr[-2000:])
    assert "complex-meta.mat" in child.stdout and "end past the variable" in child.stdout
    fine = tmp_path / "fine.mat"
    scipy.io.savemat(fine, {"z": np.array([[1 + 2j, 3 - 1j]]), "b": np.array([[True, False]]),
                            "x": np.ones((2, 2))}, do_compression=False)
    ours = read_mat_variables(fine, {"z", "b", "x"})
    theirs = scipy.io.loadmat(fine)
    for k in ("z", "b", "x"):
        assert ours[k].dtype == theirs[k].dtype and np.array_equal(ours[k], theirs[k]), k
