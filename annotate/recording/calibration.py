"""The cameras of a recording and how depth reaches the colour camera: the colour camera (a camera file or
the colour camera_info), ``T_color_from_depth`` (``--extrinsic``, a RealSense file's stream extrinsics, or
tf between the two camera_info frames), whether depth is reprojected, and which clock pairs the frames."""

from __future__ import annotations

import numpy as np

from ycbvideo.errors import BadInputError
from ycbvideo.formats.camera_files import load_camera
from ycbvideo.geometry.camera import Camera

from . import bag_messages as bm
from .config import RecordingConfig
from .rgbd_sync import read_extrinsic
from .scan import Scan
from .streams import Streams


def _extrinsic(config: RecordingConfig, scan: Scan, s: Streams, where: str) -> tuple[np.ndarray | None, str]:
    """(T_color_from_depth or None, where it came from)."""
    if config.extrinsic is not None:
        return read_extrinsic(config.extrinsic), f"--extrinsic {config.extrinsic}"
    if s.layout == "realsense":
        c_pre, d_pre = s.color[: -len("/image/data")], s.depth[: -len("/image/data")]
        if c_pre in scan.realsense_tf and d_pre in scan.realsense_tf:
            (ref_c, T_ref_from_color), (ref_d, T_ref_from_depth) = scan.realsense_tf[c_pre], scan.realsense_tf[d_pre]
            if ref_c == ref_d:
                return np.linalg.inv(T_ref_from_color) @ T_ref_from_depth, f"{where}: the streams' tf/{ref_c} extrinsics"
    color_frame, depth_frame = scan.color.camera_frame(), scan.depth.camera_frame()
    if color_frame and depth_frame:
        if color_frame == depth_frame:
            return np.eye(4), f"both camera_info in the frame {color_frame}"
        T = bm.chain_transform(scan.tf, color_frame, depth_frame)
        if T is not None:
            return T, f"{where}: tf ({depth_frame} -> {color_frame})"
    return None, ""


def plan_alignment(config: RecordingConfig, scan: Scan, s: Streams, color_cam: Camera, where: str
                   ) -> tuple[Camera | None, np.ndarray | None, str]:
    """(depth camera, T_color_from_depth, description); camera None: depth written as it is.
    BadInputError naming the recording ``where`` where depth has no camera_info or no extrinsic to the
    colour camera (and is not declared aligned)."""
    if config.depth_aligned:
        return None, None, "as recorded (--depth-aligned: already in the colour camera)"
    depth_cam = scan.depth.camera("depth", where, ", so it cannot be aligned to colour: if it is already in the colour "
                                                  "camera (e.g. aligned_depth_to_color), pass --depth-aligned")
    T, source = _extrinsic(config, scan, s, where)
    same_camera = depth_cam.K.tolist() == color_cam.K.tolist() and (depth_cam.width, depth_cam.height) == (color_cam.width, color_cam.height)
    if T is None:
        raise BadInputError(where, f"no extrinsic between the depth camera ({depth_cam.name or s.depth}) and the colour camera "
                                   f"({color_cam.name or s.color}) in the recording (no tf between their frames): pass "
                                   "--extrinsic FILE (T_color_from_depth), or --depth-aligned if depth is already in the colour camera")
    if same_camera and np.allclose(T, np.eye(4), atol=1e-9):
        return None, T, f"as recorded (already in the colour camera: {source})"
    return depth_cam, T, f"reprojected into the colour camera (T_color_from_depth from {source})"


def color_camera(config: RecordingConfig, scan: Scan, where: str) -> Camera:
    """The colour camera: ``config.camera``'s file, else the colour stream's camera_info (BadInputError
    naming the recording ``where`` where it has none)."""
    if config.camera is not None:
        return load_camera(config.camera)
    return scan.color.camera("colour", where, ": pass --camera FILE")


def pairing_stamps(config: RecordingConfig, scan: Scan) -> tuple[list[int], list[int], str]:
    """(colour times, depth times, which clock) the frames are paired by, ns: the header stamps, or the
    bag times with ``--stamp bag`` or where either stream's header stamps are all 0."""
    if config.stamp == "bag":
        return scan.color.bag_ns, scan.depth.bag_ns, "bag (recording time)"
    if not any(scan.color.stamps_ns) or not any(scan.depth.stamps_ns):
        return scan.color.bag_ns, scan.depth.bag_ns, "bag (recording time: the header stamps are 0)"
    return scan.color.stamps_ns, scan.depth.stamps_ns, "header (sensor time)"
