"""Choose test keyframes from an annotated YCB-Video root and export them with their ground truth.

Three ways to choose (each within one video, frames in order):

- a given frame list (such as image_sets/keyframe.txt);
- every k-th frame, starting with each video's first;
- by camera motion: the first frame, then each frame whose camera has moved more than a distance or
  turned more than an angle since the last keyframe. Camera poses are meta ``rotation_translation_matrix``
  = ``T_cam_from_world`` (docs/conventions.md); the distance is between the camera centres
  ``c = -R^T t`` and the angle is that of ``R_a R_b^T``.

The export is a YCB-Video root: ``data/NNNN/FFFFFF-*`` copied (the meta last, so a frame whose meta
exists is complete, and a rerun skips it), ``image_sets/keyframe.txt`` (the list used),
``image_sets/classes.txt``, the models of the classes present, ``export_keyframes.json`` (how the list was
chosen, and versions); optionally a BOP test split with ``test_targets_bop19.json``, and optionally
DenseFusion-style lists of the source root (``densefusion_lists``): ``test_data_list.txt`` (the keyframes)
and ``train_data_list.txt`` (every frame of the videos without a keyframe, then the data_syn frames), as
``data/NNNN/FFFFFF`` / ``data_syn/FFFFFF`` paths under the source root, with ``classes.txt``, the
folder DenseFusion, PVN3D and FFB6D call ``dataset_config/``.
"""

from __future__ import annotations

import json
import shutil
from collections import Counter
from dataclasses import asdict, dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Sequence

import numpy as np

from ycbvideo.atomic import copy_atomic, write_text_atomic
from ycbvideo.errors import BadInputError, MissingFileError
from ycbvideo.formats.image_sets import parse_key, read_frame_list, write_classes, write_frame_list
from ycbvideo.formats.index import DatasetIndex
from ycbvideo.formats.native import frame_file, png_problem, write_frame
from ycbvideo.formats.open import FrameIndex, open_dataset
from ycbvideo.geometry import rotation_angle
from ycbvideo.models.objects import MODELS_INFO_FILE, OBJECTS_FILE
from ycbvideo.resume import DIGESTS_NAME, ContentStamps
from ycbvideo.validate import check_array, existing_file

META_SUFFIX = "-meta.mat"


# ----------------------------------------------------------------------------- functional core


def camera_motion(T_cam_from_world_a: np.ndarray, T_cam_from_world_b: np.ndarray) -> tuple[float, float]:
    """(distance between the two camera centres in metres, relative rotation angle in degrees)."""
    A = check_array("T_cam_from_world_a", T_cam_from_world_a, (4, 4), "fiu", finite=True)
    B = check_array("T_cam_from_world_b", T_cam_from_world_b, (4, 4), "fiu", finite=True)
    centre_a = -A[:3, :3].T @ A[:3, 3]
    centre_b = -B[:3, :3].T @ B[:3, 3]
    return float(np.linalg.norm(centre_a - centre_b)), float(np.degrees(rotation_angle(A[:3, :3] @ B[:3, :3].T)))


def select_by_motion(
    T_cam_from_world: np.ndarray, min_distance_m: float | None = None, min_angle_deg: float | None = None
) -> np.ndarray:
    """Indices of keyframes in one video's camera poses (n x 4 x 4, in frame order).

    Frame 0 is a keyframe; frame i becomes the next one once its camera is more than ``min_distance_m``
    away from, or turned more than ``min_angle_deg`` from, the last keyframe's (a None bound is ignored).
    """
    if min_distance_m is None and min_angle_deg is None:
        raise BadInputError("motion", "give a distance and/or an angle")
    for name, v in (("min_distance_m", min_distance_m), ("min_angle_deg", min_angle_deg)):
        if v is not None and not v > 0:
            raise BadInputError(name, f"must be > 0, got {v}")
    poses = check_array("T_cam_from_world", T_cam_from_world, (None, 4, 4), "fiu", finite=True)
    if len(poses) == 0:
        return np.zeros(0, dtype=np.int64)
    keep = [0]
    for i in range(1, len(poses)):
        dist, ang = camera_motion(poses[keep[-1]], poses[i])
        if (min_distance_m is not None and dist > min_distance_m) or (min_angle_deg is not None and ang > min_angle_deg):
            keep.append(i)
    return np.array(keep, dtype=np.int64)


def every_kth(keys: Sequence[str], k: int) -> list[str]:
    """Every k-th key of each video (keys ``NNNN/FFFFFF``), starting with its first frame; videos and
    frames sorted."""
    if k < 1:
        raise BadInputError("every", f"must be >= 1, got {k}")
    out: list[str] = []
    for _, video_keys in _by_video(keys):
        out.extend(video_keys[::k])
    return out


def _by_video(keys: Sequence[str]) -> list[tuple[int, list[str]]]:
    groups: dict[int, list[str]] = {}
    for key in keys:
        groups.setdefault(parse_key(key)[0], []).append(key)
    return [(v, sorted(ks, key=lambda s: parse_key(s)[1])) for v, ks in sorted(groups.items())]


# ----------------------------------------------------------------------------- choosing on a root


@dataclass(frozen=True)
class KeyframeSelection:
    """How to choose keyframes; exactly one of: ``list_path``, ``every``, or the motion bounds.

    Attributes:
        list_path: a frame list file (NNNN/FFFFFF lines), taken as it is.
        every: every k-th frame of each real video.
        motion_cm: new keyframe once the camera moved more than this many centimetres.
        motion_deg: new keyframe once the camera turned more than this many degrees.
    """

    list_path: str | None = None
    every: int | None = None
    motion_cm: float | None = None
    motion_deg: float | None = None

    def __post_init__(self) -> None:
        chosen = [self.list_path is not None, self.every is not None,
                  self.motion_cm is not None or self.motion_deg is not None]
        if sum(chosen) != 1:
            raise BadInputError("keyframe selection", "choose exactly one: a list, every k-th frame, or camera motion")

    @property
    def method(self) -> str:
        return "list" if self.list_path is not None else "every" if self.every is not None else "motion"


def camera_poses(index: FrameIndex, keys: Sequence[str]) -> np.ndarray:
    """n x 4 x 4 ``T_cam_from_world`` of ``keys`` from their meta files; an error names a meta without one."""
    out = np.empty((len(keys), 4, 4))
    for i, key in enumerate(keys):
        T = index.read_meta(key)["rotation_translation_matrix"]
        if T is None:
            raise BadInputError(f"{index.root}: {key} meta",
                                "no rotation_translation_matrix (camera pose): cannot choose keyframes by motion")
        out[i] = T
    return out


def choose_keyframes(index: FrameIndex, selection: KeyframeSelection) -> list[str]:
    """The keys ``selection`` picks from the real videos of ``index`` (a given list must exist there)."""
    if selection.list_path is not None:
        keys = read_frame_list(selection.list_path)
        present = set(index.keys())
        for key in keys:
            if key not in present:
                raise MissingFileError(f"{index.root}: {key}", f"frame {key} of {selection.list_path} is not in the dataset")
        return keys
    all_keys = index.keys(syn=False)
    if selection.every is not None:
        return every_kth(all_keys, selection.every)
    out: list[str] = []
    d = None if selection.motion_cm is None else selection.motion_cm / 100.0
    for _, video_keys in _by_video(all_keys):
        picked = select_by_motion(camera_poses(index, video_keys), d, selection.motion_deg)
        out.extend(video_keys[i] for i in picked)
    return out


# ----------------------------------------------------------------------------- export


@dataclass(frozen=True)
class KeyframeExport:
    """What export_keyframes wrote."""

    root: Path
    keys: list[str]
    n_objects: int
    n_copied: int
    bop_dir: Path | None = None
    densefusion_dir: Path | None = None
    n_train: int = 0  # frames in the DenseFusion train list (where written)


def copy_frame(src_prefix: Path, dst_prefix: Path, stamps: ContentStamps | None = None) -> bool:
    """Copy every ``src_prefix-*`` file to ``dst_prefix-*``, the meta last (through temporary names, keeping
    the modification times); False where every copy is already there with its source's stamp
    (:class:`ycbvideo.resume.ContentStamps`: an image's size and mtime, a meta.mat's or box.txt's size and
    content, so a pose rewritten with its mtime restored is copied again). ``stamps``: the digests' cache
    (default: none). A PNG to copy that is not whole (:func:`ycbvideo.formats.native.png_problem` with its
    image data inflated) is a BadInputError naming it, before anything of the frame is written."""
    stamps = ContentStamps() if stamps is None else stamps
    src_meta = src_prefix.with_name(src_prefix.name + META_SUFFIX)
    dst_meta = dst_prefix.with_name(dst_prefix.name + META_SUFFIX)
    existing_file(src_meta)
    files = [f for f in sorted(src_prefix.parent.glob(src_prefix.name + "-*")) if f != src_meta and f.is_file()]
    if all(stamps.stamp(f) == stamps.stamp(dst_prefix.with_name(f.name)) for f in [*files, src_meta]):
        return False
    for f in files:  # a copy is never decoded: its PNGs are checked whole (chunks, CRCs, the inflated data)
        if f.suffix == ".png" and (problem := png_problem(f.read_bytes(), inflate=True)):
            raise BadInputError(f, problem)
    dst_meta.unlink(missing_ok=True)  # the frame is incomplete until its meta is copied again
    for f in files:
        copy_atomic(f, dst_prefix.with_name(f.name))
    copy_atomic(src_meta, dst_meta)
    return True


def bop_test_targets(index: FrameIndex, keys: Sequence[str]) -> list[dict]:
    """BOP'19 test targets: one entry per (scene, image, object id) with its instance count."""
    out = []
    for key in sorted(keys, key=parse_key):
        scene, im = parse_key(key)
        counts = Counter(int(c) for c in index.read_meta(key)["cls_indexes"])
        out.extend({"im_id": im, "inst_count": n, "obj_id": c, "scene_id": scene} for c, n in sorted(counts.items()))
    return out


def densefusion_split(index: DatasetIndex, keyframes: Sequence[str]) -> tuple[list[str], list[str]]:
    """(train keys, test keys) of a root for DenseFusion-style lists: test = ``keyframes``; train = every
    frame of the real videos that hold no keyframe (so no training frame is a neighbour of a test frame,
    as in YCB-Video's split: test keyframes from 0048-0059, training on the other videos), then every
    data_syn frame."""
    test_videos = {parse_key(k)[0] for k in keyframes if not k.startswith("data_syn/")}
    train = [k for v in index.videos if int(v) not in test_videos for k in index.frames(v)]
    return train + index.syn_frames(), list(keyframes)


def write_densefusion_lists(index: DatasetIndex, keyframes: Sequence[str], folder: str | Path) -> int:
    """Write ``folder/train_data_list.txt``, ``test_data_list.txt`` (see ``densefusion_split``; lines
    ``data/NNNN/FFFFFF`` / ``data_syn/FFFFFF``, paths under ``index.root``) and ``classes.txt`` (where the
    set's ids are 1..N); returns the number of training frames."""
    folder = Path(folder)
    train, test = densefusion_split(index, keyframes)
    write_frame_list(folder / "train_data_list.txt", train, style="densefusion")
    write_frame_list(folder / "test_data_list.txt", test, style="densefusion")
    objects = index.objects
    if objects.ids == list(range(1, len(objects) + 1)):
        write_classes(folder / "classes.txt", objects)
    return len(train)


def export_keyframes(
    root: str | Path,
    out: str | Path,
    selection: KeyframeSelection,
    bop: bool = False,
    copy_models: bool = True,
    densefusion_lists: str | Path | None = None,
) -> KeyframeExport:
    """Choose keyframes from ``root`` and export them (and their ground truth) to ``out``.

    Resumable: a frame whose copies carry their sources' stamps (images: size and modification time;
    meta.mat, box.txt: size and content, digests cached in ``out/.ycbv-digests.json``) is kept, any other
    copied again (a frame changed in ``root``, or another root exported into ``out``); the temporary files
    of a killed run are removed first. One export per ``out`` at a time (a second stops naming the PID).

    Args:
        root: annotated YCB-Video root (data/NNNN/, models/).
        out: the new root; its ``image_sets/keyframe.txt`` is the list used.
        selection: how to choose.
        bop: also write a BOP test split to ``out/bop`` (ycbvideo.formats.bop.dataset.export_bop) with
            ``test_targets_bop19.json``.
        copy_models: copy ``models/<name>/`` of the classes present.
        densefusion_lists: also write DenseFusion's train/test lists of ``root`` to this folder
            (``write_densefusion_lists``; e.g. ``root/dataset_config``).
    """
    from ycbvideo.resume import output_lock

    index = open_dataset(root)
    out = Path(out)
    if densefusion_lists is not None and not isinstance(index, DatasetIndex):
        raise BadInputError(root, "DenseFusion lists name PNG files under a root: export them from the root the pack was made of")
    if out.resolve() == index.root.resolve():
        raise BadInputError(out, "the export folder must differ from the dataset root")
    keys = choose_keyframes(index, selection)
    if not keys:
        raise BadInputError(root, f"the {selection.method} selection chose no frames")
    with output_lock(out, "ycbv export-keyframes"):
        return _export_locked(index, out, keys, selection, bop, copy_models, densefusion_lists)


def remove_stale_frames(data: Path, keys: set[str]) -> list[Path]:
    """Delete the frame files (``NNNN/FFFFFF-*``) under an export's ``data`` folder whose key ``NNNN/FFFFFF``
    is not in ``keys``: an earlier export's frames (another selection) that keyframe.txt no longer lists.
    Returns the paths removed."""
    removed = []
    if not data.is_dir():
        return removed
    for video in data.iterdir():
        if not video.is_dir():
            continue
        for p in video.iterdir():
            frame = p.name.split("-")[0]
            if p.is_file() and "-" in p.name and frame.isdigit() and f"{video.name}/{frame}" not in keys:
                p.unlink()
                removed.append(p)
    return removed


def _export_locked(index: FrameIndex, out: Path, keys: list[str], selection: KeyframeSelection, bop: bool,
                   copy_models: bool, densefusion_lists: str | Path | None) -> KeyframeExport:
    """export_keyframes' copies and lists, with ``out`` locked and a killed run's temporaries removed."""
    from ycbvideo import __version__
    from ycbvideo.resume import remove_temporaries

    root = index.root
    remove_temporaries(out)
    n_copied, classes = 0, Counter()
    stamps = ContentStamps(out / DIGESTS_NAME)  # unchanged meta.mat files (sources and copies) are not read again
    for key in keys:
        if isinstance(index, DatasetIndex):
            n_copied += copy_frame(index.prefix(key), out / "data" / key, stamps)
        elif not frame_file(out / "data" / key, "meta.mat").is_file():  # a pack: its frames written out
            write_frame(out / "data" / key, index.read(key))
            n_copied += 1
        classes.update(int(c) for c in index.read_meta(key)["cls_indexes"])
    stamps.save()
    remove_stale_frames(out / "data", set(keys))
    write_frame_list(out / "image_sets" / "keyframe.txt", keys)
    objects = index.objects
    if objects.ids == list(range(1, len(objects) + 1)):
        write_classes(out / "image_sets" / "classes.txt", objects)
    if copy_models and index.models_dir.is_dir():
        for c in sorted(classes):
            src = index.models_dir / objects.name_of(c)
            if src.is_dir():
                shutil.copytree(src, out / "models" / objects.name_of(c), dirs_exist_ok=True)
        for name in (OBJECTS_FILE, MODELS_INFO_FILE):  # the set's own records travel with its models
            if (index.models_dir / name).is_file():
                (out / "models").mkdir(parents=True, exist_ok=True)
                shutil.copy2(index.models_dir / name, out / "models" / name)
    bop_dir = None
    if bop:
        from ycbvideo.formats.bop.dataset import export_bop

        bop_dir = out / "bop"
        export_bop(root if isinstance(index, DatasetIndex) else out, bop_dir, keys=keys, split="test")
        write_text_atomic(bop_dir / "test_targets_bop19.json", json.dumps(bop_test_targets(index, keys), indent=1))
    df_dir, n_train = None, 0
    if densefusion_lists is not None:
        df_dir = Path(densefusion_lists)
        n_train = write_densefusion_lists(index, keys, df_dir)
    record = {"source": str(index.root.resolve()), "selection": asdict(selection), "method": selection.method,
              "frames": len(keys), "objects": sum(classes.values()), "bop": bop,
              "densefusion_lists": None if df_dir is None else str(df_dir.resolve()), "ycbv": __version__,
              "created": datetime.now(timezone.utc).isoformat(timespec="seconds")}
    write_text_atomic(out / "export_keyframes.json", json.dumps(record, indent=1) + "\n")
    return KeyframeExport(out, keys, sum(classes.values()), n_copied, bop_dir, df_dir, n_train)
