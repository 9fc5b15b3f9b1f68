"""Pose arithmetic of the pose tool: key nudges in the camera frame, and the cameras that show a model
alone from a few directions.

Frames and units: poses are 4x4 ``T_cam_from_obj`` (model frame -> OpenCV camera frame: x right, y down,
z forward), metres, radians.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from ycbvideo.errors import BadInputError
from ycbvideo.geometry import axis_angle_to_matrix, inverse
from ycbvideo.geometry.camera import Camera
from ycbvideo.validate import check_array

NudgeMode = Literal["translate", "rotate"]
AXES: dict[str, int] = {"x": 0, "y": 1, "z": 2}

#: Directions (model frame) from which the model is shown alone: the six faces of its box and two
#: opposite corners. A view camera sits on the ray from the box centre along the direction.
VIEW_DIRECTIONS: tuple[tuple[float, float, float], ...] = (
    (0.0, 0.0, 1.0), (0.0, 0.0, -1.0), (1.0, 0.0, 0.0), (-1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, -1.0, 0.0),
    (1.0, 1.0, 1.0), (-1.0, -1.0, -1.0),
)


def nudge_pose(T_cam_from_obj: np.ndarray, mode: NudgeMode, axis: str, step: float,
               center_obj: np.ndarray | None = None) -> np.ndarray:
    """The pose moved by one key step along or about a camera axis.

    Args:
        T_cam_from_obj: 4x4 pose.
        mode: "translate" (the object moves by ``step`` metres along the camera axis) or "rotate" (it
            turns by ``step`` radians, right-handed, about the camera axis through ``center_obj``).
        axis: "x", "y" or "z" (camera axes).
        step: signed step, metres or radians.
        center_obj: (3,) model-frame point that stays fixed under rotation (default: the model origin).
    Returns:
        The new 4x4 pose.
    """
    T = check_array("pose", T_cam_from_obj, (4, 4), "fiu", finite=True).astype(np.float64)
    if axis not in AXES:
        raise BadInputError("axis", f"expected one of x, y, z, got {axis!r}")
    if not np.isfinite(step):
        raise BadInputError("step", f"must be a finite number, got {step!r}")
    e = np.zeros(3)
    e[AXES[axis]] = 1.0
    out = T.copy()
    if mode == "translate":
        out[:3, 3] += float(step) * e
        return out
    if mode != "rotate":
        raise BadInputError("mode", f"expected 'translate' or 'rotate', got {mode!r}")
    c = np.zeros(3) if center_obj is None else check_array("center_obj", center_obj, (3,), "fiu", finite=True)
    c_cam = T[:3, :3] @ c + T[:3, 3]
    R = axis_angle_to_matrix(float(step) * e)
    out[:3, :3] = R @ T[:3, :3]
    out[:3, 3] = R @ (T[:3, 3] - c_cam) + c_cam
    return out


def look_at(eye_obj: np.ndarray, target_obj: np.ndarray, up_obj: np.ndarray) -> np.ndarray:
    """T_cam_from_obj of an OpenCV camera at ``eye_obj`` looking at ``target_obj`` (model frame, m), with
    ``up_obj`` pointing up in the image (it must not be parallel to the viewing direction)."""
    eye, target, up = (np.asarray(a, dtype=np.float64) for a in (eye_obj, target_obj, up_obj))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)  # image y points down, i.e. along -up: x = y cross z = z cross up
    if np.linalg.norm(x) < 1e-9:
        raise BadInputError("up_obj", "parallel to the viewing direction")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T_obj_from_cam = np.eye(4)
    T_obj_from_cam[:3, :3] = np.stack([x, y, z], axis=1)
    T_obj_from_cam[:3, 3] = eye
    return inverse(T_obj_from_cam)


@dataclass(frozen=True)
class ViewCamera:
    """A camera showing one model alone.

    Attributes:
        camera: the camera of a square image (width = height, pixels).
        T_cam_from_obj: 4x4 pose of the model in this camera.
        znear, zfar: clipping distances (m) that bracket the model.
    """

    camera: Camera
    T_cam_from_obj: np.ndarray
    znear: float
    zfar: float


def model_view_cameras(lower: np.ndarray, upper: np.ndarray, size: int,
                       directions: tuple[tuple[float, float, float], ...] = VIEW_DIRECTIONS) -> list[ViewCamera]:
    """Cameras looking at the centre of a model's bounding box [lower, upper] (model frame, m) from each
    of ``directions``, at the distance where the box's circumscribed sphere just fits the
    ``size`` x ``size`` image (focal length ``size`` pixels: a 53 degree field of view)."""
    lo = check_array("lower", lower, (3,), "fiu", finite=True).astype(np.float64)
    hi = check_array("upper", upper, (3,), "fiu", finite=True).astype(np.float64)
    if int(size) < 16:
        raise BadInputError("size", f"view images need at least 16 pixels, got {size}")
    size = int(size)
    centre = (lo + hi) / 2
    radius = max(float(np.linalg.norm(hi - lo)) / 2, 1e-3)
    f = float(size)
    distance = 1.05 * radius / np.sin(np.arctan(size / 2 / f))
    camera = Camera(f, f, (size - 1) / 2, (size - 1) / 2, size, size, "model view")
    out = []
    for d in directions:
        d = np.asarray(d, dtype=np.float64) / np.linalg.norm(d)
        up = np.array([0.0, 0.0, 1.0]) if abs(d[2]) < 0.9 else np.array([0.0, 1.0, 0.0])
        T = look_at(centre + distance * d, centre, up)
        out.append(ViewCamera(camera, T, znear=0.5 * (distance - radius), zfar=distance + 2 * radius))
    return out
