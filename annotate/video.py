"""The input of ``ycbv annotate``: a folder of RGB-D frames in YCB-Video naming.

``FFFFFF-color.png`` and ``FFFFFF-depth.png`` per frame (16-bit depth, metres x factor_depth). The camera
is read once, here, into one :class:`~ycbvideo.geometry.camera.Camera` that every stage gets: its
intrinsics and image size from, in order, an explicit camera file (any format
:func:`ycbvideo.formats.camera_files.load_camera` reads), ``camera.json`` in the folder, the first frame's
``-meta.mat`` (with the first colour image's size); its ``factor_depth`` (PNG units per metre) from, in
order, the explicit factor (``--depth-scale``), the explicit camera file's ``factor_depth`` /
``depth_scale``, ``camera.json`` in the folder, the first meta, 10000 (YCB-Video's 0.1 mm). Where the
factor came from is kept (``factor_source``) for reports and unit errors; a file is read only where an
earlier one leaves something open.
"""

from __future__ import annotations

import re
import struct
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ycbvideo.errors import BadInputError, MissingFileError
from ycbvideo.validate import existing_file
from ycbvideo.formats.camera_files import load_camera
from ycbvideo.formats.frame import Frame
from ycbvideo.formats.native import DEFAULT_FACTOR_DEPTH, frame_file, read_color, read_depth, read_meta
from ycbvideo.geometry.camera import Camera

_COLOR = re.compile(r"^(\d{6})-color\.png$")


@dataclass(frozen=True)
class VideoInput:
    """An RGB-D video on disk.

    Attributes:
        folder: the frames' folder.
        frame_ids: ``"000001"``, ... in order (frames with both colour and depth).
        camera: the colour camera: intrinsics, image size and the depth factor the depth PNGs are read with
            (``camera.factor_depth``, always set; see :func:`video_camera`).
        video_id: the folder's name where it is a 4-digit video id, else "0000".
        factor_source: where the depth factor came from (e.g. "--depth-scale", "cam.json: factor_depth").
    """

    folder: Path
    frame_ids: tuple[str, ...]
    camera: Camera
    video_id: str
    factor_source: str = "default"

    @property
    def factor_depth(self) -> float:
        """Depth PNG value per metre (the camera's)."""
        return self.camera.factor_depth

    def prefix(self, frame_id: str) -> Path:
        return self.folder / frame_id

    def depth(self, frame_id: str) -> np.ndarray:
        """H x W float32 metres."""
        return read_depth(frame_file(self.prefix(frame_id), "depth.png"), self.factor_depth)

    def rgb(self, frame_id: str) -> np.ndarray:
        """H x W x 3 uint8 RGB."""
        return read_color(frame_file(self.prefix(frame_id), "color.png"))[0]

    def frame(self, frame_id: str) -> Frame:
        """Frame ``frame_id`` ("000001") as a Frame with rgb, depth (metres), K and factor_depth (no label
        or objects; ``key`` = ``frame_id``). Raises MissingFileError for a frame the folder does not hold,
        BadInputError where colour and depth differ in size."""
        if frame_id not in self.frame_ids:
            raise MissingFileError(frame_file(self.prefix(frame_id), "color.png"), "no such frame in the video")
        rgb, depth = self.rgb(frame_id), self.depth(frame_id)
        if depth.shape != rgb.shape[:2]:
            raise BadInputError(frame_file(self.prefix(frame_id), "depth.png"),
                                f"depth is {depth.shape[1]}x{depth.shape[0]} but colour is {rgb.shape[1]}x{rgb.shape[0]}")
        return Frame(rgb=rgb, depth=depth, label=None, K=self.camera.K, factor_depth=self.factor_depth, key=frame_id)


def parse_depth_scale(value: str | float) -> float:
    """``--depth-scale``: depth PNG units per metre, as a number (10000, 1000) or a unit word: "0.1mm"
    (10000), "mm" (1000), "cm" (100), "m" (1). BadInputError for anything else."""
    words = {"0.1mm": 10000.0, "100um": 10000.0, "mm": 1000.0, "cm": 100.0, "m": 1.0}
    text = str(value).strip().lower()
    if text in words:
        return words[text]
    try:
        f = float(text)
    except ValueError:
        raise BadInputError("--depth-scale", f"expected depth PNG units per metre (e.g. 10000, 1000) or mm/0.1mm/cm/m, "
                                             f"got {value!r}") from None
    if not np.isfinite(f) or f <= 0:
        raise BadInputError("--depth-scale", f"must be positive, got {value!r}")
    return f


def video_camera(folder: Path, first_frame: str, camera: str | Path | None = None,
                 factor_depth: float | None = None) -> tuple[Camera, str]:
    """(the video's camera with its ``factor_depth`` set, where that factor came from), each file read at
    most once and only where needed (the order is the module doc's). ``folder``: the video folder;
    ``first_frame``: its first frame's id, whose meta.mat and colour size stand in for a camera file."""
    first_meta = frame_file(folder / first_frame, "meta.mat")
    cam_json = folder / "camera.json"
    meta: dict | None = None
    if camera is not None:
        cam, source = load_camera(camera), f"{camera}: factor_depth/depth_scale"
    elif cam_json.is_file():
        cam, source = load_camera(cam_json), f"{cam_json}: factor_depth/depth_scale"
    elif first_meta.is_file():
        meta = read_meta(first_meta, vertmap=False)
        w, h = png_header(frame_file(folder / first_frame, "color.png"))[:2]
        cam, source = Camera.from_K(meta["intrinsic_matrix"], w, h, "meta"), ""
    else:
        raise BadInputError(folder, "no intrinsics: pass --camera FILE, or put camera.json or a -meta.mat beside the frames")
    if factor_depth is not None:
        factor, source = factor_depth, "--depth-scale"
    elif cam.factor_depth is not None:
        factor = cam.factor_depth  # the file the intrinsics came from states it
    else:
        factor = None
        if camera is not None and cam_json.is_file():
            factor, source = load_camera(cam_json).factor_depth, f"{cam_json}: factor_depth/depth_scale"
        if factor is None and first_meta.is_file():
            meta = meta if meta is not None else read_meta(first_meta, vertmap=False)
            factor, source = float(meta["factor_depth"]), f"{first_meta}: factor_depth"
        if factor is None:
            factor, source = DEFAULT_FACTOR_DEPTH, "the default (YCB-Video's 10000 units per metre, 0.1 mm)"
    if not np.isfinite(factor) or factor <= 0:
        raise BadInputError(source, f"depth factor must be positive, got {factor}")
    return replace(cam, factor_depth=float(factor)), source


def open_video(folder: str | Path, camera: str | Path | None = None, factor_depth: float | None = None) -> VideoInput:
    """Index a video folder and read its camera (:func:`video_camera`); errors name the folder or the frame
    that is missing something.

    ``factor_depth`` (depth PNG units per metre) overrides every file; ``camera`` is a camera file
    whose own depth factor, where it states one, overrides the folder's camera.json and meta."""
    folder = Path(folder)
    if not folder.is_dir():
        raise MissingFileError(folder, "video folder does not exist")
    ids = sorted(m.group(1) for p in folder.iterdir() if (m := _COLOR.match(p.name)))
    if not ids:
        raise BadInputError(folder, "no frames (FFFFFF-color.png) in the video folder")
    for f in ids:
        if not frame_file(folder / f, "depth.png").is_file():
            raise MissingFileError(frame_file(folder / f, "depth.png"), "frame has colour but no depth")
    cam, source = video_camera(folder, ids[0], camera, factor_depth)
    video_id = folder.name if folder.name.isdigit() and len(folder.name) == 4 else "0000"
    return VideoInput(folder, tuple(ids), cam, video_id, source)


#: PNG colour types: 0 grey, 2 RGB, 6 RGBA (the PNG specification's IHDR field).
_PNG_GREY, _PNG_RGB, _PNG_RGBA = 0, 2, 6


def png_header(path: Path) -> tuple[int, int, int, int]:
    """(width, height, bit depth, colour type) of a PNG from its IHDR chunk, after checking without decoding
    that the file starts with the PNG signature and IHDR and ends with the IEND chunk (a truncated file does
    not). BadInputError naming the file otherwise, MissingFileError where it does not exist."""
    existing_file(path)
    with path.open("rb") as f:
        head = f.read(26)
        size = f.seek(0, 2)
        f.seek(max(size - 12, 0))
        tail = f.read(12)
    if len(head) < 26 or head[:8] != b"\x89PNG\r\n\x1a\n" or head[12:16] != b"IHDR":
        raise BadInputError(path, "not a PNG file")
    if len(tail) < 12 or tail[4:8] != b"IEND":
        raise BadInputError(path, "truncated PNG (no IEND chunk at the end)")
    w, h = struct.unpack(">II", head[16:24])
    if w == 0 or h == 0:
        raise BadInputError(path, f"PNG of size {w} x {h}")
    return w, h, head[24], head[25]


def check_frames(video: VideoInput) -> None:
    """Check every frame's files before anything is written: colour an 8-bit RGB or RGBA PNG and depth a 16-bit
    one-channel PNG, both of the camera's image size, both whole (every chunk's CRC, IEND last, the image data's
    zlib stream complete and of the right size: :func:`ycbvideo.formats.native.png_problem`; no pixels decoded).
    BadInputError naming the first file that is wrong."""
    from ycbvideo.formats.native import png_problem

    cam = video.camera
    for f in video.frame_ids:
        color, depth = frame_file(video.prefix(f), "color.png"), frame_file(video.prefix(f), "depth.png")
        for path in (color, depth):
            problem = png_problem(existing_file(path).read_bytes(), inflate=True)
            if problem:
                raise BadInputError(path, problem)
        cw, ch, cbits, ctype = png_header(color)
        if cbits != 8 or ctype not in (_PNG_RGB, _PNG_RGBA):
            raise BadInputError(color, f"colour must be an 8-bit RGB or RGBA PNG, got bit depth {cbits}, colour type {ctype}")
        dw, dh, dbits, dtype = png_header(depth)
        if dbits != 16 or dtype != _PNG_GREY:
            raise BadInputError(depth, f"depth must be a 16-bit one-channel PNG (metres x factor_depth), got bit depth "
                                       f"{dbits}, colour type {dtype}")
        if (dw, dh) != (cw, ch):
            raise BadInputError(depth, f"depth is {dw}x{dh} but colour is {cw}x{ch}")
        if (cw, ch) != (cam.width, cam.height):
            raise BadInputError(color, f"the frame is {cw}x{ch} but the camera ({cam.name or 'camera file'}) says "
                                       f"{cam.width}x{cam.height}: give the camera file of these frames")
