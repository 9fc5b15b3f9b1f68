"""How ``ycbv import-recording`` reads a recording: the options of the command as one checked record."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ycbvideo.errors import BadInputError
from ycbvideo.formats.native import DEFAULT_FACTOR_DEPTH


@dataclass(frozen=True)
class RecordingConfig:
    """How to read a recording.

    Attributes:
        color_topic, depth_topic: the image topics; None: found in the recording (an error lists the
            candidates where there is more than one).
        tolerance_s: the largest colour-depth time difference of a pair, seconds.
        stamp: "header" (the messages' header stamps, the sensor time; the bag's receive time where
            they are all 0) or "bag" (the time each message was recorded).
        factor_depth: depth PNG units per metre written (10000: YCB-Video's 0.1 mm; 1000: mm, which
            keeps depth beyond 6.55 m).
        camera: a camera file (any format ycbvideo.formats.camera_files.load_camera reads) for the colour camera,
            instead of the recording's camera_info.
        extrinsic: a JSON file with ``T_color_from_depth`` (4x4, metres), instead of the recording's.
        depth_aligned: the depth is already in the colour camera (same pixels): written as it is.
    """

    color_topic: str | None = None
    depth_topic: str | None = None
    tolerance_s: float = 0.015
    stamp: str = "header"
    factor_depth: float = DEFAULT_FACTOR_DEPTH
    camera: str | None = None
    extrinsic: str | None = None
    depth_aligned: bool = False

    def __post_init__(self) -> None:
        if self.stamp not in ("header", "bag"):
            raise BadInputError("--stamp", f"expected 'header' or 'bag', got {self.stamp!r}")
        if not (np.isfinite(self.tolerance_s) and self.tolerance_s >= 0):
            raise BadInputError("--tolerance-ms", f"must be >= 0, got {self.tolerance_s * 1000:g}")
        if not (np.isfinite(self.factor_depth) and self.factor_depth > 0):
            raise BadInputError("--factor-depth", f"must be positive, got {self.factor_depth}")
        if self.depth_aligned and self.extrinsic is not None:
            raise BadInputError("--depth-aligned", "give either --depth-aligned or --extrinsic, not both")
