"""``image_sets/``: classes.txt, and frame lists such as train.txt, val.txt, keyframe.txt.

Frame lists hold one key per line: ``NNNN/FFFFFF`` (video / frame, real frames numbered from 1), or
``data_syn/FFFFFF`` for a synthetic frame (ycbv's own lists of held-out synthetic frames).
"""

from __future__ import annotations

import re
from pathlib import Path

from .atomic import write_text_atomic
from .classes import default_objects
from .errors import BadInputError, MissingFileError
from .objects import ObjectSet, read_classes_txt

KEY_PATTERN = re.compile(r"^(\d{4})/(\d{6})$")
SYN_KEY_PATTERN = re.compile(r"^data_syn/(\d{6})$")


def parse_key(key: str, where: str = "key") -> tuple[int, int]:
    """``"0048/000001"`` -> (48, 1); raises BadInputError for another form."""
    m = KEY_PATTERN.match(key.strip())
    if not m:
        raise BadInputError(where, f"expected a key 'NNNN/FFFFFF', got {key!r}")
    return int(m.group(1)), int(m.group(2))


def check_list_key(key: str, where: str = "key") -> str:
    """``key`` stripped, where it is a real-video or a data_syn key; BadInputError otherwise."""
    k = key.strip()
    if not (KEY_PATTERN.match(k) or SYN_KEY_PATTERN.match(k)):
        raise BadInputError(where, f"expected a key 'NNNN/FFFFFF' or 'data_syn/FFFFFF', got {key!r}")
    return k


def make_key(video: int, frame: int) -> str:
    """(48, 1) -> ``"0048/000001"``."""
    return f"{video:04d}/{frame:06d}"


def read_frame_list(path: str | Path) -> list[str]:
    """Read a frame list (train.txt, keyframe.txt, ...): keys in file order; blank lines ignored."""
    path = Path(path)
    if not path.is_file():
        raise MissingFileError(path)
    keys = []
    for lineno, line in enumerate(path.read_text().splitlines(), 1):
        if line.strip():
            keys.append(check_list_key(line, f"{path}:{lineno}"))
    return keys


def write_frame_list(path: str | Path, keys: list[str]) -> None:
    """Write keys one per line (atomically)."""
    for k in keys:
        check_list_key(k, str(path))
    write_text_atomic(path, "".join(f"{k}\n" for k in keys))


def read_classes(path: str | Path) -> list[str]:
    """Read classes.txt: the object names, one per line (ids are line numbers from 1)."""
    return read_classes_txt(path)


def write_classes(path: str | Path, objects: ObjectSet | None = None) -> None:
    """Write classes.txt for ``objects`` (default: the 21 YCB-Video classes), one name per line.

    classes.txt numbers objects by line, so ``objects`` must have ids 1..N; BadInputError otherwise.
    """
    objects = objects or default_objects()
    if objects.ids != list(range(1, len(objects) + 1)):
        raise BadInputError(path, f"classes.txt numbers objects by line: ids must be 1..{len(objects)}, got {objects.ids}")
    write_text_atomic(path, "".join(f"{n}\n" for n in objects.names))
