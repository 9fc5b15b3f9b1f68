"""Frame comparisons for the format tests: every field exactly (a packed frame against its source) or the
annotation and images within a round trip's tolerances (BOP, keyframe export, native write/read)."""

from __future__ import annotations

from typing import Sequence

import numpy as np

from ycbvideo.formats.frame import Frame


def assert_same_frame(a: Frame, b: Frame) -> None:
    """Every field of two Frame records equal, exactly (dtypes included)."""
    assert a.key == b.key
    for name in ("rgb", "depth", "label", "K", "T_cam_from_world", "vertmap", "background_mask"):
        x, y = getattr(a, name), getattr(b, name)
        assert (x is None) == (y is None), (a.key, name)
        if x is not None:
            assert x.dtype == y.dtype and x.shape == y.shape, (a.key, name, x.dtype, y.dtype)
            np.testing.assert_array_equal(x, y, err_msg=f"{a.key} {name}")
    assert a.factor_depth == b.factor_depth
    assert len(a.objects) == len(b.objects)
    for o, p in zip(a.objects, b.objects):
        assert (o.name, o.box, o.center) == (p.name, p.box, p.center)
        assert o.T_cam_from_obj.dtype == p.T_cam_from_obj.dtype
        np.testing.assert_array_equal(o.T_cam_from_obj, p.T_cam_from_obj)


def assert_frames_match(a: Frame, b: Frame, pose_atol: float = 0.0, images: Sequence[str] = ("rgb",),
                        depth_atol: float | None = None, world_atol: float | None = None, boxes: bool = False) -> None:
    """Two frames with the same objects (names and class ids in order, ``boxes`` too where asked), each pose
    within ``pose_atol`` (largest entry difference of T_cam_from_obj: metres and rotation entries), the named
    images equal exactly, depth (m) within ``depth_atol`` and T_cam_from_world within ``world_atol`` where
    those are given."""
    assert [(o.name, o.class_id) for o in a.objects] == [(o.name, o.class_id) for o in b.objects], a.key
    for oa, ob in zip(a.objects, b.objects):
        assert np.abs(oa.T_cam_from_obj - ob.T_cam_from_obj).max() <= pose_atol, (a.key, oa.name)
        assert not boxes or oa.box == ob.box, (a.key, oa.name, oa.box, ob.box)
    for name in images:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=f"{a.key} {name}")
    if depth_atol is not None:
        np.testing.assert_allclose(a.depth, b.depth, rtol=0, atol=depth_atol, err_msg=f"{a.key} depth")
    if world_atol is not None:
        np.testing.assert_allclose(a.T_cam_from_world, b.T_cam_from_world, rtol=0, atol=world_atol)
