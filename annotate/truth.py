"""Scoring an annotation against the ground truth of a simulated video (synth-video's ``ground_truth/NNNN.npz``:
``T_cam_from_world`` (F x 4 x 4), ``T_world_from_obj`` (N x 4 x 4), ``names`` (N,)).

Three errors per pose, metres, over the model points x_i (points.xyz):
- ADD: ``mean_i |T_est x_i - T_gt x_i|``;
- ADD-S: ``mean_i`` of the distance from ``T_gt x_i`` to the estimated model's *surface* (the exact
  closest point on the mesh, open3d). The toolbox's ADD-S takes the closest of the 2,620 model points
  instead, which has a sampling floor: a bowl turned about its axis by 10 degrees, a perfect pose for a
  symmetric object, scores 2.4 mm that way (a can 1.6-2.4 mm), and ~0 against the surface;
- ADD(-S) ("addsym"): ADD-S for the symmetric objects (YCB-Video classes: the BOP convention; other
  sets: their own flags, see :func:`annotate.pipeline.symmetric_flags`), ADD for the others.

Several copies of one object are told apart by their instance keys: the truth's k-th object of a name
(in its order) is "name#k" (:func:`ycbvideo.formats.frame.instance_key`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from ycbvideo.errors import BadInputError
from ycbvideo.validate import existing_file
from ycbvideo.eval.metrics import add_distance
from ycbvideo.formats.frame import instance_key, instance_model_name
from ycbvideo.geometry import inverse
from ycbvideo.geometry.raycast import triangle_scene
from ycbvideo.models.model_set import ModelSet


def read_truth(path: str | Path) -> dict:
    """A simulated video's ground truth (see module doc)."""
    path = existing_file(path, "ground truth file does not exist")
    try:
        with np.load(path) as z:
            return {"T_cam_from_world": z["T_cam_from_world"], "T_world_from_obj": z["T_world_from_obj"],
                    "names": [str(n) for n in z["names"]]}
    except (KeyError, ValueError, OSError) as e:
        raise BadInputError(path, f"not a ground-truth file (T_cam_from_world, T_world_from_obj, names): {e}") from None


def surface_scene(mesh):
    """An open3d ray-casting scene of a mesh (trimesh, model frame), for :func:`surface_distances`."""
    return triangle_scene(mesh.vertices, mesh.faces)


def surface_distances(T_est: np.ndarray, T_gt: np.ndarray, points: np.ndarray, scene) -> np.ndarray:
    """(F,) ADD-S against the surface (m): mean distance of the true-posed points (P x 3) to the mesh of
    ``scene`` (:func:`surface_scene`) at each of the F estimated poses (F x 4 x 4 T_cam_from_obj)."""
    import open3d as o3d

    A = np.linalg.inv(T_est) @ T_gt  # true-posed points in the estimate's model frame: A x
    q = np.einsum("fij,pj->fpi", A[:, :3, :3], points) + A[:, None, :3, 3]
    d = scene.compute_distance(o3d.core.Tensor(q.reshape(-1, 3).astype(np.float32))).numpy()
    return d.reshape(len(A), len(points)).mean(axis=1).astype(np.float64)


def truth_keys(names: Sequence[str]) -> list[str]:
    """Instance keys of the truth's objects, in its order ("a", "b", "a" -> "a", "b", "a#1")."""
    seen: dict[str, int] = {}
    out = []
    for n in names:
        out.append(instance_key(n, seen.get(n, 0)))
        seen[n] = seen.get(n, 0) + 1
    return out


@dataclass(frozen=True)
class Reference:
    """What a stage's poses are scored against: the ground truth (:func:`read_truth`), the instance keys of
    the estimated objects (in the estimate's order), their models and a :func:`surface_scene` per model name."""

    truth: dict
    keys: Sequence[str]
    models: ModelSet
    scenes: Mapping[str, object]


def stage_errors(ref: Reference, T_world_from_cam: np.ndarray, T_world_from_obj: np.ndarray,
                 frames: Sequence[int] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(ADD, ADD-S), each (F, J) metres, of each frame's and object's T_cam_from_obj =
    T_world_from_cam^-1 T_world_from_obj against the truth, for the frames ``frames`` (default: the
    first F) (the annotation's world frame need not be the truth's); the objects are ``ref.keys``."""
    truth, keys, models, scenes = ref.truth, ref.keys, ref.models, ref.scenes
    F = len(T_world_from_cam)
    idx = list(range(F)) if frames is None else list(frames)
    T_cw_gt = truth["T_cam_from_world"][idx]
    T_cw = inverse(np.asarray(T_world_from_cam))
    gt_keys = truth_keys(truth["names"])
    add, adds = np.zeros((F, len(keys))), np.zeros((F, len(keys)))
    for j, key in enumerate(keys):
        if key not in gt_keys:
            raise BadInputError(f"ground truth ({key})", f"object not in the ground truth ({', '.join(gt_keys)})")
        name = instance_model_name(key)
        T_gt = T_cw_gt @ truth["T_world_from_obj"][gt_keys.index(key)]
        T_est = T_cw @ T_world_from_obj[j]
        add[:, j] = add_distance(T_est, T_gt, models[name].points)
        adds[:, j] = surface_distances(T_est, T_gt, models[name].points, scenes[name])
    return add, adds


def summarize(err: np.ndarray, metric: str = "add") -> dict[str, float]:
    """Mean, median, 99th percentile and max (mm) of an error array (m) as ``mean_<metric>_mm`` etc., and
    its size as ``poses``."""
    a = np.asarray(err).ravel() * 1000
    return {f"mean_{metric}_mm": float(a.mean()), f"median_{metric}_mm": float(np.median(a)),
            f"p99_{metric}_mm": float(np.percentile(a, 99)), f"max_{metric}_mm": float(a.max()), "poses": int(a.size)}


def ground_truth_errors(truth_path: str | Path, keys: Sequence[str], models: ModelSet,
                        stages: Mapping[str, tuple], symmetric: Mapping[str, bool] | None = None) -> dict[str, dict]:
    """Per stage: summarize() of ADD (``*_add_mm``), ADD-S (``*_adds_mm``) and ADD(-S) (``*_addsym_mm``,
    see the module doc), ``per_object`` {name: {"add_mm", "adds_mm" (means), "symmetric"}} and
    ``per_frame_mean_mm`` (F,), the mean ADD over the objects of each frame.

    ``stages``: name -> (T_world_from_cam of F frames, T_world_from_obj (J x 4 x 4) in ``keys`` order[, the
    F frame indices, default the first F]); ``symmetric``: per key, whether ADD(-S) takes ADD-S (default:
    the models' own flags).
    """
    truth = read_truth(truth_path)
    names = [instance_model_name(k) for k in keys]
    sym = np.array([symmetric[k] if symmetric is not None else models[n].is_symmetric() for k, n in zip(keys, names)])
    scenes = {n: surface_scene(models[n].mesh) for n in dict.fromkeys(names)}  # once, for every stage
    ref = Reference(truth, keys, models, scenes)
    out = {}
    for stage, spec in stages.items():
        T_wc, T_wo, frames = (*spec, None)[:3]
        add, adds = stage_errors(ref, np.asarray(T_wc), np.asarray(T_wo), frames)
        out[stage] = {**summarize(add), **summarize(adds, "adds"), **summarize(np.where(sym, adds, add), "addsym"),
                      "per_object": {k: {"add_mm": float(add[:, j].mean() * 1000), "adds_mm": float(adds[:, j].mean() * 1000),
                                         "max_adds_mm": float(adds[:, j].max() * 1000), "symmetric": bool(sym[j])}
                                     for j, k in enumerate(keys)},
                      "per_frame_mean_mm": (add.mean(axis=1) * 1000).tolist()}
    return out
