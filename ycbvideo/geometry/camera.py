"""Pinhole cameras: the camera record, projection and back-projection, depth <-> points, the two
YCB-Video colour cameras, and the check of an intrinsic matrix read from a file (the camera-file readers
are ``ycbvideo.formats.camera_files``).

Every function takes the intrinsics first (``project(K, points_cam)``, ``depth_to_points(K, depth)``).

Intrinsics follow OpenCV: ``K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]``, pixel centres at integer
coordinates. The YCB-Video values are the dataset's own (cameras/asus-uw.json for videos 0000-0059,
asus-cmu.json for 0060-0091; 640 x 480 at 30 fps).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ycbvideo.errors import BadInputError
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

    def scaled(self, sx: float, sy: float) -> "Camera":
        """This camera for its image scaled by (sx, sy): intrinsics by :func:`scale_intrinsics`, size
        (width sx, height sy), which must be whole pixels; name, depth factor and distortion (in normalised
        coordinates, so unchanged) kept."""
        width, height = self.width * sx, self.height * sy
        if not (float(width).is_integer() and float(height).is_integer()) or width < 1 or height < 1:
            raise BadInputError("camera scale", f"{self.width} x {self.height} scaled by ({sx:g}, {sy:g}) is "
                                                f"{width:g} x {height:g}, not whole pixels")
        K = scale_intrinsics(self.K, sx, sy)
        return replace(self, fx=float(K[0, 0]), fy=float(K[1, 1]), cx=float(K[0, 2]), cy=float(K[1, 2]),
                       width=int(width), height=int(height))

    @property
    def has_distortion(self) -> bool:
        """Whether any distortion coefficient is non-zero."""
        return any(abs(c) > 0 for c in self.distortion)


# ----------------------------------------------------------------------------- projection


def scale_intrinsics(K: np.ndarray, sx: float, sy: float) -> np.ndarray:
    """K (3x3) of the image scaled by (sx, sy), pixel centres at integers: ``f' = s f`` (skew times sx) and
    ``c' = s c + (s - 1) / 2`` (= s (c + 0.5) - 0.5: pixel u covers [u - 0.5, u + 0.5), which becomes
    [s u + (s - 1) / 2 - s / 2, ...); for an integer s, pixel u's centre is the middle one of its s
    samples, s u + (s - 1) / 2). float64."""
    K = check_array("K", K, (3, 3), "fiu").astype(np.float64)
    out = K.copy()
    out[0, :2] *= sx
    out[1, 1] *= sy
    out[0, 2] = sx * K[0, 2] + (sx - 1) / 2.0
    out[1, 2] = sy * K[1, 2] + (sy - 1) / 2.0
    return out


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
    K: np.ndarray, depth: np.ndarray, mask: np.ndarray | None = None, origin: tuple[int, int] = (0, 0)
) -> tuple[np.ndarray, np.ndarray]:
    """Point cloud of a metric depth image, or of a crop of one.

    Args:
        K: 3x3 intrinsics.
        depth: H x W float depth in metres, 0 where there is no measurement.
        mask: optional H x W bool; only pixels inside it (and with depth > 0) are used.
        origin: (u0, v0), the camera image's pixel at ``depth[0, 0]`` (a crop's top-left corner; integers).
    Returns:
        (points_cam N x 3 float64, pixel indices N x 2 as (row v, column u) int64 in the camera's image).
    """
    depth = check_array("depth", depth, (None, None), "fiu")
    valid = np.isfinite(depth) & (depth > 0)
    if mask is not None:
        mask = check_array("mask", mask, depth.shape, "b")
        valid &= mask
    v, u = np.nonzero(valid)
    z = depth[v, u]
    u, v = u + int(origin[0]), v + int(origin[1])
    pts = backproject(K, np.stack([u, v], axis=1).astype(np.float64), z)
    return pts, np.stack([v, u], axis=1)


@dataclass(frozen=True)
class DepthSampler:
    """Every ``stride``-th pixel (rows and columns from 0) of a camera's images, with their rays computed once,
    to take many depth images' points at the same pixels.

    Attributes:
        rays: (h, w, 3) camera-frame ray directions with z = 1 of the sampled pixels (skew included).
        rows, cols: the slices selecting the sampled pixels of an H x W image.
    """

    rays: np.ndarray
    rows: slice
    cols: slice

    @classmethod
    def of(cls, K: np.ndarray, width: int, height: int, stride: int = 1) -> "DepthSampler":
        """The sampler of ``width`` x ``height`` images under intrinsics K (3x3), every ``stride`` >= 1 pixels."""
        K = check_array("K", K, (3, 3), "fiu", finite=True)
        if int(stride) != stride or stride < 1:
            raise BadInputError("pixel stride", f"must be a whole number >= 1, got {stride}")
        rows, cols = slice(0, int(height), int(stride)), slice(0, int(width), int(stride))
        v, u = np.mgrid[rows, cols]
        return cls(pixel_rays(K, np.stack([u, v], axis=-1)), rows, cols)

    @classmethod
    def of_camera(cls, camera: Camera, stride: int = 1) -> "DepthSampler":
        """The sampler of ``camera``'s images (its K and size)."""
        return cls.of(camera.K, camera.width, camera.height, stride)

    def points(self, depth: np.ndarray) -> np.ndarray:
        """Camera-frame points (N x 3 float64, m) of the sampled pixels of ``depth`` (H x W metres) that have
        a depth (finite, > 0), row by row: the points ``depth_to_points`` gives for those pixels."""
        z = check_array("depth", depth, (None, None), "fiu")[self.rows, self.cols]
        if z.shape != self.rays.shape[:2]:
            raise BadInputError("depth", f"a {depth.shape[1]} x {depth.shape[0]} image gives {z.shape[1]} x {z.shape[0]} "
                                         f"samples, the sampler's image {self.rays.shape[1]} x {self.rays.shape[0]}")
        ok = np.isfinite(z) & (z > 0)
        return self.rays[ok] * z[ok, None].astype(np.float64)


def points_to_depth(K: np.ndarray, points_cam: np.ndarray, width: int, height: int) -> np.ndarray:
    """Depth image (height x width float32 metres, 0 = empty) of camera-frame points, nearest point per pixel
    (width before height, as a Camera and the renderer take them).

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
