"""``ycbv import-recording``: a recorded RGB-D stream (ROS 1 bag, ROS 2 bag or MCAP file, RealSense .bag) ->
a video folder that ``ycbv annotate`` reads. The face of the package: every public name lives in a module below."""

from .importer import (IMAGE_TYPES, INFO_TYPE, REALSENSE_IMAGE, RECORD_FILE, TF_TYPES, RecordingConfig, RecordingImport,
                       Streams, find_streams, import_recording, stream_base)

__all__ = ["IMAGE_TYPES", "INFO_TYPE", "REALSENSE_IMAGE", "RECORD_FILE", "TF_TYPES", "RecordingConfig", "RecordingImport",
           "Streams", "find_streams", "import_recording", "stream_base"]
