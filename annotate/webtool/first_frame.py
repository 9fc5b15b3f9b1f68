"""The frame the pose tool shows, and the objects a video folder names.

A video folder holds YCB-Video named frames ``FFFFFF-color.png`` and ``FFFFFF-depth.png`` (16-bit,
metres x factor_depth); intrinsics and depth factor come as :func:`annotate.video.open_video` finds them
(an explicit camera file, the folder's ``camera.json``, the first frame's ``-meta.mat``).
"""

from __future__ import annotations

from pathlib import Path

from ycbvideo.errors import BadInputError
from ycbvideo.formats.frame import Frame

from ..video import open_video


def read_rgbd_frame(video: str | Path, frame: int = 1, camera: str | Path | None = None,
                    factor_depth: float | None = None) -> Frame:
    """Frame number ``frame`` of a video folder as a Frame with rgb, depth (metres), K and factor_depth
    (no label or objects; ``key`` is the six-digit frame name, e.g. "000001"). Raises MissingFileError /
    BadInputError naming the file that is missing or wrong."""
    if int(frame) < 0:
        raise BadInputError("frame", f"frame numbers are non-negative, got {frame}")
    return open_video(video, camera, factor_depth).frame(f"{int(frame):06d}")


def read_object_list(video: str | Path) -> list[str]:
    """The objects in the folder's ``objects.txt`` (one model name a line; a name repeated for several
    copies), as instance keys ("my_cup", "my_cup#1"), or [] where there is none."""
    from ycbvideo.formats.frame import instance_key

    path = Path(video) / "objects.txt"
    if not path.is_file():
        return []
    seen: dict[str, int] = {}
    out = []
    for name in (line.strip() for line in path.read_text(encoding="utf-8").splitlines()):
        if name:
            out.append(name if "#" in name else instance_key(name, seen.get(name, 0)))
            seen[name] = seen.get(name, 0) + 1
    return out
