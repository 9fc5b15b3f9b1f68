"""First-frame poses for a simulated video without a person: the truth moved by a random error.

Stands in for the clicks of the manual tool when benchmarking the pipeline: each object's true init-frame
pose is moved by a translation of up to ``max_translation`` (m) and a turn of up to ``max_angle`` (rad).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ycbvideo.formats.frame import parse_instance_key
from ycbvideo.geometry import perturb_pose

from .correspondences import InitObject, InitPoses, write_init_json
from .truth import read_truth, truth_keys


def perturbed_init(truth_path: str | Path, max_translation: float, max_angle: float, seed: int = 0,
                   frame: int = 0, exact: bool = False) -> InitPoses:
    """InitPoses of every object (instance) in the truth, its pose in frame index ``frame`` (0-based; the
    video's frame ids count from 1) perturbed (seeded; by exactly the translation and angle with ``exact``)."""
    truth = read_truth(truth_path)
    rng = np.random.default_rng(seed)
    T_cw = truth["T_cam_from_world"][frame]
    objects = []
    for key, T_wo in zip(truth_keys(truth["names"]), truth["T_world_from_obj"]):
        name, instance = parse_instance_key(key)
        objects.append(InitObject(name, perturb_pose(T_cw @ T_wo, rng, max_translation, max_angle, exact), instance=instance))
    return InitPoses(objects, f"{frame + 1:06d}")


def write_perturbed_init(path: str | Path, truth_path: str | Path, max_translation: float, max_angle: float, seed: int = 0,
                         frame: int = 0, exact: bool = False) -> Path:
    """Write perturbed_init(...) as init.json."""
    return write_init_json(path, perturbed_init(truth_path, max_translation, max_angle, seed, frame, exact))
