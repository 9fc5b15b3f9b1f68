"""The plain records every stage exchanges: one annotated RGB-D frame and its objects.

Units and frames: depth in float32 metres (0 = no measurement); poses 4x4 ``T_cam_from_obj``
(object model frame -> camera frame, OpenCV camera); pixel coordinates (u, v) = (column, row),
pixel centres at integer coordinates.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from ycbvideo.errors import BadInputError
from ycbvideo.geometry import project, transform_points
from ycbvideo.geometry.camera import Camera
from ycbvideo.models.classes import default_objects
from ycbvideo.models.objects import MAX_OBJECT_ID, ObjectSet

if TYPE_CHECKING:
    from ycbvideo.models.model_set import ObjectModel


@dataclass
class ObjectAnnotation:
    """One object instance in a frame.

    Attributes:
        name: object name (one of the frame's object set; ``models/<name>/`` holds its model).
        T_cam_from_obj: 4x4 float64 pose, metres.
        box: (x1, y1, x2, y2) box of the object in pixels (the projected model, occlusion ignored, as
            the dataset's box.txt), or None.
        center: (u, v) projection of the object origin in pixels, or None.
        class_id: 1-based id of the object in its object set (meta ``cls_indexes``, label value);
            0 at construction means "look the name up in the YCB-Video set" (UnknownObjectError
            for any other name: pass the id for objects of other sets).
    """

    name: str
    T_cam_from_obj: np.ndarray
    box: tuple[float, float, float, float] | None = None
    center: tuple[float, float] | None = None
    class_id: int = 0

    def __post_init__(self) -> None:
        if not self.class_id:
            self.class_id = default_objects().id_of(self.name)
        elif not 1 <= int(self.class_id) <= MAX_OBJECT_ID:
            raise BadInputError(f"object {self.name}", f"class id {self.class_id} not in 1..{MAX_OBJECT_ID}")
        self.class_id = int(self.class_id)
        self.T_cam_from_obj = np.asarray(self.T_cam_from_obj, dtype=np.float64)

    @classmethod
    def from_class_id(cls, cls_id: int, T_cam_from_obj: np.ndarray, objects: ObjectSet | None = None,
                      **kw) -> "ObjectAnnotation":
        """Construct from a 1-based id of ``objects`` (default: the YCB-Video set)."""
        objects = objects or default_objects()
        return cls(objects.name_of(int(cls_id)), T_cam_from_obj, class_id=int(cls_id), **kw)


def instance_numbers(objects: list[ObjectAnnotation]) -> list[int]:
    """0-based number of each object among the earlier objects of its class, in list (meta) order:
    the second instance of a class is 1. Instances are told apart by this and their pose."""
    seen: dict[int, int] = {}
    out = []
    for o in objects:
        out.append(seen.get(o.class_id, 0))
        seen[o.class_id] = out[-1] + 1
    return out


def instance_key(name: str, instance: int) -> str:
    """``"my_cup"`` for instance 0, ``"my_cup#1"`` for the second: how init.json and reports name instances."""
    return name if instance == 0 else f"{name}#{instance}"


def parse_instance_key(key: str) -> tuple[str, int]:
    """``"my_cup#1"`` -> ("my_cup", 1); ``"my_cup"`` -> ("my_cup", 0); BadInputError for a bad number."""
    name, sep, num = key.partition("#")
    if not sep:
        return key, 0
    if not num.isdigit():
        raise BadInputError(key, "an instance is written <name>#<number>, number >= 0")
    return name, int(num)


def instance_model_name(key: str) -> str:
    """The model name of an instance key (``"my_cup#1"`` -> ``"my_cup"``); BadInputError for a bad number."""
    return parse_instance_key(key)[0]


@dataclass
class Frame:
    """One RGB-D frame with its annotation, as read from or written to the YCB-Video layout.

    Attributes:
        rgb: H x W x 3 uint8, RGB order.
        depth: H x W float32 metres, 0 where there is no measurement; or None.
        label: H x W uint8 class id per pixel (0 = background); or None.
        K: 3x3 float64 colour-camera intrinsics.
        objects: the annotated objects, in meta order.
        T_cam_from_world: 4x4 camera pose (meta ``rotation_translation_matrix``: world -> camera),
            or None where the file has none (data_syn).
        vertmap: H x W x 3 float32 model coordinates (metres) of the object seen at each pixel; or None.
        background_mask: H x W bool, True where the synthetic colour's alpha marks background
            (data_syn RGBA colour); None otherwise.
        factor_depth: depth PNG value per metre (YCB-Video: 10000).
        key: dataset key, e.g. ``"0000/000001"`` or ``"data_syn/000000"``; "" if unknown.
        instance_label: H x W uint8, 0 background, i + 1 where the i-th object is seen nearest
            (``-instance.png``); or None.
    """

    rgb: np.ndarray
    depth: np.ndarray | None
    label: np.ndarray | None
    K: np.ndarray
    objects: list[ObjectAnnotation] = field(default_factory=list)
    T_cam_from_world: np.ndarray | None = None
    vertmap: np.ndarray | None = None
    background_mask: np.ndarray | None = None
    factor_depth: float = 10000.0
    key: str = ""
    instance_label: np.ndarray | None = None

    @property
    def height(self) -> int:
        return int(self.rgb.shape[0])

    @property
    def width(self) -> int:
        return int(self.rgb.shape[1])

    @property
    def camera(self) -> Camera:
        """The frame's colour camera: K, the image size (of ``rgb``) and ``factor_depth``."""
        return replace(Camera.from_K(self.K, self.width, self.height), factor_depth=self.factor_depth)

    @property
    def class_ids(self) -> np.ndarray:
        """(N,) int64 1-based class ids in meta order."""
        return np.array([o.class_id for o in self.objects], dtype=np.int64)

    def object(self, name: str) -> ObjectAnnotation:
        """The (first) object of class ``name``; KeyError where the frame has none."""
        for o in self.objects:
            if o.name == name:
                return o
        raise KeyError(f"{self.key or 'frame'}: no object {name}")


def projected_centers(K: np.ndarray, poses: list[np.ndarray] | np.ndarray) -> np.ndarray:
    """(N, 2) pixel projections (u, v) of each pose's origin: meta ``center``."""
    if len(poses) == 0:
        return np.zeros((0, 2))
    origins = np.stack([np.asarray(T)[:3, 3] for T in poses])
    return project(K, origins)


def projected_box(K: np.ndarray, T_cam_from_obj: np.ndarray, points_obj: np.ndarray) -> tuple[float, float, float, float]:
    """(x1, y1, x2, y2) pixel bounds of the projected model points: the whole object, occlusion ignored.

    This is how the dataset's box.txt boxes behave (they follow the model's projection, not the
    visible label; checked on the real sample frame to within 3 px, the points being a subsample).
    """
    uv = project(K, transform_points(T_cam_from_obj, points_obj))
    (x1, y1), (x2, y2) = uv.min(axis=0), uv.max(axis=0)
    return float(x1), float(y1), float(x2), float(y2)


def model_box(K: np.ndarray, T_cam_from_obj: np.ndarray, model: "ObjectModel") -> tuple[float, float, float, float]:
    """``projected_box`` of the ``model``'s points, from their hull's vertices (``ObjectModel.hull_points``) where
    all of those lie in front of the camera (the same box to rounding: 0.03-0.1 against 0.28 ms for 2,620
    points), else from every point."""
    hull = model.hull_points
    if np.all(hull @ T_cam_from_obj[2, :3] + T_cam_from_obj[2, 3] > 0):
        return projected_box(K, T_cam_from_obj, hull)
    return projected_box(K, T_cam_from_obj, model.points)


def boxes_from_label(label: np.ndarray, class_ids: np.ndarray) -> list[tuple[float, float, float, float] | None]:
    """Tight pixel boxes (x1, y1, x2, y2) of each class's pixels in ``label`` (None where absent).

    Boxes span pixel centres (x2 = last column with the class), as integers stored as floats.
    """
    out: list[tuple[float, float, float, float] | None] = []
    for c in class_ids:
        v, u = np.nonzero(label == c)
        out.append(None if u.size == 0 else (float(u.min()), float(v.min()), float(u.max()), float(v.max())))
    return out
