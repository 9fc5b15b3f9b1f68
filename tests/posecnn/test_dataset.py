"""Training targets and the Dataset: the real sample frames, and small frames written with write_frame
(a class seen twice, split by the vertmap). Targets fed to Hough voting give back the true translations."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch

from posecnn.dataset import DataConfig, PoseCNNDataset, mixed_keys, network_image
from posecnn.hough import hough_voting
from posecnn.network import NetworkConfig, normalize_image
from posecnn.targets import center_targets, center_weights, instance_map, resize_intrinsics, resize_nearest, visible_boxes
from ycbvideo.errors import BadInputError
from ycbvideo.formats.frame import Frame, ObjectAnnotation
from ycbvideo.formats.index import DatasetIndex
from ycbvideo.formats.native import write_frame
from ycbvideo.geometry import backproject, inverse, make_pose, matrix_to_quat, project, axis_angle_to_matrix
from ycbvideo.models.model_set import ModelSet, write_points_xyz
from tests.helpers.posecnn_tiny import OWN_IDS

CPU = NetworkConfig.cpu()
NO_AUG = DataConfig(augment=False, model_points=64)


# ----------------------------------------------------------------------------- target functions


def test_resize_intrinsics_and_nearest_share_the_half_pixel_convention():
    K = np.array([[500.0, 0, 319.5], [0, 500.0, 239.5], [0, 0, 1]])  # principal point at the image centre
    K2 = resize_intrinsics(K, 0.5, 0.25)
    assert np.allclose(K2, [[250, 0, 159.5], [0, 125, 59.5], [0, 0, 1]])  # still at the centre
    img = np.arange(12).reshape(3, 4)
    assert resize_nearest(img, width=8, height=6).tolist()[0] == [0, 0, 1, 1, 2, 2, 3, 3]
    assert resize_nearest(img, width=2, height=3).tolist() == [[1, 3], [5, 7], [9, 11]]  # pixel holding each centre


def test_center_targets_hand_worked():
    inst = np.full((3, 4), -1)
    inst[1, 1:3] = 0  # object 0, class 2, centre (3, 1): pixel (1, 1) looks along +u; (2, 1) too
    inst[0, 0] = 1  # object 1, class 1, centre (0, 3): pixel (0, 0) looks along +v
    target = center_targets(inst, np.array([2, 1]), np.array([[3.0, 1.0], [0.0, 3.0]]), np.array([0.7, 1.5]), 4)
    assert target.shape == (12, 3, 4)
    assert target[6:9, 1, 1].tolist() == pytest.approx([1.0, 0.0, 0.7])
    assert target[3:6, 0, 0].tolist() == pytest.approx([0.0, 1.0, 1.5])
    label = np.where(inst >= 0, np.array([2, 1])[np.maximum(inst, 0)], 0)
    weight = center_weights(label, 4)
    assert weight.sum() == 3 * 3 and weight[6:9, 1, 2].tolist() == [1, 1, 1] and weight[:3].sum() == 0
    assert np.all((target != 0) <= (weight > 0))  # targets only where the label weighs them
    assert visible_boxes(inst, 3)[0].tolist() == [1, 1, 2, 1] and np.isnan(visible_boxes(inst, 3)[2]).all()
    with pytest.raises(BadInputError, match="class_ids"):
        center_targets(inst, np.array([2, 4]), np.zeros((2, 2)), np.ones(2), 4)


# ----------------------------------------------------------------------------- small written frames

SMALL_K = np.array([[60.0, 0, 31.5], [0, 60.0, 23.5], [0, 0, 1]])


def twin_frame() -> tuple[Frame, np.ndarray]:
    """A 48 x 64 frame with two 005_tomato_soup_can instances side by side (planar patches at their
    depths); the left one's pixels reach nearer the right one's centre than its own. Returns (frame,
    true instance map)."""
    H, W = 48, 64
    R = axis_angle_to_matrix([0.0, 0.3, 0.2])
    poses = [make_pose(R, backproject(SMALL_K, np.array([[8.0, 20.0]]), np.array([0.9]))[0]),
             make_pose(R, backproject(SMALL_K, np.array([[52.0, 26.0]]), np.array([1.1]))[0])]
    truth = np.full((H, W), -1)
    truth[10:40, 0:38] = 0
    truth[14:44, 38:64] = 1
    vv, uu = np.mgrid[0:H, 0:W]
    label = np.where(truth >= 0, 4, 0).astype(np.uint8)  # class 4 = 005_tomato_soup_can
    depth = np.zeros((H, W), np.float32)
    vertmap = np.zeros((H, W, 3), np.float32)
    for i, T in enumerate(poses):
        v, u = np.nonzero(truth == i)
        z = np.full(v.size, T[2, 3])
        pts = backproject(SMALL_K, np.stack([u, v], 1).astype(float), z)
        vertmap[v, u] = pts @ inverse(T)[:3, :3].T + inverse(T)[:3, 3]
        depth[v, u] = z
    rgb = np.random.default_rng(0).integers(0, 255, (H, W, 3), dtype=np.uint8)
    objects = [ObjectAnnotation("005_tomato_soup_can", T) for T in poses]
    return Frame(rgb=rgb, depth=depth, label=label, K=SMALL_K, objects=objects, vertmap=vertmap), truth


@pytest.fixture()
def small_root(tmp_path):
    frame, truth = twin_frame()
    write_frame(tmp_path / "data" / "0000" / "000001", frame)
    models = tmp_path / "models" / "005_tomato_soup_can"
    models.mkdir(parents=True)
    write_points_xyz(models / "points.xyz", np.random.default_rng(1).normal(0, 0.03, (300, 3)))
    return tmp_path, truth


def test_instance_map_splits_a_repeated_class_with_the_vertmap(small_root):
    root, truth = small_root
    f = DatasetIndex(root).read("0000/000001")
    poses = np.stack([o.T_cam_from_obj for o in f.objects])
    inst = instance_map(f.label, f.class_ids, poses, f.K, f.vertmap)
    assert np.array_equal(inst, truth)
    # without the vertmap, the nearest projected centre takes some of the left object's pixels
    guess = instance_map(f.label, f.class_ids, poses, f.K)
    assert (guess != truth).sum() > 20


def test_small_frame_sample_at_full_size(small_root):
    root, truth = small_root
    net = NetworkConfig.cpu(input_width=64, input_height=48)
    ds = PoseCNNDataset(DatasetIndex(root), ["0000/000001"], ModelSet.load(root / "models"), net, NO_AUG)
    s = ds[0]
    assert s["n_objects"] == 2 and s["class_ids"][:3].tolist() == [4, 4, 0]
    assert s["visible"][:3].tolist() == [True, True, False] and bool(s["has_model"][0])
    assert s["boxes"][0].tolist() == [0, 10, 37, 39] and s["boxes"][1].tolist() == [38, 14, 63, 43]
    assert s["points"].shape == (16, 64, 3) and s["points"][1].abs().sum() > 0 and s["points"][2].abs().sum() == 0
    f = DatasetIndex(root).read("0000/000001")
    assert np.allclose(s["quaternions"][1].numpy(), matrix_to_quat(f.objects[1].T_cam_from_obj[:3, :3]), atol=1e-6)
    assert torch.allclose(s["image"], normalize_image(torch.from_numpy(f.rgb).permute(2, 0, 1)))
    # Hough voting on the targets finds both instances at their true translations
    det = hough_voting(s["label"], s["center_target"], s["K"])
    assert len(det) == 2
    found = det.translations[det.centers[:, 0].argsort()].numpy()
    assert np.allclose(found, [o.T_cam_from_obj[:3, 3] for o in f.objects], atol=1e-3)


# ----------------------------------------------------------------------------- the real sample


def test_real_frame_sample(sample_root, real_models):
    index = DatasetIndex(sample_root)
    ds = PoseCNNDataset(index, ["0000/000001"], real_models, CPU, NO_AUG)
    s = ds[0]
    f = index.read("0000/000001")
    assert s["image"].shape == (3, 240, 320) and s["label"].shape == (240, 320)
    assert s["center_target"].shape == (66, 240, 320)
    assert set(torch.unique(s["label"]).tolist()) == {0, 8, 14, 21}
    # K at half size; the projected centres at half size are the meta centres halved (half-pixel rule)
    meta_centres = np.array([o.center for o in f.objects])
    half = project(s["K"].double().numpy(), np.stack([o.T_cam_from_obj[:3, 3] for o in f.objects]))
    assert np.allclose(half, (meta_centres + 0.5) * 0.5 - 0.5, atol=0.01)
    # targets -> Hough voting -> the annotated translations (ideal directions: well under 1 mm)
    det = hough_voting(s["label"], s["center_target"], s["K"])
    assert sorted(det.class_ids.tolist()) == [8, 14, 21]
    for o in f.objects:
        k = det.class_ids.tolist().index(o.class_id)
        assert np.allclose(det.translations[k].numpy(), o.T_cam_from_obj[:3, 3], atol=1e-3)
    # visible boxes follow the label (halved), inside the dataset's whole-object boxes
    for k, o in enumerate(f.objects):
        x1, y1, x2, y2 = s["boxes"][k].tolist()
        assert o.box[0] / 2 - 2 <= x1 < x2 <= o.box[2] / 2 + 2 and o.box[1] / 2 - 2 <= y1 < y2 <= o.box[3] / 2 + 2


def test_augmentation_is_deterministic_and_replaces_synthetic_backgrounds(sample_root):
    index = DatasetIndex(sample_root)
    keys = ["data_syn/000000", "data_syn/000000"]
    ds = PoseCNNDataset(index, keys, None, CPU, DataConfig(model_points=8), seed=3)
    a, b = ds[0], ds[0]
    assert torch.equal(a["image"], b["image"])
    assert not torch.equal(a["image"], ds[1]["image"])  # another item, other random numbers
    ds.set_epoch(1)
    assert not torch.equal(a["image"], ds[0]["image"])
    assert not a["has_model"].any()  # no models given: no points, no rotation targets
    # no jitter: object pixels keep their colour, background pixels get the random field
    plain = DataConfig(brightness=0, contrast=0, saturation=0, channel_gain=0, noise_std=0, model_points=8)
    f = index.read("data_syn/000000")
    net = NetworkConfig.cpu(input_width=640, input_height=480)
    s = PoseCNNDataset(index, keys, None, net, plain).__getitem__(0)
    raw = normalize_image(torch.from_numpy(f.rgb).permute(2, 0, 1))
    bg = torch.from_numpy(f.background_mask)
    assert torch.allclose(s["image"][:, ~bg], raw[:, ~bg], atol=1e-5)
    assert (s["image"][:, bg] - raw[:, bg]).abs().mean() > 0.1


def test_mixed_keys_and_collate(small_root, sample_root):
    real, syn = [f"r{i}" for i in range(5)], ["s0", "s1"]
    keys = mixed_keys(real, syn, 0.3, 2000, seed=1)
    assert keys == mixed_keys(real, syn, 0.3, 2000, seed=1) and keys != mixed_keys(real, syn, 0.3, 2000, seed=1, epoch=1)
    frac = np.mean([k.startswith("s") for k in keys])
    assert 0.26 < frac < 0.34
    assert all(k.startswith("r") for k in mixed_keys(real, [], 0.5, 50, seed=0))
    assert all(k.startswith("s") for k in mixed_keys([], syn, 0.0, 50, seed=0))
    with pytest.raises(BadInputError):
        mixed_keys([], [], 0.5, 5, seed=0)
    root, _ = small_root
    net = NetworkConfig.cpu(input_width=32, input_height=32)
    ds = PoseCNNDataset(DatasetIndex(root), ["0000/000001"] * 2, ModelSet.load(root / "models"), net, NO_AUG)
    batch = next(iter(torch.utils.data.DataLoader(ds, batch_size=2)))
    assert batch["image"].shape == (2, 3, 32, 32) and batch["points"].shape == (2, 16, 64, 3)
    assert batch["n_objects"].tolist() == [2, 2]


def test_bad_frames(small_root):
    root, _ = small_root
    index = DatasetIndex(root)
    f = index.read("0000/000001")
    ds = PoseCNNDataset(index, [], None, CPU, DataConfig(max_objects=1))
    with pytest.raises(BadInputError, match="max_objects"):
        ds.sample(f)
    f.label = None
    with pytest.raises(BadInputError, match="no label"):
        PoseCNNDataset(index, [], None, CPU).sample(f)


def test_samples_of_a_set_of_other_objects_keep_two_instances_apart(own_root):
    """Frames of the six-object own set (ids with gaps; two "wedge" instances, id 5, and a "tube", id 3):
    targets sized by the set (10 classes), each instance's pixels from the instance mask, their centre
    rays pointing at their own centres, and Hough voting on the targets finds both wedges."""

    index = DatasetIndex(own_root)
    objects = index.objects
    assert objects.ids == [1, 2, 3, 5, 7, 9] and objects.num_classes == 10
    net = NetworkConfig(num_classes=objects.num_classes, input_width=96, input_height=48)
    ds = PoseCNNDataset(index, index.syn_frames(), ModelSet.load(index.models_dir, objects=objects), net, NO_AUG)
    frame = index.read("data_syn/000000")
    x = ds[0]
    assert x["center_target"].shape == (30, 48, 96)
    cls = x["class_ids"][: x["n_objects"]].tolist()
    assert sorted(cls) == [OWN_IDS["tube"], OWN_IDS["wedge"], OWN_IDS["wedge"]]
    assert set(np.unique(x["label"].numpy())) == {0, 3, 5}
    assert x["has_model"][:3].all() and x["visible"][:3].all()
    for k in range(3):  # each object's visible box is its own rectangle in the instance mask
        v, u = np.nonzero(frame.instance_label == k + 1)
        assert x["boxes"][k].tolist() == [u.min(), v.min(), u.max(), v.max()]
    det = hough_voting(x["label"], x["center_target"], x["K"].numpy())
    wedges = det.class_ids == OWN_IDS["wedge"]
    assert int(wedges.sum()) == 2
    true_t = np.stack([o.T_cam_from_obj[:3, 3] for o in frame.objects if o.name == "wedge"])
    found = det.translations[wedges].numpy()
    assert np.abs(np.sort(found[:, 0]) - np.sort(true_t[:, 0])).max() < 2e-3


def test_network_image_equals_normalize_image_bit_for_bit():
    """network_image normalises uint8 RGB in numpy: every value 0..255 in each channel (and a resized
    frame) gives normalize_image's float32 values to the bit, as (3, H, W) contiguous."""
    net = NetworkConfig.cpu(input_width=32, input_height=24)
    values = np.arange(32 * 24 * 3) % 256
    rgb = np.stack([values[:768], values[::-1][:768], (values[:768] * 7) % 256], axis=1).reshape(24, 32, 3).astype(np.uint8)
    for image in (rgb, np.repeat(np.repeat(rgb, 2, axis=0), 2, axis=1)):
        got = network_image(image, net)
        small = rgb if image.shape[0] == 24 else cv2.resize(image, (32, 24), interpolation=cv2.INTER_AREA)
        want = normalize_image(torch.from_numpy(np.ascontiguousarray(small)).permute(2, 0, 1))
        assert got.is_contiguous() and torch.equal(got, want)
