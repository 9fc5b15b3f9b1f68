"""Tiny YCB-Video roots for tests: 8 x 8 frames written by ycbvideo.formats.native, sparse model points,
and cameras moving on known paths around static objects."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np

from ycbvideo.formats.frame import Frame, ObjectAnnotation
from ycbvideo.formats.image_sets import write_classes, write_frame_list
from ycbvideo.formats.native import write_frame
from ycbvideo.geometry import axis_angle_to_matrix, inverse, make_pose
from ycbvideo.models.classes import class_name
from ycbvideo.models.model_set import write_points_xyz

K = np.array([[1066.778, 0.0, 312.9869], [0.0, 1067.487, 241.3109], [0.0, 0.0, 1.0]])
#: 8 corners of a 10 cm cube: a 1 cm shift leaves each corner nearest to its own original.
CUBE = np.array(list(itertools.product([-0.05, 0.05], repeat=3)))


def camera(centre, rotvec=(0.0, 0.0, 0.0)) -> np.ndarray:
    """``T_cam_from_world`` of a camera at ``centre`` (world, m) turned by ``rotvec`` (world from camera)."""
    return inverse(make_pose(axis_angle_to_matrix(np.asarray(rotvec, float)), np.asarray(centre, float)))


def write_video(root: Path, video: int, cams: list[np.ndarray], world_objects: dict[int, np.ndarray],
                first_frame: int = 1) -> list[str]:
    """One video: frame i seen from ``cams[i]`` (T_cam_from_world), the objects (class id -> T_world_from_obj)
    static in the world. Returns the keys."""
    keys = []
    for i, T_cw in enumerate(cams):
        objects = [ObjectAnnotation(class_name(c), T_cw @ T_wo, box=(1.0, 1.0, 5.0, 5.0)) for c, T_wo in world_objects.items()]
        key = f"{video:04d}/{first_frame + i:06d}"
        frame = Frame(rgb=np.full((8, 8, 3), 40 + i, np.uint8), depth=np.full((8, 8), 0.8, np.float32),
                      label=np.zeros((8, 8), np.uint8), K=K, objects=objects, T_cam_from_world=T_cw, key=key)
        write_frame(root / "data" / key, frame)
        keys.append(key)
    return keys


def write_models(root: Path, class_ids, points: np.ndarray = CUBE) -> None:
    for c in class_ids:
        (root / "models" / class_name(c)).mkdir(parents=True, exist_ok=True)
        write_points_xyz(root / "models" / class_name(c) / "points.xyz", points)


def make_root(root: Path) -> dict[str, list[str]]:
    """Two videos of 4 and 3 frames; objects 025_mug (14) and 061_foam_brick (21) in both, 003 (2) in the
    second; the camera slides 1 cm per frame along world x. keyframe.txt lists frames 1 and 3 of each."""
    objects = {14: make_pose(np.eye(3), [0.0, 0.0, 0.0]), 21: make_pose(axis_angle_to_matrix([0, 0, 0.5]), [0.1, 0.05, 0.0])}
    v0 = write_video(root, 48, [camera([0.01 * i, 0.0, -0.8]) for i in range(4)], objects)
    v1 = write_video(root, 49, [camera([0.01 * i, 0.1, -0.7]) for i in range(3)],
                     {**objects, 2: make_pose(np.eye(3), [-0.1, 0.0, 0.0])})
    write_models(root, [2, 14, 21])
    write_classes(root / "image_sets" / "classes.txt")
    keyframes = [v0[0], v0[2], v1[0], v1[2]]
    write_frame_list(root / "image_sets" / "keyframe.txt", keyframes)
    return {"0048": v0, "0049": v1, "keyframe": keyframes}
