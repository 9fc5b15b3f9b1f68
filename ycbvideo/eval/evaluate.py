"""Evaluate pose predictions against a YCB-Video root and write the report.

The report (folder ``out``): ``table.csv`` and ``table.md`` (per class as PoseCNN's Table 1: ADD AUC and
ADD-S AUC, with ADD(-S) AUC and ADD-S < 2 cm as DenseFusion reports, then ALL pooled), ``errors.csv``
(every ground-truth instance's errors; ``inf`` for a miss), ``curves.png`` (accuracy-threshold curves)
and ``eval_config.json`` (the resolved config, counts and versions).
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
from dataclasses import asdict, dataclass, field, replace
from datetime import datetime, timezone
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Mapping, Sequence

import numpy as np

from ycbvideo.atomic import atomic_path
from ycbvideo.errors import BadInputError
from ycbvideo.eval.matching import matched_poses
from ycbvideo.eval.metrics import (ACCURACY_THRESHOLD, AUC_MAX_DISTANCE, ERRORS, OBJECT_MEAN, SCORES, ClassScores, InstanceErrors,
                                   ScoreColumn, instance_errors, score_table)
from ycbvideo.eval.predictions import PredictedObject, read_predictions
from ycbvideo.eval.targets import read_targets, target_mask
from ycbvideo.formats.index import DatasetIndex
from ycbvideo.formats.native import frame_file, read_meta_objects
from ycbvideo.formats.open import FrameIndex, open_dataset
from ycbvideo.models.classes import SymmetryConvention, default_objects
from ycbvideo.models.model_set import ModelSet
from ycbvideo.models.objects import ObjectSet, check_convention
from ycbvideo.provenance import versions

if TYPE_CHECKING:
    from ycbvideo.eval.bop import BopObject


@dataclass(frozen=True)
class EvalConfig:
    """What ``ycbv eval`` evaluates and how.

    Attributes:
        dataset: YCB-Video style root holding data/, models/ and image_sets/ (or its ``ycbv pack`` shards);
            its object set (image_sets/classes.txt with models/) names the objects and their symmetries.
        predictions: predictions file (.jsonl, .csv, BOP .csv) or toolbox/DenseFusion result folder.
        keyframes: frame list to evaluate on; None: ``dataset/image_sets/keyframe.txt``.
        symmetric: symmetry convention for ADD(-S) of the YCB-Video classes: "ycbv" (PoseCNN/DenseFusion)
            or "bop"; objects of other sets use their own symmetries (models_info.json / objects.json).
        out: report folder; None: no files written.
        max_distance: AUC upper threshold, metres (the toolbox: 0.1).
        threshold: accuracy threshold, metres (DenseFusion's ADD-S < 2 cm: 0.02).
        rois_folder: PoseCNN result folder giving the classes of DenseFusion result files.
        poses_field: which poses of a toolbox MAT file to evaluate ("poses", or PoseCNN's "poses_icp").
        bop_frame: the model frame of a BOP results CSV: "ycbv" (the models' own frame, as ycbv writes) or
            "bop" (BOP's YCB-V release: each model re-centred on its bounding box), converted with the
            models' boxes.
        bop_scores: the BOP'19 scores (VSD, MSSD, MSPD and their average recalls, ycbvideo.eval.bop):
            True, False, or None: computed where ``targets`` is given or the dataset is a BOP import
            (``bop_import.json`` at its root). VSD needs the frames' depth and the models' meshes.
        targets: a BOP targets file (test_targets_bop19.json): only its frames and, in each, the first
            ``inst_count`` instances of its objects are scored (the keyframe list is not read); None: every
            instance of the keyframe list.
    """

    dataset: str
    predictions: str
    keyframes: str | None = None
    symmetric: SymmetryConvention = "ycbv"
    out: str | None = None
    max_distance: float = AUC_MAX_DISTANCE
    threshold: float = ACCURACY_THRESHOLD
    rois_folder: str | None = None
    poses_field: str = "poses"
    bop_frame: str = "ycbv"
    bop_scores: bool | None = None
    targets: str | None = None

    def __post_init__(self) -> None:
        check_convention(self.symmetric)
        if self.bop_frame not in ("ycbv", "bop"):
            raise BadInputError("bop_frame", f"must be ycbv or bop, got {self.bop_frame!r}")
        if not 0 < self.threshold <= self.max_distance:
            raise BadInputError("threshold", f"need 0 < threshold <= max_distance, got {self.threshold}, {self.max_distance}")


@dataclass(frozen=True)
class GroundTruth:
    """The ground-truth instances of a list of frames (parallel arrays, frames in list order).

    Attributes:
        keys: (n,) frame key of each instance.
        object_index: (n,) 0-based index of the instance in its frame's meta.
        class_ids: (n,) 1-based class ids.
        poses: n x 4 x 4 ``T_cam_from_obj``, metres.
    """

    keys: np.ndarray
    object_index: np.ndarray
    class_ids: np.ndarray
    poses: np.ndarray


@dataclass
class EvalResult:
    """Errors per instance, the table rows, the object set they were scored with, and what was written."""

    ground_truth: GroundTruth
    errors: InstanceErrors
    table: list[ClassScores]
    counts: dict[str, float] = field(default_factory=dict)
    files: dict[str, Path] = field(default_factory=dict)
    objects: ObjectSet | None = None
    notes: list[str] = field(default_factory=list)

    def table_markdown(self, config: "EvalConfig") -> str:
        """The table as Markdown, symmetric objects marked as the evaluation chose them, with the notes
        (e.g. why VSD was not computed)."""
        objects = self.objects or default_objects(config.symmetric)
        return table_markdown(self.table, config.symmetric if objects.is_ycbv else objects, config.threshold, self.notes)


def load_ground_truth(index: FrameIndex, keys: Sequence[str]) -> GroundTruth:
    """Read poses and class ids of ``keys`` from their meta.mat files only (no images; of a YCB-Video root's
    files only those two variables, checked as read_meta checks them: ycbvideo.formats.native.read_meta_objects)."""
    read = _meta_objects_reader(index)
    k_out, i_out, c_out, p_out = [], [], [], []
    for key in keys:
        meta = read(key)
        n = len(meta["cls_indexes"])
        k_out += [key] * n
        i_out.append(np.arange(n))
        c_out.append(meta["cls_indexes"])
        p_out.append(meta["poses"])
    if not k_out:
        return GroundTruth(np.array([], dtype=str), np.zeros(0, int), np.zeros(0, int), np.zeros((0, 4, 4)))
    return GroundTruth(np.array(k_out), np.concatenate(i_out), np.concatenate(c_out).astype(np.int64),
                       np.concatenate(p_out))


def _meta_objects_reader(index: FrameIndex) -> Callable[[str], Mapping[str, np.ndarray]]:
    """key -> its meta's ``poses`` (N x 4 x 4) and ``cls_indexes`` (N,): for a YCB-Video root only those two
    variables of the meta.mat read (half the time of read_meta without the vertmap), else (a pack) the
    index's read_meta."""
    if not isinstance(index, DatasetIndex):
        return index.read_meta
    return lambda key: read_meta_objects(frame_file(index.prefix(key), "meta.mat"), index.objects)


def load_model_points(models_dir: str | Path, class_ids: Sequence[int], objects: ObjectSet | None = None) -> dict[int, np.ndarray]:
    """class id -> M x 3 model points (``models/<name>/points.xyz``) for each distinct id of ``objects``
    (default: the YCB-Video set)."""
    objects = objects or default_objects()
    ids = sorted({int(c) for c in class_ids})
    models = ModelSet.load(models_dir, names=[objects.name_of(c) for c in ids], objects=objects) if ids else None
    return {c: models[objects.name_of(c)].points for c in ids} if models else {}


def estimated_poses(gt: GroundTruth, predictions: Mapping[str, Sequence[PredictedObject]]) -> np.ndarray:
    """n x 4 x 4 matched predicted pose per ground-truth instance, NaN for a miss (see ycbvideo.eval.matching)."""
    est = np.full((len(gt.keys), 4, 4), np.nan)
    starts = np.flatnonzero(np.r_[True, gt.keys[1:] != gt.keys[:-1]]) if len(gt.keys) else np.zeros(0, int)
    for s, e in zip(starts, np.r_[starts[1:], len(gt.keys)]):
        preds = predictions.get(str(gt.keys[s]), [])
        if preds:
            est[s:e] = matched_poses(gt.class_ids[s:e], gt.poses[s:e], preds)
    return est


def evaluate(
    gt: GroundTruth,
    predictions: Mapping[str, Sequence[PredictedObject]],
    model_points: Mapping[int, np.ndarray],
    convention: SymmetryConvention | ObjectSet = "ycbv",
    max_distance: float = AUC_MAX_DISTANCE,
    threshold: float = ACCURACY_THRESHOLD,
) -> tuple[InstanceErrors, list[ClassScores]]:
    """Match, measure every instance, and score per class and pooled. ``convention``: the object set
    (names, ADD-S flags, diameters), or the YCB-Video set's symmetry convention."""
    objects = convention if isinstance(convention, ObjectSet) else default_objects(convention)
    errors = instance_errors(gt.class_ids, estimated_poses(gt, predictions), gt.poses, model_points, objects)
    return errors, score_table(errors, max_distance, threshold, objects)


def _bop_objects(models_dir: Path, class_ids: Sequence[int], objects: ObjectSet, points: Mapping[int, np.ndarray],
                 with_meshes: bool) -> tuple[dict[int, "BopObject"], list[str]]:
    """class id -> what the BOP errors need (points, diameter, symmetry transformations, a depth caster
    where the model has a mesh and ``with_meshes``), and the names of the objects without a mesh."""
    from ycbvideo.eval.bop import BopObject, DepthCaster, symmetry_transformations
    from ycbvideo.geometry.points import points_diameter

    ids = sorted({int(c) for c in class_ids})
    models = ModelSet.load(models_dir, names=[objects.name_of(c) for c in ids], objects=objects) if ids else None
    out, no_mesh = {}, []
    for c in ids:
        info = objects.info(c)
        pts = np.asarray(points[c], dtype=np.float64)
        caster = None
        model = models[info.name] if models is not None else None
        if with_meshes and model is not None and model.mesh_path is not None and Path(model.mesh_path).is_file():
            mesh = model.mesh
            caster = DepthCaster(np.asarray(mesh.vertices), np.asarray(mesh.faces), np.asarray(mesh.vertices))
        elif with_meshes:
            no_mesh.append(info.name)
        diameter = info.diameter if info.diameter is not None else points_diameter(pts)
        out[c] = BopObject(pts, float(diameter), symmetry_transformations(info.symmetry), caster)
    return out, no_mesh


def bop_errors(index: FrameIndex, gt: GroundTruth, predictions: Mapping[str, Sequence[PredictedObject]],
               objects: ObjectSet, points: Mapping[int, np.ndarray]) -> tuple[dict[str, np.ndarray], list[str]]:
    """BOP'19 errors of every ground-truth instance (each one target) and the notes for table.md.

    Per frame and object, the n_top = (its instances) best-scoring estimates are compared with each instance
    and matched per threshold (ycbvideo.eval.bop). Returns name -> array with one row per instance:
    "mssd" (m), "mspd" (px at width 640), "vsd" (n, 10 taus) errors of the estimate the ADD matching gave
    the instance (inf for a miss), and "mssd_correct", "mspd_correct" (n, 10), "vsd_correct" (n, 100)
    booleans for the recalls. VSD is left out, with a note, where a frame has no depth or a model no mesh.
    """
    from ycbvideo.eval.bop import VSD_TAUS, BopView, frame_object_errors, top_estimates
    from ycbvideo.eval.matching import match_frame

    n = len(gt.keys)
    out = {"mssd": np.full(n, np.inf), "mspd": np.full(n, np.inf), "vsd": np.full((n, len(VSD_TAUS)), np.inf),
           "mssd_correct": np.zeros((n, 10), bool), "mspd_correct": np.zeros((n, 10), bool),
           "vsd_correct": np.zeros((n, 10 * len(VSD_TAUS)), bool)}
    bop_objects, no_mesh = _bop_objects(index.models_dir, gt.class_ids, objects, points, with_meshes=True)
    no_depth = 0
    starts = np.flatnonzero(np.r_[True, gt.keys[1:] != gt.keys[:-1]]) if n else np.zeros(0, int)
    for s, e in zip(starts, np.r_[starts[1:], n]):
        key = str(gt.keys[s])
        frame = index.read(key, vertmap=False)
        depth = frame.depth if frame.depth is not None and np.any(frame.depth > 0) else None
        no_depth += depth is None
        view = BopView(frame.K, frame.width, frame.height, depth)
        preds = list(predictions.get(key, []))
        matched = match_frame(gt.class_ids[s:e], gt.poses[s:e], preds)
        for c in np.unique(gt.class_ids[s:e]):
            idx = s + np.flatnonzero(gt.class_ids[s:e] == c)
            cands = [p for p in preds if p.class_id == int(c)]
            top = [cands[i] for i in top_estimates([p.score for p in cands], len(idx))]
            if not top:
                continue
            res = frame_object_errors([p.score for p in top], [p.T_cam_from_obj for p in top], gt.poses[idx],
                                      bop_objects[int(c)], view, with_vsd=not no_depth and not no_mesh)
            for name in ("mssd_correct", "mspd_correct", "vsd_correct"):
                out[name][idx] = res[name]
            for j, i in enumerate(idx):
                pos = next((k for k, p in enumerate(top) if p is matched[i - s]), None)
                if pos is not None:
                    for name in ("mssd", "mspd", "vsd"):
                        out[name][i] = res[name][pos, j]
    notes = []
    if no_depth or no_mesh:
        why = (f"{no_depth} of {len(starts)} frames have no depth" if no_depth else
               f"no mesh for {', '.join(no_mesh)}")
        notes.append(f"VSD not computed ({why}): AR_VSD and AR are n/a.")
        del out["vsd"]
        del out["vsd_correct"]
    return out, notes


# ----------------------------------------------------------------------------- report files

def table_columns(rows: Sequence[ClassScores]) -> list[ScoreColumn]:
    """The score columns of a table: the entries of ``SCORES`` its rows hold, in ``SCORES`` order."""
    held = rows[0].scores if rows else {}
    return [c for c in SCORES if c.key in held]


def _header(rows: Sequence[ClassScores]) -> list[str]:
    return ["object", *(c.column for c in table_columns(rows)), "instances", "misses"]


def _row_values(r: ClassScores, columns: Sequence[ScoreColumn]) -> list:
    return [r.name, *(r.scores[c.key] for c in columns), r.instances, r.misses]


def table_csv(rows: Sequence[ClassScores]) -> str:
    """The table as CSV (percent, 4 decimals; ``nan`` where a score is not defined), columns as ``SCORES``."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(_header(rows))
    columns = table_columns(rows)
    for r in rows:
        w.writerow([f"{v:.4f}" if isinstance(v, float) else v for v in _row_values(r, columns)])
    return buf.getvalue()


def _markdown_notes(rows: Sequence[ClassScores], columns: Sequence[ScoreColumn], label: str, notes: Sequence[str]) -> str:
    """table.md's legend: what the columns and rows are, then ``notes``."""
    text = (f"AUC of the accuracy-threshold curve up to the maximum threshold, percent; * symmetric ({label}): "
            "ADD(-S) uses ADD-S for them. ADD(-S)<0.1d: percent of instances with ADD(-S) below 10% of the "
            "object's diameter (the LINEMOD / LM-O figure).")
    if any(c.key == "ar" for c in columns):
        text += (" AR_VSD, AR_MSSD, AR_MSPD: BOP'19 average recalls, percent (VSD: delta 15 mm, taus and "
                 "thresholds 0.05..0.5; MSSD: 0.05..0.5 of the diameter; MSPD: 5..50 px x width/640); AR: their mean.")
    if any(r.name == OBJECT_MEAN for r in rows):
        text += f" {OBJECT_MEAN}: each object weighs the same; ALL pools the instances."
    return " ".join([text, *notes])


def table_markdown(rows: Sequence[ClassScores], convention: SymmetryConvention | ObjectSet = "ycbv", threshold: float = 0.02,
                   notes: Sequence[str] = ()) -> str:
    """The table as Markdown (percent, 1 decimal as PoseCNN's Table 1; ``n/a`` where a score is not
    defined); symmetric objects (of the object set, or of the YCB-Video convention) marked with *;
    ``notes`` (e.g. why VSD was not computed) follow the legend."""
    objects = convention if isinstance(convention, ObjectSet) else default_objects(convention)
    label = f"{convention} convention" if isinstance(convention, str) else "the object set's symmetries"
    cm = f"{threshold * 100:g}cm"
    columns = table_columns(rows)
    head = [c.replace("2cm", cm) for c in _header(rows)]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join(["---"] + ["---:"] * (len(head) - 1)) + "|"]
    for r in rows:
        vals = _row_values(r, columns)
        name = f"{r.name} *" if r.name in objects and objects.is_symmetric(r.name) else r.name
        cells = [name] + [("n/a" if np.isnan(v) else f"{v:.1f}") if isinstance(v, float) else str(v) for v in vals[1:]]
        if r.name == "ALL":
            cells = [f"**{c}**" for c in cells]
        lines.append("| " + " | ".join(cells) + " |")
    lines.append("")
    lines.append(_markdown_notes(rows, columns, label, notes))
    return "\n".join(lines) + "\n"


def errors_csv(gt: GroundTruth, errors: InstanceErrors, objects: ObjectSet | None = None) -> str:
    """Every instance's errors (the entries of ``ERRORS`` that were computed: metres, degrees, pixels; inf
    for a miss), objects named by ``objects``."""
    objects = objects or default_objects()
    present = [e for e in ERRORS if e.key in errors]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["key", "object_index", "class", *(c for e in present for c in e.csv_columns())])
    names = {c: objects.name_of(c) for c in np.unique(errors.class_ids).tolist()}
    columns = [[f"{v:.6g}" for v in a[:, j].tolist()] for e in present
               for a in [np.asarray(errors.errors[e.key], dtype=np.float64).reshape(len(errors), -1)] for j in range(a.shape[1])]
    w.writerows(zip(gt.keys.tolist(), gt.object_index.tolist(), [names[c] for c in errors.class_ids.tolist()], *columns))
    return buf.getvalue()


def plot_curves(path: str | Path, errors: InstanceErrors, max_distance: float = AUC_MAX_DISTANCE,
                objects: ObjectSet | None = None) -> Path:
    """Accuracy-threshold curves of the entries of ``ERRORS`` marked ``curve`` (ADD, ADD-S, ADD(-S)): one
    thin line per class, ALL in black; PNG, written atomically."""
    path = Path(path)
    with atomic_path(path) as tmp:
        _save_curves(tmp, errors, max_distance, objects)
    return path


def _save_curves(path: Path, errors: InstanceErrors, max_distance: float, objects: ObjectSet | None) -> None:
    """Draw plot_curves' figure into the PNG ``path`` (written in place).

    Drawn on a bare matplotlib Figure (no pyplot, whose import alone costs about as much as the drawing) with
    fixed margins (``tight_layout`` would draw the whole figure once more to measure it).
    """
    import matplotlib
    from matplotlib.figure import Figure

    from ycbvideo.eval.metrics import auc

    objects = objects or default_objects()
    curves = [e for e in ERRORS if e.curve and e.key in errors]
    t = np.linspace(0.0, max_distance, 201)
    fig = Figure(figsize=(6 * len(curves), 6))
    axes = fig.subplots(1, len(curves), sharey=True, squeeze=False)
    fig.subplots_adjust(left=0.06 / len(curves), right=1 - 0.02 / len(curves), bottom=0.1, top=0.93, wspace=0.1)
    classes = np.unique(errors.class_ids)
    cmap = matplotlib.colormaps["tab20"].resampled(max(len(classes), 1))
    for ax, spec in zip(axes[0], curves):
        title, d_all = spec.label, errors.errors[spec.key]
        for j, c in enumerate(classes):
            d = d_all[errors.class_ids == c]
            ax.plot(t, (d[None, :] <= t[:, None]).mean(axis=1), lw=1, color=cmap(j),
                    label=f"{objects.name_of(int(c))} ({auc(d, max_distance):.1f})")
        if d_all.size:
            ax.plot(t, (d_all[None, :] <= t[:, None]).mean(axis=1), lw=3, color="black",
                    label=f"ALL ({auc(d_all, max_distance):.1f})")
        ax.set_title(f"{title} (AUC in legend)")
        ax.set_xlabel(f"{title} threshold (m)")
        ax.set_xlim(0, max_distance)
        ax.set_ylim(0, 1)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower right")
    axes[0][0].set_ylabel("accuracy")
    fig.savefig(path, dpi=100, format="png", pil_kwargs={"compress_level": 3})  # PIL's default 6: 60 % more CPU, a larger file


def write_report(out: str | Path, result: EvalResult, config: EvalConfig) -> dict[str, Path]:
    """Write table.csv, table.md, errors.csv, curves.png and eval_config.json (with the object set) into ``out``.

    All or nothing: every file is written under a temporary name first and the five are renamed into place
    only when all were written, so a failure (a full disk: OSError) leaves the previous report whole and no
    temporary file behind.
    """
    objects = result.objects or default_objects(config.symmetric)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    texts = {"table_csv": ("table.csv", table_csv(result.table)),
             "table_md": ("table.md", result.table_markdown(config)),
             "errors_csv": ("errors.csv", errors_csv(result.ground_truth, result.errors, objects))}
    files = {k: out / name for k, (name, _) in texts.items()} | {"curves_png": out / "curves.png"}
    meta = {"config": asdict(config), "objects": objects.to_json(), "object_set_digest": objects.digest(),
            "counts": result.counts, "versions": versions(),
            "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
            "files": {k: p.name for k, p in files.items()}}
    texts["config_json"] = ("eval_config.json", json.dumps(meta, indent=1) + "\n")
    files["config_json"] = out / "eval_config.json"
    with contextlib.ExitStack() as renames:  # each atomic_path renames on a clean exit, removes on an error
        for key, (name, text) in texts.items():
            renames.enter_context(atomic_path(out / name)).write_text(text, encoding="utf-8")
        _save_curves(renames.enter_context(atomic_path(files["curves_png"])), result.errors, config.max_distance, objects)
    return files


def resolve_config(config: EvalConfig) -> EvalConfig:
    """``config`` with absolute paths and the default keyframe list filled in."""
    def absolute(p: str | None) -> str | None:
        return None if p is None else str(Path(p).resolve())

    keyframes = config.keyframes or str(Path(config.dataset) / "image_sets" / "keyframe.txt")
    return replace(config, dataset=absolute(config.dataset), predictions=absolute(config.predictions),
                   keyframes=absolute(keyframes), out=absolute(config.out), rois_folder=absolute(config.rois_folder),
                   targets=absolute(config.targets))


def run_evaluation(config: EvalConfig) -> EvalResult:
    """Read ground truth, predictions and models as ``config`` says, evaluate, and write the report
    (with the resolved config) where ``config.out`` is set."""
    from ycbvideo.formats.image_sets import read_frame_list

    index = open_dataset(config.dataset)
    objects = _dataset_objects(index, config.symmetric)
    default_list = config.keyframes is None
    config = resolve_config(config)
    targets = read_targets(config.targets) if config.targets is not None else None
    if targets is not None:
        keys = sorted(targets)
    elif default_list and not Path(config.keyframes).is_file() and "keyframe" in index.image_sets:
        keys = index.image_set("keyframe")  # a pack keeps its frame lists inside
    else:
        keys = read_frame_list(config.keyframes)  # type: ignore[arg-type]
    if config.bop_frame == "bop":  # BOP's re-centred frame: the conversion needs each model's box
        from ycbvideo.formats.bop.models import model_set_geometry

        objects = objects.with_info({o.name: o for o in model_set_geometry(ModelSet.load(index.models_dir, objects=objects))})
    read_stats: dict[str, float] = {}
    preds = read_predictions(config.predictions, keys=keys, rois_folder=config.rois_folder, poses_field=config.poses_field,
                             objects=objects, bop_frame=config.bop_frame, stats=read_stats)
    in_list = set(keys)
    used = [k for k in preds if k in in_list]
    if preds and not used:
        example = next(iter(preds))
        raise BadInputError(config.predictions, f"none of its {len(preds)} frames (e.g. {example!r}) is in the "
                                                f"keyframe list (e.g. {keys[0]!r})" if keys else "the keyframe list is empty")
    gt = load_ground_truth(index, keys)
    counts: dict[str, float] = {}
    if targets is not None:
        keep = target_mask(gt.keys, gt.class_ids, targets)
        counts.update(targets=sum(sum(t.values()) for t in targets.values()), targets_with_ground_truth=int(keep.sum()))
        gt = GroundTruth(gt.keys[keep], gt.object_index[keep], gt.class_ids[keep], gt.poses[keep])
    points = load_model_points(index.models_dir, gt.class_ids, objects)
    errors = instance_errors(gt.class_ids, estimated_poses(gt, preds), gt.poses, points, objects)
    notes: list[str] = []
    with_bop = config.bop_scores if config.bop_scores is not None else (
        targets is not None or (Path(config.dataset) / "bop_import.json").is_file())
    if with_bop:
        more, notes = bop_errors(index, gt, preds, objects, points)
        errors = errors.with_errors(more)
    table = score_table(errors, config.max_distance, config.threshold, objects, mean_row=with_bop)
    counts.update({"frames": len(keys), "instances": len(errors), "misses": int(np.sum(errors.missed)),
                   "predicted_frames": len(preds), "predicted_frames_in_list": len(used),
                   "predicted_objects": int(sum(len(v) for k, v in preds.items() if k in in_list)), **read_stats})
    result = EvalResult(gt, errors, table, counts, objects=objects, notes=notes)
    if config.out is not None:
        result.files = write_report(config.out, result, config)
    return result


def _dataset_objects(index: FrameIndex, symmetric: SymmetryConvention) -> ObjectSet:
    """The dataset's object set with the YCB-Video ADD-S flags of ``symmetric`` where it is that set."""
    objects = index.objects
    if objects.is_ycbv:
        return default_objects(symmetric)
    return objects
