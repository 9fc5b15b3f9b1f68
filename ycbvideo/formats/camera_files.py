"""Camera files, read at the edge into one ``Camera`` record (intrinsics, image size, depth factor,
distortion): ycbv's JSON, BOP's camera.json, JSON with a K, ROS camera_info YAML, OpenCV calibration
YAML/XML and the YCB-Video rig files (:func:`load_camera`); the depth factor such a file states
(:func:`factor_from_depth_fields`). A new camera-file format goes here, recognised from its fields."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from ycbvideo.errors import BadInputError
from ycbvideo.validate import existing_file, float_array
from ycbvideo.geometry.camera import Camera, check_intrinsics


def _positive(where: str, value: Any) -> float:
    """``value`` as a finite positive float; BadInputError naming ``where`` otherwise."""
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


def _matrix3(where: str, value: Any) -> np.ndarray:
    """A 3x3 matrix from nested lists, a flat list of 9, or a ROS/OpenCV ``{rows, cols, data}`` mapping."""
    if isinstance(value, dict):
        if "data" not in value:
            raise BadInputError(where, "a matrix mapping needs 'data' (with rows and cols)")
        value = value["data"]
    arr = float_array(value, where, "must be a 3x3 matrix of numbers (or 9 numbers row by row)")
    if arr.size != 9:
        raise BadInputError(where, f"must be a 3x3 matrix (or 9 numbers row by row), got {arr.size} numbers")
    return arr.reshape(3, 3)


def _distortion(where: str, value: Any) -> tuple[float, ...]:
    """Distortion coefficients (OpenCV order) from a list or a ROS/OpenCV ``{data}`` mapping."""
    if isinstance(value, dict):
        value = value.get("data", [])
    arr = float_array(value, where, "must be a list of numbers").ravel()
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
    path = existing_file(path, "camera file does not exist")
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
