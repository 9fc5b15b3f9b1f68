"""BOP targets files (``test_targets_bop19.json``): which objects of which frames are scored, and how many
instances of each.

The file is a JSON list of ``{"scene_id": int, "im_id": int, "obj_id": int, "inst_count": int}``; the frame
key is ``%04d/%06d`` of (scene_id, im_id), as BOP results CSVs are read (ycbvideo.eval.predictions), and
obj_id is the object's id in the dataset's object set. BOP'19 scores the ``inst_count`` instances of each
target (its most visible ones; here, without visibility fractions, the first ``inst_count`` in the frame's
ground-truth order) and takes that many best-scoring estimates (n_top).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ycbvideo.errors import BadInputError
from ycbvideo.validate import read_json_file

#: frame key -> obj_id -> inst_count
Targets = dict[str, dict[int, int]]


def read_targets(path: str | Path) -> Targets:
    """Read a BOP targets file; BadInputError naming the file and entry for anything else."""
    path = Path(path)
    entries = read_json_file(path, "targets file")
    if not isinstance(entries, list):
        raise BadInputError(path, "expected a JSON list of {scene_id, im_id, obj_id, inst_count}")
    out: Targets = {}
    for i, t in enumerate(entries):
        where = f"{path}: entry {i}"
        if not isinstance(t, dict) or not all(isinstance(t.get(k), int) and not isinstance(t.get(k), bool)
                                              for k in ("scene_id", "im_id", "obj_id", "inst_count")):
            raise BadInputError(where, f"expected integers scene_id, im_id, obj_id, inst_count, got {t!r}")
        if t["inst_count"] < 1 or t["obj_id"] < 1 or t["scene_id"] < 0 or t["im_id"] < 0:
            raise BadInputError(where, f"ids must be >= 0 (obj_id >= 1) and inst_count >= 1, got {t!r}")
        key = f"{t['scene_id']:04d}/{t['im_id']:06d}"
        if t["obj_id"] in out.get(key, {}):
            raise BadInputError(where, f"frame {key}, obj_id {t['obj_id']} is already a target")
        out.setdefault(key, {})[t["obj_id"]] = t["inst_count"]
    if not out:
        raise BadInputError(path, "no targets")
    return out


def target_mask(keys: np.ndarray, class_ids: np.ndarray, targets: Targets) -> np.ndarray:
    """(n,) bool over ground-truth instances (parallel ``keys`` and ``class_ids``): the first ``inst_count``
    instances of each target object in its frame, in ground-truth order."""
    keep = np.zeros(len(keys), dtype=bool)
    taken: dict[tuple[str, int], int] = {}
    for i, (k, c) in enumerate(zip(keys, class_ids)):
        want = targets.get(str(k), {}).get(int(c), 0)
        have = taken.get((str(k), int(c)), 0)
        if have < want:
            keep[i] = True
            taken[(str(k), int(c))] = have + 1
    return keep
