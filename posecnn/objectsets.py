"""The object set of a training run: read from the data, stored in every checkpoint, compared on reuse.

A network's outputs are indexed by the set's 1-based ids (ids may leave gaps: the outputs number
``max_id + 1``, class 0 the background), so a checkpoint is only meaningful with the set it was trained
on. ``checkpoint_fields`` is what a checkpoint stores; ``checkpoint_objects`` reads it back (a checkpoint
written before sets were stored is one of the YCB-Video set, and a log line says so); ``require_same``
refuses a mismatch with a message naming both sides.
"""

from __future__ import annotations

import dataclasses
import logging
from typing import Any

from ycbvideo.errors import BadInputError
from ycbvideo.formats.open import FrameIndex
from ycbvideo.models.objects import ObjectSet, check_convention

LOG = logging.getLogger("posecnn")


def data_objects(index: FrameIndex, symmetric: str = "ycbv") -> ObjectSet:
    """The object set of a dataset (``index.objects``); for the YCB-Video set, its ADD-S flags those of
    the convention ``symmetric`` ("ycbv" or "bop"); other sets keep the flags their data gives."""
    objects = index.objects
    convention = check_convention(symmetric)
    if not objects.is_ycbv:
        return objects
    flags = ObjectSet.ycbv(convention)
    return ObjectSet([dataclasses.replace(o, symmetric=flags.is_symmetric(o.id)) for o in objects],
                     objects.source or flags.source)


def checkpoint_fields(objects: ObjectSet) -> dict[str, Any]:
    """What a checkpoint records of its set: the full set (``ObjectSet.to_json``), its identity
    ([[id, name, symmetric], ...]) and the identity's digest."""
    return {"objects": objects.to_json(), "objects_identity": objects.identity(), "objects_digest": objects.digest()}


def checkpoint_objects(state: dict[str, Any], where: str) -> ObjectSet:
    """The object set a checkpoint was trained on. Checkpoints from before sets were stored hold the
    YCB-Video set (the only one training knew then); a warning on the ``posecnn`` logger says so."""
    data = state.get("objects")
    if data is None:
        LOG.warning("%s: the checkpoint records no object set (written before sets were stored): "
                    "taking it as the 21-class YCB-Video set", where)
        convention = state.get("config", {}).get("loss", {}).get("symmetry", "ycbv")
        return ObjectSet.ycbv(convention if convention in ("ycbv", "bop") else "ycbv")
    return ObjectSet.from_json(data, f"{where}: objects")


def require_same(checkpoint_set: ObjectSet, checkpoint: str, data_set: ObjectSet, data: str) -> None:
    """BadInputError (exit 2) naming the checkpoint and the dataset, and both sets' objects, where they
    number their objects differently."""
    try:
        checkpoint_set.require_same_ids(data_set, f"checkpoint {checkpoint}", f"dataset {data}")
    except BadInputError as e:
        raise BadInputError(e.where, f"{e.problem}. The checkpoint was trained on {describe(checkpoint_set)}; "
                                     f"the dataset holds {describe(data_set)}") from None


def describe(objects: ObjectSet, limit: int = 8) -> str:
    """``"6 objects (1 cyl_a, 2 box_b, ...)"``: a set in a line, ids and names."""
    items = [f"{o.id} {o.name}" for o in objects]
    shown = ", ".join(items[:limit]) + (", ..." if len(items) > limit else "")
    return f"{len(items)} objects ({shown})"
