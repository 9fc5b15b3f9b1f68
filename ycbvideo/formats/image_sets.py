"""``image_sets/``: classes.txt, and frame lists such as train.txt, val.txt, keyframe.txt.

Frame lists hold one key per line: ``NNNN/FFFFFF`` (video / frame, real frames numbered from 1), or
``data_syn/FFFFFF`` for a synthetic frame (ycbv's own lists of held-out synthetic frames). Lists as
DenseFusion, PVN3D and FFB6D keep them (``dataset_config/train_data_list.txt``, ``test_data_list.txt``:
paths under the dataset root, ``data/0048/000001`` and ``data_syn/000000``) are read too: a
``data/NNNN/FFFFFF`` line is the key ``NNNN/FFFFFF``. ``write_frame_list(..., style="densefusion")``
writes that form.
"""

from __future__ import annotations

import re
from pathlib import Path

from ycbvideo.atomic import write_text_atomic
from ycbvideo.errors import BadInputError
from ycbvideo.validate import existing_file
from ycbvideo.models.classes import default_objects
from ycbvideo.models.objects import ObjectSet, read_classes_txt

KEY_PATTERN = re.compile(r"^(\d{4})/(\d{6})$")
SYN_KEY_PATTERN = re.compile(r"^data_syn/(\d{6})$")
DATA_PREFIX = "data/"  # DenseFusion / PVN3D / FFB6D lists: paths under the root, data/NNNN/FFFFFF
LIST_STYLES = ("ycbv", "densefusion")


def parse_key(key: str, where: str = "key") -> tuple[int, int]:
    """``"0048/000001"`` (or DenseFusion's ``"data/0048/000001"``) -> (48, 1); BadInputError otherwise."""
    k = key.strip()
    m = KEY_PATTERN.match(k[len(DATA_PREFIX):] if k.startswith(DATA_PREFIX) else k)
    if not m:
        raise BadInputError(where, f"expected a key 'NNNN/FFFFFF' (or 'data/NNNN/FFFFFF'), got {key!r}")
    return int(m.group(1)), int(m.group(2))


def check_list_key(key: str, where: str = "key") -> str:
    """The key of a frame-list line in ycbv's form: ``NNNN/FFFFFF`` (also from DenseFusion's
    ``data/NNNN/FFFFFF``) or ``data_syn/FFFFFF``; BadInputError for anything else."""
    k = key.strip()
    real = k[len(DATA_PREFIX):] if k.startswith(DATA_PREFIX) else k
    if KEY_PATTERN.match(real):
        return real
    if SYN_KEY_PATTERN.match(k):
        return k
    raise BadInputError(where, f"expected a key 'NNNN/FFFFFF', 'data/NNNN/FFFFFF' or 'data_syn/FFFFFF', got {key!r}")


def list_line(key: str, style: str = "ycbv") -> str:
    """A key as a frame-list line: ycbv's ``NNNN/FFFFFF``, or ``data/NNNN/FFFFFF`` for ``style``
    "densefusion" (the path under the root that DenseFusion, PVN3D and FFB6D lists hold);
    ``data_syn/FFFFFF`` is the same in both."""
    if style not in LIST_STYLES:
        raise BadInputError("frame list style", f"expected one of {', '.join(LIST_STYLES)}, got {style!r}")
    k = check_list_key(key)
    return DATA_PREFIX + k if style == "densefusion" and KEY_PATTERN.match(k) else k


def make_key(video: int, frame: int) -> str:
    """(48, 1) -> ``"0048/000001"``."""
    return f"{video:04d}/{frame:06d}"


def read_frame_list(path: str | Path) -> list[str]:
    """Read a frame list (train.txt, keyframe.txt, DenseFusion's test_data_list.txt, ...): keys in ycbv's form
    (``NNNN/FFFFFF``, ``data_syn/FFFFFF``) in file order; blank lines ignored."""
    path = existing_file(path)
    keys = []
    for lineno, line in enumerate(path.read_text().splitlines(), 1):
        if line.strip():
            keys.append(check_list_key(line, f"{path}:{lineno}"))
    return keys


def write_frame_list(path: str | Path, keys: list[str], style: str = "ycbv") -> None:
    """Write keys one per line (atomically), in ``style`` "ycbv" (``NNNN/FFFFFF``) or "densefusion"
    (``data/NNNN/FFFFFF``; see ``list_line``)."""
    for k in keys:
        check_list_key(k, str(path))
    write_text_atomic(path, "".join(f"{list_line(k, style)}\n" for k in keys))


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
