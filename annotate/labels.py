"""The last stage: the annotation of every frame, rendered from the final poses, in the YCB-Video layout.

For frame f and object i: ``T_cam_from_obj = T_cam_from_world[f] @ T_world_from_obj[i]``; the label image
and vertex map come from a render at those poses, ``center`` from the projected origins and the boxes
from the projected model points (as the dataset's box.txt). Colour and depth are copied unchanged.
Frames whose meta.mat exists are skipped (meta last: a frame with meta is complete).
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from ycbvideo.frame import Frame, ObjectAnnotation, projected_box
from ycbvideo.models import ModelSet
from ycbvideo.ycbv_format import frame_file, write_boxes, write_label, write_meta

from .video import VideoInput


def frame_annotation(
    renderer, video: VideoInput, models: ModelSet, T_world_from_obj: Mapping[str, np.ndarray],
    T_cam_from_world: np.ndarray, vertmap: bool = True,
) -> Frame:
    """The annotation (label, vertmap, objects, camera pose) of one frame; rgb/depth left empty."""
    cam = video.camera
    K = cam.K
    objects = [(n, T_cam_from_world @ T) for n, T in T_world_from_obj.items()]
    res = renderer.render(K, cam.width, cam.height, objects, label=True, vertmap=vertmap)
    ann = [ObjectAnnotation(n, T, box=projected_box(K, T, models[n].points)) for n, T in objects]
    return Frame(rgb=np.zeros((cam.height, cam.width, 3), np.uint8), depth=None, label=res.label, K=K, objects=ann,
                 T_cam_from_world=T_cam_from_world, vertmap=res.vertmap, factor_depth=video.factor_depth)


def write_annotated_video(
    video: VideoInput,
    out_dir: str | Path,
    models: ModelSet,
    T_world_from_obj: Mapping[str, np.ndarray],
    T_cam_from_world: Sequence[np.ndarray],
    vertmap: bool = True,
    progress: bool = True,
) -> int:
    """Write every frame's colour, depth, label, box.txt and meta.mat into ``out_dir``; returns frames written."""
    from ycbvideo.progress import progress_bar

    from ycbvideo.render import Renderer

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    todo = [(i, f) for i, f in enumerate(video.frame_ids) if not frame_file(out_dir / f, "meta.mat").is_file()]
    if not todo:
        return 0
    names = list(T_world_from_obj)
    with Renderer({n: models[n].mesh for n in names}, width=video.camera.width, height=video.camera.height) as r:
        for i, f in progress_bar(todo, desc="labels", unit="frame", disable=not progress):
            ann = frame_annotation(r, video, models, T_world_from_obj, np.asarray(T_cam_from_world[i]), vertmap)
            src, dst = video.prefix(f), out_dir / f
            for s in ("color.png", "depth.png"):
                if frame_file(src, s).resolve() != frame_file(dst, s).resolve():
                    shutil.copyfile(frame_file(src, s), frame_file(dst, s))
            write_label(frame_file(dst, "label.png"), ann.label)
            write_boxes(frame_file(dst, "box.txt"), ann.objects)
            write_meta(frame_file(dst, "meta.mat"), ann)
    return len(todo)
