"""The evaluation overlays: what is drawn where (ground-truth outlines, predictions coloured by error, labels
capped and apart, the legend), on tiny synthetic masks; one render of a written root through the file API."""

from __future__ import annotations

import numpy as np
import pytest

from ycbvideo.errors import BadInputError
from ycbvideo.vis.eval_overlay import (
    GT_COLOR, MISS_COLOR, MatchedObject, _font_scale, _overlaps, draw_legend, draw_matches, error_color, label_layout,
)

W, H = 320, 240


def box_mask(x0: int, y0: int, x1: int, y1: int) -> np.ndarray:
    m = np.zeros((H, W), bool)
    m[y0:y1, x0:x1] = True
    return m


def edge_of(mask: np.ndarray) -> np.ndarray:
    """The mask's pixels with a 4-neighbour outside it (the outline cv2 draws at 1 px)."""
    p = np.pad(mask, 1)
    inner = p[:-2, 1:-1] & p[2:, 1:-1] & p[1:-1, :-2] & p[1:-1, 2:]
    return mask & ~inner


def test_error_colour_runs_green_yellow_red_and_grey_for_a_miss():
    assert error_color(0.0) == (0, 255, 0)
    assert error_color(25.0) == (255, 255, 0)
    assert error_color(50.0) == error_color(400.0) == (255, 0, 0)
    assert error_color(12.5) == (128, 255, 0)
    assert error_color(float("inf")) == MISS_COLOR
    reds = [error_color(e)[0] - error_color(e)[1] for e in np.linspace(0, 60, 13)]
    assert reds == sorted(reds)  # always redder with the error


def test_ground_truth_outline_is_drawn_on_the_masks_edge():
    gt = box_mask(40, 30, 100, 90)
    out = draw_matches(np.full((H, W, 3), 60, np.uint8), [MatchedObject("a", gt, None, float("inf"))], max_labels=0, min_width=0)
    edge = edge_of(gt)
    assert (out[edge] == GT_COLOR).all()
    assert (out[gt & ~edge] == 60).all()  # a miss: nothing inside
    assert (out[: H - 60, :30] == 60).all()  # nothing left of it above the legend (bottom-right)


def test_prediction_colour_follows_its_error():
    gt_a, gt_b = box_mask(20, 20, 80, 80), box_mask(120, 20, 180, 80)
    pr_a, pr_b = box_mask(24, 22, 84, 82), box_mask(130, 25, 190, 85)
    objs = [MatchedObject("good", gt_a, pr_a, 2.0), MatchedObject("bad", gt_b, pr_b, 80.0)]
    alpha = 0.45
    out = draw_matches(np.full((H, W, 3), 100, np.uint8), objs, max_labels=0, alpha=alpha, min_width=0)
    for o, (v, u) in zip(objs, [(50, 50), (55, 160)]):  # inside both masks, away from the outlines
        want = np.rint((1 - alpha) * 100 + alpha * np.asarray(error_color(o.error_mm)))
        assert out[v, u].tolist() == want.tolist()
    assert out[50, 50, 1] > out[50, 50, 0] and out[55, 160, 0] > out[55, 160, 1]  # green vs red
    # the prediction's own outline in its colour where it leaves the ground truth, the ground truth's on top
    assert out[81, 60].tolist() == list(error_color(2.0))
    assert (out[edge_of(gt_b)] == GT_COLOR).all()


def test_labels_capped_one_per_object_and_apart():
    objs = [MatchedObject(f"object_{i:02d}", box_mask(10 + 24 * (i % 6), 10 + 40 * (i // 6), 30 + 24 * (i % 6), 40 + 40 * (i // 6)),
                          None, float(i)) for i in range(12)]
    scale = _font_scale(W)
    legend = draw_legend(np.zeros((H, W, 3), np.uint8), 50.0, "ADD(-S)", scale)
    for cap in (0, 3, 8):
        placed = label_layout(objs, (W, H), scale, cap, [legend])
        assert 0 < len(placed) <= cap or cap == len(placed) == 0
        assert len({id(o) for _, _, o in placed}) == len(placed)  # one label per object
        rects = [r for r, _, _ in placed] + [legend]
        assert not any(_overlaps(a, b) for i, a in enumerate(rects) for b in rects[i + 1:])
        assert all(0 <= r[0] and r[2] <= W and 0 <= r[1] and r[3] <= H for r in rects)
    texts = [t for _, t, _ in label_layout(objs[:2], (W, H), scale, 8)]
    assert texts == ["object_00 0 mm", "object_01 1 mm"]  # equal areas: the given order
    assert label_layout([MatchedObject("m", objs[0].gt_mask, None, float("inf"))], (W, H), scale, 1)[0][1] == "m missed"


def test_legend_in_the_bottom_right_shows_the_scale():
    out = draw_matches(np.zeros((H, W, 3), np.uint8), [], min_width=0)
    rect = draw_legend(np.zeros((H, W, 3), np.uint8), 50.0, "ADD(-S)", _font_scale(W))
    assert rect[2] > W - 10 and rect[3] > H - 10
    region = out[rect[1]:rect[3], rect[0]:rect[2]].reshape(-1, 3).tolist()
    assert [0, 255, 0] in region and [255, 0, 0] in region  # the bar's two ends
    assert (out[: rect[1]] == 0).all()


def test_bad_masks_are_named():
    with pytest.raises(BadInputError, match=r"objects\[0\].pred_mask"):
        draw_matches(np.zeros((H, W, 3), np.uint8), [MatchedObject("a", box_mask(0, 0, 5, 5), np.zeros((H, W + 1), bool), 1.0)])


def test_written_overlay_of_a_root_at_full_size(tmp_path):
    """A written root (bop_scenes, 160 x 120): the box's prediction exact, the bracket's 30 mm off (ADD), the
    can missed."""
    import cv2
    from PIL import Image

    from tests.helpers import bop_scenes
    from ycbvideo.eval.predictions import PredictedObject, write_predictions
    from ycbvideo.formats.open import open_dataset
    from ycbvideo.models.model_set import ModelSet
    from ycbvideo.vis.eval_overlay import frame_errors_mm, write_prediction_overlays

    objects, keys = bop_scenes.write_root(tmp_path / "root")
    frame = open_dataset(tmp_path / "root").read(keys[0], vertmap=False)
    box, can, bracket = frame.objects
    off = bracket.T_cam_from_obj.copy()
    off[0, 3] += 0.03
    preds = [PredictedObject(box.class_id, 0.9, box.T_cam_from_obj, object_name=box.name), PredictedObject(bracket.class_id, 0.8, off, object_name=bracket.name)]
    points = {objects.id_of(m.name): m.points for m in ModelSet.load(tmp_path / "root" / "models", objects=objects)}
    errors = frame_errors_mm(frame, [preds[0], None, preds[1]], points, objects)
    assert errors[0] == pytest.approx(0.0, abs=1e-9) and errors[1] == np.inf and errors[2] == pytest.approx(30.0)

    pred_file = write_predictions(tmp_path / "preds.jsonl", {keys[0]: preds})
    written = write_prediction_overlays(tmp_path / "root", pred_file, keys[:1], tmp_path / "out")
    assert [p.name for p in written] == ["0001_000001.png"]
    img = np.asarray(Image.open(written[0]).convert("RGB")).astype(float)
    assert img.shape == (4 * bop_scenes.H, 4 * bop_scenes.W, 3)  # the frame's full size, enlarged 4 x to 640 wide
    full, img = img, img[::4, ::4]
    inner = cv2.erode((frame.label == box.class_id).astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    want = np.rint(0.55 * frame.rgb[inner] + 0.45 * np.asarray(error_color(0.0)))
    assert (np.abs(img[inner] - want).max(axis=1) <= 1).mean() > 0.6  # green, where no label covers it
    can_edge = edge_of(np.kron(frame.label == can.class_id, np.ones((4, 4), bool)))
    assert (full[can_edge] == GT_COLOR).all(axis=1).mean() > 0.9  # the missed can's outline
