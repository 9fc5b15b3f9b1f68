"""One entry point for every on-disk form of a dataset: ``open_dataset(path)`` gives a DatasetIndex for a
YCB-Video root (PNG layout) and a PackedIndex for a folder ``ycbv pack`` wrote; both read the same
``Frame`` records, so a loader takes either."""

from __future__ import annotations

from pathlib import Path

from ycbvideo.errors import BadInputError, MissingFileError
from ycbvideo.formats.index import DatasetIndex, FrameIndex
from ycbvideo.formats.packed.layout import INDEX_NAME, SHARD_PATTERN
from ycbvideo.formats.packed.reader import PackedIndex


def open_dataset(path: str | Path) -> FrameIndex:
    """DatasetIndex for a YCB-Video root (data/ or data_syn/), PackedIndex for a packed folder (index.json).

    Raises MissingFileError where ``path`` does not exist, BadInputError where it is neither, or is a
    pack whose index.json is missing (an unfinished ``ycbv pack``).
    """
    path = Path(path)
    if not path.exists():
        raise MissingFileError(path)
    if not path.is_dir():
        raise BadInputError(path, "expected a folder: a YCB-Video root or a packed dataset")
    if (path / INDEX_NAME).is_file():
        return PackedIndex(path)
    if (path / "data").is_dir() or (path / "data_syn").is_dir():
        return DatasetIndex(path)
    if any(SHARD_PATTERN.match(p.name) for p in path.iterdir()):
        raise BadInputError(path, f"unfinished pack: shards but no {INDEX_NAME} (rerun `ycbv pack` to finish it)")
    raise BadInputError(path, f"neither a YCB-Video root (data/, data_syn/) nor a packed dataset ({INDEX_NAME})")
