"""Support of a pose by a depth frame (annotate.support) on hand-made images: a pose on its object is
supported, one slid onto the table, one standing in seen-through space, one hidden or out of view is not."""

from __future__ import annotations

import numpy as np
import pytest

from annotate.report import flag_objects
from annotate.support import Observed, Support, SupportConfig, classify, frame_support, model_jump
from ycbvideo.geometry import axis_angle_to_matrix, make_pose
from ycbvideo.render import RenderResult

K = np.array([[200.0, 0, 79.5], [0, 200.0, 59.5], [0, 0, 1]])
H, W = 120, 160
PLANE = np.array([0.0, 0.0, -1.0, 1.0])  # the table: z = 1 m, facing the camera


def _scene():
    """Measured depth: the table at 1 m with a box (rows 40-80, cols 50-90) at 0.9 m, and the table's plane."""
    depth = np.full((H, W), 1.0, np.float32)
    depth[40:80, 50:90] = 0.9
    return Observed(depth, PLANE)


def _render(rows, cols, z):
    inst = np.zeros((H, W), np.int32)
    rd = np.zeros((H, W), np.float32)
    inst[rows, cols] = 1
    rd[rows, cols] = z
    return inst, rd, (inst == 1)[None]


def _support(inst, rd, full):
    """The support of the one object rendered as (instance, depth, full mask) in the scene."""
    return frame_support(_scene(), K, RenderResult(np.array([1]), instance=inst, depth=rd, full_masks=full))


def test_pose_on_its_object_is_supported():
    s = _support(*_render(slice(40, 80), slice(50, 90), 0.9))[0]
    assert s.status == "supported" and s.agree_fraction == 1.0 and s.violation_fraction == 0.0
    assert s.silhouette_iou == pytest.approx(1.0) and s.visible_fraction == 1.0 and s.depth_rms_m == pytest.approx(0.0, abs=1e-6)
    assert s.edge_agreement == 1.0  # the box's outline is a depth step everywhere


def test_pose_slid_onto_the_table_or_into_free_space_is_not():
    slid = _support(*_render(slice(40, 80), slice(95, 135), 0.99))[0]  # beside it, on the table
    assert slid.status == "unsupported" and slid.silhouette_iou < 0.1
    assert any("IoU" in r for r in slid.reasons)
    floating = _support(*_render(slice(40, 80), slice(50, 90), 0.8))[0]  # 10 cm in front
    assert floating.status == "unsupported" and floating.violation_fraction == 1.0 and floating.agree_pixels == 0
    assert floating.depth_rms_m == pytest.approx(0.05)  # clipped at 5 cm
    off = _support(*_render(slice(40, 80), slice(50, 90), 0.891))[0]  # 9 mm in front
    assert off.agree_fraction == 1.0 and off.status == "unsupported" and "depth RMS 9.0 mm over the best 90 %" in off.reasons[0]
    half = _support(*_render(slice(40, 80), slice(70, 110), 0.9))[0]  # half on, half off
    assert half.status == "unsupported" and 0.3 < half.silhouette_iou < 0.6


def test_hidden_and_out_of_view():
    inst, rd, full = _render(slice(40, 80), slice(50, 90), 0.95)
    inst[:] = 0  # something annotated in front of it everywhere
    s = _support(inst, rd, full)[0]
    assert s.status == "hidden" and s.visible_fraction == 0.0
    inst, rd, full = _render(slice(0, 2), slice(0, 3), 0.9)
    assert _support(inst, rd, full)[0].status == "out_of_view"
    with pytest.raises(Exception, match="differ in size"):
        _support(inst[:10], rd, full)


def test_jump_measures_a_hidden_spin_as_no_move():
    ring = np.stack([np.cos(a := np.linspace(0, 2 * np.pi, 360, endpoint=False)), np.sin(a), np.zeros_like(a)], 1) * 0.05
    T = make_pose(np.eye(3), [0, 0, 0.7])
    spun = T @ make_pose(axis_angle_to_matrix([0, 0, 0.5]), [0, 0, 0])
    assert model_jump(spun, T, ring) > 0.02
    assert model_jump(spun, T, ring, symmetric=True) < 1e-3
    moved = make_pose(np.eye(3), [0.03, 0, 0.7])
    assert model_jump(moved, T, ring, symmetric=True) == pytest.approx(0.03, abs=1e-3)


def _record(status):
    return classify(Support(100, 100, 1.0, 90 if status == "supported" else 5, 0.9 if status == "supported" else 0.05,
                            0.0, 0.002, 0.8, 0.9), SupportConfig()).to_json() if status in ("supported", "unsupported") else \
        {**classify(Support(0, 0, 0.0, 0, 0.0, 0.0, float("nan"), 0.0, 0.0), SupportConfig()).to_json(), "status": status}


def test_flags_name_every_object_without_support():
    frames = [f"{i:06d}" for i in range(1, 11)]
    support = {"good": [_record("supported")] * 10,
               "drifts": [_record("supported")] * 7 + [_record("unsupported")] * 3,
               "gone": [_record("out_of_view")] * 10,
               "refused": [_record("supported")] * 10}
    refine = {k: {"accepted": k != "refused", "reason": "0 inlier points (< 30)"} for k in support}
    flags = flag_objects(list(support), frames, refine, {"good": {"accepted": True}}, support, SupportConfig())
    assert not flags["good"]["flagged"] and flags["good"]["supported_frames"] == 10
    assert flags["drifts"]["flagged"] and flags["drifts"]["unsupported_frames"] == frames[7:]
    assert "unsupported in 3 of 10 frames" in flags["drifts"]["reasons"][0]
    assert flags["gone"]["flagged"] and "hidden or out of view in every frame" in flags["gone"]["reasons"][0]
    assert "000008, 000009, 000010: agree_pixels in 3, agree_fraction in 3" in flags["drifts"]["reasons"][0]
    # a refused refinement whose final poses every frame supports is a note, not a flag
    assert not flags["refused"]["flagged"] and "refinement refused (0 inlier points" in flags["refused"]["notes"][0]
    support["refused"] = [_record("unsupported")] * 10
    flags = flag_objects(list(support), frames, refine, {}, support, SupportConfig())
    assert flags["refused"]["flagged"] and "refinement refused (0 inlier points" in flags["refused"]["reasons"][1]
    assert flags["refused"]["reasons"][0].startswith("no frame's depth supports its pose (unsupported in 10: 000001,")
