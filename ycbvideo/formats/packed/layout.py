"""The packed layout: names and constants the writer (``writer``) and the reader (``reader``) share.

Layout of the output folder OUT:

- ``shard_00000.h5``, ...: consecutive frames in key order (real videos, then data_syn),
  ``frames_per_shard`` per shard (the last one fewer);
- ``models``: the source's models/ folder, linked or copied (or only its path recorded in the index);
- ``index.json``, written last: format and version, the config and package versions, each shard's keys
  (a key's row in its shard is its position in that list), the ``image_sets/*.txt`` lists, the models.

A shard (HDF5 file), n frames holding m objects in all:

- attrs ``format``, ``version``, ``compression``, ``vertmap`` (whether vertmaps were packed);
- ``frames/`` one row per frame: ``key`` (n,) str; ``size`` (n, 2) int32 (H, W); ``row`` (n,) int32,
  the frame's row in ``images/HxW``; ``K`` (n, 3, 3) f8; ``factor_depth`` (n,) f8;
  ``T_cam_from_world`` (n, 3, 4) f8 (meta ``rotation_translation_matrix``, NaN where absent);
  ``has_depth``, ``has_label``, ``has_background``, ``has_camera``, ``has_center``, ``has_vertmap``
  (n,) bool; ``object_start`` (n + 1,) int64: frame i's objects are rows
  ``object_start[i]:object_start[i + 1]`` of
- ``objects/``: ``class_id`` (m,) uint8 (1-based); ``pose`` (m, 3, 4) f8 ``T_cam_from_obj`` (meta
  ``poses``); ``box`` (m, 4) f8 (x1, y1, x2, y2) from box.txt, NaN where the frame has none;
  ``center`` (m, 2) f8 (meta ``center``, pixels);
- ``images/HxW/``: ``rgb`` (k, H, W, 3) uint8; ``depth`` (k, H, W) uint16, metres x factor_depth
  exactly as the PNG stores it; ``label`` (k, H, W) uint8; ``background`` (k, H, W) uint8, 1 where
  the data_syn RGBA alpha marks background (only where some frame has one); ``vertmap``
  (k, H, W, 3) float32 (only when packing vertmaps). One chunk per frame (``chunks=(1, H, W[, 3])``),
  byte-shuffled and compressed (gzip level 4 or lzf; or stored uncompressed) and with a fletcher32 checksum, so that a damaged
  chunk is an error when read, never wrong pixels.

Frames of different sizes are grouped by size inside a shard (one ``images/HxW`` group per size:
YCB-Video has only 480 x 640, so one group) rather than stored as one dataset per frame: a few
large datasets keep HDF5's metadata small, and a frame is still one chunk read. Rows of a frame that
lacks an image (no depth, no label, no background) are left unwritten (no space, zeros) and its
``has_*`` flag is False.
"""

from __future__ import annotations

import re

PACK_FORMAT = "ycbv-pack"
PACK_VERSION = 1
INDEX_NAME = "index.json"
SHARD_PATTERN = re.compile(r"^shard_(\d{5,})\.h5$")
COMPRESSIONS = ("gzip", "lzf", "none")
MODELS_MODES = ("link", "copy", "record")
GZIP_LEVEL = 4
#: Per-frame boolean flags in ``frames/``.
FLAGS = ("has_depth", "has_label", "has_background", "has_camera", "has_center", "has_vertmap")


def shard_name(i: int) -> str:
    """File name of shard ``i``: ``shard_00000.h5``."""
    return f"shard_{i:05d}.h5"
