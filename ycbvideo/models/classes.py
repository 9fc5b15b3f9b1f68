"""The 21 YCB-Video classes: the default object set, and name <-> id look-ups in it.

Kept for code written against the YCB-Video classes; everything that can hold other objects takes an
:class:`ycbvideo.models.objects.ObjectSet` instead (``default_objects()`` is the YCB-Video set).
"""

from __future__ import annotations

from functools import lru_cache

from ycbvideo.models.objects import YCBV_NAMES, YCBV_SYMMETRIC, ObjectSet, SymmetryConvention, check_convention

CLASS_NAMES: tuple[str, ...] = YCBV_NAMES
NUM_CLASSES = len(CLASS_NAMES)
SYMMETRIC_CLASSES = YCBV_SYMMETRIC

__all__ = ["CLASS_NAMES", "NUM_CLASSES", "SYMMETRIC_CLASSES", "SymmetryConvention", "class_id", "class_name", "default_objects", "is_symmetric"]


@lru_cache(maxsize=None)
def default_objects(symmetric: str = "ycbv") -> ObjectSet:
    """The YCB-Video set with the ADD-S objects of ``symmetric`` ("ycbv" or "bop"); one shared immutable copy."""
    return ObjectSet.ycbv(symmetric)


def class_id(name: str) -> int:
    """1-based YCB-Video class id of a class name; raises UnknownObjectError naming the name."""
    return default_objects().id_of(name)


def class_name(cls_id: int) -> str:
    """YCB-Video class name of a 1-based class id; raises UnknownObjectError for ids outside 1..21."""
    return default_objects().name_of(cls_id)


def is_symmetric(name: str, convention: SymmetryConvention = "ycbv") -> bool:
    """Whether ADD-S (closest point) is the metric for YCB-Video class ``name`` under ``convention``."""
    return default_objects(check_convention(convention)).is_symmetric(name)
