"""The one place where the OpenCV camera becomes an OpenGL camera."""

from __future__ import annotations

import numpy as np

from ycbvideo.errors import BadInputError
from ycbvideo.validate import check_array


def opengl_camera(
    K: np.ndarray, width: int, height: int, znear: float, zfar: float
) -> tuple[np.ndarray, np.ndarray]:
    """An OpenCV pinhole camera as an OpenGL camera whose pixels sample exactly the OpenCV pixel centres.

    Args:
        K: 3x3 intrinsics ``[[fx, s, cx], [0, fy, cy], [0, 0, 1]]`` (pixels; skew s allowed).
        width, height: image size in pixels.
        znear, zfar: clipping distances along the optical axis (m), 0 < znear < zfar.
    Returns:
        (P, T_cv_from_gl): the 4x4 OpenGL projection matrix, and the 4x4 pose of the OpenGL camera frame
        in the OpenCV camera frame. The renderer's world frame is the OpenCV camera frame, so objects are
        placed at ``T_cam_from_obj`` and the OpenGL camera at ``T_cv_from_gl``.

    Conventions bridged:
    - Axes. OpenCV: x right, y down, z forward (the viewing direction). OpenGL: x right, y up, and the
      camera looks along -z. So x_gl = x, y_gl = -y, z_gl = -z: ``T_cv_from_gl = diag(1, -1, -1, 1)``
      (its own inverse).
    - Pixels. OpenCV puts pixel (u, v)'s centre at the integer coordinates (u, v), u along columns and
      v along rows from the top. OpenGL samples pixel column i at window x = i + 0.5 and counts rows
      from the bottom; pyrender flips the rows it reads back, so image row r is window row H - 1 - r,
      sampled at window y = H - r - 0.5. For column u to sample OpenCV u we need window x = u + 0.5,
      i.e. NDC x = 2 (u + 0.5) / W - 1; for row v, window y = H - v - 0.5, i.e. NDC y = 1 - 2 (v + 0.5) / H.
    - Projection. With u = (fx x + s y) / z + cx, v = fy y / z + cy and clip w = z = -z_gl, multiplying
      the NDC targets by w and substituting the OpenGL axes gives the first two rows of P below: pyrender's
      IntrinsicsCamera with cx + 0.5, cy + 0.5 (its own matrix puts pixel centres at half-integers) and the
      skew term. Rows 3 and 4 are the standard perspective depth mapping of [znear, zfar] to [-1, 1],
      which pyrender inverts when it reads metric depth back.
    """
    K = check_array("K", K, (3, 3), "fiu", finite=True)
    fx, s, cx = float(K[0, 0]), float(K[0, 1]), float(K[0, 2])
    fy, cy = float(K[1, 1]), float(K[1, 2])
    if fx <= 0 or fy <= 0 or K[1, 0] != 0 or not np.allclose(K[2], [0.0, 0.0, 1.0]):
        raise BadInputError("K", f"not a pinhole intrinsic matrix with positive focal lengths: {K.tolist()}")
    if int(width) <= 0 or int(height) <= 0:
        raise BadInputError("image size", f"width and height must be positive, got {width} x {height}")
    if not 0.0 < znear < zfar:
        raise BadInputError("znear/zfar", f"need 0 < znear < zfar, got znear={znear}, zfar={zfar}")
    W, H = float(width), float(height)
    P = np.zeros((4, 4))
    P[0, 0] = 2.0 * fx / W
    P[0, 1] = -2.0 * s / W  # y_gl = -y
    P[0, 2] = 1.0 - 2.0 * (cx + 0.5) / W
    P[1, 1] = 2.0 * fy / H
    P[1, 2] = 2.0 * (cy + 0.5) / H - 1.0
    P[2, 2] = (zfar + znear) / (znear - zfar)
    P[2, 3] = 2.0 * zfar * znear / (znear - zfar)
    P[3, 2] = -1.0
    T_cv_from_gl = np.diag([1.0, -1.0, -1.0, 1.0])
    return P, T_cv_from_gl
