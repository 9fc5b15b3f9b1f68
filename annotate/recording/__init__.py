"""A recorded RGB-D stream (ROS 1 bag, ROS 2 bag or MCAP file, RealSense .bag) -> a video folder that
``ycbv annotate`` reads (annotate/video.py): ``FFFFFF-color.png`` (RGB), ``FFFFFF-depth.png`` (uint16,
metres x factor_depth, in the colour camera), ``camera.json`` (the colour camera and factor_depth) and
``import_recording.json`` (what was read, paired, dropped and how depth was aligned).

The steps, each in its module (a module imports only those before it in this list):

0. ``config``: the options (``RecordingConfig``); ``reader``: the recording opened with ``rosbags``
   (pure Python; ``pip install 'ycbv[recording]'``) and its messages; ``bag_messages``: a message as
   arrays (images in every encoding and transport, camera_info, transforms); ``rgbd_sync``: the maths of
   two streams made one (pairing by time, depth moved into another camera, the extrinsic file);
1. ``streams``: the colour and depth image topics (given, or found: one colour and one depth image stream,
   each raw or through image_transport's ``compressed`` / ``compressedDepth`` transport, known by the
   message type and its encoding or format (bag_messages.image_kind), not by the name; where one stream
   is recorded in several transports the raw one is read and a note says so; RealSense's
   ``/device_0/sensor_S/Color_0/image/data`` layout is recognised), each with its ``camera_info``
   (``X/camera_info`` beside a ROS image topic ``X/image_raw`` and its transports
   ``X/image_raw/<transport>``, ``.../info/camera_info`` in a RealSense file);
2. ``scan``: one pass over the streams' stamps, camera_info, the transforms and depth units;
3. ``calibration``: the colour camera, and how depth reaches it: where depth and colour come from
   different cameras, depth is reprojected into the colour camera (``rgbd_sync.register_depth``) with
   ``T_color_from_depth`` from the recording (``/tf_static`` / ``/tf`` between the two camera_info frames;
   a RealSense file's per-stream extrinsics) or from ``--extrinsic``; without an extrinsic the depth must
   be declared already aligned (``--depth-aligned``). Lens distortion is not undone: the frames are taken
   as rectified, as the annotation does;
4. pairing (``rgbd_sync.pair_by_time``): each colour frame with the depth frame nearest in time, one to
   one, within a tolerance; frames without a partner are dropped and counted;
5. ``frames``: a frame pair decoded, checked, aligned and written; ``importer``: the steps in order.

Nothing is written (camera.json included) before these steps pass and the first frame pair decodes
into the colour camera. Frames are numbered from 000001 in colour-time order and written atomically; a
rerun skips the frames already written.
"""

from .calibration import color_camera, pairing_stamps, plan_alignment
from .config import RecordingConfig
from .importer import RECORD_FILE, RecordingImport, import_recording
from .rgbd_sync import pair_by_time, read_extrinsic, register_depth
from .scan import TF_TYPES, Scan, StreamScan, scan_recording
from .streams import IMAGE_TYPES, INFO_TYPE, REALSENSE_IMAGE, Streams, find_streams, stream_base

__all__ = ["IMAGE_TYPES", "INFO_TYPE", "REALSENSE_IMAGE", "RECORD_FILE", "TF_TYPES", "RecordingConfig", "RecordingImport",
           "Scan", "StreamScan", "Streams", "color_camera", "find_streams", "import_recording", "pair_by_time",
           "pairing_stamps", "plan_alignment", "read_extrinsic", "register_depth", "scan_recording", "stream_base"]
