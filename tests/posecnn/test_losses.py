"""The losses against values worked out by hand; symmetry picks SLoss; gradients flow and descend."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from posecnn.losses import (
    LossConfig,
    balanced_class_weights,
    center_loss,
    label_entries,
    pose_loss,
    posecnn_losses,
    quaternion_to_matrix,
    rotation_loss,
    semantic_loss,
    shape_match_loss,
    symmetric_classes,
)
from posecnn.targets import center_weights
from ycbvideo.errors import BadInputError
from ycbvideo.geometry import axis_angle_to_matrix, matrix_to_quat, quat_to_matrix
from ycbvideo.models.classes import class_id
from ycbvideo.models.objects import ObjectInfo, ObjectSet

Q_ID = torch.tensor([[1.0, 0.0, 0.0, 0.0]], dtype=torch.float64)


def quat_about_z(angle: float) -> torch.Tensor:
    return torch.tensor([[math.cos(angle / 2), 0.0, 0.0, math.sin(angle / 2)]], dtype=torch.float64)


# a box's 8 corners: symmetric under a half turn about z
BOX = torch.tensor([[sx * 0.05, sy * 0.02, sz * 0.01] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)],
                   dtype=torch.float64)[None]


def test_quaternion_to_matrix_matches_geometry():
    rng = np.random.default_rng(0)
    q = rng.normal(size=(5, 4))
    assert np.allclose(quaternion_to_matrix(torch.tensor(q)).numpy(), quat_to_matrix(q), atol=1e-12)
    R = axis_angle_to_matrix([0.3, -0.2, 1.1])
    assert np.allclose(quaternion_to_matrix(torch.tensor(matrix_to_quat(R))).numpy(), R, atol=1e-12)


def test_pose_loss_hand_worked():
    # a turn by t about z moves a point at radius r by the chord 2 r sin(t/2): PLoss = 1/2 mean chord^2
    pts = torch.tensor([[[0.1, 0.0, 0.0], [0.0, 0.2, 0.5], [0.0, 0.0, 0.3]]], dtype=torch.float64)
    t = math.radians(40)
    expected = 0.5 * np.mean([(2 * r * math.sin(t / 2)) ** 2 for r in (0.1, 0.2, 0.0)])
    assert torch.allclose(pose_loss(quat_about_z(t), Q_ID, pts), torch.tensor([expected], dtype=torch.float64))
    assert pose_loss(Q_ID, Q_ID, pts).item() == 0.0
    # q and -q are the same rotation; unnormalised quaternions are normalised
    assert pose_loss(-3 * quat_about_z(t), quat_about_z(t), pts).abs().item() < 1e-15


def test_shape_match_loss_symmetric_half_turn_and_hand_value():
    half = quat_about_z(math.pi)
    assert shape_match_loss(half, Q_ID, BOX).item() < 1e-12  # the box maps onto itself
    # PLoss: each corner (x, y, z) goes to (-x, -y, z): |d|^2 = 4 (x^2 + y^2)
    assert math.isclose(pose_loss(half, Q_ID, BOX).item(), 0.5 * 4 * (0.05**2 + 0.02**2), rel_tol=1e-12)
    # three points on the x axis {-1, 0, 2} cm turned a quarter about z land on the y axis: the closest
    # model point of (0, y) is the origin, |d|^2 = y^2 -> SLoss = 1/(2*3) (1 + 0 + 4) cm^2
    pts = torch.tensor([[[-0.01, 0, 0], [0.0, 0, 0], [0.02, 0, 0]]], dtype=torch.float64)
    assert math.isclose(shape_match_loss(quat_about_z(math.pi / 2), Q_ID, pts).item(), 5e-4 / 6, rel_tol=1e-9)
    assert shape_match_loss(Q_ID, Q_ID, pts).item() < 1e-15


def test_rotation_loss_chooses_by_the_object_sets_symmetry():
    mug, brick = class_id("025_mug"), class_id("061_foam_brick")
    ycbv, bop = symmetric_classes(ObjectSet.ycbv("ycbv")), symmetric_classes(ObjectSet.ycbv("bop"))
    assert ycbv.shape == (22,) and ycbv[brick] and not ycbv[mug] and int(ycbv.sum()) == 5
    assert bop[mug] and not bop[0] and int(bop.sum()) == 8
    q = torch.cat([quat_about_z(math.pi)] * 2)
    pts = BOX.expand(2, -1, -1)
    plain = pose_loss(q[:1], Q_ID, BOX).item()
    assert math.isclose(rotation_loss(q, Q_ID.expand(2, 4), pts, ycbv[torch.tensor([mug, brick])]).item(), plain / 2,
                        rel_tol=1e-9)
    assert rotation_loss(q, Q_ID.expand(2, 4), pts, bop[torch.tensor([mug, brick])]).item() < 1e-12
    # a set of other objects, ids with a gap (1, 2, 5): the flags are the set's, padded to the outputs
    own = ObjectSet([ObjectInfo(1, "plate", symmetric=True), ObjectInfo(2, "drill"), ObjectInfo(5, "can", symmetric=True)])
    assert symmetric_classes(own).tolist() == [False, True, False, False, False, True]
    assert symmetric_classes(own, 8).tolist() == [False, True, False, False, False, True, False, False]
    with pytest.raises(BadInputError, match="ids up to 5"):
        symmetric_classes(own, 4)
    # through posecnn_losses: RoIs of class 5 take SLoss (0 for a half turn of the box), class 2 PLoss
    out = {"semantic": torch.zeros(1, 6, 2, 2), "center": torch.zeros(1, 18, 2, 2), "quaternion": q}
    tgt = {"label": torch.zeros(1, 2, 2, dtype=torch.long), "center_target": torch.zeros(1, 18, 2, 2),
           "center_weight": torch.zeros(1, 18, 2, 2)}
    both = posecnn_losses(out, tgt, torch.tensor([5, 2]), Q_ID.expand(2, 4), pts, symmetric=symmetric_classes(own))
    assert math.isclose(both["rotation"].item(), plain / 2, rel_tol=1e-6)
    none = posecnn_losses(out, tgt, torch.tensor([5, 2]), Q_ID.expand(2, 4), pts)
    assert math.isclose(none["rotation"].item(), plain, rel_tol=1e-6)
    with pytest.raises(BadInputError, match="one per class output"):
        posecnn_losses(out, tgt, torch.tensor([5, 2]), Q_ID.expand(2, 4), pts, symmetric=ycbv)


def test_gradients_flow_and_descent_reaches_the_true_rotation():
    # random points have no symmetry: both losses have their minimum at the true rotation (SLoss, like
    # ICP, only locally: start it 30 degrees away)
    torch.manual_seed(0)
    pts = torch.randn(1, 50, 3, dtype=torch.float64) * 0.05
    R_true = axis_angle_to_matrix([0.4, -0.9, 0.3])
    q_true = torch.tensor(matrix_to_quat(R_true))[None]
    starts = {False: matrix_to_quat(axis_angle_to_matrix([2.0, 0.5, -1.0])),
              True: matrix_to_quat(R_true @ axis_angle_to_matrix(np.radians(30) * np.array([0.6, 0.0, 0.8])))}
    for symmetric, q0 in starts.items():
        q = torch.tensor(q0[None], requires_grad=True)
        opt = torch.optim.Adam([q], lr=0.03)
        for i in range(150):
            opt.zero_grad()
            loss = rotation_loss(q, q_true, pts, torch.tensor([symmetric]))
            loss.backward()
            if i == 0:
                first = loss.item()
            assert q.grad.abs().sum() > 0
            opt.step()
        assert loss.item() < 1e-4 * first
        assert np.allclose(quaternion_to_matrix(q.detach())[0].numpy(), R_true, atol=1e-2)


def test_semantic_and_center_losses_hand_worked():
    logits = torch.zeros(1, 4, 2, 3)
    assert math.isclose(semantic_loss(logits, torch.zeros(1, 2, 3, dtype=torch.long)).item(), math.log(4), rel_tol=1e-6)
    pred = torch.zeros(1, 6, 2, 2)
    target = torch.zeros(1, 6, 2, 2)
    weight = torch.zeros(1, 6, 2, 2)
    target[0, 3, 0, 0], weight[0, 3:6, 0, 0] = 0.5, 1.0  # smooth L1 (beta 1): 0.5 * 0.5^2 = 0.125
    target[0, 4, 0, 0] = 2.0  # 2 - 0.5 = 1.5
    target[0, 0, 1, 1] = 9.0  # outside any mask: ignored
    assert math.isclose(center_loss(pred, target, weight).item(), (0.125 + 1.5 + 0.0) / 3, rel_tol=1e-6)
    assert center_loss(pred, target, torch.zeros_like(weight)).item() == 0.0


def test_posecnn_losses_total_and_no_rois():
    torch.manual_seed(1)
    out = {"semantic": torch.randn(2, 22, 4, 4, requires_grad=True), "center": torch.randn(2, 66, 4, 4, requires_grad=True),
           "quaternion": torch.zeros(0, 4)}
    tgt = {"label": torch.randint(0, 22, (2, 4, 4)), "center_target": torch.randn(2, 66, 4, 4),
           "center_weight": (torch.rand(2, 66, 4, 4) > 0.5).float()}
    losses = posecnn_losses(out, tgt, torch.zeros(0, dtype=torch.long), torch.zeros(0, 4), torch.zeros(0, 10, 3),
                            LossConfig(center_weight=2.0))
    assert losses["rotation"].item() == 0.0
    assert math.isclose(losses["total"].item(), losses["semantic"].item() + 2 * losses["center"].item(), rel_tol=1e-6)
    losses["total"].backward()
    assert out["semantic"].grad.abs().sum() > 0 and out["center"].grad.abs().sum() > 0


def test_balanced_class_weights_hand_worked():
    label = torch.tensor([[0, 0, 0, 0, 0, 0, 1, 1]])
    w = balanced_class_weights(label, 3)
    assert w.tolist() == pytest.approx([8 / 12, 8 / 4, 0.0])  # N / (k n_c), k = 2 classes present
    # every present class then weighs the same: logits giving loss a on class 0 and b on class 1 pixels
    logits = torch.zeros(1, 3, 1, 8)
    logits[0, 0, 0, :6] = 2.0
    a = -torch.log_softmax(torch.tensor([2.0, 0.0, 0.0]), 0)[0]
    b = -torch.log_softmax(torch.tensor([0.0, 0.0, 0.0]), 0)[1]
    loss = semantic_loss(logits, label.view(1, 1, 8), w)
    assert loss.item() == pytest.approx(((a + b) / 2).item(), rel=1e-6)
    out = {"semantic": logits, "center": torch.zeros(1, 9, 1, 8), "quaternion": torch.zeros(0, 4)}
    tgt = {"label": label.view(1, 1, 8), "center_target": torch.zeros(1, 9, 1, 8), "center_weight": torch.zeros(1, 9, 1, 8)}
    none = torch.zeros(0, dtype=torch.long)
    balanced = posecnn_losses(out, tgt, none, torch.zeros(0, 4), torch.zeros(0, 5, 3), LossConfig(balance_classes=True))
    assert balanced["semantic"].item() == pytest.approx(loss.item(), rel=1e-6)


def test_center_loss_equals_the_dense_weighted_mean_and_ignores_unweighted_entries():
    torch.manual_seed(3)
    pred = torch.randn(2, 9, 5, 6, dtype=torch.float64, requires_grad=True)
    target = torch.randn(2, 9, 5, 6, dtype=torch.float64) * 2
    weight = (torch.rand(2, 9, 5, 6) > 0.7).double() * torch.rand(2, 9, 5, 6).double() * 2
    dense = (torch.nn.functional.smooth_l1_loss(pred, target, reduction="none", beta=0.5) * weight).sum() / weight.sum()
    (want,) = torch.autograd.grad(dense, pred)
    got = center_loss(pred, target, weight, beta=0.5)
    (grad,) = torch.autograd.grad(got, pred)
    assert got.item() == pytest.approx(dense.item(), rel=1e-12)
    assert torch.allclose(grad, want, rtol=1e-12, atol=0) and (grad[weight == 0] == 0).all()
    # a target that is not finite where nothing weighs it (outside every mask) does not reach the loss
    target[weight == 0] = float("nan")
    assert center_loss(pred, target, weight, beta=0.5).item() == pytest.approx(dense.item(), rel=1e-12)


def test_channels_last_outputs_give_the_same_losses_and_gradients():
    # the training step's network runs channels-last on a CPU: its outputs are read in that layout
    torch.manual_seed(4)
    pred = torch.randn(2, 9, 5, 6, dtype=torch.float64)
    target, label = torch.randn(2, 9, 5, 6, dtype=torch.float64), torch.randint(0, 9, (2, 5, 6))
    weight, classes = (torch.rand(2, 9, 5, 6) > 0.6).double(), torch.rand(9, dtype=torch.float64)
    got = []
    for layout in (torch.contiguous_format, torch.channels_last):
        x = pred.clone(memory_format=layout).requires_grad_()
        loss = center_loss(x, target, weight) + 0.5 * semantic_loss(x, label, classes)
        got.append((loss.item(), *torch.autograd.grad(loss, x)))
    assert got[1][0] == pytest.approx(got[0][0], rel=1e-12)
    assert torch.allclose(got[1][1], got[0][1], rtol=1e-12, atol=1e-15)


def test_center_loss_from_the_label_equals_the_dense_weights_it_implies():
    """Without a weight tensor the label image says where the centre loss looks (3 channels of each
    labelled pixel's class): the value and gradient are those with targets.center_weights' dense weights."""
    torch.manual_seed(4)
    label = torch.randint(0, 4, (2, 5, 6))
    pred = torch.randn(2, 12, 5, 6, dtype=torch.float64, requires_grad=True)
    target = torch.randn(2, 12, 5, 6, dtype=torch.float64)
    weight = torch.from_numpy(np.stack([center_weights(lab.numpy(), 4) for lab in label])).double()
    dense = center_loss(pred, target, weight, beta=0.5)
    from_label = center_loss(pred, target, beta=0.5, label=label)
    assert from_label.item() == pytest.approx(dense.item(), rel=1e-12)
    (g_dense,), (g_label,) = torch.autograd.grad(dense, pred), torch.autograd.grad(from_label, pred)
    assert torch.allclose(g_dense, g_label, rtol=0, atol=1e-15)
    assert set(zip(*(t.tolist() for t in label_entries(label)))) == set(zip(*(t.tolist() for t in weight.nonzero(as_tuple=True))))
    # posecnn_losses takes that path where the targets carry no weights; an empty label weighs nothing
    out = {"semantic": torch.zeros(2, 4, 5, 6), "center": pred, "quaternion": torch.zeros(0, 4)}
    none = torch.zeros(0, dtype=torch.long)
    both = posecnn_losses(out, {"label": label, "center_target": target}, none, torch.zeros(0, 4), torch.zeros(0, 5, 3),
                          LossConfig(smooth_l1_beta=0.5))
    assert both["center"].item() == pytest.approx(dense.item(), rel=1e-12)
    assert center_loss(pred, target, label=torch.zeros_like(label)).item() == 0.0
    with pytest.raises(BadInputError, match="weights or the label"):
        center_loss(pred, target)


def test_center_loss_on_the_branch_features_equals_the_dense_maps():
    """The trainer's form (``CenterFeatures``: the branch before its last 1x1 convolution): the loss of each
    labelled pixel's 3 channels, computed there only, is the dense map's loss, and its gradients into the
    features, the weight and the bias are the dense path's; with dense weights it takes the map itself."""
    from posecnn.network import CenterFeatures

    torch.manual_seed(6)
    label = torch.randint(0, 4, (2, 5, 6))
    features = torch.randn(2, 7, 5, 6, dtype=torch.float64).contiguous(memory_format=torch.channels_last)
    features.requires_grad_(True)
    weight = torch.randn(12, 7, dtype=torch.float64, requires_grad=True)
    bias = torch.randn(12, dtype=torch.float64, requires_grad=True)
    target = torch.randn(2, 12, 5, 6, dtype=torch.float64)
    head = CenterFeatures(features, weight, bias)
    dense_map = torch.nn.functional.conv2d(features, weight[:, :, None, None], bias)
    assert torch.allclose(head.dense(), dense_map, rtol=0, atol=1e-14)
    sparse = center_loss(head, target, beta=0.5, label=label)
    dense = center_loss(dense_map, target, beta=0.5, label=label)
    assert sparse.item() == pytest.approx(dense.item(), rel=1e-12) and dense.item() > 0
    for a, b in zip(torch.autograd.grad(sparse, (features, weight, bias)), torch.autograd.grad(dense, (features, weight, bias))):
        assert torch.allclose(a, b, rtol=0, atol=1e-13)
    b, y, x = (label > 0).nonzero(as_tuple=True)
    cls = label[b, y, x]
    at = head.at_pixels(b, y, x, cls)
    assert torch.allclose(at, dense_map[b[:, None], 3 * cls[:, None] + torch.arange(3), y[:, None], x[:, None]], atol=1e-14)
    weights = torch.from_numpy(np.stack([center_weights(lab.numpy(), 4) for lab in label])).double()
    assert center_loss(head, target, weights, beta=0.5).item() == pytest.approx(dense.item(), rel=1e-12)
    assert center_loss(head, target, label=torch.zeros_like(label)).item() == 0.0
