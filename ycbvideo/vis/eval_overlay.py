"""Evaluation overlays: a frame at its full size with each ground-truth object's outline and its matched
prediction's silhouette, coloured by the prediction's error, one label per object and a legend in mm.

What is drawn (``draw_matches``):
- each matched prediction's visible mask blended in its error's colour (green 0 mm -> yellow -> red at
  ``max_mm`` and above), with a 2-pixel outline in the same colour;
- each ground-truth object's visible outline, 1 pixel, white (over the predictions, so it stays visible);
- one label per object, ``<name> <error> mm`` (or ``<name> missed``), the largest objects first, at most
  ``max_labels``, each placed where it overlaps no other label nor the legend (an object without room gets
  none);
- a legend in the bottom-right corner: the colour bar with its mm ticks, the metric, the outline's meaning.

The error is the evaluation's: ADD-S for the objects the object set calls symmetric, ADD for the others
(ycbvideo.eval.metrics), the prediction matched as the evaluation does (ycbvideo.eval.matching).
Images are H x W x 3 uint8 RGB; masks H x W bool; errors in millimetres.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Mapping, Sequence

import numpy as np

from ycbvideo.errors import BadInputError
from ycbvideo.validate import check_array

if TYPE_CHECKING:
    from ycbvideo.eval.predictions import PredictedObject
    from ycbvideo.formats.frame import Frame
    from ycbvideo.models.objects import ObjectSet
    from ycbvideo.render import Renderer

ERROR_SCALE_MM = 50.0
"""The error (mm) at and above which a prediction is drawn red."""
MAX_LABELS = 8
MIN_WIDTH = 640
"""Pictures narrower than this are drawn enlarged (a whole factor)."""
GT_COLOR = (255, 255, 255)
MISS_COLOR = (170, 170, 170)
Rect = tuple[int, int, int, int]  # x0, y0, x1, y1 (pixels, exclusive ends)


@dataclass(frozen=True)
class MatchedObject:
    """One ground-truth object of a frame and its matched prediction.

    Attributes:
        name: the object's name (its label).
        gt_mask: H x W bool, the ground truth's visible pixels.
        pred_mask: H x W bool, the matched prediction's visible pixels; None for a miss.
        error_mm: the prediction's error in mm (ADD or ADD-S); ``inf`` for a miss.
    """

    name: str
    gt_mask: np.ndarray
    pred_mask: np.ndarray | None
    error_mm: float


def error_color(error_mm: float, max_mm: float = ERROR_SCALE_MM) -> tuple[int, int, int]:
    """RGB (0-255) of an error: green at 0, yellow at ``max_mm / 2``, red at ``max_mm`` and above; grey for
    a miss (a non-finite error)."""
    if not np.isfinite(error_mm):
        return MISS_COLOR
    f = float(np.clip(error_mm / max_mm, 0.0, 1.0))
    return (round(255 * min(1.0, 2 * f)), round(255 * min(1.0, 2 * (1 - f))), 0)


def _font_scale(width: int) -> float:
    """cv2 Hershey font scale for an image ``width`` pixels wide: 0.4 at 320, 0.55 at 640, 0.8 at 1280."""
    return float(np.clip(0.25 + width / 2133.0, 0.4, 1.0))


def _overlaps(a: Rect, b: Rect) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def place_label(size: tuple[int, int], mask: np.ndarray, taken: Sequence[Rect], image_wh: tuple[int, int]) -> Rect | None:
    """Where a label of ``size`` (w, h pixels) goes for an object of ``mask`` (H x W bool, not empty): the
    first of above its box, below it, on its centre, left of it, right of it that lies inside the image and
    overlaps none of ``taken``; None where none does."""
    w, h = size
    W, H = image_wh
    v, u = np.nonzero(mask)
    x0, x1, y0, y1 = int(u.min()), int(u.max()), int(v.min()), int(v.max())
    cx, cy = (x0 + x1) // 2, (y0 + y1) // 2
    corners = [(x0, y0 - h - 2), (x0, y1 + 3), (cx - w // 2, cy - h // 2), (x0 - w - 3, cy - h // 2), (x1 + 3, cy - h // 2)]
    for x, y in corners:
        x = int(np.clip(x, 0, max(W - w, 0)))
        y = int(np.clip(y, 0, max(H - h, 0)))
        rect = (x, y, x + w, y + h)
        if not any(_overlaps(rect, t) for t in taken):
            return rect
    return None


def _label_text(obj: MatchedObject) -> str:
    return f"{obj.name} {obj.error_mm:.0f} mm" if np.isfinite(obj.error_mm) else f"{obj.name} missed"


def _draw_text_box(out: np.ndarray, rect: Rect, text: str, color: tuple[int, int, int], scale: float) -> None:
    """``text`` in ``color`` on a dark box filling ``rect`` (in place)."""
    import cv2

    x0, y0, x1, y1 = rect
    out[y0:y1, x0:x1] = (out[y0:y1, x0:x1] * 0.3).astype(np.uint8)
    (_, th), base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
    cv2.putText(out, text, (x0 + 3, y0 + 2 + th), cv2.FONT_HERSHEY_SIMPLEX, scale, color, 1, cv2.LINE_AA)


def _text_size(text: str, scale: float) -> tuple[int, int]:
    """(w, h) in pixels of a label box holding ``text`` (3 px margin left and right, 2 above, the baseline below)."""
    import cv2

    (tw, th), base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
    return tw + 6, th + base + 4


def draw_legend(out: np.ndarray, max_mm: float, metric: str, scale: float) -> Rect:
    """The colour bar (0 .. ``max_mm`` mm, ticks at 0, half and the maximum) with ``metric`` and the
    ground-truth outline's key, in the bottom-right corner of ``out`` (in place); returns its rectangle."""
    import cv2

    H, W = out.shape[:2]
    title = f"{metric} error (mm); white line: ground truth"
    tw, th = _text_size(title, scale)
    while tw > W - 8 and scale > 0.25:  # a small image: a smaller font
        scale *= 0.9
        tw, th = _text_size(title, scale)
    bar_w, bar_h = max(tw - 12, 60), max(6, th // 2)
    w, h = tw, 2 * th + bar_h + 4
    x0, y0 = max(W - w - 4, 0), max(H - h - 4, 0)
    rect = (x0, y0, min(x0 + w, W), min(y0 + h, H))
    _draw_text_box(out, rect, title, GT_COLOR, scale)
    bx, by = x0 + 6, y0 + th + 2
    bar_w = max(min(bar_w, rect[2] - bx - 6), 1)
    for i in range(bar_w):
        out[by: by + bar_h, bx + i] = error_color(max_mm * i / max(bar_w - 1, 1), max_mm)
    for frac, tick in ((0.0, "0"), (0.5, f"{max_mm / 2:g}"), (1.0, f"{max_mm:g}+")):
        (lw, lh), _ = cv2.getTextSize(tick, cv2.FONT_HERSHEY_SIMPLEX, scale * 0.9, 1)
        x = int(np.clip(bx + frac * bar_w - lw / 2, x0, rect[2] - lw))
        cv2.putText(out, tick, (x, by + bar_h + lh + 2), cv2.FONT_HERSHEY_SIMPLEX, scale * 0.9, GT_COLOR, 1, cv2.LINE_AA)
    return rect


def _outline(mask: np.ndarray) -> list[np.ndarray]:
    import cv2

    return list(cv2.findContours(mask.astype(np.uint8), cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)[0])


def label_layout(objects: Sequence[MatchedObject], image_wh: tuple[int, int], scale: float, max_labels: int,
                 taken: Sequence[Rect] = ()) -> list[tuple[Rect, str, MatchedObject]]:
    """(rectangle, text, object) of each label drawn: one per object with visible pixels, the largest
    first, at most ``max_labels``, none overlapping another or ``taken`` (objects without room get none)."""
    placed: list[tuple[Rect, str, MatchedObject]] = []
    busy = list(taken)
    for o in sorted((o for o in objects if o.gt_mask.any()), key=lambda o: -int(o.gt_mask.sum())):
        if len(placed) >= max_labels:
            break
        text = _label_text(o)
        rect = place_label(_text_size(text, scale), o.gt_mask, busy, image_wh)
        if rect is not None:
            placed.append((rect, text, o))
            busy.append(rect)
    return placed


def draw_matches(rgb: np.ndarray, objects: Sequence[MatchedObject], metric: str = "ADD(-S)", max_mm: float = ERROR_SCALE_MM,
                 max_labels: int = MAX_LABELS, alpha: float = 0.45, min_width: int = MIN_WIDTH) -> np.ndarray:
    """``rgb`` (H x W x 3 uint8) with the predictions' silhouettes coloured by error, the ground-truth
    outlines, at most ``max_labels`` labels placed apart and the legend (see the module docstring); an image
    narrower than ``min_width`` is first enlarged by the smallest whole factor that reaches it (pixels
    repeated), so that the labels stay readable: the result is (z H) x (z W) x 3."""
    import cv2

    rgb = check_array("rgb", rgb, (None, None, 3), "u")
    H, W = rgb.shape[:2]
    for i, o in enumerate(objects):
        for what, m in (("gt_mask", o.gt_mask), ("pred_mask", o.pred_mask)):
            if m is not None:
                check_array(f"objects[{i}].{what}", m, (H, W), "b")
    if max_mm <= 0 or max_labels < 0:
        raise BadInputError("draw_matches", f"max_mm must be > 0 and max_labels >= 0, got {max_mm}, {max_labels}")
    zoom = max(1, -(-int(min_width) // W))
    if zoom > 1:
        def up(a: np.ndarray | None) -> np.ndarray | None:
            return None if a is None else np.repeat(np.repeat(a, zoom, axis=0), zoom, axis=1)
        rgb = up(rgb)
        objects = [MatchedObject(o.name, up(o.gt_mask), up(o.pred_mask), o.error_mm) for o in objects]
        H, W = rgb.shape[:2]
    out = rgb.astype(np.float64)
    for o in objects:
        if o.pred_mask is not None:
            out[o.pred_mask] = (1 - alpha) * out[o.pred_mask] + alpha * np.asarray(error_color(o.error_mm, max_mm), float)
    out = np.ascontiguousarray(np.clip(np.rint(out), 0, 255).astype(np.uint8))
    for o in objects:
        if o.pred_mask is not None:
            cv2.drawContours(out, _outline(o.pred_mask), -1, error_color(o.error_mm, max_mm), 2, cv2.LINE_8)
    for o in objects:
        cv2.drawContours(out, _outline(o.gt_mask), -1, GT_COLOR, 1, cv2.LINE_8)
    scale = _font_scale(W)
    legend = draw_legend(out, max_mm, metric, scale)
    for rect, text, o in label_layout(objects, (W, H), scale, max_labels, [legend]):
        _draw_text_box(out, rect, text, error_color(o.error_mm, max_mm), scale)
    return out


def frame_errors_mm(frame: "Frame", matched: Sequence["PredictedObject | None"], points: Mapping[int, np.ndarray],
                    objects: "ObjectSet") -> np.ndarray:
    """(n,) the error in mm of each ground-truth object's ``matched`` prediction (ADD-S for symmetric
    objects, ADD otherwise; ``points``: class id -> M x 3 model points in metres); inf for a miss."""
    from ycbvideo.eval.metrics import add_distance, adds_distance

    out = np.full(len(frame.objects), np.inf)
    for i, (gt, p) in enumerate(zip(frame.objects, matched)):
        if p is None:
            continue
        metric = adds_distance if objects.is_symmetric(gt.class_id) else add_distance
        out[i] = 1000.0 * float(metric(p.T_cam_from_obj[None], gt.T_cam_from_obj[None], points[gt.class_id])[0])
    return out


def prediction_overlay(frame: "Frame", predictions: Sequence["PredictedObject"], renderer: "Renderer",
                       points: Mapping[int, np.ndarray], max_mm: float = ERROR_SCALE_MM, max_labels: int = MAX_LABELS) -> np.ndarray:
    """The frame's RGB image at its full size with its ground truth and matched ``predictions`` drawn
    (``draw_matches``); ``renderer`` holds every class of the frame, ``points`` their model points (m)."""
    from ycbvideo.eval.matching import match_frame

    objs = renderer.objects
    gt_poses = np.stack([o.T_cam_from_obj for o in frame.objects]) if frame.objects else np.zeros((0, 4, 4))
    matched = match_frame([o.class_id for o in frame.objects], gt_poses, predictions)
    errors = frame_errors_mm(frame, matched, points, objs)
    if not frame.objects:
        return draw_matches(frame.rgb, [], max_mm=max_mm, max_labels=max_labels)
    camera = frame.camera
    gt = renderer.render(camera, frame.objects, visible_masks=True).visible_masks
    pairs = [(objs.name_of(p.class_id), p.T_cam_from_obj) for p in matched if p is not None]
    pred = renderer.render(camera, pairs, visible_masks=True).visible_masks if pairs else []
    pred_masks, k = [], 0
    for p in matched:
        pred_masks.append(None if p is None else pred[k])
        k += p is not None
    drawn = [MatchedObject(objs.name_of(o.class_id), gt[i], pred_masks[i], float(errors[i])) for i, o in enumerate(frame.objects)]
    return draw_matches(frame.rgb, drawn, max_mm=max_mm, max_labels=max_labels)


def write_prediction_overlays(dataset: str | Path, predictions: str | Path, keys: Sequence[str], out: str | Path,
                              models_dir: str | Path | None = None) -> list[Path]:
    """``OUT/<key with / as _>.png`` for each frame of ``keys`` of ``dataset``: its ground truth and the
    matched predictions of the ``predictions`` file (prediction_overlay). ``models_dir`` (default the
    dataset's models) must hold every class the frames show."""
    from PIL import Image

    from ycbvideo.atomic import write_atomic
    from ycbvideo.eval.predictions import read_predictions
    from ycbvideo.formats.open import open_dataset
    from ycbvideo.models.model_set import ModelSet
    from ycbvideo.render import Renderer

    index = open_dataset(dataset)
    preds = read_predictions(predictions, objects=index.objects)
    frames = [index.read(k, vertmap=False) for k in keys]
    names = sorted({o.name for f in frames for o in f.objects})
    out = Path(out)
    written = []
    if not names:  # no objects in these frames: nothing to render (a renderer needs a model)
        models, renderer_cm = None, contextlib.nullcontext()
    else:
        models = ModelSet.load(models_dir if models_dir is not None else index.models_dir, names=names, objects=index.objects)
        renderer_cm = Renderer(models)
    with renderer_cm as renderer:
        points = {index.objects.id_of(n): models[n].points for n in names} if models else {}
        for key, frame in zip(keys, frames):
            image = prediction_overlay(frame, preds.get(key, []), renderer, points)
            path = out / f"{key.replace('/', '_')}.png"
            write_atomic(path, lambda p: Image.fromarray(image).save(p, format="PNG"))
            written.append(path)
    return written
