"""The frame writers synth uses (ycbvideo.formats.native): depth conversion, label PNG and meta.mat give
what the earlier code gave (values, pixels, fields), faster."""

from __future__ import annotations

import io
import struct
import zlib

import cv2
import numpy as np
import pytest
import scipy.io

from ycbvideo.errors import BadInputError
from ycbvideo.formats.frame import Frame, ObjectAnnotation
from ycbvideo.formats.native import depth_to_png_values, read_label, read_meta, write_label, write_meta
from ycbvideo.geometry.camera import YCBV_CAMERA_UW


def _reference_png_values(depth: np.ndarray, factor: float) -> np.ndarray:
    """The earlier code's conversion: float64, non-finite to 0, rint(d * factor), uint16."""
    d = np.asarray(depth, dtype=np.float64)
    return np.rint(np.where(np.isfinite(d), d, 0.0) * factor).astype(np.uint16)


def test_depth_png_values_are_the_reference_conversion():
    rng = np.random.default_rng(0)
    depth = (rng.uniform(0.0, 6.5, (48, 64)) * (rng.random((48, 64)) > 0.3)).astype(np.float32)
    depth[3, 4], depth[5, 6], depth[7, 8] = np.nan, np.inf, -np.inf  # non-finite: 0
    depth[9, 10] = 0.00005  # half a step: rint to even
    for d in (depth, depth.astype(np.float64), depth[:, ::3]):
        for factor in (10000.0, np.uint16(10000), 1000):
            got = depth_to_png_values(d, factor)
            assert got.dtype == np.uint16 and np.array_equal(got, _reference_png_values(d, float(factor)))
    assert depth_to_png_values(np.zeros((0, 4), np.float32), 10000).shape == (0, 4)


@pytest.mark.parametrize("value, problem", [(-0.01, "negative depth"), (6.6, r"depth up to 6\.60 m does not fit 16 bits")])
def test_depth_png_values_refuse_what_does_not_fit(value, problem):
    d = np.ones((4, 4), np.float32)
    d[2, 2] = value
    with pytest.raises(BadInputError, match=problem):
        depth_to_png_values(d, 10000)


def test_label_png_reads_back_and_is_smaller_than_level_1(tmp_path):
    """Discs and boxes of class ids on 640 x 480 (a label image's runs): the same pixels read back, in
    under 0.7 of the bytes of cv2's default level-1 encode (no filter + run-length deflate)."""
    label = np.zeros((480, 640), np.uint8)
    yy, xx = np.mgrid[:480, :640]
    for cid, (cy, cx, r) in enumerate([(120, 200, 60), (300, 400, 90), (250, 100, 40), (400, 560, 70)], start=1):
        label[(yy - cy) ** 2 + (xx - cx) ** 2 < r * r] = cid
    label[20:90, 450:600] = 5
    write_label(tmp_path / "l.png", label)
    assert np.array_equal(read_label(tmp_path / "l.png"), label)
    ok, level1 = cv2.imencode(".png", label, [cv2.IMWRITE_PNG_COMPRESSION, 1])
    assert ok and (tmp_path / "l.png").stat().st_size < 0.7 * len(level1)


def _frame_with_vertmap() -> Frame:
    rng = np.random.default_rng(1)
    T = np.eye(4)
    T[:3, 3] = [0.05, -0.02, 0.8]
    vertmap = np.zeros((48, 64, 3), np.float32)
    vertmap[10:30, 20:50] = rng.uniform(-0.05, 0.05, (20, 30, 3))
    return Frame(rgb=np.zeros((48, 64, 3), np.uint8), depth=None, label=None, K=YCBV_CAMERA_UW.K,
                 objects=[ObjectAnnotation("003_cracker_box", T, class_id=2), ObjectAnnotation("025_mug", T, class_id=14)],
                 T_cam_from_world=np.eye(4), vertmap=vertmap)


def test_meta_mat_reads_back_the_fields_of_scipys_compressed_file(tmp_path):
    """write_meta's file (each variable deflated at level 1) against savemat(do_compression=True) of the
    same fields: every field equal in value, dtype and shape; each top-level element miCOMPRESSED."""
    from ycbvideo.formats.native import meta_dict

    frame = _frame_with_vertmap()
    write_meta(tmp_path / "m.mat", frame)
    ref = io.BytesIO()
    scipy.io.savemat(ref, meta_dict(frame), do_compression=True, oned_as="column")
    a, b = scipy.io.loadmat(tmp_path / "m.mat"), scipy.io.loadmat(io.BytesIO(ref.getvalue()))
    fields = {k for k in b if not k.startswith("__")}
    assert {k for k in a if not k.startswith("__")} == fields and "vertmap" in fields
    for k in fields:
        assert a[k].dtype == b[k].dtype and np.array_equal(a[k], b[k]), k
    data, pos, n = (tmp_path / "m.mat").read_bytes(), 128, 0
    while pos < len(data):
        mtype, nbytes = struct.unpack("<II", data[pos:pos + 8])
        assert mtype == 15 and zlib.decompressobj().decompress(data[pos + 8:pos + 8 + nbytes], 8)[:4] == struct.pack("<I", 14)
        pos, n = pos + 8 + nbytes, n + 1
    assert n == len(fields)
    meta = read_meta(tmp_path / "m.mat")
    assert np.array_equal(meta["vertmap"], frame.vertmap) and list(meta["cls_indexes"]) == [2, 14]
    assert read_meta(tmp_path / "m.mat", vertmap=False)["vertmap"] is None
