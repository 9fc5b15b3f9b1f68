"""An index over a YCB-Video dataset root: ``data/NNNN/`` videos, ``data_syn/``, ``image_sets/``, ``models/``.

Keys name frames: ``"0048/000001"`` for real videos (frames numbered from 1), ``"data_syn/000000"`` for
synthetic frames (numbered from 0). A frame exists once its ``-meta.mat`` exists (writers write it last).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from functools import cached_property
from pathlib import Path

from ycbvideo.errors import BadInputError, MissingFileError
from ycbvideo.formats.frame import Frame
from ycbvideo.formats.image_sets import parse_key, read_frame_list
from ycbvideo.formats.native import read_frame, read_meta
from ycbvideo.models.objects import ObjectSet, load_root_set

SYN_PREFIX = "data_syn/"
_META_SUFFIX = "-meta.mat"


def _frame_ids(folder: Path) -> list[str]:
    """Sorted frame ids (``"000001"``) of the complete frames in ``folder``."""
    return sorted(p.name[: -len(_META_SUFFIX)] for p in folder.glob(f"*{_META_SUFFIX}") if not p.name.startswith("."))


class FrameIndex(ABC):
    """What every on-disk form of a dataset offers (a YCB-Video root: :class:`DatasetIndex`; a pack:
    ``ycbvideo.formats.packed.reader.PackedIndex``), so that loaders, evaluation and exports take either.

    Attributes every index has: ``root`` (Path), ``videos`` (sorted video ids, ``"0000"``), ``objects``
    (the ObjectSet), ``models_dir`` (Path), ``image_sets`` (names of the frame lists).
    """

    root: Path
    videos: list[str]
    objects: ObjectSet
    models_dir: Path
    image_sets: list[str]

    @abstractmethod
    def frames(self, video: str) -> list[str]:
        """Keys of one video's frames (``"0000/000001"``, ...), sorted."""

    @abstractmethod
    def syn_frames(self) -> list[str]:
        """Keys of the data_syn frames (``"data_syn/000000"``, ...), sorted."""

    @abstractmethod
    def read(self, key: str, vertmap: bool = True) -> Frame:
        """The frame ``key`` with ids those of ``objects``."""

    @abstractmethod
    def read_meta(self, key: str, vertmap: bool = False) -> dict:
        """Only the meta fields of ``key``, as ``formats.native.read_meta`` returns them."""

    @abstractmethod
    def image_set(self, name: str) -> list[str]:
        """Keys listed in the frame list ``name`` (e.g. "train", "val", "keyframe")."""

    def keys(self, real: bool = True, syn: bool = True) -> list[str]:
        """All frame keys: real videos first, then data_syn."""
        out: list[str] = []
        if real:
            for v in self.videos:
                out.extend(self.frames(v))
        if syn:
            out.extend(self.syn_frames())
        return out


class DatasetIndex(FrameIndex):
    """The frames of a YCB-Video root, listed lazily.

    Args:
        root: folder holding ``data/`` and/or ``data_syn/`` (and usually image_sets/, models/).
    """

    def __init__(self, root: str | Path, symmetric: str = "ycbv") -> None:
        self.root = Path(root)
        self.symmetric = symmetric
        if not self.root.is_dir():
            raise MissingFileError(self.root, "dataset root does not exist")
        if not (self.root / "data").is_dir() and not (self.root / "data_syn").is_dir():
            raise BadInputError(self.root, "not a YCB-Video root: it has neither data/ nor data_syn/")

    @cached_property
    def videos(self) -> list[str]:
        """Video ids (``"0000"``) under data/, sorted."""
        data = self.root / "data"
        if not data.is_dir():
            return []
        return sorted(p.name for p in data.iterdir() if p.is_dir() and p.name.isdigit() and len(p.name) == 4)

    def frames(self, video: str) -> list[str]:
        """Keys of one video's frames (``"0000/000001"``, ...), sorted."""
        folder = self.root / "data" / video
        if not folder.is_dir():
            raise MissingFileError(folder, "video folder does not exist")
        return [f"{video}/{f}" for f in _frame_ids(folder)]

    def syn_frames(self) -> list[str]:
        """Keys of the data_syn frames (``"data_syn/000000"``, ...), sorted."""
        folder = self.root / "data_syn"
        return [f"{SYN_PREFIX}{f}" for f in _frame_ids(folder)] if folder.is_dir() else []

    def prefix(self, key: str) -> Path:
        """File prefix of a key: ``root/data/0000/000001`` or ``root/data_syn/000000``."""
        if key.startswith(SYN_PREFIX):
            frame = key[len(SYN_PREFIX):]
            if not (frame.isdigit() and len(frame) == 6):
                raise BadInputError("key", f"expected 'data_syn/FFFFFF', got {key!r}")
            return self.root / "data_syn" / frame
        video, frame = parse_key(key)
        return self.root / "data" / f"{video:04d}" / f"{frame:06d}"

    @cached_property
    def objects(self) -> ObjectSet:
        """The root's object set: image_sets/classes.txt with models/ (see ycbvideo.models.objects.load_root_set)."""
        return load_root_set(self.root, self.symmetric)

    def read(self, key: str, vertmap: bool = True) -> Frame:
        """The frame ``key`` (see formats.native.read_frame), ids those of :attr:`objects`."""
        return read_frame(self.prefix(key), vertmap=vertmap, key=key, objects=self.objects)

    def read_meta(self, key: str, vertmap: bool = False) -> dict:
        """Only the meta.mat fields of ``key`` (fast: no images, no vertmap by default)."""
        return read_meta(self.prefix(key).with_name(f"{self.prefix(key).name}{_META_SUFFIX}"), vertmap=vertmap,
                         objects=self.objects)

    def image_set(self, name: str) -> list[str]:
        """Keys listed in ``image_sets/<name>.txt`` (e.g. "train", "val", "keyframe")."""
        return read_frame_list(self.root / "image_sets" / f"{name}.txt")

    @property
    def image_sets(self) -> list[str]:
        """Names of the frame lists in image_sets/ (classes.txt excluded)."""
        folder = self.root / "image_sets"
        return sorted(p.stem for p in folder.glob("*.txt") if p.stem != "classes") if folder.is_dir() else []

    @property
    def models_dir(self) -> Path:
        """``root/models``."""
        return self.root / "models"
