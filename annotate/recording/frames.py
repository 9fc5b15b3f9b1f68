"""Writing a frame pair: the colour and depth messages decoded (bag_messages), their sizes checked against
their cameras, depth reprojected into the colour camera where it comes from another one (rgbd_sync), and
the two PNGs of the YCB-Video layout written (``FFFFFF-color.png``, ``FFFFFF-depth.png``), each atomically."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ycbvideo.errors import BadInputError
from ycbvideo.formats.native import frame_file, write_color, write_depth
from ycbvideo.geometry.camera import Camera

from . import bag_messages as bm
from .rgbd_sync import register_depth
from .streams import Streams


def _check_size(image: np.ndarray, camera: Camera, where: str, says: str) -> None:
    """BadInputError naming ``where`` (the recording and topic) where ``image`` (H x W or H x W x C) is
    not ``camera``'s size; ``says`` names the camera ("the colour camera is", "its camera_info says")."""
    if image.shape[:2] != (camera.height, camera.width):
        raise BadInputError(where, f"image is {image.shape[1]}x{image.shape[0]} but {says} {camera.width}x{camera.height}")


@dataclass(frozen=True)
class FrameWriter:
    """How each frame pair is written: into the colour camera (with the factor_depth written), depth
    reprojected from ``depth_cam`` by ``T_color_from_depth`` (None: written as it is), read in the
    recording's depth units, depth beyond ``limit_m`` set to 0; ``streams`` and ``where`` name the topics
    and the recording in errors."""

    camera: Camera
    depth_cam: Camera | None
    T_color_from_depth: np.ndarray | None
    depth_units_m: float | None
    streams: Streams
    limit_m: float
    where: str

    def frame(self, color_msg: Any, depth_msg: Any) -> tuple[np.ndarray, np.ndarray, int]:
        """One frame pair decoded and checked: (H x W x 3 uint8 RGB, H x W float32 depth in metres in
        the colour camera with the pixels beyond ``limit_m`` set to 0, how many those were);
        BadInputError naming the topic where a message cannot be decoded or has the wrong size."""
        color_where, depth_where = f"{self.where}: {self.streams.color}", f"{self.where}: {self.streams.depth}"
        rgb = bm.color_image(color_msg, color_where)
        depth = bm.depth_image(depth_msg, depth_where, self.depth_units_m)
        _check_size(rgb, self.camera, color_where, "the colour camera is")
        if self.depth_cam is not None:
            _check_size(depth, self.depth_cam, depth_where, "its camera_info says")
            depth = register_depth(depth, self.depth_cam, self.camera, self.T_color_from_depth)
        elif depth.shape != rgb.shape[:2]:
            raise BadInputError(depth_where, f"depth is {depth.shape[1]}x{depth.shape[0]} but colour is "
                                             f"{rgb.shape[1]}x{rgb.shape[0]}: it is not aligned to colour")
        beyond = depth > self.limit_m
        return rgb, np.where(beyond, 0.0, depth).astype(np.float32), int(beyond.sum())

    def write(self, prefix: Path, color_msg: Any, depth_msg: Any) -> int:
        """Write one frame pair (depth aligned to colour) as ``prefix``-color.png and -depth.png; returns
        the depth pixels beyond ``limit_m`` set to 0."""
        rgb, depth, beyond = self.frame(color_msg, depth_msg)
        write_color(frame_file(prefix, "color.png"), rgb)
        write_depth(frame_file(prefix, "depth.png"), depth, self.camera.factor_depth)
        return beyond

    def is_written(self, prefix: Path) -> bool:
        """Whether both PNGs of the frame ``prefix`` exist (written by an earlier run)."""
        return frame_file(prefix, "color.png").is_file() and frame_file(prefix, "depth.png").is_file()
