"""Pack a YCB-Video root into chunked, compressed HDF5 shards, so that training reads a few large files
instead of hundreds of thousands of small ones. ``ycbvideo.formats.packed.reader.PackedIndex`` reads them back
as the same ``Frame`` records ``DatasetIndex`` gives.

The layout is ``ycbvideo.formats.packed.layout``'s docstring.

Resumable and atomic: each shard is written to a temporary name and renamed; ``index.json`` is
removed at the start of a run that has shards to write and written last. Each shard records (attr
``inputs``) a digest of what it was made from: the source root's path, its object set, and the size and
modification time of every source image of its frames, the size and content of the others (meta.mat,
box.txt; :func:`shard_inputs`; the content digests are cached in ``OUT/.ycbv-digests.json``, so a rerun
reads only the files whose size, mtime, ctime or inode changed). A rerun keeps every shard
whose keys, settings and inputs match the plan and writes only the missing or different ones, so a
frame changed in ROOT, or another root packed into the same OUT, re-packs exactly the shards it touches.
A folder without ``index.json`` is an unfinished pack. One packer per OUT at a time: a second one stops
at once naming the first one's PID (:func:`ycbvideo.resume.output_lock`); the temporary files of a
killed run are removed at the next start.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np

from ycbvideo.atomic import atomic_path, write_text_atomic
from ycbvideo.errors import BadInputError
from ycbvideo.formats.frame import Frame
from ycbvideo.formats.index import DatasetIndex
from ycbvideo.formats.native import depth_to_png_values
from ycbvideo.formats.root import place_models
from ycbvideo.formats.packed.layout import (PACK_FORMAT, PACK_VERSION, INDEX_NAME, SHARD_PATTERN, COMPRESSIONS, MODELS_MODES, GZIP_LEVEL, FLAGS, shard_name)
from ycbvideo.resume import DIGESTS_NAME, ContentStamps

@dataclass(frozen=True)
class PackConfig:
    """What ``pack_dataset`` packs and how.

    Attributes:
        root: the YCB-Video root (data/, data_syn/, image_sets/, models/).
        out: the output folder (created).
        frames_per_shard: frames per HDF5 shard (256 x ~1.5 MB of 640 x 480 frames: ~0.4 GB shards).
        compression: "gzip" (level 4: smallest), "lzf" (faster to write and read, ~15 % larger) or "none"
            (fastest to read, ~1.7x the size of gzip; see benchmarks/RESULTS.md "loader").
        vertmap: also pack each frame's meta ``vertmap`` (H x W x 3 float32, about 3.7 MB a frame raw).
        models: "link" (OUT/models a symbolic link to the source's models/), "copy" (copied into
            OUT/models), "record" (only the source path written into the index).
        real, syn: pack the real videos / the data_syn frames.
        workers: processes writing shards in parallel (1: in this process).
    """

    root: str | Path
    out: str | Path
    frames_per_shard: int = 256
    compression: str = "gzip"
    vertmap: bool = False
    models: str = "link"
    real: bool = True
    syn: bool = True
    workers: int = 1

    def __post_init__(self) -> None:
        if not isinstance(self.workers, int) or self.workers < 1:
            raise BadInputError("workers", f"must be a positive integer, got {self.workers!r}")
        if not isinstance(self.frames_per_shard, int) or self.frames_per_shard < 1:
            raise BadInputError("frames_per_shard", f"must be a positive integer, got {self.frames_per_shard!r}")
        if self.compression not in COMPRESSIONS:
            raise BadInputError("compression", f"must be one of {', '.join(COMPRESSIONS)}, got {self.compression!r}")
        if self.models not in MODELS_MODES:
            raise BadInputError("models", f"must be one of {', '.join(MODELS_MODES)}, got {self.models!r}")

    def shard_settings(self) -> dict[str, Any]:
        """The settings a shard records and a rerun compares."""
        return {"compression": self.compression, "vertmap": bool(self.vertmap)}


@dataclass(frozen=True)
class PackSummary:
    """What a ``pack_dataset`` run did: frames and shards in the pack, shards written and kept, bytes."""

    frames: int
    shards: int
    shards_written: int
    shards_kept: int
    bytes: int


# ----------------------------------------------------------------------------- per-frame records


def frame_tables(frame: Frame) -> dict[str, Any]:
    """The ``frames/`` row (without ``size``/``row``) and ``objects/`` rows of one frame, as arrays."""
    n = len(frame.objects)
    T_cw = np.full((3, 4), np.nan) if frame.T_cam_from_world is None else np.asarray(frame.T_cam_from_world, np.float64)[:3]
    # read_frame gives every object a center or none; a frame without objects counts as having them
    has_center = all(o.center is not None for o in frame.objects)
    return {
        "key": frame.key,
        "K": np.asarray(frame.K, np.float64),
        "factor_depth": float(frame.factor_depth),
        "T_cam_from_world": T_cw,
        "has_depth": frame.depth is not None,
        "has_label": frame.label is not None,
        "has_background": frame.background_mask is not None,
        "has_camera": frame.T_cam_from_world is not None,
        "has_center": has_center,
        "has_vertmap": frame.vertmap is not None,
        "class_id": np.array([o.class_id for o in frame.objects], np.uint8),
        "pose": np.array([o.T_cam_from_obj[:3] for o in frame.objects], np.float64).reshape(n, 3, 4),
        "box": np.array([(np.nan,) * 4 if o.box is None else o.box for o in frame.objects], np.float64).reshape(n, 4),
        "center": np.array([(np.nan,) * 2 if o.center is None else o.center for o in frame.objects], np.float64).reshape(n, 2),
    }


def frame_images(frame: Frame, vertmap: bool) -> dict[str, np.ndarray]:
    """The images of ``frame`` as stored: rgb, depth (uint16 PNG values), label, background, vertmap."""
    out = {"rgb": np.ascontiguousarray(frame.rgb, np.uint8)}
    if frame.depth is not None:
        # exact: read_depth's float32 metres times the factor round back to the PNG's integers
        out["depth"] = depth_to_png_values(frame.depth, frame.factor_depth, f"{frame.key} (depth)")
    if frame.label is not None:
        out["label"] = np.asarray(frame.label, np.uint8)
    if frame.background_mask is not None:
        out["background"] = np.asarray(frame.background_mask, np.uint8)
    if vertmap and frame.vertmap is not None:
        out["vertmap"] = np.asarray(frame.vertmap, np.float32)
    return out


# ----------------------------------------------------------------------------- one shard


#: Room (bytes) kept free beyond the image bytes HDF5 may still write: its metadata, B-trees and tables.
SHARD_DISK_MARGIN = 1 << 20


class _ShardWriter:
    """Appends frames to an open HDF5 file; ``close`` writes the tables.

    HDF5 cannot survive a full disk (a failed write leaves its caches unflushable: dozens of tracebacks
    and a crashed interpreter), so the writer checks the room on the disk before each frame instead: at
    least the raw bytes of this frame and of the last one (HDF5's chunk cache may still hold it; the
    compressed chunks are no larger) plus ``SHARD_DISK_MARGIN``; a ResourceError (exit 5) naming the
    shard ``path`` and the free space is raised before HDF5 is asked to write what does not fit.
    """

    def __init__(self, h5, settings: dict[str, Any], path: str | Path) -> None:
        self.h5 = h5
        self.settings = settings
        self.path = Path(path)
        self.rows: list[dict[str, Any]] = []
        self.group_counts: dict[str, int] = {}
        self.pending = 0  # raw bytes of the last frame, which may still sit in HDF5's chunk cache

    def require_room(self, nbytes: int) -> None:
        """ResourceError unless the shard's disk has ``nbytes`` + the pending bytes + the margin free."""
        from ycbvideo.errors import disk_full_error, free_bytes

        need = nbytes + self.pending + SHARD_DISK_MARGIN
        free = free_bytes(self.path.parent)
        if free is not None and free < need:
            raise disk_full_error(self.path, need)

    def _filters(self) -> dict[str, Any]:
        if self.settings["compression"] == "gzip":
            return {"compression": "gzip", "compression_opts": GZIP_LEVEL, "shuffle": True, "fletcher32": True}
        if self.settings["compression"] == "lzf":
            return {"compression": "lzf", "shuffle": True, "fletcher32": True}
        return {"fletcher32": True}

    def add(self, frame: Frame) -> None:
        H, W = frame.rgb.shape[:2]
        name = f"{H}x{W}"
        row = self.group_counts.get(name, 0)
        self.group_counts[name] = row + 1
        group = self.h5.require_group(f"images/{name}")
        images = frame_images(frame, self.settings["vertmap"])
        raw = sum(img.nbytes for img in images.values())
        self.require_room(raw)
        self.pending = raw
        for field, img in images.items():
            if img.shape[:2] != (H, W):
                raise BadInputError(f"{frame.key} ({field})", f"is {img.shape[1]}x{img.shape[0]} but colour is {W}x{H}")
            if field not in group:
                group.create_dataset(field, shape=(0, *img.shape), maxshape=(None, *img.shape), dtype=img.dtype,
                                     chunks=(1, *img.shape), **self._filters())
            ds = group[field]
            if ds.shape[0] <= row:
                ds.resize(row + 1, axis=0)
            ds[row] = img
        self.rows.append({**frame_tables(frame), "size": (H, W), "row": row})

    def close(self) -> None:
        import h5py

        rows, h5 = self.rows, self.h5
        self.require_room(sum(len(r["class_id"]) * 160 + 200 for r in rows))  # the tables: poses, boxes, K, keys
        for name, count in self.group_counts.items():  # every image dataset of a group has its rows
            for ds in h5[f"images/{name}"].values():
                ds.resize(count, axis=0)
        n_objects = [len(r["class_id"]) for r in rows]
        frames = h5.create_group("frames")
        frames.create_dataset("key", data=np.array([r["key"] for r in rows], dtype=object), dtype=h5py.string_dtype())
        frames["size"] = np.array([r["size"] for r in rows], np.int32).reshape(-1, 2)
        frames["row"] = np.array([r["row"] for r in rows], np.int32)
        frames["K"] = np.array([r["K"] for r in rows], np.float64).reshape(-1, 3, 3)
        frames["factor_depth"] = np.array([r["factor_depth"] for r in rows], np.float64)
        frames["T_cam_from_world"] = np.array([r["T_cam_from_world"] for r in rows], np.float64).reshape(-1, 3, 4)
        for flag in FLAGS:
            frames[flag] = np.array([r[flag] for r in rows], bool)
        frames["object_start"] = np.concatenate([[0], np.cumsum(n_objects)]).astype(np.int64)
        objects = h5.create_group("objects")
        for field, tail, dtype in (("class_id", (), np.uint8), ("pose", (3, 4), np.float64),
                                   ("box", (4,), np.float64), ("center", (2,), np.float64)):
            objects[field] = np.concatenate([r[field] for r in rows]).astype(dtype).reshape(-1, *tail) if rows \
                else np.zeros((0, *tail), dtype)
        h5.attrs.update({"format": f"{PACK_FORMAT}-shard", "version": PACK_VERSION, **self.settings})


def write_shard(path: str | Path, index: DatasetIndex, keys: list[str], settings: dict[str, Any], progress=None) -> None:
    """Read ``keys`` from ``index`` and write them as one shard at ``path`` (temporary name, then renamed)."""
    import h5py

    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as h5:
            writer = _ShardWriter(h5, settings, path)
            for key in keys:
                writer.add(index.read(key, vertmap=settings["vertmap"]))
                if progress is not None:
                    progress.update(1)
            writer.close()


def shard_matches(path: str | Path, keys: list[str], settings: dict[str, Any]) -> bool:
    """Whether the shard at ``path`` is complete and holds exactly ``keys`` written with ``settings``."""
    import h5py

    path = Path(path)
    if not path.is_file():
        return False
    try:
        with h5py.File(path, "r") as h5:
            attrs = dict(h5.attrs)
            stored = list(h5["frames/key"].asstr()[()])
    except (OSError, KeyError, ValueError):
        return False
    return (attrs.get("format") == f"{PACK_FORMAT}-shard" and attrs.get("version") == PACK_VERSION
            and all(_attr_equal(attrs.get(k), v) for k, v in settings.items()) and stored == keys)


def _attr_equal(stored: Any, wanted: Any) -> bool:
    if isinstance(stored, bytes):
        stored = stored.decode()
    if isinstance(stored, np.generic):
        stored = stored.item()
    return stored == wanted


# ----------------------------------------------------------------------------- the whole pack


def shard_inputs(index: DatasetIndex, keys: list[str], listings: dict[Path, dict[str, list]],
                 stamps: ContentStamps | None = None) -> str:
    """Digest of what the shard of ``keys`` is made from: the root (resolved), its object set, and the
    :class:`ycbvideo.resume.ContentStamps` stamp of every ``<prefix>-*`` file of each key (images: size and
    mtime; meta.mat and box.txt: size and content, so a pose rewritten with its mtime restored counts as
    changed). ``listings`` caches each source folder's stamps grouped by frame (filled here: one listing
    per folder, so a data_syn folder of 80,000 frames is not scanned once per frame); ``stamps``: the
    digests' cache (default: none, every non-image file read)."""
    from ycbvideo.resume import plain_digest

    stamps = ContentStamps() if stamps is None else stamps
    files = {}
    for key in keys:
        prefix = index.prefix(key)
        if prefix.parent not in listings:
            listings[prefix.parent] = _stamps_by_frame(stamps.folder(prefix.parent))
        files[key] = listings[prefix.parent].get(prefix.name, [])
    return plain_digest({"root": str(index.root.resolve()), "objects": index.objects.to_json(), "files": files})


def _stamps_by_frame(stamps: dict[str, list]) -> dict[str, list]:
    """A folder's {file name: stamp} grouped by frame: {"000001": [(name, stamp), ...] sorted by name} for
    the files ``000001-*``."""
    out: dict[str, list] = {}
    for name in sorted(stamps):
        frame, dash, _ = name.partition("-")
        if dash:
            out.setdefault(frame, []).append((name, stamps[name]))
    return out


def _image_sets(root: Path) -> dict[str, list[str]]:
    """Every ``image_sets/*.txt`` frame list (classes.txt excluded), read and checked."""
    from ycbvideo.formats.image_sets import read_frame_list

    folder = root / "image_sets"
    if not folder.is_dir():
        return {}
    return {p.stem: read_frame_list(p) for p in sorted(folder.glob("*.txt")) if p.stem != "classes"}


def _remove_leftovers(out: Path, planned: set[str]) -> None:
    """Delete temporary files of killed runs, and shards the plan no longer has."""
    from ycbvideo.resume import remove_temporaries

    remove_temporaries(out, recursive=False)  # OUT/models may be a link to the source: never walked
    for p in out.iterdir():
        if SHARD_PATTERN.match(p.name) and p.name not in planned:
            p.unlink()


def _shard_job(*job) -> tuple | None:
    """``write_shard(*job)`` in a worker; a BadInputError comes back as (class, where, problem), since
    the exception itself does not survive pickling (its args hold only the joined message)."""
    try:
        write_shard(*job)
    except BadInputError as e:
        return type(e), e.where, e.problem
    return None


def _write_shards_in_parallel(workers: int, jobs: list[tuple], bar) -> None:
    """``write_shard(*job)`` for each job in ``workers`` spawned processes (tied to this one:
    ycbvideo.workers); the bar advances per shard. The first failure cancels the shards not yet started and is raised here."""
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    from ycbvideo.workers import tether_for, tie_to_parent

    tether = tether_for(Path(jobs[0][0]).parent)  # the workers die with this process, holding OUT's lock
    with ProcessPoolExecutor(max_workers=min(workers, len(jobs)), mp_context=mp.get_context("spawn"),
                             initializer=tie_to_parent, initargs=(tether,)) as pool:
        futures = {pool.submit(_shard_job, *job): len(job[2]) for job in jobs}
        pending = set(futures)
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for f in done:
                failed = f.exception()
                if failed is None and f.result() is not None:
                    cls, where, problem = f.result()
                    failed = cls(where, problem)
                if failed is not None:
                    for p in pending:
                        p.cancel()
                    raise failed
                bar.update(futures[f])


def pack_dataset(config: PackConfig, progress: bool = True) -> PackSummary:
    """Pack the frames of ``config.root`` into shards under ``config.out`` (see the module docstring).

    Resumable: shards that already match (keys, settings and source files) are kept; ``index.json`` is
    written last. Raises MissingFileError / BadInputError for a missing or malformed root, or a bad frame
    (naming its file); ResourceError where another process is packing into ``config.out``.
    """
    from ycbvideo.resume import output_lock

    root, out = Path(config.root), Path(config.out)
    index = DatasetIndex(root)
    image_sets = _image_sets(root)  # read first: a bad list fails before hours of packing (and writes nothing)
    keys = index.keys(real=config.real, syn=config.syn)
    if not keys:
        raise BadInputError(root, "no frames to pack (no data/NNNN/*-meta.mat or data_syn/*-meta.mat)")
    if out.exists() and not out.is_dir():
        raise BadInputError(out, "output exists and is not a folder")
    with output_lock(out, "ycbv pack"):
        return _pack_locked(config, index, image_sets, keys, progress)


def _pack_locked(config: PackConfig, index: DatasetIndex, image_sets: dict[str, list[str]], keys: list[str],
                 progress: bool) -> PackSummary:
    """pack_dataset's work on the checked source, with the lock of ``config.out`` held."""
    from ycbvideo.progress import progress_bar
    from ycbvideo.provenance import to_jsonable, versions

    root, out = Path(config.root), Path(config.out)
    n = config.frames_per_shard
    plan = [keys[i:i + n] for i in range(0, len(keys), n)]
    names = [shard_name(i) for i in range(len(plan))]
    listings: dict[Path, dict[str, list]] = {}
    stamps = ContentStamps(out / DIGESTS_NAME)  # unchanged meta.mat files are not read again
    settings = [{**config.shard_settings(), "inputs": shard_inputs(index, part, listings, stamps)} for part in plan]
    stamps.save()
    todo = [i for i, part in enumerate(plan) if not shard_matches(out / names[i], part, settings[i])]
    if todo and (out / INDEX_NAME).exists():
        (out / INDEX_NAME).unlink()  # the pack is unfinished until the new index is written
    _remove_leftovers(out, set(names))
    bar = progress_bar(total=sum(len(plan[i]) for i in todo), unit="frame", desc="pack", disable=not progress)
    try:
        if config.workers == 1 or len(todo) < 2:
            for i in todo:
                write_shard(out / names[i], index, plan[i], settings[i], progress=bar)
        else:
            _write_shards_in_parallel(config.workers, [(out / names[i], index, plan[i], settings[i]) for i in todo], bar)
    finally:
        bar.close()
    models = place_models(index.models_dir, out, config.models)
    data = {
        "format": PACK_FORMAT,
        "version": PACK_VERSION,
        "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "source": str(root.resolve()),
        "config": to_jsonable(config),
        "versions": versions(),
        "frames": len(keys),
        "models": models,
        "image_sets": image_sets,
        "objects": index.objects.to_json(),
        "shards": [{"file": name, "keys": part} for name, part in zip(names, plan)],
    }
    write_text_atomic(out / INDEX_NAME, json.dumps(data))
    return PackSummary(frames=len(keys), shards=len(plan), shards_written=len(todo), shards_kept=len(plan) - len(todo),
                       bytes=sum((out / name).stat().st_size for name in names))
