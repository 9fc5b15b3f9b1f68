"""Read a packed dataset (``ycbv pack``, layout in ``ycbvideo.formats.packed.writer``) with DatasetIndex's interface.

``PackedIndex(out).read(key)`` gives the same ``Frame`` record ``DatasetIndex(root).read(key)`` gives for
the PNG layout it was packed from (depth in identical float32 metres), and ``read_meta`` the same dict.

HDF5 handles are opened lazily, per process: a process opens a shard on its first read of it, a forked
DataLoader worker notices the new process id and opens its own, and pickling drops open handles. At most
``max_open`` shards stay open per process (least recently used closed first), so that random access over
a large pack neither runs out of file descriptors nor piles up HDF5 chunk caches.
"""

from __future__ import annotations

import json
import os
from collections import OrderedDict
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from ycbvideo.errors import BadInputError, MissingFileError
from ycbvideo.formats.frame import Frame, ObjectAnnotation
from ycbvideo.formats.index import SYN_PREFIX, FrameIndex
from ycbvideo.formats.packed.layout import FLAGS, INDEX_NAME, PACK_FORMAT, PACK_VERSION
from ycbvideo.models.objects import ObjectSet, load_models_folder_set, load_root_set


def depth_metres(png_values: np.ndarray, factor_depth: float) -> np.ndarray:
    """uint16 PNG depth -> H x W float32 metres, with the same arithmetic as formats.native.read_depth."""
    return (png_values.astype(np.float64) / factor_depth).astype(np.float32)


def load_pack_index(root: str | Path) -> dict[str, Any]:
    """``root/index.json`` read and checked; clear errors for a missing, unfinished or foreign pack."""
    root = Path(root)
    if not root.is_dir():
        raise MissingFileError(root, "packed dataset folder does not exist")
    path = root / INDEX_NAME
    if not path.is_file():
        raise BadInputError(root, f"unfinished pack: no {INDEX_NAME} (rerun `ycbv pack` to finish it)")
    try:
        data = json.loads(path.read_text())
    except (ValueError, UnicodeDecodeError) as e:
        raise BadInputError(path, f"not valid JSON ({e})") from None
    if not isinstance(data, dict) or data.get("format") != PACK_FORMAT:
        raise BadInputError(path, f"not a {PACK_FORMAT} index")
    if data.get("version") != PACK_VERSION:
        raise BadInputError(path, f"pack version {data.get('version')!r}; this ycbv reads version {PACK_VERSION}")
    for field in ("shards", "image_sets"):
        if field not in data:
            raise BadInputError(path, f"index has no '{field}' field")
    for shard in data["shards"]:
        if not (root / shard["file"]).is_file():
            raise MissingFileError(root / shard["file"], "shard listed in index.json does not exist")
    return data


def _check_finite(where: str, meta: dict[str, Any]) -> None:
    """BadInputError naming ``where`` and the field where a pose, the intrinsics, the camera pose or a
    centre holds NaN or infinity, or the depth factor is not a positive number."""
    for field, values in meta.items():
        if isinstance(values, np.ndarray) and not np.all(np.isfinite(values)):
            raise BadInputError(f"{where}: {field}", "contains NaN or infinite values")
    if not meta["factor_depth"] > 0:
        raise BadInputError(f"{where}: factor_depth", f"must be a positive number, got {meta['factor_depth']}")


class _OpenShard:
    """One shard opened in this process: the file, its small tables in memory, its image datasets."""

    def __init__(self, path: Path) -> None:
        import h5py

        self.path = path
        try:
            # each chunk (one frame's image) is read once: no chunk cache
            self.h5 = h5py.File(path, "r", rdcc_nbytes=0)
            f = self.h5["frames"]
            self.tables = {name: f[name][()] for name in ("size", "row", "K", "factor_depth", "T_cam_from_world",
                                                         "object_start", *FLAGS)}
            self.objects = {name: self.h5["objects"][name][()] for name in ("class_id", "pose", "box", "center")}
        except (OSError, KeyError, ValueError) as e:
            raise BadInputError(path, f"corrupt or incomplete HDF5 shard ({e}); delete it and rerun `ycbv pack`") from None
        self.images: dict[str, Any] = {}

    def image(self, size: np.ndarray, field: str, row: int) -> np.ndarray:
        """Row ``row`` of ``images/HxW/field``."""
        name = f"images/{int(size[0])}x{int(size[1])}/{field}"
        if name not in self.images:
            self.images[name] = self.h5[name]
        return self.images[name][row]


class PackedIndex(FrameIndex):
    """The frames of a packed dataset, with the interface of ``ycbvideo.formats.index.DatasetIndex``.

    Args:
        root: the folder ``ycbv pack`` wrote (index.json, shard_*.h5, models).
        max_open: shards kept open at once per process.
    """

    def __init__(self, root: str | Path, max_open: int = 16) -> None:
        if max_open < 1:
            raise BadInputError("max_open", f"must be >= 1, got {max_open}")
        self.root = Path(root)
        self.max_open = int(max_open)
        data = load_pack_index(self.root)
        self.config: dict[str, Any] = data.get("config", {})
        self.source: str = data.get("source", "")
        self._files = [shard["file"] for shard in data["shards"]]
        self._where: dict[str, tuple[int, int]] = {}
        for s, shard in enumerate(data["shards"]):
            for r, key in enumerate(shard["keys"]):
                self._where[key] = (s, r)
        self._image_sets: dict[str, list[str]] = data["image_sets"]
        self._models = data.get("models")
        self._objects_json = data.get("objects")
        self._open: OrderedDict[int, _OpenShard] = OrderedDict()
        self._pid = os.getpid()

    # --------------------------------------------------------------- listing (as DatasetIndex)

    @cached_property
    def videos(self) -> list[str]:
        """Video ids (``"0000"``) in the pack, sorted."""
        return sorted({k.split("/")[0] for k in self._where if not k.startswith(SYN_PREFIX)})

    @cached_property
    def _video_keys(self) -> dict[str, list[str]]:
        out: dict[str, list[str]] = {}
        for k in self._where:
            if not k.startswith(SYN_PREFIX):
                out.setdefault(k.split("/")[0], []).append(k)
        return {v: sorted(ks) for v, ks in out.items()}

    def frames(self, video: str) -> list[str]:
        """Keys of one video's frames (``"0000/000001"``, ...), sorted."""
        if video not in self._video_keys:
            raise MissingFileError(f"{self.root}: video {video}", "not in the pack")
        return list(self._video_keys[video])

    def syn_frames(self) -> list[str]:
        """Keys of the data_syn frames (``"data_syn/000000"``, ...), sorted."""
        return sorted(k for k in self._where if k.startswith(SYN_PREFIX))

    def __contains__(self, key: str) -> bool:
        return key in self._where

    def __len__(self) -> int:
        return len(self._where)

    def image_set(self, name: str) -> list[str]:
        """Keys of the packed ``image_sets/<name>.txt`` (e.g. "train", "val", "keyframe")."""
        if name not in self._image_sets:
            raise MissingFileError(f"{self.root / INDEX_NAME}: image set {name!r}",
                                   f"not in the pack (it has: {', '.join(self.image_sets) or 'none'})")
        return list(self._image_sets[name])

    @property
    def image_sets(self) -> list[str]:
        """Names of the packed frame lists."""
        return sorted(self._image_sets)

    @property
    def models_dir(self) -> Path:
        """The models folder: ``root/models`` (linked or copied there) or the source path the pack recorded."""
        if self._models is None or self._models == "models":
            return self.root / "models"
        return Path(self._models)

    @cached_property
    def objects(self) -> ObjectSet:
        """The object set the pack recorded (packs older than that: the source root's rules on models/)."""
        if self._objects_json is not None:
            return ObjectSet.from_json(self._objects_json, f"{self.root / INDEX_NAME}: objects")
        return load_root_set(self.root) if not self.models_dir.is_dir() else load_models_folder_set(self.models_dir)

    # --------------------------------------------------------------- reading

    def _shard(self, key: str) -> tuple[_OpenShard, int]:
        if key not in self._where:
            raise MissingFileError(f"{self.root}: key {key!r}", "not in the pack")
        if os.getpid() != self._pid:  # a forked worker: never share the parent's HDF5 handles
            self._open, self._pid = OrderedDict(), os.getpid()
        s, r = self._where[key]
        if s in self._open:
            self._open.move_to_end(s)
        else:
            while len(self._open) >= self.max_open:
                self._open.popitem(last=False)[1].h5.close()
            self._open[s] = _OpenShard(self.root / self._files[s])
        return self._open[s], r

    def read_meta(self, key: str, vertmap: bool = False) -> dict[str, Any]:
        """The meta fields of ``key`` as ``formats.native.read_meta`` returns them: ``poses`` N x 4 x 4,
        ``cls_indexes`` (N,) int64, ``center`` N x 2 or None, ``factor_depth``, ``intrinsic_matrix`` 3x3,
        ``rotation_translation_matrix`` 4x4 or None, ``vertmap`` H x W x 3 float32 or None (where packed)."""
        meta, _ = self._meta_and_boxes(key, vertmap)
        return meta

    def _meta_and_boxes(self, key: str, vertmap: bool) -> tuple[dict[str, Any], np.ndarray]:
        """read_meta's dict, and the (N, 4) box.txt boxes (NaN rows where an object has none)."""
        shard, r = self._shard(key)
        t, o = shard.tables, shard.objects
        a, b = int(t["object_start"][r]), int(t["object_start"][r + 1])
        poses = np.tile(np.eye(4), (b - a, 1, 1))
        poses[:, :3, :] = o["pose"][a:b]
        camera = None
        if t["has_camera"][r]:
            camera = np.vstack([t["T_cam_from_world"][r], [0.0, 0.0, 0.0, 1.0]])
        meta = {
            "poses": poses,
            "cls_indexes": o["class_id"][a:b].astype(np.int64),
            "center": o["center"][a:b].copy() if t["has_center"][r] else None,
            "factor_depth": float(t["factor_depth"][r]),
            "intrinsic_matrix": t["K"][r].copy(),
            "rotation_translation_matrix": camera,
        }
        _check_finite(f"{shard.path}: frame {key}", meta)
        meta["vertmap"] = self._image(shard, key, r, "vertmap") if vertmap and t["has_vertmap"][r] else None
        return meta, o["box"][a:b]

    def _image(self, shard: _OpenShard, key: str, r: int, field: str) -> np.ndarray:
        try:
            return shard.image(shard.tables["size"][r], field, int(shard.tables["row"][r]))
        except (OSError, KeyError, ValueError) as e:
            raise BadInputError(shard.path, f"cannot read {field} of {key} ({e}): the shard is damaged; "
                                            "delete it and rerun `ycbv pack`") from None

    def read(self, key: str, vertmap: bool = True) -> Frame:
        """The frame ``key`` as a Frame (vertmap only where the pack holds it: ``ycbv pack --vertmap``)."""
        meta, boxes = self._meta_and_boxes(key, vertmap)
        shard, r = self._shard(key)
        t = shard.tables
        objects = []
        for i, cid in enumerate(meta["cls_indexes"]):
            box = None if np.isnan(boxes[i]).any() else tuple(float(x) for x in boxes[i])
            center = None if meta["center"] is None else (float(meta["center"][i, 0]), float(meta["center"][i, 1]))
            objects.append(ObjectAnnotation.from_class_id(int(cid), meta["poses"][i], self.objects, box=box, center=center))
        depth = depth_metres(self._image(shard, key, r, "depth"), meta["factor_depth"]) if t["has_depth"][r] else None
        label = self._image(shard, key, r, "label") if t["has_label"][r] else None
        background = self._image(shard, key, r, "background") != 0 if t["has_background"][r] else None
        return Frame(rgb=self._image(shard, key, r, "rgb"), depth=depth, label=label, K=meta["intrinsic_matrix"],
                     objects=objects, T_cam_from_world=meta["rotation_translation_matrix"], vertmap=meta["vertmap"],
                     background_mask=background, factor_depth=meta["factor_depth"], key=key)

    # --------------------------------------------------------------- processes

    def close(self) -> None:
        """Close this process's open shards (they reopen on the next read)."""
        if os.getpid() == self._pid:
            for shard in self._open.values():
                shard.h5.close()
        self._open = OrderedDict()

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_open"] = OrderedDict()  # never pickle an open HDF5 handle
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._pid = os.getpid()

    def __repr__(self) -> str:
        return f"PackedIndex({str(self.root)!r}, {len(self)} frames in {len(self._files)} shards)"
