"""Pinhole cameras: the camera record, projection and back-projection, depth <-> points, the two
YCB-Video colour cameras, and the camera-file readers.

Every function takes the intrinsics first (``project(K, points_cam)``, ``depth_to_points(K, depth)``).

Intrinsics follow OpenCV: ``K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]``, pixel centres at integer
coordinates. The YCB-Video values are the dataset's own (cameras/asus-uw.json for videos 0000-0059,
asus-cmu.json for 0060-0091; 640 x 480 at 30 fps).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ycbvideo.errors import BadInputError, MissingFileError
from ycbvideo.validate import check_array


@dataclass(frozen=True)
class Camera:
    """A pinhole camera.

    Attributes:
        fx, fy: focal lengths in pixels.
        cx, cy: principal point in pixels (pixel centres at integer coordinates).
        width, height: image size in pixels.
        name: a label for reports.
        factor_depth: depth PNG units per metre where the camera file states it (10000: YCB-Video's
            0.1 mm; 1000: millimetres), None where it does not (the reader decides).
        distortion: lens distortion coefficients as OpenCV orders them (k1, k2, p1, p2[, k3, ...]); empty
            for none stated. The annotation treats frames as rectified.
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int = 640
    height: int = 480
    name: str = ""
    factor_depth: float | None = None
    distortion: tuple[float, ...] = ()

    @property
    def K(self) -> np.ndarray:
        """3x3 float64 intrinsic matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @classmethod
    def from_K(cls, K: np.ndarray, width: int = 640, height: int = 480, name: str = "") -> "Camera":
        """Camera from a 3x3 intrinsic matrix (skew must be zero)."""
        K = check_array("intrinsic matrix", K, (3, 3), "fiu", finite=True)
        if abs(K[0, 1]) > 1e-9 or not np.allclose(K[2], [0, 0, 1]):
            raise BadInputError("intrinsic matrix", f"not a zero-skew pinhole matrix: {K.tolist()}")
        return cls(float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]), width, height, name)

    def to_json(self) -> dict:
        """A plain dict: fx, fy, cx, cy, width, height, name, and factor_depth / distortion where set."""
        out: dict[str, Any] = {"fx": self.fx, "fy": self.fy, "cx": self.cx, "cy": self.cy,
                               "width": self.width, "height": self.height, "name": self.name}
        if self.factor_depth is not None:
            out["factor_depth"] = self.factor_depth
        if self.distortion:
            out["distortion_coefficients"] = list(self.distortion)
        return out

    @property
    def has_distortion(self) -> bool:
        """Whether any distortion coefficient is non-zero."""
        return any(abs(c) > 0 for c in self.distortion)


# ----------------------------------------------------------------------------- projection


def _last_axis(where: str, value: np.ndarray, n: int) -> np.ndarray:
    """``value`` as float64 with a last axis of length ``n`` (any leading shape), else BadInputError."""
    arr = np.asarray(value)
    if arr.shape[-1:] != (n,) or arr.dtype.kind not in "fiu":
        raise BadInputError(where, f"expected ... x {n} numbers, got shape {arr.shape} of {arr.dtype}")
    return arr.astype(np.float64, copy=False)


def project(K: np.ndarray, points_cam: np.ndarray) -> np.ndarray:
    """Pixel coordinates (... x 2, (u, v)) of camera-frame points (... x 3, z > 0) under intrinsics K, skew
    included."""
    K = check_array("K", K, (3, 3), "fiu")
    p = _last_axis("points_cam", points_cam, 3)
    z = p[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = K[0, 0] * p[..., 0] / z + K[0, 1] * p[..., 1] / z + K[0, 2]
        v = K[1, 1] * p[..., 1] / z + K[1, 2]
    return np.stack([u, v], axis=-1)


def pixel_rays(K: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Camera-frame ray directions with z = 1 (... x 3) of pixels ``uv`` (... x 2, (u, v) = (column, row)),
    skew included: ``backproject`` is these rays times the depth."""
    K = check_array("K", K, (3, 3), "fiu")
    uv = _last_axis("uv", uv, 2)
    y = (uv[..., 1] - K[1, 2]) / K[1, 1]
    x = (uv[..., 0] - K[0, 2] - K[0, 1] * y) / K[0, 0]
    return np.stack([x, y, np.ones_like(x)], axis=-1)


def backproject(K: np.ndarray, uv: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """Camera-frame points (... x 3) of pixels ``uv`` (... x 2) at depths ``depth`` (the leading shape ...),
    metres."""
    uv = _last_axis("uv", uv, 2)
    z = check_array("depth", depth, uv.shape[:-1], "fiu").astype(np.float64)
    return pixel_rays(K, uv) * z[..., None]


def depth_to_points(
    K: np.ndarray, depth: np.ndarray, mask: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Point cloud of a metric depth image.

    Args:
        K: 3x3 intrinsics.
        depth: H x W float depth in metres, 0 where there is no measurement.
        mask: optional H x W bool; only pixels inside it (and with depth > 0) are used.
    Returns:
        (points_cam N x 3 float64, pixel indices N x 2 as (row v, column u) int64).
    """
    depth = check_array("depth", depth, (None, None), "fiu")
    valid = np.isfinite(depth) & (depth > 0)
    if mask is not None:
        mask = check_array("mask", mask, depth.shape, "b")
        valid &= mask
    v, u = np.nonzero(valid)
    pts = backproject(K, np.stack([u, v], axis=1).astype(np.float64), depth[v, u])
    return pts, np.stack([v, u], axis=1)


def points_to_depth(K: np.ndarray, points_cam: np.ndarray, height: int, width: int) -> np.ndarray:
    """Depth image (H x W float32 metres, 0 = empty) of camera-frame points, nearest point per pixel.

    Each point lands on the pixel whose centre is nearest to its projection.
    """
    p = check_array("points_cam", points_cam, (None, 3), "fiu")
    p = p[p[:, 2] > 0]
    uv = np.rint(project(K, p)).astype(np.int64)
    ok = (uv[:, 0] >= 0) & (uv[:, 0] < width) & (uv[:, 1] >= 0) & (uv[:, 1] < height)
    uv, z = uv[ok], p[ok, 2]
    order = np.argsort(-z)  # far first, so the nearest is written last
    depth = np.zeros((height, width), dtype=np.float32)
    depth[uv[order, 1], uv[order, 0]] = z[order]
    return depth


YCBV_CAMERA_UW = Camera(1066.778, 1067.487, 312.9869, 241.3109, 640, 480, "asus-uw")
YCBV_CAMERA_CMU = Camera(1077.836, 1078.189, 323.7872, 279.6921, 640, 480, "asus-cmu")
YCBV_FPS = 30.0


def ycbv_camera_for_video(video_id: int) -> Camera:
    """The colour camera of YCB-Video video ``video_id``: asus-uw for 0-59, asus-cmu for 60-91."""
    if video_id < 0:
        raise BadInputError(f"video {video_id}", "video ids are non-negative")
    return YCBV_CAMERA_UW if video_id < 60 else YCBV_CAMERA_CMU


def _positive(where: str, value: Any) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise BadInputError(where, f"must be a number, got {value!r}") from None
    if not np.isfinite(v) or v <= 0:
        raise BadInputError(where, f"must be a positive number, got {value!r}")
    return v


def _file_node(node: Any) -> Any:
    """A cv2.FileNode as plain Python: maps -> dict, sequences -> list, OpenCV matrices -> nested lists."""
    if node.isMap():
        keys = node.keys()
        if "dt" in keys and "data" in keys and "rows" in keys:  # !!opencv-matrix
            return node.mat().tolist()
        return {k: _file_node(node.getNode(k)) for k in keys}
    if node.isSeq():
        return [_file_node(node.at(i)) for i in range(node.size())]
    if node.isString():
        return node.string()
    if node.isInt() or node.isReal():
        return node.real()
    return None


def _read_opencv_storage(path: Path) -> dict:
    """A YAML (ROS camera_info, OpenCV FileStorage) or OpenCV XML file as a dict, read with OpenCV's parser
    (ROS files lack the ``%YAML:1.0`` header OpenCV needs: it is added in memory)."""
    import cv2

    text = path.read_text(encoding="utf-8", errors="replace")
    if path.suffix.lower() in (".yaml", ".yml") and not text.lstrip().startswith("%YAML"):
        text = "%YAML:1.0\n---\n" + text
    try:
        fs = cv2.FileStorage(text, cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_MEMORY)
        data = _file_node(fs.root())
        fs.release()
    except (cv2.error, SystemError) as e:  # OpenCV's parser raises SystemError on some syntax errors
        lines = str(e).strip().splitlines() or [type(e).__name__]
        raise BadInputError(path, f"not a readable YAML/XML camera file ({lines[-1]})") from None
    if not isinstance(data, dict):
        raise BadInputError(path, "not a camera file: the top level is not a mapping")
    return data


def check_intrinsics(where: str, K: np.ndarray) -> np.ndarray:
    """``K`` (3x3, pixels) after checking it is a camera matrix: every entry finite, fx and fy positive
    (an all-zero K, as a camera_info of an uncalibrated driver sends, is refused); BadInputError naming
    ``where`` (the file and field)."""
    K = np.asarray(K, dtype=np.float64)
    if not np.all(np.isfinite(K)):
        raise BadInputError(where, f"contains NaN or infinite values: {K.reshape(-1).tolist()}")
    if not (K[0, 0] > 0 and K[1, 1] > 0):
        raise BadInputError(where, f"focal lengths must be positive, got fx {K[0, 0]:g}, fy {K[1, 1]:g}"
                                   + (" (K is all zeros: an uncalibrated camera)" if not np.any(K) else ""))
    return K


def _matrix3(where: str, value: Any) -> np.ndarray:
    """A 3x3 matrix from nested lists, a flat list of 9, or a ROS/OpenCV ``{rows, cols, data}`` mapping."""
    if isinstance(value, dict):
        if "data" not in value:
            raise BadInputError(where, "a matrix mapping needs 'data' (with rows and cols)")
        value = value["data"]
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise BadInputError(where, "must be a 3x3 matrix of numbers (or 9 numbers row by row)") from None
    if arr.size != 9:
        raise BadInputError(where, f"must be a 3x3 matrix (or 9 numbers row by row), got {arr.size} numbers")
    return arr.reshape(3, 3)


def _distortion(where: str, value: Any) -> tuple[float, ...]:
    if isinstance(value, dict):
        value = value.get("data", [])
    try:
        arr = np.asarray(value, dtype=np.float64).ravel()
    except (TypeError, ValueError):
        raise BadInputError(where, "must be a list of numbers") from None
    if not np.all(np.isfinite(arr)):
        raise BadInputError(where, "must be finite numbers")
    return tuple(float(v) for v in arr)


def factor_from_depth_fields(data: dict, where: str) -> float | None:
    """The depth factor (PNG units per metre) a camera file states, or None: ``factor_depth`` (ycbv, YCB-Video
    meta), ``depth_scale`` (BOP: millimetres per unit, factor = 1000 / depth_scale), ``depth_unit_m`` /
    ``depth_units_m`` (metres per unit, factor = 1 / value). Two fields that disagree are an error."""
    found: list[tuple[str, float]] = []
    if data.get("factor_depth") is not None:
        found.append(("factor_depth", _positive(f"{where}: factor_depth", data["factor_depth"])))
    if data.get("depth_scale") is not None:
        found.append(("depth_scale", 1000.0 / _positive(f"{where}: depth_scale", data["depth_scale"])))
    for key in ("depth_unit_m", "depth_units_m"):
        if data.get(key) is not None:
            found.append((key, 1.0 / _positive(f"{where}: {key}", data[key])))
    if not found:
        return None
    if any(abs(f / found[0][1] - 1.0) > 1e-6 for _, f in found):
        raise BadInputError(where, "depth unit fields disagree: " + ", ".join(f"{k} -> {f:g} units/m" for k, f in found))
    return found[0][1]


def camera_from_dict(data: dict, where: str, name: str = "") -> Camera:
    """A Camera from the fields of any supported camera file (see :func:`load_camera`)."""
    try:
        if "rig" in data:  # YCB-Video rig files (cameras/asus-*.json)
            model = data["rig"]["camera"][0]["camera_model"]
            fu, fv, u0, v0 = (float(v) for v in model["params"][:4])
            return Camera(fu, fv, u0, v0, int(model["width"]), int(model["height"]), name)
        key = next((k for k in _K_KEYS if k in data), None)
        width = data.get("width", data.get("image_width", data.get("img_width", 640)))
        height = data.get("height", data.get("image_height", data.get("img_height", 480)))
        dist_key = next((k for k in _DIST_KEYS if k in data), None)
        distortion = _distortion(f"{where}: {dist_key}", data[dist_key]) if dist_key else ()
        factor = factor_from_depth_fields(data, where)
        if key is not None:
            K = Camera.from_K(check_intrinsics(f"{where}: {key}", _matrix3(f"{where}: {key}", data[key]))).K
            fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
        else:
            missing = [k for k in ("fx", "fy", "cx", "cy") if k not in data]
            if missing:
                raise BadInputError(where, f"not a camera file: no {', '.join(missing)} (nor K, camera_matrix, "
                                           "intrinsic_matrix, cam_K or a ROS k)")
            fx, fy, cx, cy = (_positive(f"{where}: {k}", data[k]) if k in ("fx", "fy") else float(data[k])
                              for k in ("fx", "fy", "cx", "cy"))
            if not (np.isfinite(cx) and np.isfinite(cy)):
                raise BadInputError(f"{where}: cx, cy", f"must be finite numbers, got {cx}, {cy}")
        w, h = int(float(width)), int(float(height))
        if w <= 0 or h <= 0:
            raise BadInputError(where, f"image size must be positive, got {w} x {h}")
        return Camera(float(fx), float(fy), float(cx), float(cy), w, h, str(data.get("name", data.get("camera_name", name))),
                      factor, distortion)
    except BadInputError as e:
        if str(where) in str(e.where):
            raise
        raise BadInputError(f"{where}: {e.where}", e.problem) from None
    except (KeyError, IndexError, TypeError, ValueError) as e:
        raise BadInputError(where, f"not a camera file: missing or bad field {e}") from None


_K_KEYS = ("K", "k", "camera_matrix", "intrinsic_matrix", "cam_K")
_DIST_KEYS = ("distortion_coefficients", "dist_coeffs", "distortion", "D", "d")


def load_camera(path: str | Path) -> Camera:
    """Read a camera file into one Camera record (intrinsics, image size, depth factor, distortion).

    Accepted (the format is recognised from the fields, YAML/XML from the suffix):

    - ycbv's JSON ``{"fx", "fy", "cx", "cy", "width", "height"}``, optionally ``factor_depth`` (depth
      PNG units per metre);
    - BOP's ``camera.json`` (the same fields with ``depth_scale``: millimetres per depth unit, so
      factor_depth = 1000 / depth_scale);
    - JSON with a 3x3 ``K`` (or ``intrinsic_matrix``, ``camera_matrix``, BOP's flat ``cam_K``) and
      ``width``/``height``;
    - a ROS ``camera_info`` YAML (ROS 1: ``camera_matrix: {rows, cols, data}``, ``image_width``,
      ``distortion_coefficients``; ROS 2: ``k``, ``d``, ``width``, ``height``);
    - an OpenCV calibration file (YAML or XML from cv::FileStorage: ``camera_matrix``,
      ``distortion_coefficients``, ``image_width``, ``image_height``);
    - the YCB-Video rig files (cameras/asus-*.json: the first camera's ``params`` fu, fv, u0, v0).

    Errors name the file and the field.
    """
    path = Path(path)
    if not path.is_file():
        raise MissingFileError(path, "camera file does not exist")
    if path.suffix.lower() in (".yaml", ".yml", ".xml"):
        data = _read_opencv_storage(path)
    else:
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError) as e:
            raise BadInputError(path, f"not valid JSON ({e}); YAML/XML camera files need a .yaml/.yml/.xml suffix") from None
        if not isinstance(data, dict):
            raise BadInputError(path, "not a camera file: the top level is not a JSON object")
    return camera_from_dict(data, str(path), path.stem)
