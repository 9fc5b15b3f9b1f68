"""First-frame poses: least-squares rigid fits to point correspondences, and the ``init.json`` format.

A person (or another tool) picks three or more points on an object's model and the same points in the
first frame; the pose is the rigid transform that maps the model points onto the frame points in the
least-squares sense (Kabsch / Umeyama without scale), as LabelFusion does.

``init.json`` (UTF-8 JSON) holds the first frame's manual poses::

    {
      "format": "ycbv-init",           # required, this exact string
      "version": 1,                    # required
      "frame": "000001",               # optional: the frame the poses are for (default: the first);
                                       # tracking runs forward and backward from it
      "objects": [                     # required: one entry per object instance
        {
          "name": "025_mug",           # an object of the models folder's set (any names, not only YCB-Video)
          "instance": 0,               # optional: 0, 1, ... tells several copies of one object apart
                                       # ("name": "025_mug#1" says the same); (name, instance) unique
          # the pose T_cam_from_obj (model frame -> camera frame, metres), in ONE of two forms:
          "T_cam_from_obj": [[r00, r01, r02, tx], [r10, r11, r12, ty], [r20, r21, r22, tz], [0, 0, 0, 1]],
          # or
          "quaternion_wxyz": [w, x, y, z], "translation_m": [tx, ty, tz],
          # optional: the picked points (at least 3, not collinear); where the pose is absent it is
          # fitted from them
          "correspondences": {
            "model_points_m": [[x, y, z], ...],      # model frame, metres
            "frame_pixels_uv": [[u, v], ...]         # pixels in the frame (3D from its depth), or
            "frame_points_m": [[x, y, z], ...]       # camera-frame points, metres
          }
        }
      ]
    }

A 3x4 ``T_cam_from_obj`` (no last row) is accepted too. The writer writes the 4x4 form, the instance
where it is not 0, and the correspondences where present. Objects are keyed by their instance key
(:func:`ycbvideo.formats.frame.instance_key`: "025_mug", "025_mug#1").
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ycbvideo.atomic import write_text_atomic
from ycbvideo.errors import BadInputError, UnknownObjectError
from ycbvideo.formats.frame import instance_key, parse_instance_key
from ycbvideo.geometry import backproject, pose_from_quat_t, transform_points
from ycbvideo.geometry.camera import Camera
from ycbvideo.validate import check_array, read_json_file

INIT_FORMAT = "ycbv-init"
INIT_VERSION = 1
#: Smallest spread (m, RMS distance from the best-fit line) of picked points for a well-posed fit.
MIN_SPREAD = 0.002
#: Tolerance on R R^T = I for hand-written rotation matrices (6 decimals are common).
ROTATION_ATOL = 1e-3


# ----------------------------------------------------------------------------- rigid fit


def check_not_degenerate(points: np.ndarray, where: str, min_spread: float = MIN_SPREAD) -> None:
    """Raise BadInputError unless the N x 3 ``points`` (N >= 3) span a plane: their RMS distance from
    their best-fit line must be at least ``min_spread`` metres."""
    pts = check_array(where, points, (None, 3), "fiu", finite=True)
    if len(pts) < 3:
        raise BadInputError(where, f"need at least 3 points for a rigid fit, got {len(pts)}")
    s = np.linalg.svd(pts - pts.mean(axis=0), compute_uv=False)
    off_line = float(np.sqrt((s[1:] ** 2).sum() / len(pts)))
    if off_line < min_spread:
        raise BadInputError(where, f"points are (nearly) collinear or coincident (spread {off_line * 1000:.2f} mm "
                                   f"off their common line; need {min_spread * 1000:.1f} mm): the rotation is not determined")


def rigid_fit(
    points_src: np.ndarray, points_dst: np.ndarray, weights: np.ndarray | None = None, min_spread: float = MIN_SPREAD,
) -> tuple[np.ndarray, float]:
    """Least-squares rigid transform mapping ``points_src`` onto ``points_dst`` (Kabsch / Umeyama).

    Args:
        points_src, points_dst: N x 3 corresponding points (N >= 3), metres.
        weights: optional (N,) non-negative weights.
        min_spread: degeneracy threshold (m) for :func:`check_not_degenerate`, applied to both sets.
    Returns:
        (T_dst_from_src 4x4, weighted RMS residual in metres).
    """
    src = check_array("points_src", points_src, (None, 3), "fiu", finite=True).astype(np.float64)
    dst = check_array("points_dst", points_dst, (None, 3), "fiu", finite=True).astype(np.float64)
    if len(src) != len(dst):
        raise BadInputError("points_dst", f"{len(dst)} points but points_src has {len(src)}")
    w = np.ones(len(src)) if weights is None else check_array("weights", weights, (len(src),), "fiu", finite=True).astype(np.float64)
    if np.any(w < 0) or w.sum() <= 0:
        raise BadInputError("weights", "must be non-negative with a positive sum")
    check_not_degenerate(src[w > 0], "points_src", min_spread)
    check_not_degenerate(dst[w > 0], "points_dst", min_spread)
    w = w / w.sum()
    mu_s, mu_d = w @ src, w @ dst
    H = (src - mu_s).T @ ((dst - mu_d) * w[:, None])  # 3x3 cross-covariance
    U, _, Vt = np.linalg.svd(H)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])  # no reflections
    R = Vt.T @ D @ U.T
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = mu_d - R @ mu_s
    res = transform_points(T, src) - dst
    return T, float(np.sqrt(w @ np.einsum("ij,ij->i", res, res)))


def points_at_pixels(depth: np.ndarray, K: np.ndarray, pixels_uv: np.ndarray, window: int = 2) -> np.ndarray:
    """Camera-frame points (N x 3, m) of picked pixels (N x 2, (u, v)), each at the median valid depth
    in a (2 window + 1)^2 neighbourhood of its nearest pixel. BadInputError names a pixel outside the image
    or without depth."""
    depth = check_array("depth", depth, (None, None), "fiu")
    uv = check_array("frame_pixels_uv", pixels_uv, (None, 2), "fiu", finite=True).astype(np.float64)
    h, w = depth.shape
    z = np.empty(len(uv))
    for i, (u, v) in enumerate(np.rint(uv).astype(np.int64)):
        if not (0 <= u < w and 0 <= v < h):
            raise BadInputError(f"frame_pixels_uv[{i}]", f"pixel ({uv[i, 0]:g}, {uv[i, 1]:g}) is outside the {w}x{h} image")
        patch = depth[max(v - window, 0): v + window + 1, max(u - window, 0): u + window + 1]
        patch = patch[np.isfinite(patch) & (patch > 0)]
        if patch.size == 0:
            raise BadInputError(f"frame_pixels_uv[{i}]", f"no depth near pixel ({uv[i, 0]:g}, {uv[i, 1]:g})")
        z[i] = np.median(patch)
    return backproject(K, uv, z)


def pose_from_correspondences(model_points: np.ndarray, frame_points: np.ndarray) -> tuple[np.ndarray, float]:
    """(T_cam_from_obj, RMS residual m) from N >= 3 model points (model frame) and the same points in
    the camera frame."""
    return rigid_fit(model_points, frame_points)


# ----------------------------------------------------------------------------- init.json records


@dataclass
class Correspondences:
    """Picked point pairs of one object.

    Attributes:
        model_points: N x 3 model-frame points, metres.
        frame_pixels: N x 2 pixels (u, v) in the frame, or None.
        frame_points: N x 3 camera-frame points, metres, or None (one of the two is given).
    """

    model_points: np.ndarray
    frame_pixels: np.ndarray | None = None
    frame_points: np.ndarray | None = None

    def camera_points(self, depth: np.ndarray | None = None, K: np.ndarray | None = None) -> np.ndarray:
        """The frame points (N x 3, camera frame): given, or the pixels back-projected with ``depth``."""
        if self.frame_points is not None:
            return self.frame_points
        if depth is None or K is None:
            raise BadInputError("correspondences", "frame pixels need the frame's depth and intrinsics for 3D points")
        return points_at_pixels(depth, K, self.frame_pixels)


@dataclass
class InitObject:
    """One object of init.json: model name, pose (or None), optional correspondences, instance number."""

    name: str
    T_cam_from_obj: np.ndarray | None = None
    correspondences: Correspondences | None = None
    instance: int = 0

    @property
    def key(self) -> str:
        """The instance key: "name" for instance 0, "name#k" for instance k."""
        return instance_key(self.name, self.instance)


@dataclass
class InitPoses:
    """The contents of init.json: the first frame's objects."""

    objects: list[InitObject] = field(default_factory=list)
    frame: str = ""

    @property
    def names(self) -> list[str]:
        """Model names, one per object (repeated for several instances)."""
        return [o.name for o in self.objects]

    @property
    def keys(self) -> list[str]:
        """Instance keys, one per object, unique."""
        return [o.key for o in self.objects]


def resolve_poses(init: InitPoses, depth: np.ndarray | None = None, K: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """T_cam_from_obj (4x4) per instance key: the given pose, else the rigid fit of the correspondences
    (pixels are lifted to 3D with ``depth`` (H x W, m) and ``K``)."""
    out: dict[str, np.ndarray] = {}
    for i, o in enumerate(init.objects):
        if o.T_cam_from_obj is not None:
            out[o.key] = np.array(o.T_cam_from_obj, dtype=np.float64)
            continue
        c = o.correspondences
        try:
            out[o.key] = pose_from_correspondences(c.model_points, c.camera_points(depth, K))[0]
        except BadInputError as e:
            raise BadInputError(f"objects[{i}] ({o.name}): {e.where}", e.problem) from None
    return out


# ----------------------------------------------------------------------------- JSON


def _matrix(where: str, value: Any, shape: tuple[int | None, ...]) -> np.ndarray:
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise BadInputError(where, "must be a list of numbers") from None
    return check_array(where, arr, shape, "f", finite=True)


def _pose_from_json(where: str, d: dict) -> np.ndarray | None:
    has_T = "T_cam_from_obj" in d
    has_q = "quaternion_wxyz" in d or "translation_m" in d
    if has_T and has_q:
        raise BadInputError(where, "give either T_cam_from_obj or quaternion_wxyz + translation_m, not both")
    if has_T:
        shape = (3, 4) if isinstance(d["T_cam_from_obj"], list) and len(d["T_cam_from_obj"]) == 3 else (4, 4)
        T3 = _matrix(f"{where}.T_cam_from_obj", d["T_cam_from_obj"], shape)
        if shape == (4, 4) and not np.allclose(T3[3], [0, 0, 0, 1]):
            raise BadInputError(f"{where}.T_cam_from_obj", f"last row must be [0, 0, 0, 1], got {T3[3].tolist()}")
        R = T3[:3, :3]
        if not (np.allclose(R @ R.T, np.eye(3), atol=ROTATION_ATOL) and np.linalg.det(R) > 0):
            raise BadInputError(f"{where}.T_cam_from_obj", "the 3x3 part is not a rotation matrix")
        U, _, Vt = np.linalg.svd(R)  # remove rounding from hand-written values
        T = np.eye(4)
        T[:3, :3] = U @ Vt
        T[:3, 3] = T3[:3, 3]
        return T
    if has_q:
        for k in ("quaternion_wxyz", "translation_m"):
            if k not in d:
                raise BadInputError(where, f"'{k}' is missing (a quaternion pose needs quaternion_wxyz and translation_m)")
        q = _matrix(f"{where}.quaternion_wxyz", d["quaternion_wxyz"], (4,))
        if np.linalg.norm(q) < 1e-6:
            raise BadInputError(f"{where}.quaternion_wxyz", "zero quaternion")
        return pose_from_quat_t(q, _matrix(f"{where}.translation_m", d["translation_m"], (3,)))
    return None


def _correspondences_from_json(where: str, d: Any) -> Correspondences:
    if not isinstance(d, dict):
        raise BadInputError(where, "must be an object with model_points_m and frame_pixels_uv or frame_points_m")
    if "model_points_m" not in d:
        raise BadInputError(where, "'model_points_m' is missing")
    model = _matrix(f"{where}.model_points_m", d["model_points_m"], (None, 3))
    keys = [k for k in ("frame_pixels_uv", "frame_points_m") if k in d]
    if len(keys) != 1:
        raise BadInputError(where, "give exactly one of 'frame_pixels_uv' and 'frame_points_m'")
    k = keys[0]
    frame = _matrix(f"{where}.{k}", d[k], (None, 2 if k == "frame_pixels_uv" else 3))
    if len(frame) != len(model):
        raise BadInputError(f"{where}.{k}", f"{len(frame)} points but model_points_m has {len(model)}")
    check_not_degenerate(model, f"{where}.model_points_m")
    if k == "frame_points_m":
        check_not_degenerate(frame, f"{where}.{k}")
        return Correspondences(model, frame_points=frame)
    return Correspondences(model, frame_pixels=frame)


def _instance_of(where: str, d: dict) -> tuple[str, int]:
    """(model name, instance) of an init.json entry: "name" may carry "#k"; "instance" says the same."""
    try:
        name, inst = parse_instance_key(d["name"])
    except BadInputError as e:
        raise BadInputError(f"{where}.name", e.problem) from None
    if "instance" in d:
        k = d["instance"]
        if isinstance(k, bool) or not isinstance(k, int) or k < 0:
            raise BadInputError(f"{where}.instance", f"must be an integer >= 0, got {k!r}")
        if "#" in d["name"] and k != inst:
            raise BadInputError(f"{where}.instance", f"{k} but the name {d['name']!r} says instance {inst}")
        inst = k
    return name, inst


def init_from_dict(data: Any, where: str = "init.json", objects=None) -> InitPoses:
    """Parse and validate the JSON structure of init.json (see module doc). With ``objects`` (an
    ObjectSet: the models folder's) every name must be one of its objects (UnknownObjectError)."""
    if not isinstance(data, dict):
        raise BadInputError(where, "top level must be a JSON object")
    if data.get("format") != INIT_FORMAT:
        raise BadInputError(f"{where}: format", f"expected \"{INIT_FORMAT}\", got {data.get('format')!r}")
    if data.get("version") != INIT_VERSION:
        raise BadInputError(f"{where}: version", f"unsupported version {data.get('version')!r} (this reader: {INIT_VERSION})")
    objs = data.get("objects")
    if not isinstance(objs, list) or not objs:
        raise BadInputError(f"{where}: objects", "must be a non-empty list")
    out: list[InitObject] = []
    for i, d in enumerate(objs):
        w = f"{where}: objects[{i}]"
        if not isinstance(d, dict) or not isinstance(d.get("name"), str):
            raise BadInputError(w, "must be an object with a 'name' (class name)")
        name, inst = _instance_of(w, d)
        if objects is not None and name not in objects:
            known = ", ".join(objects.names[:8]) + (", ..." if len(objects) > 8 else "")
            raise UnknownObjectError(f"{w}.name", f"{name!r} is not an object of the models folder ({known})")
        key = instance_key(name, inst)
        if key in (o.key for o in out):
            raise BadInputError(f"{w}.name", f"{key} appears twice (give each copy its own \"instance\": 0, 1, ...)")
        T = _pose_from_json(w, d)
        corr = _correspondences_from_json(f"{w}.correspondences", d["correspondences"]) if "correspondences" in d else None
        if T is None and corr is None:
            raise BadInputError(w, f"{key} has neither a pose (T_cam_from_obj or quaternion_wxyz + translation_m) "
                                   "nor correspondences")
        out.append(InitObject(name, T, corr, inst))
    frame = data.get("frame", "")
    if not isinstance(frame, str):
        raise BadInputError(f"{where}: frame", "must be a string")
    return InitPoses(out, frame)


def init_to_dict(init: InitPoses) -> dict:
    """The JSON structure of ``init`` (4x4 poses; correspondences where present)."""
    objs = []
    for o in init.objects:
        d: dict[str, Any] = {"name": o.name}
        if o.instance:
            d["instance"] = int(o.instance)
        if o.T_cam_from_obj is not None:
            d["T_cam_from_obj"] = np.asarray(o.T_cam_from_obj, dtype=np.float64).tolist()
        c = o.correspondences
        if c is not None:
            cd: dict[str, Any] = {"model_points_m": np.asarray(c.model_points).tolist()}
            if c.frame_points is not None:
                cd["frame_points_m"] = np.asarray(c.frame_points).tolist()
            else:
                cd["frame_pixels_uv"] = np.asarray(c.frame_pixels).tolist()
            d["correspondences"] = cd
        objs.append(d)
    out: dict[str, Any] = {"format": INIT_FORMAT, "version": INIT_VERSION}
    if init.frame:
        out["frame"] = init.frame
    out["objects"] = objs
    return out


def read_init_json(path: str | Path, objects=None) -> InitPoses:
    """Read and validate init.json; errors name the file and the field. ``objects``: the ObjectSet the
    names must belong to (None: not checked here)."""
    path = Path(path)
    data = read_json_file(path)
    return init_from_dict(data, str(path), objects)


def write_init_json(path: str | Path, init: InitPoses) -> Path:
    """Write init.json atomically (indented JSON, full float precision)."""
    init_from_dict(init_to_dict(init), str(path))  # validate before writing
    return write_text_atomic(path, json.dumps(init_to_dict(init), indent=2) + "\n")


#: How far outside the image an init pose's model origin may project, as a fraction of the image size
#: (objects partly outside the first frame are legitimate; an origin a whole image away is a wrong pose).
VIEW_MARGIN = 0.5


def check_init_in_view(init: InitPoses, camera: Camera, where: str, margin: float = VIEW_MARGIN) -> None:
    """BadInputError naming init.json's object where a given pose puts the model origin behind the camera
    (z <= 0, camera frame, metres) or projects it further than ``margin`` x the image size outside the
    camera's image (OpenCV convention), or where camera-frame correspondence points lie behind the camera.
    Poses fitted from picked pixels are in the image by construction."""
    K, width, height = camera.K, camera.width, camera.height
    lo_u, hi_u = -margin * width, (1.0 + margin) * width - 1.0
    lo_v, hi_v = -margin * height, (1.0 + margin) * height - 1.0
    for i, o in enumerate(init.objects):
        w = f"{where}: objects[{i}] ({o.key})"
        if o.T_cam_from_obj is not None:
            t = np.asarray(o.T_cam_from_obj, dtype=np.float64)[:3, 3]
            if not t[2] > 0:
                raise BadInputError(w, f"the pose puts the object behind the camera (z = {t[2]:.3f} m; z points forward)")
            u, v = (K @ t)[:2] / t[2]
            if not (lo_u <= u <= hi_u and lo_v <= v <= hi_v):
                raise BadInputError(w, f"the pose projects the object to pixel ({u:.0f}, {v:.0f}), far outside the "
                                       f"{width}x{height} image: a wrong pose or camera")
        c = o.correspondences
        if c is not None and c.frame_points is not None and not np.all(c.frame_points[:, 2] > 0):
            raise BadInputError(f"{w}.correspondences.frame_points_m", "points behind the camera (z <= 0 m)")
