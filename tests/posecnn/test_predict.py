"""Inference: detections -> poses and boxes in frame pixels (hand-worked), predictions written in the
ycbvideo format and read back, checkpoints loaded, ICP refinement wired to the predicted labels."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh

from posecnn.hough import HoughDetections
from posecnn.icp import MeshRaycaster
from posecnn.network import NetworkConfig, PoseCNN
from posecnn.predict import (NetworkPrediction, PredictConfig, allowed_labels, labelled_ids, load_model, poses_of,
                             refine_objects, run_network, run_predict)
from posecnn.train import train
from ycbvideo.errors import BadInputError, MissingFileError
from ycbvideo.eval.metrics import add_distance
from ycbvideo.eval.predictions import PredictedObject, read_predictions
from ycbvideo.formats.frame import Frame
from ycbvideo.geometry import axis_angle_to_matrix, make_pose, matrix_to_quat
from tests.helpers.posecnn_tiny import own_objects


def test_allowed_labels_in_either_layout_hand_worked():
    """The argmax over the background and the set's ids only, the first of equal scores, the same for
    scores laid out channel after channel or channels last (run_network's); ids outside the outputs refused."""
    scores = torch.zeros(1, 5, 1, 4)
    scores[0, :, 0, 0] = torch.tensor([0.0, 1.0, 3.0, 2.0, 2.0])  # 2 is the best, but not in the set
    scores[0, :, 0, 1] = torch.tensor([0.0, 2.0, 0.0, 2.0, 1.0])  # 1 and 3 equal: the first
    scores[0, :, 0, 2] = torch.tensor([5.0, 1.0, 1.0, 1.0, 9.0])  # 4 is not in the set: background
    scores[0, :, 0, 3] = torch.tensor([0.0, 0.0, 9.0, 1.0, 0.0])
    for s in (scores, scores.contiguous(memory_format=torch.channels_last)):
        assert allowed_labels(s, [1, 3]).tolist() == [[[3, 1, 0, 3]]]
        assert allowed_labels(s, None).tolist() == [[[2, 1, 4, 2]]]
    with pytest.raises(BadInputError, match="do not fit"):
        allowed_labels(scores, [1, 5])


def test_allowed_labels_compiled_equal_torch_on_ties_nans_and_infinities():
    """The compiled argmax (channels-last CPU scores) gives torch's masked argmax everywhere: random scores
    drawn from a few values (many ties), NaNs (the first wins), -inf and inf, with and without an object set."""
    pytest.importorskip("numba")
    from posecnn.predict import kernels_module

    assert kernels_module("._label_kernels", "posecnn") is not None
    rng = np.random.default_rng(7)
    values = np.array([0.0, 1.0, 2.0, -1.0, np.nan, np.inf, -np.inf], np.float32)
    scores = torch.from_numpy(rng.choice(values, size=(2, 6, 9, 11), p=[.3, .25, .2, .1, .05, .05, .05]))
    last = scores.contiguous(memory_format=torch.channels_last)
    for classes in (None, [2, 4], [5], [1, 2, 3, 4, 5]):
        allowed = torch.zeros(6, dtype=torch.bool)
        allowed[[0] + (classes or list(range(1, 6)))] = True
        expected = scores.permute(0, 2, 3, 1).masked_fill(~allowed, float("-inf")).argmax(dim=-1)
        assert torch.equal(allowed_labels(last, classes), expected), classes
        assert torch.equal(allowed_labels(scores, classes), expected), classes  # torch's path (not contiguous)
        assert torch.equal(allowed_labels(last.double(), classes), expected), classes


def test_labelled_ids_of_a_batch():
    """The ids labelling at least min_pixels pixels in some image (the background never), ascending."""
    labels = torch.zeros(2, 4, 5, dtype=torch.long)
    labels[0, 0, :3] = 7  # 3 pixels
    labels[1, 1, :2] = 2  # 2 in one image, 2 in the other: not 4 in one
    labels[0, 2, :2] = 2
    labels[1, 3, 0] = 9
    assert labelled_ids(labels, 1) == [2, 7, 9]
    assert labelled_ids(labels, 0) == [2, 7, 9]
    assert labelled_ids(labels, 3) == [7]
    assert labelled_ids(labels, 4) == []
    assert labelled_ids(torch.zeros(1, 3, 3, dtype=torch.long), 1) == []


def test_run_network_computes_the_labelled_classes_centres_only(monkeypatch):
    """Inference computes the centre channels of the labelled classes only, and gives the detections and
    labels of Hough voting on the full dense outputs, bit for bit."""
    import posecnn.predict as predict
    from posecnn.hough import hough_voting_batch

    torch.manual_seed(2)
    model = PoseCNN(NetworkConfig(num_classes=8, input_width=96, input_height=64, width_multiplier=1 / 16,
                                  semantic_channels=4, center_channels=6, fc_width=16)).eval()
    images = torch.randn(2, 3, 64, 96)
    Ks = torch.tensor([[80.0, 0, 48], [0, 80.0, 32], [0, 0, 1]]).expand(2, 3, 3)
    asked = []
    monkeypatch.setattr(predict, "hough_voting_batch",
                        lambda *a, **k: asked.append(k["center_ids"]) or hough_voting_batch(*a, **k))
    pred = run_network(model, images, Ks, masks_cos=0.9)
    with torch.no_grad():
        semantic, center, _, _ = model.dense(images.contiguous(memory_format=torch.channels_last))
    labels = semantic.argmax(1)
    assert torch.equal(pred.labels, labels)
    present = sorted(set(labels.unique().tolist()) - {0})
    assert asked == [present] and 0 < len(present) < 7
    det = hough_voting_batch(labels, center, Ks)
    assert len(det) > 0
    for f in det.__dataclass_fields__:
        assert torch.equal(getattr(pred.detections, f), getattr(det, f)), f
    with torch.no_grad():
        model.semantic.score.bias[0] = 1e4  # the background everywhere: no centre channels, no detections
    empty = run_network(model, images, Ks, masks_cos=0.9)
    assert asked[-1] == [] and len(empty.detections) == 0 and empty.quaternions.shape == (0, 4)
    assert bool((empty.labels == 0).all()) and bool((empty.instances == -1).all())


def test_poses_of_hand_worked():
    R = axis_angle_to_matrix([0.2, -0.5, 0.1])
    det = HoughDetections(
        batch_index=torch.tensor([0, 1, 1]), class_ids=torch.tensor([3, 5, 7]),
        centers=torch.zeros(3, 2), depths=torch.ones(3), translations=torch.tensor([[0.1, 0.2, 0.9]] * 3),
        boxes=torch.tensor([[9.5, 19.5, 29.5, 39.5]] * 3), inliers=torch.tensor([50, 60, 70]), votes=torch.ones(3))
    q = torch.tensor(np.stack([matrix_to_quat(R)] * 3), dtype=torch.float32)
    objs = poses_of(NetworkPrediction(torch.zeros(2, 4, 4, dtype=torch.long), det, q), 1, 0.5, 0.5)
    assert [o.class_id for o in objs] == [5, 7] and [o.score for o in objs] == [60.0, 70.0]
    assert np.allclose(objs[0].T_cam_from_obj, make_pose(R, [0.1, 0.2, 0.9]), atol=1e-6)
    # half resolution: pixel centre x at the network is (x + 0.5) / 0.5 - 0.5 in the frame
    assert objs[0].box == pytest.approx((19.5, 39.5, 59.5, 79.5))


def test_predict_writes_readable_predictions(tiny_root, tiny_config, tmp_path):
    train(tiny_config(tiny_root, tmp_path / "run", steps=2, checkpoint_every=2, val_frames=0))
    ckpt = tmp_path / "run" / "checkpoints" / "latest.pt"
    model = load_model(ckpt)
    assert not model.training and model.config.input_width == 64
    keys = ["data_syn/000000", "data_syn/000003"]
    path = run_predict(ckpt, tiny_root, tmp_path / "preds.jsonl", keys=keys)
    preds = read_predictions(path)
    assert set(preds) <= set(keys)  # frames without detections may be absent
    for objs in preds.values():
        for o in objs:
            assert isinstance(o, PredictedObject) and np.isfinite(o.T_cam_from_obj).all()
    with pytest.raises(MissingFileError):
        load_model(tmp_path / "none.pt")
    (tmp_path / "bad.pt").write_bytes(b"")
    with pytest.raises(BadInputError):
        load_model(tmp_path / "bad.pt")
    with pytest.raises(BadInputError, match="models"):
        from posecnn.predict import predict_dataset
        from ycbvideo.formats.index import DatasetIndex

        predict_dataset(model, DatasetIndex(tiny_root), keys, PredictConfig(refine="icp"))


def _box_and_sphere_frame():
    """(mesh, its raycaster, true pose, a 160 x 120 frame of its ray-cast depth, the object's instance mask at
    the network's half size (object 0), a prediction of class 2 off by ~1.8 cm)."""
    K = np.array([[200.0, 0, 79.5], [0, 200.0, 59.5], [0, 0, 1]])
    mesh = trimesh.util.concatenate([trimesh.creation.box(extents=(0.08, 0.05, 0.03)),
                                     trimesh.creation.icosphere(2, 0.02)])
    mesh.vertices[len(mesh.vertices) // 2:] += (0.04, 0.02, 0.0)  # the sphere off-centre: no symmetry
    rc = MeshRaycaster.from_trimesh(mesh)
    T_gt = make_pose(axis_angle_to_matrix([0.5, 0.8, 0.1]), [0.0, 0.01, 0.5])
    vv, uu = np.mgrid[0:120, 0:160]
    d, _ = rc.cast(T_gt, K, np.stack([uu.ravel(), vv.ravel()], 1).astype(float))
    d = d.reshape(120, 160)
    depth = np.where(np.isfinite(d), d, 0).astype(np.float32)
    frame = Frame(rgb=np.zeros((120, 160, 3), np.uint8), depth=depth, label=None, K=K)
    inst_net = np.where(depth[::2, ::2] > 0, 0, -1)
    T0 = T_gt.copy()
    T0[:3, 3] += (0.012, -0.01, 0.008)
    return mesh, rc, T_gt, frame, inst_net, PredictedObject(2, 1.0, T0, (0.0, 0.0, 159.0, 119.0))


def test_refine_objects_uses_the_predicted_label_and_depth():
    mesh, rc, T_gt, frame, inst_net, obj = _box_and_sphere_frame()
    T0 = obj.T_cam_from_obj
    pts = mesh.sample(500, seed=0)
    refined = refine_objects([obj], frame, inst_net, {2: rc}, PredictConfig(refine="icp"))[0]
    assert add_distance(refined.T_cam_from_obj, T_gt, pts)[0] < 0.2 * add_distance(T0, T_gt, pts)[0]
    # an instance mask that is another object's: too few points, the pose stays where it was
    kept = refine_objects([obj], frame, np.where(inst_net == 0, 1, -1), {2: rc}, PredictConfig(refine="icp"))[0]
    assert np.allclose(kept.T_cam_from_obj, T0)
    # no mesh for the class, or no depth: unchanged
    assert refine_objects([obj], frame, inst_net, {}, PredictConfig())[0] is obj
    frame.depth = None
    assert refine_objects([obj], frame, inst_net, {2: rc}, PredictConfig())[0] is obj


def test_icp_jobs_carry_the_boxs_crop_and_refine_as_on_the_whole_frame():
    """A job holds the depth and mask of its box (grown by the margin) only, with the crop's origin: its
    refinement is the whole frame's with the mask outside the box false, bit for bit; two frames refined at
    once give each frame's own refinement."""
    from posecnn.icp import refine_pose
    from posecnn.predict import icp_jobs, refine_frames
    from posecnn.targets import resize_nearest

    mesh, rc, T_gt, frame, inst_net, obj = _box_and_sphere_frame()
    v, u = np.nonzero(frame.depth > 0)
    tight = PredictedObject(2, 1.0, obj.T_cam_from_obj, (float(u.min()) + 3, float(v.min()) + 2, float(u.max()) - 4,
                                                          float(v.max())))
    cfg = PredictConfig(refine="icp")
    (i, job), = icp_jobs([tight], frame, inst_net, {2}, cfg)
    m = cfg.icp_box_margin
    x0, y0 = int(u.min()) + 3 - m, int(v.min()) + 2 - m
    assert i == 0 and job.origin == (x0, y0) and job.depth.shape == (int(v.max()) + m + 1 - y0, int(u.max()) - 4 + m + 1 - x0)
    assert job.depth.shape[0] < frame.height and job.depth.shape[1] < frame.width
    mask = np.zeros(frame.depth.shape, bool)
    mask[y0: y0 + job.depth.shape[0], x0: x0 + job.depth.shape[1]] = True
    mask &= resize_nearest(inst_net, width=frame.width, height=frame.height) == 0
    whole = refine_pose(frame.depth, mask, frame.K, rc, tight.T_cam_from_obj, cfg.icp, rng=np.random.default_rng(0))
    cropped = refine_objects([tight], frame, inst_net, {2: rc}, cfg)[0]
    assert np.array_equal(cropped.T_cam_from_obj, whole.T_cam_from_obj) and whole.n_points > 100
    moved = PredictedObject(2, 0.5, obj.T_cam_from_obj @ make_pose(axis_angle_to_matrix([0, 0.1, 0]), [0, 0.01, 0]), obj.box)
    both = refine_frames([[tight], [moved, tight]], [frame, frame], [inst_net, np.where(inst_net == 0, 1, -1)],
                         {2: rc}, cfg)
    alone = [refine_objects([tight], frame, inst_net, {2: rc}, cfg),
             refine_objects([moved, tight], frame, np.where(inst_net == 0, 1, -1), {2: rc}, cfg)]
    for a, b in zip(both, alone):
        assert [o.T_cam_from_obj.tolist() for o in a] == [o.T_cam_from_obj.tolist() for o in b]
    assert np.array_equal(both[1][0].T_cam_from_obj, moved.T_cam_from_obj)  # no pixels of its instance (0) there
    assert not np.array_equal(both[1][1].T_cam_from_obj, tight.T_cam_from_obj)


def test_icp_workers_give_the_results_of_refining_in_this_process():
    """Objects refined by 2 worker processes: the same poses to the bit as in this process, in the objects'
    order (each object's starts have its own seed), an object without a mesh left as it is."""
    from posecnn.icp_workers import ICPWorkers

    mesh, rc, _, frame, inst_net, obj = _box_and_sphere_frame()
    moved = PredictedObject(2, 0.5, obj.T_cam_from_obj @ make_pose(axis_angle_to_matrix([0, 0, 0.2]), [0.01, 0, 0]), obj.box)
    unknown = PredictedObject(7, 0.9, obj.T_cam_from_obj, obj.box)
    objects, cfg = [obj, unknown, moved, obj], PredictConfig(refine="icp")
    # the object's pixels dealt out to instances 0, 2 and 3 in turn (1, of the unknown class, gets none)
    masks = np.where(inst_net == 0, np.array([0, 2, 3])[np.arange(inst_net.size).reshape(inst_net.shape) % 3], -1)
    here = refine_objects(objects, frame, masks, {2: rc}, cfg)
    with ICPWorkers({2: (np.asarray(mesh.vertices), np.asarray(mesh.faces))}, cfg.icp, 2) as workers:
        there = refine_objects(objects, frame, masks, {}, cfg, workers)
    assert there[1] is unknown
    for a, b in zip(here, there):
        assert np.array_equal(a.T_cam_from_obj, b.T_cam_from_obj) and (a.class_id, a.score) == (b.class_id, b.score)
    assert not np.array_equal(here[2].T_cam_from_obj, moved.T_cam_from_obj)  # refined, not passed through


class _FixedRotation(torch.nn.Module):
    """Stands in for the rotation head: every box gets the quaternion ``q``."""

    def __init__(self, q: np.ndarray) -> None:
        super().__init__()
        self.q = torch.tensor(q, dtype=torch.float32)

    def forward(self, f8, f16, batch_index, boxes, class_ids):
        return self.q.expand(len(boxes), 4)


class _FixedDense(torch.nn.Module):
    """Stands in for a dense branch: every image gets the (1, k, H, W) ``scores``."""

    def __init__(self, scores: torch.Tensor) -> None:
        super().__init__()
        self.scores = scores

    def forward(self, f8, f16, outputs=None):
        out = self.scores if outputs is None else self.scores[:, outputs]
        return out.expand(len(f8), *out.shape[1:])


def test_two_instances_of_one_class_give_two_predictions_each_refined_on_its_own():
    """Ideal dense outputs (labels and rays of two instances of the set's id 5 "wedge"; Tz 1.5 cm too far)
    through predict_frames: two predictions of id 5 named by the set, and ICP on each instance's own mask
    brings each to its own pose (a mask holding both would pull them together)."""
    import torch.nn.functional as F

    from posecnn.predict import predict_frames
    from ycbvideo.geometry import project

    objects = own_objects()
    H, W = 120, 160
    K = np.array([[200.0, 0, 79.5], [0, 200.0, 59.5], [0, 0, 1]])
    mesh = trimesh.util.concatenate([trimesh.creation.box(extents=(0.05, 0.04, 0.03)),
                                     trimesh.creation.icosphere(2, 0.015)])
    mesh.vertices[len(mesh.vertices) // 2:] += (0.025, 0.015, 0.0)
    rc = MeshRaycaster.from_trimesh(mesh)
    R = axis_angle_to_matrix([0.4, 0.7, 0.2])
    truth = [make_pose(R, [-0.07, 0.0, 0.55]), make_pose(R, [0.065, 0.01, 0.6])]
    vv, uu = np.mgrid[0:H, 0:W]
    uv = np.stack([uu.ravel(), vv.ravel()], 1).astype(float)
    d = np.stack([rc.cast(T, K, uv)[0].reshape(H, W) for T in truth])  # (2, H, W), inf where missed
    nearest = np.argmin(np.nan_to_num(d, nan=np.inf, posinf=np.inf), axis=0)
    seen = np.isfinite(d).any(axis=0)
    depth = np.where(seen, np.take_along_axis(np.nan_to_num(d, posinf=0), nearest[None], 0)[0], 0).astype(np.float32)
    label = np.where(seen, 5, 0)
    center = np.zeros((30, H, W), np.float32)
    for k, T in enumerate(truth):
        m = seen & (nearest == k)
        cu, cv = project(K, T[:3, 3][None])[0]
        ray = np.stack([cu - uu, cv - vv])
        ray /= np.maximum(np.linalg.norm(ray, axis=0), 1e-9)
        center[15:17, m] = ray[:, m]
        center[17, m] = T[2, 3] + 0.015
    net = NetworkConfig(num_classes=10, input_width=W, input_height=H, width_multiplier=1 / 16, semantic_channels=4,
                        center_channels=6, fc_width=16)

    class IdealNet(PoseCNN):
        def centers_of(self, f8, f16, ids, size):  # the ideal map's channels of the classes asked for
            full = torch.from_numpy(center)[None]
            return full if ids is None else full[:, [3 * c + j for c in ids for j in range(3)]]

    model = IdealNet(net).eval()
    model.semantic = _FixedDense(F.one_hot(torch.from_numpy(label), 10).permute(2, 0, 1)[None].float() * 10)
    model.rotation = _FixedRotation(matrix_to_quat(R))
    frame = Frame(rgb=np.zeros((H, W, 3), np.uint8), depth=depth, label=None, K=K)
    pts = mesh.sample(400, seed=1)
    plain = predict_frames(model, [frame], PredictConfig(), objects=objects)[0]
    assert [(o.class_id, o.name) for o in plain] == [(5, "wedge"), (5, "wedge")]
    plain = sorted(plain, key=lambda o: o.T_cam_from_obj[0, 3])
    for o, T in zip(plain, truth):
        assert 0.012 < add_distance(o.T_cam_from_obj, T, pts)[0] < 0.02  # the 1.5 cm of Tz, less the ray's slant
    refined = predict_frames(model, [frame], PredictConfig(refine="icp"), {5: rc}, objects)[0]
    refined = sorted(refined, key=lambda o: o.T_cam_from_obj[0, 3])
    assert [o.name for o in refined] == ["wedge", "wedge"]
    for o, T in zip(refined, truth):
        assert add_distance(o.T_cam_from_obj, T, pts)[0] < 0.002


def test_predict_refuses_a_dataset_of_another_set_and_reads_old_checkpoints(own_root, tiny_root, tiny_config, tmp_path,
                                                                            caplog):
    train(tiny_config(own_root, tmp_path / "own", steps=1, checkpoint_every=1, val_frames=0))
    ckpt = tmp_path / "own" / "checkpoints" / "latest.pt"
    with pytest.raises(BadInputError) as e:
        run_predict(ckpt, tiny_root, tmp_path / "p.jsonl")
    msg = str(e.value)
    assert e.value.exit_code == 2
    assert str(ckpt) in msg and str(tiny_root) in msg and "5 wedge" in msg and "4 005_tomato_soup_can" in msg
    # on its own set: predictions of the set's ids and names
    path = run_predict(ckpt, own_root, tmp_path / "own.jsonl", keys=["data_syn/000000", "data_syn/000001"])

    preds = read_predictions(path, objects=own_objects())
    for objs in preds.values():
        assert all(o.class_id in own_objects() for o in objs)
    # a checkpoint from before sets were stored: the YCB-Video set, said in a log line
    train(tiny_config(tiny_root, tmp_path / "ycb", steps=1, checkpoint_every=1, val_frames=0))
    old = tmp_path / "old.pt"
    state = torch.load(tmp_path / "ycb" / "checkpoints" / "latest.pt", weights_only=False)
    for k in ("objects", "objects_identity", "objects_digest"):
        state.pop(k)
    torch.save(state, old)
    with caplog.at_level("WARNING", logger="posecnn"):
        run_predict(old, tiny_root, tmp_path / "old.jsonl", keys=["data_syn/000000"])
    assert any("records no object set" in r.message and "YCB-Video" in r.message for r in caplog.records)
    with pytest.raises(BadInputError, match="wedge"):
        run_predict(old, own_root, tmp_path / "old2.jsonl")
