"""BOP format export and import (the layout of bop_toolkit's docs/bop_datasets_format.md).

Export writes, for frames of a YCB-Video root, a BOP dataset ``OUT``:

- ``OUT/<split>/<scene:06d>/``: ``scene_camera.json`` (cam_K, depth_scale = mm per depth unit,
  cam_R_w2c / cam_t_w2c (mm) where the frame has a camera pose), ``scene_gt.json`` (cam_R_m2c row-major,
  cam_t_m2c in mm, obj_id), ``scene_gt_info.json`` (bbox_obj, bbox_visib, px_count_all, px_count_valid,
  px_count_visib, visib_fract: ycbvideo.formats.bop.info, as bop_toolkit's calc_gt_info), ``rgb/``, ``depth/``
  (the 16-bit values as they are), ``mask/`` and ``mask_visib/`` (``{im_id:06d}_{gt_id:06d}.png``, 0/255);
- ``OUT/models/``: ``obj_{obj_id:06d}.ply`` (mm), ``models_info.json`` (diameter, min/size/max, symmetries)
  and our ``objects.json`` (obj_id <-> name, so that names come back on import);
- ``OUT/camera.json`` (fx, fy, cx, cy, width, height, depth_scale of the first frame),
  ``OUT/test_targets_bop19.json`` for a test split (objects with visib_fract >= 0.1 per image, as
  bop_toolkit's create_test_targets), and ``OUT/ycbv_bop.json``: what ycbv wrote (the model frame, the
  per-object offsets between the frames, the splits).

Model frames (ycbvideo.formats.bop.models): ``frame="ycbv"`` keeps the model files' frame (YCB-Video's
points.xyz); ``frame="bop"`` re-centres each model on its bounding box as BOP's release of YCB-Video
does, poses and models alike. ``ycbv_bop.json`` says which, with the offsets in mm.

``obj_id`` is the object's id in the root's object set (for YCB-Video, the class id, as in BOP's YCB-V);
video ids are scene ids and frame numbers image ids. Synthetic frames (``data_syn/FFFFFF``) go, as BOP's
synthetic splits, into scenes of 1,000 images: scene ``FFFFFF // 1000``, image ``FFFFFF % 1000``.

Import reads all of it back (:func:`import_bop`). Millimetres appear only in the files.
"""

from __future__ import annotations

import json
from collections import Counter
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np

from ycbvideo.atomic import atomic_path, copy_atomic, write_text_atomic
from ycbvideo.formats.bop.info import BOP_DELTA, gt_infos
from ycbvideo.formats.bop.models import (MM, bbox_centres, check_frame, model_files, model_set_geometry, offsets_for, pose_from_bop,
                         pose_to_bop, read_model_ply, shift_info)
from ycbvideo.errors import BadInputError, MissingFileError, UnknownObjectError, check_output_dir
from ycbvideo.formats.bop.models import export_models as write_models_folder
from ycbvideo.formats.frame import Frame, ObjectAnnotation
from ycbvideo.geometry.camera import check_intrinsics
from ycbvideo.formats.image_sets import make_key, parse_key, write_classes, write_frame_list
from ycbvideo.formats.index import SYN_PREFIX, DatasetIndex
from ycbvideo.formats.native import read_color, read_depth, write_boxes, write_frame, write_meta
from ycbvideo.models.model_set import ModelSet, write_points_xyz
from ycbvideo.models.objects import (ObjectInfo, ObjectSet, check_bop_names, load_object_set, object_info_from_points,
                                     read_models_info)
from ycbvideo.validate import float_array, read_json_file

SYN_IMAGES_PER_SCENE = 1000
TARGETS_FILE = "test_targets_bop19.json"
META_FILE = "ycbv_bop.json"
#: A scene folder's image folders, as our export writes them.
IMAGE_FOLDERS = ("rgb", "depth", "mask", "mask_visib")
VISIB_TARGET_MIN = 0.1  # bop_toolkit's visib_gt_min for the BOP'19 test targets


@dataclass(frozen=True)
class BopExportResult:
    """What export_bop wrote: the split folder, the number of images and of object instances."""

    split_dir: Path
    n_images: int
    n_instances: int
    frame: str = "ycbv"
    targets: int = 0
    hull_masks: list[str] = field(default_factory=list)


@dataclass
class RotationRounding:
    """What projecting BOP's rounded rotations onto the nearest rotation changed (bop_import.json).

    Attributes:
        read: rotations read (cam_R_m2c and cam_R_w2c).
        projected: those moved, by more than ``PROJECTED_MIN`` (a rotation exact to float32 precision is
            kept as written, and not counted).
        largest: the largest correction max |R_nearest - R| over all entries (dimensionless).
        where: the field of the largest correction.
    """

    read: int = 0
    projected: int = 0
    largest: float = 0.0
    where: str = ""

    PROJECTED_MIN = 1e-6

    def rotation(self, values: object, where: str) -> np.ndarray:
        """The 3x3 rotation nearest to 9 row-major numbers within rounding (ycbvideo.geometry.nearest_rotation),
        counted here; BadInputError naming ``where`` for anything no rounding explains."""
        from ycbvideo.geometry import nearest_rotation

        matrix = float_array(values, where, f"expected 9 numbers (a row-major 3x3 rotation), got {values!r}", (3, 3))
        R, correction = nearest_rotation(matrix, where)
        self.read += 1
        if correction <= self.PROJECTED_MIN:
            return matrix  # a rotation to float32 precision is kept as written (round trips stay exact)
        self.projected += 1
        if correction > self.largest:
            self.largest, self.where = correction, where
        return R

    def to_json(self) -> dict:
        """The bop_import.json record."""
        return {"read": self.read, "projected": self.projected, "largest_correction": self.largest,
                "largest_at": self.where or None,
                "about": "rotations within rounding of orthonormal (max |R R^T - I| <= 0.05) projected to the "
                         f"nearest rotation (SVD); 'projected' counts corrections above {self.PROJECTED_MIN:g}"}

    def summary(self) -> str:
        """One sentence for the command's report, or "" where nothing was moved."""
        if not self.projected:
            return ""
        return (f"{self.projected} of {self.read} rotations projected onto the nearest rotation (released values are "
                f"rounded; largest correction {self.largest:.2g}, at {self.where})")


@dataclass
class BopImportResult:
    """What import_bop wrote: the keys, the frame the poses are in, the object set, counts."""

    keys: list[str]
    frame: str
    objects: ObjectSet
    gt_only: int = 0
    models: list[str] = field(default_factory=list)
    rotations: RotationRounding = field(default_factory=RotationRounding)


def _json_dump(path: Path, data: object) -> None:
    write_text_atomic(path, json.dumps(data, indent=1) + "\n")


def _write_mask(path: Path, mask: np.ndarray) -> None:
    import cv2

    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        if not cv2.imwrite(str(tmp), mask.astype(np.uint8) * 255):
            raise BadInputError(path, "cannot write mask PNG")


def bop_scene_image(key: str) -> tuple[int, int]:
    """(BOP scene id, image id) of a frame key: (video, frame) for "NNNN/FFFFFF"; for "data_syn/FFFFFF"
    scenes of 1,000 images."""
    if key.startswith(SYN_PREFIX):
        frame = key[len(SYN_PREFIX):]
        if not (frame.isdigit() and len(frame) == 6):
            raise BadInputError(key, "expected 'data_syn/FFFFFF'")
        return int(frame) // SYN_IMAGES_PER_SCENE, int(frame) % SYN_IMAGES_PER_SCENE
    return parse_key(key)


def gt_entry(T_cam_from_obj: np.ndarray, obj_id: int) -> dict:
    """One scene_gt.json entry: rotation row-major, translation in mm."""
    T = np.asarray(T_cam_from_obj, dtype=np.float64)
    return {"cam_R_m2c": [float(v) for v in T[:3, :3].reshape(-1)], "cam_t_m2c": [float(v) * MM for v in T[:3, 3]],
            "obj_id": int(obj_id)}


def camera_entry(frame: Frame) -> dict:
    """One scene_camera.json entry (depth_scale: mm per depth PNG unit)."""
    entry = {"cam_K": [float(v) for v in np.asarray(frame.K).reshape(-1)], "depth_scale": MM / float(frame.factor_depth)}
    if frame.T_cam_from_world is not None:
        entry["cam_R_w2c"] = [float(v) for v in frame.T_cam_from_world[:3, :3].reshape(-1)]
        entry["cam_t_w2c"] = [float(v) * MM for v in frame.T_cam_from_world[:3, 3]]
    return entry


def camera_json(frame: Frame) -> dict:
    """BOP ``camera.json`` of a frame's camera."""
    K = np.asarray(frame.K, dtype=np.float64)
    return {"cx": float(K[0, 2]), "cy": float(K[1, 2]), "depth_scale": MM / float(frame.factor_depth),
            "fx": float(K[0, 0]), "fy": float(K[1, 1]), "height": frame.height, "width": frame.width}


def test_targets(gt: Mapping[int, Mapping[str, list]], infos: Mapping[int, Mapping[str, list]],
                 visib_min: float = VISIB_TARGET_MIN) -> list[dict]:
    """BOP'19 test targets: per (scene, image, obj_id) the number of instances with visib_fract >= visib_min.

    ``gt`` / ``infos``: scene id -> scene_gt / scene_gt_info contents (string image keys).
    """
    out = []
    for scene in sorted(gt):
        for im in sorted(gt[scene], key=int):
            counts = Counter(g["obj_id"] for g, i in zip(gt[scene][im], infos[scene][im]) if i["visib_fract"] >= visib_min)
            out.extend({"im_id": int(im), "inst_count": n, "obj_id": int(o), "scene_id": int(scene)}
                       for o, n in sorted(counts.items()))
    return out


def _remove_stale_images(sdir: Path, im_ids: set[int]) -> list[Path]:
    """Delete the images, depths and masks of an earlier export in scene folder ``sdir`` whose image id is
    not in ``im_ids`` (this export's): the scene's new scene_gt.json lists only these. Returns the paths."""
    removed = []
    for sub in IMAGE_FOLDERS:
        folder = sdir / sub
        if not folder.is_dir():
            continue
        for p in folder.iterdir():
            head = p.name.split(".")[0].split("_")[0]
            if p.is_file() and head.isdigit() and int(head) not in im_ids:
                p.unlink()
                removed.append(p)
    return removed


#: The files our export writes in a scene folder beside its image folders (which _remove_stale_images empties).
SCENE_FILES = ("scene_camera.json", "scene_gt.json", "scene_gt_info.json")


def _recorded_scenes(out: Path, split: str) -> set[int]:
    """The scene ids of ``split`` that ``OUT/ycbv_bop.json`` says our exports wrote (empty where none)."""
    path = out / META_FILE
    meta = read_json_file(path) if path.is_file() else {}
    scenes = meta.get("splits", {}).get(split, {}).get("scenes", []) if isinstance(meta, dict) else []
    if not isinstance(scenes, list) or not all(isinstance(s, int) for s in scenes):
        raise BadInputError(f"{path}: splits.{split}.scenes", "must be a list of scene ids; remove the folder "
                                                              "or export into a new one")
    return set(scenes)


def _record_scenes(out: Path, split: str, scenes: set[int]) -> None:
    """Add ``scenes`` to the scenes ``OUT/ycbv_bop.json`` records for ``split``, before they are written: a
    killed export's scene folders stay known as ours (the finished export's record replaces the list)."""
    path = out / META_FILE
    meta = read_json_file(path) if path.is_file() else {}
    record = meta.setdefault("splits", {}).setdefault(split, {})
    record["scenes"] = sorted(set(record.get("scenes", [])) | scenes)
    _json_dump(path, meta)


def _remove_stale_scenes(split_dir: Path, stale: Iterable[int]) -> list[Path]:
    """Delete what an earlier export of ours wrote in the scene folders ``stale`` of ``split_dir`` (their
    images, masks and scene JSON files), then the folders where nothing else is left: a user's own files
    there, and scene folders no record of ours names, are kept. Returns the paths removed."""
    removed: list[Path] = []
    for scene in sorted(stale):
        sdir = split_dir / f"{scene:06d}"
        if not sdir.is_dir():
            continue
        removed += _remove_stale_images(sdir, set())
        for name in SCENE_FILES:
            if (sdir / name).is_file():
                (sdir / name).unlink()
                removed.append(sdir / name)
        for folder in (*(sdir / sub for sub in IMAGE_FOLDERS), sdir):
            if folder.is_dir() and not any(folder.iterdir()):
                folder.rmdir()
                removed.append(folder)
    return removed


def _copy_rgb(src: Path, dst: Path, frame: Frame) -> None:
    if frame.background_mask is None:
        copy_atomic(src, dst)
    else:  # RGBA data_syn colour: BOP rgb is 3-channel
        from ycbvideo.formats.native import write_color

        write_color(dst, frame.rgb)


def _update_meta(out: Path, split: str, record: dict) -> None:
    """Merge this export into ``OUT/ycbv_bop.json`` (one frame per dataset: a second export must agree)."""
    from ycbvideo import __version__

    path = out / META_FILE
    meta = read_json_file(path) if path.is_file() else {}
    if meta.get("model_frame", record["model_frame"]) != record["model_frame"]:
        raise BadInputError(path, f"this BOP folder holds {meta['model_frame']}-frame data; export with the same frame")
    offsets = {**meta.get("frame_offsets_mm", {}), **record.pop("frame_offsets_mm")}
    splits = {**meta.get("splits", {}), split: record.pop("split")}
    meta.update(record)
    meta.update({"frame_offsets_mm": offsets, "splits": splits, "ycbv": __version__,
                 "created": datetime.now(timezone.utc).isoformat(timespec="seconds")})
    _json_dump(path, meta)


def export_bop(ycbv_root: str | Path, out: str | Path, **options: Any) -> BopExportResult:
    """:func:`export_bop_unlocked` (its docstring says what is written and the options) holding ``out``'s
    lock (:func:`ycbvideo.resume.output_lock`): a second export into the same OUT stops at once (exit 5,
    naming the first one's PID) instead of mixing two exports' images; a killed export's temporary files
    are removed first."""
    from ycbvideo.resume import output_lock, remove_temporaries

    check_output_dir(out, "BOP output folder")
    with output_lock(out, "ycbv bop export"):
        remove_temporaries(out)
        return export_bop_unlocked(ycbv_root, out, **options)


def export_bop_unlocked(
    ycbv_root: str | Path,
    out: str | Path,
    keys: Iterable[str] | None = None,
    split: str = "test",
    models: ModelSet | None = None,
    export_models: bool = True,
    frame: str = "ycbv",
    delta: float = BOP_DELTA,
    targets: bool | None = None,
) -> BopExportResult:
    """Export frames of a YCB-Video root (real videos, or data_syn: see the module doc) as a BOP split.

    Args:
        ycbv_root: the YCB-Video root (data/NNNN/..., models/).
        out: BOP dataset folder; the split goes to ``out/split`` and models to ``out/models``.
        keys: frame keys ("NNNN/FFFFFF" or "data_syn/FFFFFF") to export; default all real-video frames.
        models: models with meshes (for masks, gt info and models/); default ``ycbv_root/models``.
        export_models: write ``out/models``.
        frame: model frame of poses and models: "ycbv" (the model files') or "bop" (re-centred).
        delta: visibility tolerance (m), BOP's 15 mm by default.
        targets: write ``out/test_targets_bop19.json``; default for splits named ``test*``.
    Masks and gt info are rendered from each model's mesh; a model with only points.xyz is rendered as
    the convex hull of its points (logged, and listed in ``hull_masks`` and ycbv_bop.json).
    Into a used OUT, the split ends holding only this export: an earlier export's scene folders that
    ``keys`` do not reach are removed once the new scenes are written (known as ours by ycbv_bop.json's
    record of the split's scenes, which names a scene before its folder is written; a user's own files
    there and folders no record names are kept), and so are its images in the scenes kept.

    Raises:
        BadInputError when an annotated object has no model.
    """
    from ycbvideo.render import Renderer

    check_frame(frame)
    index = DatasetIndex(ycbv_root)
    out = Path(out)
    keys = list(index.keys(syn=False) if keys is None else keys)
    models = _export_model_set(index, models)
    offsets = bbox_centres(model_set_geometry(models))
    by_scene = _images_by_scene(keys)
    split_dir = out / split
    _record_scenes(out, split, set(by_scene))
    render_models, hulls = _render_models(models)
    vertices = {m.name: np.asarray(m.mesh.vertices) for m in render_models}
    written = _SplitRecords()
    with Renderer(render_models) as renderer:
        ctx = _FrameExport(index, renderer, vertices, offsets, frame, delta, models.root)
        for scene, scene_keys in sorted(by_scene.items()):
            _export_scene(ctx, split_dir / f"{scene:06d}", scene, scene_keys, written)
    _remove_stale_scenes(split_dir, _recorded_scenes(out, split) - set(by_scene))  # an earlier export's
    if export_models:
        write_models_folder(models, out / "models", frame, objects=index.objects)
    if written.first is not None:
        _json_dump(out / "camera.json", camera_json(written.first))
    n_targets = _write_targets(out, written, targets if targets is not None else split.startswith("test"))
    _update_meta(out, split, {
        "model_frame": frame, "units": "mm", "delta_mm": delta * MM, "source": str(index.root.resolve()),
        "frame_offsets_mm": {str(i): [float(v) * MM for v in c] for i, c in offsets.items()},
        "split": {"images": len(keys), "instances": written.n_instances, "scenes": sorted(by_scene)},
        "objects": "models/objects.json",
        "masks_from_points_hull": hulls,
        "about": "model_frame 'ycbv': poses and models in the model files' frame (YCB-Video points.xyz); 'bop': "
                 "re-centred on each model's bounding box (p_bop = p_ycbv - offset), as BOP's YCB-V",
    })
    return BopExportResult(split_dir, len(keys), written.n_instances, frame, n_targets, hulls)


def _export_model_set(index: DatasetIndex, models: ModelSet | None) -> ModelSet:
    """``models``, or the root's ``models/`` (with its object set) where None.

    Raises:
        MissingFileError when the root has no models/ folder."""
    if models is not None:
        return models
    if not index.models_dir.is_dir():
        raise MissingFileError(index.models_dir, "BOP masks and visib_fract need the object meshes (models/)")
    return ModelSet.load(index.models_dir, objects=index.objects)


def _images_by_scene(keys: Iterable[str]) -> dict[int, list[tuple[int, str]]]:
    """Frame keys grouped by BOP scene id: scene -> [(image id, key)] in the keys' order."""
    by_scene: dict[int, list[tuple[int, str]]] = {}
    for k in keys:
        scene, im = bop_scene_image(k)
        by_scene.setdefault(scene, []).append((im, k))
    return by_scene


@dataclass(frozen=True)
class _FrameExport:
    """What exporting one frame needs: the source root, the mask renderer, the render models' vertices (m,
    model frame) by name, the per-class bbox centres (m) for ``frame="bop"``, the model frame, the visibility
    tolerance (m) and the models folder (for error messages)."""

    index: DatasetIndex
    renderer: Any
    vertices: dict[str, np.ndarray]
    offsets: dict[int, np.ndarray]
    frame: str
    delta: float
    models_root: Path


@dataclass
class _SplitRecords:
    """The split's records gathered scene by scene: scene -> scene_gt / scene_gt_info contents, the instance
    count and the first frame read (for camera.json)."""

    gt: dict[int, dict] = field(default_factory=dict)
    info: dict[int, dict] = field(default_factory=dict)
    n_instances: int = 0
    first: Frame | None = None


def _export_scene(ctx: _FrameExport, sdir: Path, scene: int, scene_keys: list[tuple[int, str]],
                  written: _SplitRecords) -> None:
    """One scene folder: its images (stale ones removed), masks and the three scene JSON files; adds its
    records to ``written``."""
    _remove_stale_images(sdir, {im for im, _ in scene_keys})
    cams, gts, infos = {}, {}, {}
    for im_id, k in sorted(scene_keys):
        fr = _export_image(ctx, sdir, im_id, k)
        written.first = written.first or fr
        cams[str(im_id)], gts[str(im_id)], infos[str(im_id)] = _image_records(ctx, sdir, im_id, fr)
        written.n_instances += len(fr.objects)
    _json_dump(sdir / "scene_camera.json", cams)
    _json_dump(sdir / "scene_gt.json", gts)
    _json_dump(sdir / "scene_gt_info.json", infos)
    written.gt[scene], written.info[scene] = gts, infos


def _export_image(ctx: _FrameExport, sdir: Path, im_id: int, key: str) -> Frame:
    """Frame ``key`` read, checked to have every object's model, and its rgb/ (and depth/) image copied;
    returns the frame.

    Raises:
        BadInputError when an annotated object has no model."""
    fr = ctx.index.read(key, vertmap=False)
    for o in fr.objects:
        if o.name not in ctx.vertices:
            raise BadInputError(f"{ctx.index.prefix(key)}-meta.mat", f"{o.name} has no model in {ctx.models_root}: "
                                                                   "BOP masks and visib_fract are rendered from it")
    prefix = ctx.index.prefix(key)
    _copy_rgb(Path(f"{prefix}-color.png"), sdir / "rgb" / f"{im_id:06d}.png", fr)
    if fr.depth is not None:
        copy_atomic(f"{prefix}-depth.png", sdir / "depth" / f"{im_id:06d}.png")
    return fr


def _image_records(ctx: _FrameExport, sdir: Path, im_id: int, fr: Frame) -> tuple[dict, list[dict], list[dict]]:
    """One image's scene_camera entry, scene_gt entries (poses in ``ctx.frame``) and scene_gt_info entries;
    writes its mask/ and mask_visib/ images."""
    gts = [gt_entry(pose_to_bop(o.T_cam_from_obj, ctx.offsets[o.class_id]) if ctx.frame == "bop"
                    else o.T_cam_from_obj, o.class_id) for o in fr.objects]
    computed = gt_infos(ctx.renderer, fr.camera, [(o.name, o.T_cam_from_obj) for o in fr.objects],
                        ctx.vertices, fr.depth, ctx.delta)
    for gt_id, info in enumerate(computed):
        _write_mask(sdir / "mask" / f"{im_id:06d}_{gt_id:06d}.png", info.mask)
        _write_mask(sdir / "mask_visib" / f"{im_id:06d}_{gt_id:06d}.png", info.mask_visib)
    return camera_entry(fr), gts, [i.entry for i in computed]


def _write_targets(out: Path, written: _SplitRecords, write: bool) -> int:
    """``OUT/test_targets_bop19.json`` from the split's records where ``write``; returns the targets written."""
    if not write:
        return 0
    found = test_targets(written.gt, written.info)
    _json_dump(out / TARGETS_FILE, found)
    return len(found)


def _render_models(models: ModelSet) -> tuple[ModelSet, list[str]]:
    """The models to render masks from: each model's mesh, or for a model with only points.xyz the
    convex hull of its points (logged, and listed in the second value: such masks cover concavities)."""
    import logging

    import trimesh

    from ycbvideo.models.model_set import ObjectModel

    out, hulls = [], []
    for m in models:
        if m.mesh_path is not None and Path(m.mesh_path).is_file():
            out.append(m)
            continue
        copy = ObjectModel(m.name, m.folder, mesh_path=m.mesh_path, info=m.info)
        copy.__dict__["mesh"] = trimesh.convex.convex_hull(m.points)  # fills the cached_property
        out.append(copy)
        hulls.append(m.name)
    if hulls:
        logging.getLogger(__name__).warning("BOP masks of %s from the convex hull of points.xyz (no mesh)", ", ".join(hulls))
    return ModelSet(out, models.root, models.objects), hulls


# ----------------------------------------------------------------------------- import


def _dataset_meta(split_dir: Path) -> dict:
    path = split_dir.parent / META_FILE
    return read_json_file(path) if path.is_file() else {}


def bop_object_set(models_dir: Path | None, gt_ids: Iterable[int], objects: ObjectSet | None = None) -> ObjectSet:
    """The object set of a BOP dataset: our ``objects.json`` beside models_info.json where present; else
    ``objects`` (names by id, e.g. the YCB-Video set for BOP's YCB-V), with the geometry of
    models_info.json; else models_info.json's ids named ``obj_000001``...; else the obj_ids of the ground
    truth, named so.

    Raises BadInputError naming both files where ``objects`` and the dataset's objects.json name an id
    differently, or where a set names an object ``obj_NNNNNN`` with an id other than NNNNNN (never a
    silent renaming); UnknownObjectError where models_info.json has an id ``objects`` lacks."""
    data = str(models_dir / "models_info.json") if models_dir is not None else "the BOP ground truth's obj_ids"
    if objects is not None:
        check_bop_names(objects, objects.source or "the object set given", data)
    if models_dir is not None and (models_dir / "objects.json").is_file():
        own = load_object_set(models_dir / "objects.json")
        check_bop_names(own, str(models_dir / "objects.json"), data)
        if objects is not None:
            objects.require_agreement(own, objects.source or "the object set given", str(models_dir / "objects.json"))
        return own
    info = read_models_info(models_dir / "models_info.json") if models_dir is not None and (
        models_dir / "models_info.json").is_file() else None
    if objects is not None:
        if info is None:
            return objects
        names = {o.id: o.name for o in objects}
        missing = [o.id for o in info if o.id not in names]
        if missing:
            raise UnknownObjectError(f"{models_dir / 'models_info.json'}: obj_id {missing[0]}",
                                     f"not an id of the object set given ({len(objects)} objects)")
        return objects.with_info({names[o.id]: ObjectInfo(o.id, names[o.id], o.symmetry, o.symmetric, o.diameter,
                                                          o.extents, o.bbox_min) for o in info})
    if info is not None:
        return info
    ids = sorted(set(int(i) for i in gt_ids))
    if not ids:
        raise BadInputError("BOP split", "no objects in its ground truth and no models_info.json")
    return ObjectSet([ObjectInfo(i, f"obj_{i:06d}") for i in ids], source="BOP ground truth obj_ids")


def classes_set(objects: ObjectSet) -> ObjectSet:
    """The set classes.txt lists: ``objects`` with every id missing from 1..max_id filled by a placeholder
    named ``obj_NNNNNN`` (BOP's form), since classes.txt numbers objects by line (LM-O's obj_ids 1, 5, 6, ...
    keep their numbers; the placeholders have no model)."""
    present = set(objects.ids)
    fill = [ObjectInfo(i, f"obj_{i:06d}") for i in range(1, objects.max_id + 1) if i not in present]
    return ObjectSet([*objects, *fill], objects.source) if fill else objects


def _scene_dirs(split_dir: Path, scenes: Iterable[int] | None) -> list[Path]:
    wanted = None if scenes is None else {int(s) for s in scenes}
    return [p for p in sorted(split_dir.iterdir())
            if p.is_dir() and p.name.isdigit() and (wanted is None or int(p.name) in wanted)]


def _pose(g: dict, where: str, rounding: RotationRounding) -> np.ndarray:
    """4x4 T_cam_from_obj (metres) of a scene_gt.json entry (cam_R_m2c row-major, cam_t_m2c in mm)."""
    try:
        R = np.asarray(g["cam_R_m2c"], dtype=np.float64).reshape(3, 3)
        t = np.asarray(g["cam_t_m2c"], dtype=np.float64).reshape(3)
    except (KeyError, TypeError, ValueError):
        raise BadInputError(where, "expected cam_R_m2c (9 numbers), cam_t_m2c (3 numbers, mm)") from None
    if not np.all(np.isfinite(t)):
        raise BadInputError(f"{where}: cam_t_m2c", f"expected finite numbers, got {t.tolist()}")
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = rounding.rotation(R, f"{where}: cam_R_m2c"), t / MM
    return T


def _read_image(sdir: Path, im_id: int) -> np.ndarray | None:
    """H x W x 3 uint8 RGB of ``rgb/`` (png or jpg) or ``gray/``; None where the split has no image."""
    import cv2

    for sub in ("rgb", "gray"):
        for ext in (".png", ".jpg", ".tif"):
            p = sdir / sub / f"{im_id:06d}{ext}"
            if not p.is_file():
                continue
            if ext == ".png" and sub == "rgb":
                return read_color(p)[0]
            img = cv2.imread(str(p), cv2.IMREAD_COLOR)
            if img is None:
                raise BadInputError(p, "cannot decode image")
            return np.ascontiguousarray(img[:, :, ::-1])
    return None


def _factor_depth(depth_scale: float) -> float:
    """YCB-Video factor_depth (units per metre) keeping BOP's 16-bit values: 1000 / depth_scale where that
    is a whole number meta.mat can hold, else 10000 (0.1 mm)."""
    f = MM / depth_scale
    return float(round(f)) if abs(f - round(f)) < 1e-6 and 1 <= round(f) <= 65535 else 10000.0


def _read_mask(path: Path, shape: tuple[int, int]) -> np.ndarray | None:
    import cv2

    if not path.is_file():
        return None
    m = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if m is None or m.shape[:2] != shape:
        raise BadInputError(path, f"unreadable mask, or not {shape[1]}x{shape[0]} as the image")
    return m > 0


def _import_image(sdir: Path, im_id: int, cam: dict, gt: list, info: list | None, objects: ObjectSet,
                  offsets: Mapping[int, np.ndarray] | None, default_scale: float,
                  rounding: RotationRounding) -> tuple[Frame, bool]:
    """One BOP image as a Frame; (frame, whether it has an image). Rotations go through ``rounding``."""
    where = sdir / "scene_camera.json"
    if cam is None or "cam_K" not in cam:
        raise BadInputError(where, f"no cam_K for image {im_id}")
    K = float_array(cam["cam_K"], f"{where}: image {im_id}, cam_K", "expected 9 numbers (3x3 row by row)", (3, 3))
    check_intrinsics(f"{where}: image {im_id}, cam_K", K)
    depth_scale = float(cam.get("depth_scale", default_scale))
    annotations = []
    for i, g in enumerate(gt):
        w = f"{sdir / 'scene_gt.json'}: image {im_id}, gt {i}"
        oid = int(g.get("obj_id", -1))
        if oid not in objects:
            raise UnknownObjectError(w, f"obj_id {oid} is not in the object set ({len(objects)} objects, ids {objects.ids[:6]}...)")
        T = _pose(g, w, rounding)
        if offsets is not None:
            T = pose_from_bop(T, offsets[oid])
        box = None
        bbox = info[i].get("bbox_obj") if info is not None and i < len(info) else None
        if bbox is not None and len(bbox) == 4 and bbox[2] >= 0:
            x, y, bw, bh = (float(v) for v in bbox)
            box = (x, y, x + bw, y + bh)
        annotations.append(ObjectAnnotation(objects.name_of(oid), T, box=box, class_id=oid))
    T_cw = None
    if "cam_R_w2c" in cam and "cam_t_w2c" in cam:
        T_cw = np.eye(4)
        T_cw[:3, :3] = rounding.rotation(cam["cam_R_w2c"], f"{where}: image {im_id}: cam_R_w2c")
        T_cw[:3, 3] = np.asarray(cam["cam_t_w2c"], dtype=np.float64).reshape(3) / MM
    factor = _factor_depth(depth_scale)
    rgb = _read_image(sdir, im_id)
    if rgb is None:
        return Frame(np.zeros((0, 0, 3), np.uint8), None, None, K, annotations, T_cam_from_world=T_cw,
                     factor_depth=factor), False
    depth_path = sdir / "depth" / f"{im_id:06d}.png"
    depth = read_depth(depth_path, factor_depth=MM / depth_scale) if depth_path.is_file() else None
    label, instance = None, None
    for i, o in enumerate(annotations):
        mask = _read_mask(sdir / "mask_visib" / f"{im_id:06d}_{i:06d}.png", rgb.shape[:2])
        if mask is None:
            continue
        if label is None:
            label, instance = np.zeros(rgb.shape[:2], np.uint8), np.zeros(rgb.shape[:2], np.uint8)
        label[mask], instance[mask] = o.class_id, i + 1
    return Frame(rgb, depth, label, K, annotations, T_cam_from_world=T_cw, factor_depth=factor,
                 instance_label=instance), True


def import_bop_models(models_dir: str | Path, out: str | Path, objects: ObjectSet,
                      offsets: Mapping[int, np.ndarray] | None = None, n_points: int = 2620) -> ObjectSet:
    """BOP ``obj_NNNNNN.ply`` (mm) -> ``out/<name>/textured.ply`` and ``points.xyz`` (metres), moved by
    ``+offsets[id]`` (BOP frame -> model files' frame) where given, and ``out/objects.json``.

    A mesh gives ``n_points`` points sampled uniformly by area on its surface (seed 0); a point cloud its
    vertices. Returns the set written (geometry from the converted models).
    """
    import trimesh

    out = Path(out)
    infos = {}
    for oid, ply in model_files(Path(models_dir)).items():
        if oid not in objects:
            raise UnknownObjectError(ply, f"obj_id {oid} is not in the object set ({len(objects)} objects)")
        info = objects.info(oid)
        geom = read_model_ply(ply)
        if offsets is not None:
            geom.apply_translation(offsets[oid])
        folder = out / info.name
        folder.mkdir(parents=True, exist_ok=True)
        if isinstance(geom, trimesh.Trimesh) and len(geom.faces):
            pts, _ = trimesh.sample.sample_surface(geom, n_points, seed=0)
            with atomic_path(folder / "textured.ply") as tmp:
                geom.export(tmp, file_type="ply")
        else:
            pts = np.asarray(geom.vertices)
        with atomic_path(folder / "points.xyz") as tmp:
            write_points_xyz(tmp, pts)
        sym = info.symmetry
        if offsets is not None:
            sym = shift_info(info, offsets[oid]).symmetry
        geo = object_info_from_points(oid, info.name, np.asarray(geom.vertices), sym)
        infos[info.name] = ObjectInfo(oid, info.name, sym, info.symmetric or bool(sym), info.diameter or geo.diameter,
                                      geo.extents, geo.bbox_min)  # models_info.json's diameter where it has one
    written = objects.with_info(infos)
    written.save(out / "objects.json")
    return written


def _source_offsets(meta: dict, objects: ObjectSet, reference: str | Path | None) -> tuple[str, dict | None]:
    """(the frame the imported poses will be in, id -> offset (m) to apply, or None to keep them)."""
    if meta.get("model_frame") == "ycbv":
        return "ycbv", None
    if meta.get("model_frame") == "bop" and reference is None:
        return "ycbv", {int(k): np.asarray(v, float) / MM for k, v in meta.get("frame_offsets_mm", {}).items()}
    if reference is None:
        return "bop", None
    geometry = model_set_geometry(ModelSet.load(reference))
    centres = bbox_centres(geometry)
    return "ycbv", {objects.id_of(o.name): centres[o.id] for o in geometry if o.name in objects and o.id in centres}


def import_bop(
    split_dir: str | Path,
    out_root: str | Path,
    scenes: Iterable[int] | None = None,
    models_dir: str | Path | None = None,
    objects: ObjectSet | None = None,
    ycbv_models: str | Path | None = None,
) -> BopImportResult:
    """Import BOP scenes as YCB-Video videos ``out_root/data/NNNN/FFFFFF-*`` (scene -> video, im_id -> frame).

    Labels and ``-instance.png`` come from ``mask_visib/``, boxes from ``bbox_obj``, depth from ``depth/``
    with the image's depth_scale. An image without rgb/ or gray/ still imports its ground truth
    (meta.mat and box.txt only), for evaluation.

    Rotations (cam_R_m2c, cam_R_w2c) are taken as released: BOP rounds them (LM-O's miss orthonormality by
    up to 1e-2), so one within rounding (max |R R^T - I| <= 0.05) is projected onto the nearest rotation
    and the count and the largest correction are recorded (``BopImportResult.rotations``, bop_import.json);
    anything beyond is a BadInputError naming the file, image and gt. ``image_sets/classes.txt`` lists the
    objects by id (gaps filled by placeholders: :func:`classes_set`).

    Args:
        split_dir: the split folder (``<dataset>/test``) holding ``<scene:06d>/``.
        out_root: the YCB-Video root to write.
        scenes: scene ids to import; default all.
        models_dir: BOP models folder (mm); default ``<dataset>/models`` where it exists. Converted to
            ``out_root/models/<name>/{textured.ply, points.xyz}`` and ``objects.json``.
        objects: names for the obj_ids where the dataset has no objects.json of ours (see bop_object_set).
        ycbv_models: a models folder in YCB-Video's frame: BOP-frame poses and models are moved into it
            (offsets = its models' bounding-box centres). A ycbv export in the BOP frame is moved back with
            the offsets it recorded.
    Returns:
        BopImportResult; ``out_root/bop_import.json`` records the source and the frame.
    """
    split_dir = Path(split_dir)
    if not split_dir.is_dir():
        raise MissingFileError(split_dir, "BOP split folder does not exist")
    out_root = Path(out_root)
    if models_dir is None and (split_dir.parent / "models").is_dir():
        models_dir = split_dir.parent / "models"
    models_dir = None if models_dir is None else Path(models_dir)
    meta = _dataset_meta(split_dir)
    cam_file = split_dir.parent / "camera.json"
    default_scale = float(read_json_file(cam_file).get("depth_scale", 1.0)) if cam_file.is_file() else 1.0
    sdirs = _scene_dirs(split_dir, scenes)
    scene_gts = {int(s.name): read_json_file(s / "scene_gt.json") for s in sdirs}
    gt_ids = [g.get("obj_id", -1) for gts in scene_gts.values() for im in gts.values() for g in im]
    objects = bop_object_set(models_dir, gt_ids, objects)
    frame, offsets = _source_offsets(meta, objects, ycbv_models)
    if offsets is not None:
        offsets_for(sorted(set(int(i) for i in gt_ids)), offsets, objects, str(split_dir))
    written, gt_only, rounding = [], 0, RotationRounding()
    for sdir in sdirs:
        scene = int(sdir.name)
        cams = read_json_file(sdir / "scene_camera.json")
        info_path = sdir / "scene_gt_info.json"
        infos = read_json_file(info_path) if info_path.is_file() else {}
        for im_key in sorted(scene_gts[scene], key=int):
            fr, has_image = _import_image(sdir, int(im_key), cams.get(im_key), scene_gts[scene][im_key],
                                          infos.get(im_key), objects, offsets, default_scale, rounding)
            key = make_key(scene, int(im_key))
            prefix = out_root / "data" / key
            if has_image:
                write_frame(prefix, fr)
            else:
                prefix.parent.mkdir(parents=True, exist_ok=True)
                write_boxes(f"{prefix}-box.txt", fr.objects)
                write_meta(f"{prefix}-meta.mat", fr)
                gt_only += 1
            written.append(key)
    model_names: list[str] = []
    if models_dir is not None and models_dir.is_dir() and model_files(models_dir):
        objects = import_bop_models(models_dir, out_root / "models", objects, offsets)
        model_names = [objects.name_of(i) for i in model_files(models_dir)]
    else:
        objects.save(out_root / "models" / "objects.json")
    write_classes(out_root / "image_sets" / "classes.txt", classes_set(objects))
    write_frame_list(out_root / "image_sets" / f"{split_dir.name}.txt", written)
    targets_file = split_dir.parent / TARGETS_FILE
    if targets_file.is_file():
        wanted = {make_key(int(t["scene_id"]), int(t["im_id"])) for t in read_json_file(targets_file)}
        write_frame_list(out_root / "image_sets" / "keyframe.txt", [k for k in written if k in wanted])
    _json_dump(out_root / "bop_import.json", {
        "source": str(split_dir.resolve()), "model_frame": frame, "frames": len(written), "ground_truth_only": gt_only,
        "models": str(models_dir) if models_dir else None, "rotations": rounding.to_json(),
        "about": "model_frame 'ycbv': poses in the frame of YCB-Video's model files; 'bop': as the BOP data "
                 "(each model re-centred on its bounding box), consistent with models/ written here"})
    return BopImportResult(written, frame, objects, gt_only, model_names, rounding)
