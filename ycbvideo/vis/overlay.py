"""Annotation overlays: each object's model, rendered at its annotated pose, drawn over the frame's RGB
image (blended silhouette or outline, in the class's colour, with the class name) so that a person can
check poses by eye.

Images are H x W x 3 uint8 RGB; masks N x H x W bool; class ids 1-based.
"""

from __future__ import annotations

import colorsys
import contextlib
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import numpy as np

from ycbvideo.errors import BadInputError, MissingFileError, UnknownObjectError
from ycbvideo.models.classes import NUM_CLASSES, default_objects
from ycbvideo.models.objects import MAX_OBJECT_ID, ObjectSet
from ycbvideo.validate import check_array

if TYPE_CHECKING:
    from ycbvideo.formats.frame import Frame
    from ycbvideo.formats.open import FrameIndex
    from ycbvideo.render import Renderer

OverlayStyle = Literal["silhouette", "edges"]
STYLES: tuple[str, ...] = ("silhouette", "edges")


def _make_palette(n: int) -> tuple[tuple[int, int, int], ...]:
    """n RGB colours: hues stepped by 8/21 of the circle (so classes adjacent in id order get distant
    hues), alternating a saturated and a lighter shade."""
    out = []
    for i in range(n):
        hue = (i * 8 / n) % 1.0
        sat, val = (0.95, 1.0) if i % 2 == 0 else (0.55, 0.95)
        r, g, b = colorsys.hsv_to_rgb(hue, sat, val)
        out.append((round(r * 255), round(g * 255), round(b * 255)))
    return tuple(out)


PALETTE: tuple[tuple[int, int, int], ...] = _make_palette(NUM_CLASSES)
"""The fixed colour of ids 1..21 (the YCB-Video classes): ``PALETTE[class_id - 1]`` (RGB, 0-255)."""


def class_color(cls_id: int) -> tuple[int, int, int]:
    """RGB colour (0-255) of a 1-based class id (1..255): the palette for 1..21, golden-ratio hues above."""
    cid = int(cls_id)
    if not 1 <= cid <= MAX_OBJECT_ID:
        raise UnknownObjectError(f"class id {cls_id}", f"not in 1..{MAX_OBJECT_ID}")
    if cid <= len(PALETTE):
        return PALETTE[cid - 1]
    r, g, b = colorsys.hsv_to_rgb((cid * 0.618033988749895) % 1.0, 0.9 if cid % 2 else 0.6, 1.0)
    return round(r * 255), round(g * 255), round(b * 255)


def _check_masks(rgb: np.ndarray, masks: np.ndarray, class_ids: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rgb = check_array("rgb", rgb, (None, None, 3), "u")
    masks = check_array("masks", masks, (None, rgb.shape[0], rgb.shape[1]), "b")
    class_ids = check_array("class_ids", class_ids, (masks.shape[0],), "iu")
    return rgb, masks, class_ids


def overlay_silhouettes(rgb: np.ndarray, masks: np.ndarray, class_ids: np.ndarray, alpha: float = 0.5) -> np.ndarray:
    """``rgb`` with each mask blended in its class colour: (1 - alpha) * rgb + alpha * colour."""
    rgb, masks, class_ids = _check_masks(rgb, masks, class_ids)
    out = rgb.astype(np.float64)
    for mask, cid in zip(masks, class_ids):
        out[mask] = (1.0 - alpha) * out[mask] + alpha * np.asarray(class_color(cid), dtype=np.float64)
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


def overlay_edges(rgb: np.ndarray, masks: np.ndarray, class_ids: np.ndarray, thickness: int = 2) -> np.ndarray:
    """``rgb`` with each mask's outline drawn in its class colour, ``thickness`` pixels wide."""
    import cv2

    rgb, masks, class_ids = _check_masks(rgb, masks, class_ids)
    out = np.ascontiguousarray(rgb.copy())
    for mask, cid in zip(masks, class_ids):
        contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)
        cv2.drawContours(out, contours, -1, class_color(cid), int(thickness), lineType=cv2.LINE_8)
    return out


def draw_class_names(rgb: np.ndarray, masks: np.ndarray, class_ids: np.ndarray, objects: ObjectSet | None = None) -> np.ndarray:
    """``rgb`` with each object's name (of ``objects``, default YCB-Video) written in its colour, outlined in
    black, just above the top-left corner of its mask; objects with empty masks get no name."""
    objects = objects or default_objects()
    import cv2

    rgb, masks, class_ids = _check_masks(rgb, masks, class_ids)
    out = np.ascontiguousarray(rgb.copy())
    font, scale = cv2.FONT_HERSHEY_SIMPLEX, 0.45
    for mask, cid in zip(masks, class_ids):
        v, u = np.nonzero(mask)
        if v.size == 0:
            continue
        text = objects.name_of(int(cid))
        (tw, th), _ = cv2.getTextSize(text, font, scale, 1)
        x = int(np.clip(u.min(), 0, max(out.shape[1] - tw, 0)))
        y = int(np.clip(v.min() - 4, th + 1, out.shape[0] - 2))
        cv2.putText(out, text, (x, y), font, scale, (0, 0, 0), 3, cv2.LINE_AA)
        cv2.putText(out, text, (x, y), font, scale, class_color(cid), 1, cv2.LINE_AA)
    return out


def annotation_overlay(
    rgb: np.ndarray, masks: np.ndarray, class_ids: np.ndarray, style: OverlayStyle = "silhouette", names: bool = True,
    objects: ObjectSet | None = None,
) -> np.ndarray:
    """Silhouettes or edges of ``masks`` over ``rgb``, optionally with the names (of ``objects``)."""
    if style == "silhouette":
        out = overlay_silhouettes(rgb, masks, class_ids)
    elif style == "edges":
        out = overlay_edges(rgb, masks, class_ids)
    else:
        raise BadInputError("style", f"expected one of {', '.join(STYLES)}, got {style!r}")
    return draw_class_names(out, masks, class_ids, objects) if names else out


def frame_overlay(frame: "Frame", renderer: "Renderer", style: OverlayStyle = "silhouette", names: bool = True) -> np.ndarray:
    """The frame's objects rendered at their annotated poses (visible masks) drawn over its RGB image."""
    res = renderer.render(frame.camera, frame.objects, visible_masks=True)
    return annotation_overlay(frame.rgb, res.visible_masks, res.class_ids, style, names, renderer.objects)


def _folder_keys(folder: Path) -> tuple["FrameIndex", list[str]]:
    """(the dataset, frame keys) of a video folder ``root/data/NNNN``, of ``root/data_syn``, or of a pack
    (``ycbv pack`` output: every frame; ``PACK/NNNN`` or ``PACK/data_syn``: one video's or the synthetic ones,
    though no such folders exist in a pack)."""
    from ycbvideo.formats.open import open_dataset
    from ycbvideo.formats.packed.writer import INDEX_NAME

    if (folder / INDEX_NAME).is_file():
        index = open_dataset(folder)
        return index, index.keys()
    if (folder.parent / INDEX_NAME).is_file():
        index = open_dataset(folder.parent)
        return index, index.syn_frames() if folder.name == "data_syn" else index.frames(folder.name)
    if not folder.is_dir():
        raise BadInputError(folder, "folder does not exist")
    if folder.name == "data_syn":
        index = open_dataset(folder.parent)
        return index, index.syn_frames()
    if folder.parent.name == "data" and folder.name.isdigit() and len(folder.name) == 4:
        index = open_dataset(folder.parent.parent)
        return index, index.frames(folder.name)
    raise BadInputError(folder, "not a YCB-Video video folder (ROOT/data/NNNN), a ROOT/data_syn folder or a pack")


def write_folder_overlays(
    folder: str | Path,
    out: str | Path | None = None,
    models: str | Path | None = None,
    style: OverlayStyle = "silhouette",
    every: int = 1,
    progress: bool = True,
) -> "FolderOverlays":
    """Draw the annotations of every ``every``-th frame of a folder over its images, as PNGs; a frame
    without colour (ground truth only, as a BOP import of a split without images) is skipped and listed.

    Args:
        folder: a video folder ``ROOT/data/NNNN`` or ``ROOT/data_syn``.
        out: output folder; ``./overlays/<folder name>`` where None. Files are ``<frame>-overlay.png``.
        models: a models folder with ``<class>/textured.obj``; ``ROOT/models`` where None. Only the
            classes the frames show are loaded.
        style: "silhouette" (blended) or "edges" (outlines).
        every: keep frames 0, every, 2 every, ... of the sorted list.
        progress: show a progress bar (on stderr; whole lines when it is not a terminal).
    Returns:
        FolderOverlays: the written PNG paths in frame order, the keys skipped for want of colour.
    Raises:
        BadInputError for a folder of the wrong kind, with no frames or with no frame that has colour,
        MissingFileError for a missing model, UnknownObjectError for an unknown class.
    """
    from PIL import Image
    from ycbvideo.progress import progress_bar

    from ycbvideo.atomic import write_atomic
    from ycbvideo.models.model_set import ModelSet
    from ycbvideo.render import Renderer

    if style not in STYLES:
        raise BadInputError("style", f"expected one of {', '.join(STYLES)}, got {style!r}")
    if int(every) < 1:
        raise BadInputError("every", f"must be at least 1, got {every}")
    folder = Path(folder)
    index, keys = _folder_keys(folder)
    keys = keys[:: int(every)]
    if not keys:
        raise BadInputError(folder, "no frames (no *-meta.mat files) in it")
    out = Path(out) if out is not None else Path("overlays") / folder.name
    models_dir = Path(models) if models is not None else index.models_dir
    one_folder = len({k.rsplit("/", 1)[0] for k in keys}) == 1  # else the video goes into the file name
    objects = index.objects
    used = sorted({objects.name_of(int(c)) for k in keys for c in index.read_meta(k)["cls_indexes"]})
    written, skipped = [], []
    # frames without objects need no renderer (and a renderer needs at least one model)
    with Renderer(ModelSet.load(models_dir, names=used, objects=objects)) if used else contextlib.nullcontext() as renderer:
        for key in progress_bar(keys, desc=f"render {folder.name}", unit="frame", disable=not progress):
            try:
                frame = index.read(key, vertmap=False)
            except MissingFileError as e:
                if not e.where.endswith("color.png"):
                    raise
                skipped.append(key)  # ground truth only: nothing to draw over
                continue
            image = frame_overlay(frame, renderer, style) if frame.objects else frame.rgb
            path = out / f"{key.split('/')[-1] if one_folder else key.replace('/', '-')}-overlay.png"
            write_atomic(path, lambda p: Image.fromarray(image).save(p))
            written.append(path)
    if not written:
        raise BadInputError(folder, f"none of its {len(keys)} frames has a colour image (ground truth only): nothing to draw over")
    return FolderOverlays(written, skipped)


@dataclass(frozen=True)
class FolderOverlays:
    """What write_folder_overlays did: the PNGs written (frame order), the frame keys skipped (no colour)."""

    written: list[Path]
    skipped: list[str]
