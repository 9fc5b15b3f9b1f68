"""The last stage: the annotation of every frame, rendered from the final poses, in the YCB-Video layout,
and each object's support in every frame.

For frame f and object i: ``T_cam_from_obj = T_cam_from_world[f] @ T_world_from_obj[i]``; the label image,
the instance image (``-instance.png``: i + 1 where object i is seen, so that two copies of one object stay
apart) and vertex map come from a render at those poses, ``center`` from the projected origins and the
boxes from the projected model points (as the dataset's box.txt). Class ids are the object set's. Colour
and depth are the recording's files unchanged: hard links of them where the output is on the same file
system (no bytes written; this project's writers replace files and never write into them, so neither name
can change the other), copies elsewhere. The same render gives the support of every object by the frame's depth
(:mod:`annotate.support`), stored as ``support_dir/FFFFFF.json``. Frames whose meta.mat and support
record exist are skipped (meta last: a frame with meta is complete).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from ycbvideo.atomic import link_or_copy_atomic, write_text_atomic
from ycbvideo.formats.frame import Frame, ObjectAnnotation, instance_model_name, model_box
from ycbvideo.formats.native import frame_file, write_boxes, write_instance_label, write_label, write_meta
from ycbvideo.geometry.camera import Camera
from ycbvideo.models.model_set import ModelSet
from ycbvideo.models.objects import ObjectSet
from ycbvideo.render.maps import label_from_instances

from .support import Observed, SupportConfig, frame_support
from .plane import plane_in_camera
from .video import VideoInput


@dataclass(frozen=True)
class FinalPoses:
    """The poses a run ends with.

    Attributes:
        keys: the objects' instance keys, in meta order.
        T_world_from_obj: (J, 4, 4) in that order.
        T_cam_from_world: one 4x4 per frame.
        plane_world: the support plane in the world frame (for the foreground cue), or None.
    """

    keys: tuple[str, ...]
    T_world_from_obj: np.ndarray
    T_cam_from_world: Sequence[np.ndarray]
    plane_world: np.ndarray | None = None


def frame_annotation(result, camera: Camera, models: ModelSet, keys: Sequence[str],
                     T_cam_from_obj: Sequence[np.ndarray], T_cam_from_world: np.ndarray) -> Frame:
    """The annotation (label, instance label, vertmap, objects, camera pose) of one frame of ``camera`` (its
    K, size and factor_depth) from its render ``result`` (instance image and, where asked, vertmap);
    rgb/depth left empty. Class ids are those of ``models.objects``."""
    K = camera.K
    names = [instance_model_name(k) for k in keys]
    ids = np.array([models.objects.id_of(n) for n in names], dtype=np.int64)
    ann = [ObjectAnnotation(n, T, box=model_box(K, T, models[n]), class_id=int(c))
           for n, T, c in zip(names, T_cam_from_obj, ids)]
    label = label_from_instances(result.instance, ids).astype(np.uint8)
    return Frame(rgb=np.zeros((camera.height, camera.width, 3), np.uint8), depth=None, label=label, K=K, objects=ann,
                 T_cam_from_world=T_cam_from_world, vertmap=result.vertmap, factor_depth=camera.factor_depth,
                 instance_label=result.instance.astype(np.uint8))


def write_annotated_video(
    video: VideoInput,
    poses: FinalPoses,
    models: ModelSet,
    renderer,
    out_dir: str | Path,
    support_dir: str | Path,
    *,
    support: SupportConfig = SupportConfig(),
    vertmap: bool = True,
    progress: bool = True,
) -> dict[str, list[dict]]:
    """Write every frame's colour, depth, label, instance, box.txt and meta.mat into ``out_dir`` and its
    support record into ``support_dir``; returns each object's per-frame support records (frame order).

    Args:
        poses: the final poses of the objects and cameras, and the support plane.
        models: the objects' models; their object set (``models.objects``) gives the class ids.
        renderer: a ycbvideo.render.Renderer holding the models' meshes.
    """
    from ycbvideo.progress import progress_bar

    out_dir, support_dir = Path(out_dir), Path(support_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    support_dir.mkdir(parents=True, exist_ok=True)
    keys = poses.keys
    names = [instance_model_name(k) for k in keys]
    cam = video.camera
    todo = [(i, f) for i, f in enumerate(video.frame_ids)
            if not (frame_file(out_dir / f, "meta.mat").is_file() and (support_dir / f"{f}.json").is_file())]
    for i, f in progress_bar(todo, desc="labels", unit="frame", disable=not progress):
        T_cw = np.asarray(poses.T_cam_from_world[i])
        T_cam_from_obj = [T_cw @ T for T in poses.T_world_from_obj]
        res = renderer.render(cam, list(zip(names, T_cam_from_obj)), depth=True, full_masks=True, vertmap=vertmap)
        plane = None if poses.plane_world is None else np.append(*plane_in_camera(poses.plane_world, np.linalg.inv(T_cw)))
        sup = frame_support(Observed(video.depth(f), plane, video.rgb(f)), cam.K, res, support)
        ann = frame_annotation(res, cam, models, keys, T_cam_from_obj, T_cw)
        src, dst = video.prefix(f), out_dir / f
        for s in ("color.png", "depth.png"):
            if frame_file(src, s).resolve() != frame_file(dst, s).resolve():
                link_or_copy_atomic(frame_file(src, s), frame_file(dst, s))  # a hard link where it can: no bytes
        write_label(frame_file(dst, "label.png"), ann.label, models.objects)
        write_instance_label(frame_file(dst, "instance.png"), ann.instance_label, len(keys))
        write_boxes(frame_file(dst, "box.txt"), ann.objects)
        write_text_atomic(support_dir / f"{f}.json", json.dumps({k: s.to_json() for k, s in zip(keys, sup)}))
        write_meta(frame_file(dst, "meta.mat"), ann)
    records = [json.loads((support_dir / f"{f}.json").read_text()) for f in video.frame_ids]
    return {k: [r[k] for r in records] for k in keys}


def write_root_files(video_dir: str | Path, objects: ObjectSet, models_dir: str | Path) -> Path | None:
    """Where the annotated video lies in a YCB-Video root (``ROOT/data/NNNN``), make ROOT a root of the
    object set (``ycbvideo.formats.root.attach_object_set``: ``models`` linked to the models folder,
    ``image_sets/classes.txt``) so the loader and ``ycbv eval`` read the annotation with its own objects.
    Returns ROOT, or None where the video is not inside a ``data/`` folder. BadInputError where ROOT
    already holds another object set."""
    from ycbvideo.formats.root import attach_object_set

    video_dir = Path(video_dir).resolve()
    if video_dir.parent.name != "data":
        return None
    root = video_dir.parent.parent
    attach_object_set(root, models_dir, objects)
    return root
