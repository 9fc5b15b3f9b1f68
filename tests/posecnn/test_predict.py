"""Inference: detections -> poses and boxes in frame pixels (hand-worked), predictions written in the
ycbvideo format and read back, checkpoints loaded, ICP refinement wired to the predicted labels."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh

from posecnn.hough import HoughDetections
from posecnn.icp import MeshRaycaster
from posecnn.predict import (NetworkPrediction, PredictConfig, allowed_labels, load_model, poses_of, refine_objects,
                             run_predict)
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


def test_two_instances_of_one_class_give_two_predictions_each_refined_on_its_own():
    """Ideal dense outputs (labels and rays of two instances of the set's id 5 "wedge"; Tz 1.5 cm too far)
    through predict_frames: two predictions of id 5 named by the set, and ICP on each instance's own mask
    brings each to its own pose (a mask holding both would pull them together)."""
    import torch.nn.functional as F

    from posecnn.network import NetworkConfig, PoseCNN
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
        def dense(self, images):
            _, _, f8, f16 = super().dense(images)
            semantic = F.one_hot(torch.from_numpy(label), 10).permute(2, 0, 1)[None].float() * 10
            return semantic, torch.from_numpy(center)[None], f8, f16

    model = IdealNet(net).eval()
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
