"""What every resumable stage shares: one writer per output folder, leftovers of killed runs removed, and
kept work keyed on the inputs that made it.

A stage's run on an output folder ``OUT`` is, in this order:

1. ``with output_lock(OUT):`` an advisory ``fcntl.flock`` on ``OUT/.ycbv.lock`` (the holder's PID written
   in it). A second process on the same folder stops at once with a ResourceError naming that PID. The
   kernel releases a flock when its process dies (kill -9 included), so a lock file left behind by a
   dead process holds nothing: the next run takes it. The file itself is never removed (removing it
   would let two processes lock two different files of the same name).
2. ``remove_temporaries(OUT)``: the temporary files of :mod:`ycbvideo.atomic` (``.<stem>.<random>.tmp<suffix>``)
   that a killed run left, safe to delete because the lock says no writer is running.
3. ``changed_inputs(folder, digests)``: the stage's inputs, each reduced to a digest (:func:`digest` of
   its config, :func:`file_stamp` / :func:`content_digest` of its files), against the manifest
   ``folder/.ycbv-inputs.json`` the kept work was made with; what changed is redone (``force``) or
   refused (:func:`refuse_changed`, naming the inputs and ``--force``); :func:`record_inputs` then writes
   the new manifest before the first item is made.

Stages whose items are pure functions of their sources (pack's shards, export-keyframes' copies) key
each item itself on :class:`ContentStamps` of its sources instead (images by size and mtime, other files by
content, cached in the output folder), and redo exactly the changed ones.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import hashlib
import json
import os
import re
from pathlib import Path
from typing import Any, Iterable, Iterator, Mapping

from ycbvideo.atomic import write_text_atomic
from ycbvideo.errors import BadInputError, ResourceError

LOCK_NAME = ".ycbv.lock"
MANIFEST_NAME = ".ycbv-inputs.json"
MANIFEST_FORMAT = "ycbv-inputs"
#: ycbvideo.atomic's temporary names: "." + the final stem + "." + mkstemp's random characters
#: + ".tmp" + the final suffix.
TEMPORARY_PATTERN = re.compile(r"^\..*\.[A-Za-z0-9_]+\.tmp(\.[^.]+)?$")


# ----------------------------------------------------------------------------- one writer per folder


def lock_holder(folder: str | Path) -> int | None:
    """The PID recorded in ``folder``'s lock file (None where there is none or it is unreadable).
    Only meaningful while that process holds the lock."""
    try:
        text = (Path(folder) / LOCK_NAME).read_text().strip()
    except OSError:
        return None
    return int(text) if text.isdigit() else None


@contextlib.contextmanager
def output_lock(folder: str | Path, what: str = "ycbv") -> Iterator[Path]:
    """Hold the advisory lock of output folder ``folder`` (created) for the block; yields the folder.

    Raises:
        ResourceError: another process holds it (the message names its PID and the folder).
        BadInputError: ``folder`` exists and is not a folder.
    """
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise BadInputError(folder, "the output exists and is not a folder")
    folder.mkdir(parents=True, exist_ok=True)
    fd = os.open(folder / LOCK_NAME, os.O_RDWR | os.O_CREAT, 0o666)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as e:
            if e.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise
            pid = lock_holder(folder)
            holder = f"process {pid}" if pid is not None else "another process (PID not yet written)"
            raise ResourceError(f"{folder}: {holder} is writing this folder ({what}); wait for it to end or use "
                                "another output folder") from None
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        try:
            yield folder
        finally:
            fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)


# ----------------------------------------------------------------------------- leftovers of killed runs


def is_temporary(name: str) -> bool:
    """Whether a file name is one of ycbvideo.atomic's temporary names."""
    return bool(TEMPORARY_PATTERN.match(name))


def remove_temporaries(folder: str | Path, recursive: bool = True) -> list[Path]:
    """Delete the atomic writers' temporary files under ``folder`` (symbolic links are not followed, so a
    linked source folder is never touched); returns the paths removed. Call it only while holding
    ``output_lock(folder)``: a running writer's temporary file looks the same."""
    removed: list[Path] = []
    stack = [Path(folder)]
    while stack:
        d = stack.pop()
        try:
            entries = list(os.scandir(d))
        except (FileNotFoundError, NotADirectoryError):
            continue
        for e in entries:
            if e.is_dir(follow_symlinks=False):
                if recursive:
                    stack.append(Path(e.path))
            elif e.is_file(follow_symlinks=False) and is_temporary(e.name):
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(e.path)
                removed.append(Path(e.path))
    return removed


# ----------------------------------------------------------------------------- what made the kept work


def digest(value: Any) -> str:
    """SHA-256 (hex) of a JSON-able value (dataclasses, paths and numpy values converted), keys sorted."""
    from ycbvideo.provenance import to_jsonable

    return plain_digest(to_jsonable(value))


def plain_digest(value: Any) -> str:
    """:func:`digest` of a value already made of JSON's own types (str keys, str, int, float, bool, None,
    lists, tuples), without its conversions: for large records (pack's 256 frames of file stamps, where
    the conversions took two thirds of a resume check)."""
    text = json.dumps(value, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def file_stamp(path: str | Path) -> list[int] | None:
    """[size (bytes), mtime (ns)] of a file, or None where it does not exist: changes whenever the file is
    rewritten (cheap: no read)."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return None
    return [st.st_size, st.st_mtime_ns]


def content_digest(path: str | Path) -> str | None:
    """SHA-256 (hex) of a (small) file's bytes, or None where it does not exist: for inputs such as an
    init file or a camera file, where the same content under another name or time is the same input."""
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except FileNotFoundError:
        return None


def tree_stamp(paths: Iterable[str | Path]) -> str:
    """Digest of the :func:`file_stamp` of every file in ``paths`` (files, or folders walked recursively;
    symbolic links followed), keyed by their paths: changes when any file is added, removed or rewritten."""
    stamps: dict[str, Any] = {}
    for p in paths:
        p = Path(p)
        if p.is_dir():
            for root, _, files in os.walk(p, followlinks=True):
                for f in files:
                    if not is_temporary(f):
                        stamps[os.path.join(root, f)] = file_stamp(os.path.join(root, f))
        else:
            stamps[str(p)] = file_stamp(p)
    return digest(stamps)


def plain_files(folder: str | Path) -> list[os.DirEntry]:
    """The plain files directly in ``folder`` (symbolic links followed), temporary files left out, from
    one directory listing (not one stat call per name looked up); [] where it does not exist."""
    try:
        entries = list(os.scandir(folder))
    except FileNotFoundError:
        return []
    return [e for e in entries if e.is_file() and not is_temporary(e.name)]


def folder_stamps(folder: str | Path) -> dict[str, list[int]]:
    """{file name: :func:`file_stamp`} of every :func:`plain_files` entry of ``folder``; {} where it does
    not exist."""
    return {e.name: [e.stat().st_size, e.stat().st_mtime_ns] for e in plain_files(folder)}


#: Suffixes of image files, which :class:`ContentStamps` keys on size and modification time (reading every
#: image of 80,000 frames on each resume would cost minutes); every other file on its content.
IMAGE_SUFFIXES = frozenset({".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".exr", ".ppm", ".pgm"})
DIGESTS_NAME = ".ycbv-digests.json"
DIGESTS_FORMAT = "ycbv-digests"


def file_sha256(path: str | Path) -> str:
    """SHA-256 (hex) of a file's bytes, read 1 MiB at a time (hashlib.file_digest is Python 3.11's)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


class ContentStamps:
    """Stamps of source files that a rewrite with its size and modification time restored cannot fool:
    an image (:data:`IMAGE_SUFFIXES`) is ``[size, mtime (ns)]`` (:func:`file_stamp`), any other file (a
    meta.mat, box.txt, JSON) ``[size, SHA-256 hex of its bytes]``.

    Digests are cached in ``cache`` (an output folder's ``.ycbv-digests.json``, or None: no cache) under
    the file's path with its size, mtime, ctime and inode; a file whose four agree is not read again.
    ``os.utime`` sets mtime but not ctime (the kernel sets it on every write), so a file rewritten and its
    mtime restored is read and digested again, while an unchanged 80,000-frame root costs one stat per
    file. :meth:`save` keeps only the files looked up since the cache was read.
    """

    def __init__(self, cache: str | Path | None = None) -> None:
        self.cache = None if cache is None else Path(cache)
        self._kept: dict[str, list] = self._read_cache()
        self._seen: dict[str, list] = {}

    def _read_cache(self) -> dict[str, list]:
        """The cached {path: [size, mtime, ctime, inode, digest]}; {} where none or unreadable (a cache
        that cannot be read costs only reading the files again)."""
        if self.cache is None:
            return {}
        try:
            data = json.loads(self.cache.read_text())
        except (OSError, ValueError):
            return {}
        files = data.get("files") if isinstance(data, dict) and data.get("format") == DIGESTS_FORMAT else None
        return files if isinstance(files, dict) else {}

    def stamp(self, path: str | Path, st: os.stat_result | None = None) -> list | None:
        """The stamp of ``path`` (see the class; ``st``: its ``os.stat``, where the caller has it), or None
        where it does not exist."""
        path = str(path)
        if st is None:
            try:
                st = os.stat(path)
            except FileNotFoundError:
                return None
        if os.path.splitext(path)[1].lower() in IMAGE_SUFFIXES:
            return [st.st_size, st.st_mtime_ns]
        signature = [st.st_size, st.st_mtime_ns, st.st_ctime_ns, st.st_ino]
        kept = self._kept.get(path)
        if isinstance(kept, list) and len(kept) == 5 and kept[:4] == signature:
            self._seen[path] = kept
        else:
            try:
                self._seen[path] = [*signature, file_sha256(path)]
            except FileNotFoundError:
                return None
        return [st.st_size, self._seen[path][4]]

    def folder(self, folder: str | Path) -> dict[str, list]:
        """{file name: :meth:`stamp`} of every :func:`plain_files` entry of ``folder``; {} where it does
        not exist."""
        out: dict[str, list] = {}
        for e in plain_files(folder):
            stamp = self.stamp(e.path, e.stat())
            if stamp is not None:
                out[e.name] = stamp
        return out

    def save(self) -> None:
        """Write the cache (where there is one) with the files looked up since it was read."""
        if self.cache is not None and self._seen != self._kept:
            write_text_atomic(self.cache, json.dumps({"format": DIGESTS_FORMAT, "version": 1, "files": self._seen},
                                                     separators=(",", ":")))


def read_manifest(folder: str | Path) -> dict[str, str] | None:
    """The input digests kept work in ``folder`` was made with (None where no manifest is there)."""
    path = Path(folder) / MANIFEST_NAME
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        return None
    except (OSError, json.JSONDecodeError) as e:
        raise BadInputError(path, f"unreadable input manifest ({e}); rerun with --force to redo the folder") from None
    if not isinstance(data, dict) or data.get("format") != MANIFEST_FORMAT or not isinstance(data.get("inputs"), dict):
        raise BadInputError(path, "is not a ycbv input manifest; rerun with --force to redo the folder")
    return {str(k): str(v) for k, v in data["inputs"].items()}


def changed_inputs(folder: str | Path, digests: Mapping[str, str]) -> list[str]:
    """Names of the inputs whose digest differs from ``folder``'s manifest (added or dropped ones too),
    sorted; empty where they agree or no manifest exists (nothing kept, or kept by a version without one)."""
    kept = read_manifest(folder)
    if kept is None:
        return []
    return sorted(k for k in set(kept) | set(digests) if kept.get(k) != digests.get(k))


def record_inputs(folder: str | Path, digests: Mapping[str, str]) -> Path:
    """Write ``folder``'s manifest: the input digests the work about to be made there is made with."""
    path = Path(folder) / MANIFEST_NAME
    write_text_atomic(path, json.dumps({"format": MANIFEST_FORMAT, "version": 1, "inputs": dict(digests)},
                                       indent=1, sort_keys=True) + "\n")
    return path


def refuse_changed(folder: str | Path, changed: Iterable[str], redo: str) -> BadInputError:
    """The error for kept work whose inputs changed: names them, the folder, and ``--force`` (which
    redoes ``redo``)."""
    names = ", ".join(changed)
    return BadInputError(folder, f"was made from other inputs ({names} changed since); rerun with --force to redo "
                                 f"{redo}, or use a new output folder")
