"""Pose predictions: one documented format (JSON lines or CSV) and readers for published result files.

A prediction set maps a frame key (``"0048/000001"``, as in image_sets/keyframe.txt) to the list of
objects predicted in that frame. A frame absent from the set has no predictions (its objects are misses).

Our format (units: metres; quaternion (w, x, y, z); pose ``T_cam_from_obj``; box in pixels):

- JSON lines (``.jsonl``), one frame per line::

    {"key": "0048/000001", "objects": [
        {"class": "025_mug", "score": 0.93, "pose": [qw, qx, qy, qz, tx, ty, tz], "box": [x1, y1, x2, y2]}]}

  ``class`` is a class name or a 1-based class id; ``score`` defaults to 1; ``box`` is optional.
- CSV (``.csv``), one object per row, with this header::

    key,class,score,qw,qx,qy,qz,tx,ty,tz,x1,y1,x2,y2

  the four box columns may be empty (or absent altogether).

Published formats read here:

- YCB-Video toolbox / PoseCNN / DenseFusion: a folder of MAT files, one per keyframe, named by the
  0-based index of the frame in the keyframe list (``%06d.mat`` as PoseCNN's ``results_PoseCNN_RSS2018``,
  ``%04d.mat`` as DenseFusion's ``Densefusion_iterative_result``). ``poses`` is N x 7
  (qw qx qy qz tx ty tz, metres); ``rois`` is N x 6 or N x 7 ``[batch, class (1-based), x1, y1, x2, y2,
  score]``. DenseFusion's files have no ``rois``: their rows follow the PoseCNN rois of the same keyframe,
  so the classes come from that folder (``rois_folder``). A row whose quaternion is all zero (DenseFusion
  writes zeros for a lost detection) is no prediction.
- BOP results CSV: ``scene_id,im_id,obj_id,score,R,t,time`` with R nine values row-major and t in
  millimetres, space-separated; the key is ``%04d/%06d`` of (scene_id, im_id), obj_id the id in the
  object set. The model frame is a choice (``frame``): "ycbv" (default) takes the poses to be in the
  frame of ``models/<name>/points.xyz``; "bop" takes them in BOP's frame, each model re-centred on its
  bounding box (BOP's YCB-V: every ycbv-test results file), and converts them with the per-object
  bounding-box centres (ycbvideo.formats.bop.models).
"""

from __future__ import annotations

import csv
import io
import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Iterator, Mapping, Sequence

import numpy as np

from ycbvideo.atomic import write_text_atomic
from ycbvideo.errors import BadInputError, MissingFileError, UnknownObjectError
from ycbvideo.validate import existing_file
from ycbvideo.geometry import make_pose, matrix_to_quat, nearest_rotation, quat_to_matrix
from ycbvideo.geometry.transforms import ROUNDED_ROTATION_TOLERANCE
from ycbvideo.models.classes import default_objects
from ycbvideo.models.objects import ObjectSet

CSV_COLUMNS = ("key", "class", "score", "qw", "qx", "qy", "qz", "tx", "ty", "tz", "x1", "y1", "x2", "y2")
BOP_COLUMNS = ("scene_id", "im_id", "obj_id", "score", "R", "t", "time")
_KEY_RE = re.compile(r"^\S+$")


@dataclass(frozen=True)
class PredictedObject:
    """One predicted object.

    Attributes:
        class_id: 1-based id in the object set.
        score: detection confidence (higher is better).
        T_cam_from_obj: 4x4 float64 pose, metres.
        box: (x1, y1, x2, y2) in pixels, or None.
        object_name: the object's name; None: the YCB-Video class of ``class_id``.
    """

    class_id: int
    score: float
    T_cam_from_obj: np.ndarray
    box: tuple[float, float, float, float] | None = None
    object_name: str | None = None

    @property
    def name(self) -> str:
        return self.object_name if self.object_name is not None else default_objects().name_of(self.class_id)

    def pose7(self) -> np.ndarray:
        """(7,) ``qw qx qy qz tx ty tz`` (w >= 0)."""
        return np.concatenate([matrix_to_quat(self.T_cam_from_obj[:3, :3]), self.T_cam_from_obj[:3, 3]])


Predictions = dict[str, list[PredictedObject]]


# ----------------------------------------------------------------------------- parsing helpers


def _parse_class(value: Any, where: str, objects: ObjectSet | None = None) -> int:
    """A class given as a name, a 1-based id, or an id as text -> 1-based id of ``objects`` (default:
    the YCB-Video set); UnknownObjectError naming ``where`` for anything outside the set."""
    objects = objects or default_objects()
    try:
        if isinstance(value, str) and not value.strip().isdigit():
            return objects.id_of(value.strip())
        if isinstance(value, float) and value != int(value):
            raise UnknownObjectError(where, f"class id {value} is not an integer")
        cid = int(value)
        objects.info(cid)
        return cid
    except UnknownObjectError as e:
        raise UnknownObjectError(where, e.problem) from None
    except (TypeError, ValueError):
        raise BadInputError(where, f"class must be a name or a 1-based id, got {value!r}") from None


def _floats(values: Sequence[Any], n: int, where: str, what: str) -> np.ndarray:
    try:
        arr = np.array([float(v) for v in values], dtype=np.float64)
    except (TypeError, ValueError):
        raise BadInputError(where, f"{what} must be {n} numbers, got {values!r}") from None
    if arr.size != n:
        raise BadInputError(where, f"{what} must be {n} numbers, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise BadInputError(where, f"{what} contains NaN or infinite values")
    return arr


def poses_from_pose7(pose7: np.ndarray, where: Sequence[str]) -> np.ndarray:
    """N x 4 x 4 poses (metres) from N x 7 rows ``qw qx qy qz tx ty tz``, checked and converted as one stack.

    Each quaternion is normalised; a row with a non-finite value or a zero quaternion is a BadInputError
    naming its ``where`` (``where[i]`` describes row i; the first bad row is named).
    """
    p = np.asarray(pose7, dtype=np.float64).reshape(-1, 7)
    bad = ~np.all(np.isfinite(p), axis=1)
    if bad.any():
        raise BadInputError(where[int(np.argmax(bad))], "pose (qw qx qy qz tx ty tz) contains NaN or infinite values")
    zero = np.linalg.norm(p[:, :4], axis=1) < 1e-6
    if zero.any():
        raise BadInputError(where[int(np.argmax(zero))], "pose quaternion is zero")
    T = np.tile(np.eye(4), (p.shape[0], 1, 1))
    if p.shape[0]:
        T[:, :3, :3] = quat_to_matrix(p[:, :4])
        T[:, :3, 3] = p[:, 4:]
    return T


def pose_from_pose7(pose7: Sequence[Any], where: str) -> np.ndarray:
    """4x4 pose from ``qw qx qy qz tx ty tz`` (the quaternion is normalised; a zero one is an error)."""
    return poses_from_pose7(_floats(pose7, 7, where, "pose (qw qx qy qz tx ty tz)")[None], [where])[0]


def _number_columns(cells: Sequence[Any], k: int, where: Sequence[str], what: str) -> np.ndarray:
    """(N, k) float64 of N rows of k cells each (text or numbers), finite; a bad row is a BadInputError
    naming its ``where`` (the rows are then re-read one by one to say which and what is wrong)."""
    try:
        arr = np.array(cells, dtype=np.float64)
    except (TypeError, ValueError):
        arr = None
    if arr is None or arr.shape != (len(cells), k) or not np.all(np.isfinite(arr)):
        return np.stack([_floats(row, k, w, what) for row, w in zip(cells, where)]).reshape(len(cells), k)
    return arr


def _class_ids(values: Sequence[Any], where: Sequence[str], objects: ObjectSet | None) -> np.ndarray:
    """(N,) 1-based ids of class names or ids (each distinct value parsed once, see _parse_class)."""
    parsed: dict[Any, int] = {}
    out = np.empty(len(values), dtype=np.int64)
    for i, v in enumerate(values):
        if v not in parsed:
            parsed[v] = _parse_class(v, where[i], objects)
        out[i] = parsed[v]
    return out


def _objects_from_columns(classes: Sequence[Any], scores: np.ndarray, poses: np.ndarray,
                          boxes: Sequence[tuple[float, float, float, float] | None], objects: ObjectSet | None,
                          where: Sequence[str], class_where: Sequence[str] | None = None) -> list[PredictedObject]:
    """PredictedObjects of N rows given column by column: class names or ids, (N,) scores, N x 7 poses
    (checked by poses_from_pose7), boxes or None; ``where[i]`` names row i in errors (``class_where[i]``
    in a class's error where the classes come from another place)."""
    ids = _class_ids(classes, class_where or where, objects)
    T = poses_from_pose7(poses, where)
    names = {int(c): objects.name_of(int(c)) for c in set(ids.tolist())} if objects is not None else {}
    return [PredictedObject(int(c), float(s), T[i], b, names.get(int(c)))
            for i, (c, s, b) in enumerate(zip(ids, scores, boxes))]


def _check_key(key: Any, where: str) -> str:
    if not isinstance(key, str) or not _KEY_RE.match(key):
        raise BadInputError(where, f"frame key must be a string like '0048/000001', got {key!r}")
    return key


def _num(x: float) -> str:
    return format(float(x), ".12g")


def _check_predictions(preds: Mapping[str, Iterable[PredictedObject]], where: str) -> None:
    for key, objs in preds.items():
        _check_key(key, where)
        for o in objs:
            if not isinstance(o, PredictedObject):
                raise BadInputError(where, f"frame {key}: expected PredictedObject, got {type(o).__name__}")


#: Two predictions of one class in one frame whose poses agree this closely are one object given twice.
DUPLICATE_TRANSLATION_M = 1e-4
DUPLICATE_ROTATION_RAD = 1e-3


def check_duplicates(key: str, objs: Sequence[PredictedObject], where: Sequence[str]) -> None:
    """BadInputError naming the frame, the class and both places where a frame's predictions hold one
    object twice: the same class at the same pose (translations within 0.1 mm, rotations within 1 mrad),
    whatever their scores and boxes.

    Several predictions of one class in a frame at different poses are instances, not duplicates: the
    matching (ycbvideo.eval.matching) shares the best-scoring ones among the ground-truth instances of that class.
    """
    if len({o.class_id for o in objs}) == len(objs):
        return  # no class twice: nothing to compare
    for j in range(1, len(objs)):
        b = objs[j]
        for i in range(j):
            a = objs[i]
            if a.class_id != b.class_id:
                continue
            dt = float(np.linalg.norm(a.T_cam_from_obj[:3, 3] - b.T_cam_from_obj[:3, 3]))
            cos = (np.trace(a.T_cam_from_obj[:3, :3].T @ b.T_cam_from_obj[:3, :3]) - 1.0) / 2.0
            if dt <= DUPLICATE_TRANSLATION_M and np.arccos(np.clip(cos, -1.0, 1.0)) <= DUPLICATE_ROTATION_RAD:
                raise BadInputError(where[j], f"frame {key}: class {a.name} ({a.class_id}) predicted twice at the same "
                                              f"pose (also at {where[i]}): remove the duplicate row")


# ----------------------------------------------------------------------------- JSON lines


def write_jsonl(path: str | Path, preds: Mapping[str, Iterable[PredictedObject]]) -> Path:
    """Write predictions as JSON lines (one frame per line, keys in the given order), atomically."""
    _check_predictions(preds, str(path))
    lines = []
    for key, objs in preds.items():
        out = []
        for o in objs:
            rec: dict[str, Any] = {"class": o.name, "score": float(o.score), "pose": [float(v) for v in o.pose7()]}
            if o.box is not None:
                rec["box"] = [float(v) for v in o.box]
            out.append(rec)
        lines.append(json.dumps({"key": key, "objects": out}) + "\n")
    return write_text_atomic(path, "".join(lines))


def read_jsonl(path: str | Path, objects: ObjectSet | None = None) -> Predictions:
    """Read JSON-lines predictions; errors name the file and line."""
    path = existing_file(path)
    first_line: dict[str, int] = {}
    frames: list[tuple[str, int]] = []  # (key, number of objects), in file order
    rows = _Rows()
    for lineno, line in enumerate(_read_text(path).splitlines(), 1):
        if not line.strip():
            continue
        where = f"{path}:{lineno}"
        try:
            rec = json.loads(line)
        except json.JSONDecodeError as e:
            raise BadInputError(where, f"not valid JSON ({e.msg})") from None
        if not isinstance(rec, dict) or "key" not in rec or not isinstance(rec.get("objects", []), list):
            raise BadInputError(where, "expected an object {\"key\": ..., \"objects\": [...]}")
        key = _check_key(rec["key"], where)
        if key in first_line:
            raise BadInputError(where, f"frame {key} already given on line {first_line[key]}")
        first_line[key] = lineno
        for i, o in enumerate(rec.get("objects", [])):
            w = f"{where}: objects[{i}]"
            if not isinstance(o, dict) or "class" not in o or "pose" not in o:
                raise BadInputError(w, "each object needs 'class' and 'pose' (and optionally 'score', 'box')")
            if not isinstance(o["pose"], list):
                raise BadInputError(w, "'pose' must be a list [qw, qx, qy, qz, tx, ty, tz]")
            rows.add(o["class"], 1.0 if o.get("score") is None else o["score"], o["pose"], o.get("box"), w)
        frames.append((key, len(rec.get("objects", []))))
    objs = rows.objects(objects)
    preds: Predictions = {}
    at = 0
    for key, n in frames:
        preds[key] = objs[at:at + n]
        check_duplicates(key, preds[key], rows.where[at:at + n])
        at += n
    return preds


class _Rows:
    """Predicted objects gathered row by row (cells as read) and checked and converted at once."""

    def __init__(self) -> None:
        self.classes: list[Any] = []
        self.scores: list[Any] = []
        self.poses: list[Sequence[Any]] = []
        self.boxes: list[Sequence[Any] | None] = []
        self.where: list[str] = []

    def add(self, cls: Any, score: Any, pose7: Sequence[Any], box: Sequence[Any] | None, where: str) -> None:
        """One object: class name or id, score, ``qw qx qy qz tx ty tz``, ``x1 y1 x2 y2`` or None (numbers or
        text); ``where`` names it in errors."""
        self.classes.append(cls)
        self.scores.append(score)
        self.poses.append(pose7)
        self.boxes.append(box)
        self.where.append(where)

    def objects(self, objects: ObjectSet | None) -> list[PredictedObject]:
        """The PredictedObjects of the rows, in order; a bad cell is a BadInputError naming its row."""
        if not self.where:
            return []
        score = _number_columns([[v] for v in self.scores], 1, self.where, "score")[:, 0]
        pose7 = _number_columns(self.poses, 7, self.where, "pose (qw qx qy qz tx ty tz)")
        with_box = [i for i, b in enumerate(self.boxes) if b is not None]
        box_of: list[tuple[float, float, float, float] | None] = [None] * len(self.boxes)
        if with_box:
            values = _number_columns([self.boxes[i] for i in with_box], 4, [self.where[i] for i in with_box],
                                     "box (x1 y1 x2 y2)")
            for j, i in enumerate(with_box):
                box_of[i] = tuple(values[j].tolist())  # type: ignore[assignment]
        return _objects_from_columns(self.classes, score, pose7, box_of, objects, self.where)


# ----------------------------------------------------------------------------- CSV


def write_csv(path: str | Path, preds: Mapping[str, Iterable[PredictedObject]]) -> Path:
    """Write predictions as CSV (one object per row, header ``CSV_COLUMNS``), atomically.

    Frames without objects leave no row (they read back as absent, which means the same: no predictions).
    """
    _check_predictions(preds, str(path))
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    for key, objs in preds.items():
        for o in objs:
            box = ["", "", "", ""] if o.box is None else [_num(v) for v in o.box]
            w.writerow([key, o.name, _num(o.score), *(_num(v) for v in o.pose7()), *box])
    return write_text_atomic(path, buf.getvalue())


def read_csv(path: str | Path, objects: ObjectSet | None = None) -> Predictions:
    """Read CSV predictions (header ``key,class,score,qw,...,tz[,x1,y1,x2,y2]``); errors name file and line."""
    path = existing_file(path)
    try:
        rows = list(csv.reader(io.StringIO(_read_text(path))))
    except csv.Error as e:
        raise BadInputError(path, f"not a readable CSV file ({e})") from None
    if not rows:
        raise BadInputError(path, "empty file: expected the header " + ",".join(CSV_COLUMNS))
    header = [h.strip() for h in rows[0]]
    if tuple(header) not in (CSV_COLUMNS, CSV_COLUMNS[:10]):
        raise BadInputError(f"{path}:1", "expected the header " + ",".join(CSV_COLUMNS) + f", got {','.join(header)}")
    keys: list[str] = []
    rows_read = _Rows()
    for w, row in _csv_rows(path, [row if any(c.strip() for c in row) else None for row in rows[1:]], 2, len(header)):
        box_cells = [c.strip() for c in row[10:14]]
        if any(box_cells) and not all(box_cells):
            raise BadInputError(w, "box columns x1,y1,x2,y2 must be all filled or all empty")
        keys.append(_check_key(row[0].strip(), w))
        rows_read.add(row[1], row[2].strip() or "1", row[3:10], box_cells if all(box_cells) and box_cells else None, w)
    return _by_frame(zip(keys, rows_read.objects(objects), rows_read.where))


def _csv_rows(path: Path, rows: Sequence[list[str] | None], first_line: int, n_columns: int,
              names: str = "") -> Iterator[tuple[str, list[str]]]:
    """(where "path:line", cells) of each row that is not None (None: a blank line), the lines numbered from
    ``first_line``; BadInputError naming the line where a row has not ``n_columns`` cells (``names``, e.g.
    " (a,b,c)", follows the count in the message)."""
    for lineno, row in enumerate(rows, first_line):
        if row is None:
            continue
        where = f"{path}:{lineno}"
        if len(row) != n_columns:
            raise BadInputError(where, f"expected {n_columns} columns{names}, got {len(row)}")
        yield where, row


def _by_frame(rows: Iterable[tuple[str, PredictedObject, str]]) -> Predictions:
    """Rows (frame key, object, where) as key -> objects in row order, keys in order of first appearance;
    BadInputError (check_duplicates) where a frame holds one object twice."""
    preds: Predictions = {}
    lines: dict[str, list[str]] = {}
    for key, o, w in rows:
        preds.setdefault(key, []).append(o)
        lines.setdefault(key, []).append(w)
    for key, objs in preds.items():
        check_duplicates(key, objs, lines[key])
    return preds


# ----------------------------------------------------------------------------- BOP results CSV


def _bop_offsets(frame: str, objects: ObjectSet | None, offsets: Mapping[int, np.ndarray] | None,
                 ids: Iterable[int], where: str) -> Mapping[int, np.ndarray] | None:
    """id -> bounding-box centre (m) for a "bop"-frame file (``offsets``, else ``objects``' geometry);
    None for "ycbv"."""
    from ycbvideo.formats.bop.models import bbox_centres, check_frame, offsets_for

    if check_frame(frame, "frame") == "ycbv":
        return None
    if offsets is None:
        if objects is None:
            raise BadInputError(where, "a BOP-frame results file needs the object set with its models' bounding boxes")
        offsets = bbox_centres(objects)
    offsets_for(ids, offsets, objects, where)
    return offsets


def write_bop_csv(path: str | Path, preds: Mapping[str, Iterable[PredictedObject]], time_s: float = -1.0,
                  frame: str = "ycbv", objects: ObjectSet | None = None,
                  offsets: Mapping[int, np.ndarray] | None = None) -> Path:
    """Write predictions as a BOP results CSV (t in mm); keys must be ``NNNN/FFFFFF``.

    ``frame="bop"`` writes the poses in BOP's model frame (each model re-centred on its bounding box;
    ``offsets`` id -> centre in metres, default from ``objects``' geometry), as BOP's YCB-V expects.
    """
    from ycbvideo.formats.bop.models import pose_to_bop
    from ycbvideo.formats.image_sets import parse_key

    _check_predictions(preds, str(path))
    centres = _bop_offsets(frame, objects, offsets, sorted({o.class_id for v in preds.values() for o in v}), str(path))
    lines = [",".join(BOP_COLUMNS) + "\n"]
    for key, objs in preds.items():
        scene, im = parse_key(key, f"{path}: key")
        for o in objs:
            T = o.T_cam_from_obj if centres is None else pose_to_bop(o.T_cam_from_obj, centres[o.class_id])
            R = " ".join(_num(v) for v in T[:3, :3].reshape(-1))
            t = " ".join(_num(v * 1000.0) for v in T[:3, 3])
            lines.append(f"{scene},{im},{o.class_id},{_num(o.score)},{R},{t},{_num(time_s)}\n")
    return write_text_atomic(path, "".join(lines))


def read_bop_csv(path: str | Path, rotation_tol: float = ROUNDED_ROTATION_TOLERANCE, objects: ObjectSet | None = None,
                 frame: str = "ycbv", offsets: Mapping[int, np.ndarray] | None = None,
                 stats: dict[str, float] | None = None) -> Predictions:
    """Read a BOP results CSV (header optional); t is converted from mm to m.

    ``R`` is read as released, rounded: within ``rotation_tol`` (max |R R^T - I|, default 0.05) it is
    projected to the nearest rotation (ycbvideo.geometry.nearest_rotation); beyond, or a reflection, a
    BadInputError names the line.

    Args:
        stats: filled with "rotations_projected" (rows whose R moved by more than 1e-9) and
            "max_rotation_correction" (the largest change of an entry of R) where given.
        objects: the set whose ids the ``obj_id`` column holds (default: the YCB-Video classes).
        frame: the file's model frame: "ycbv" (the model files' frame, kept) or "bop" (each model
            re-centred on its bounding box, as BOP's YCB-V), converted to the model files' frame with
            ``offsets`` (id -> bounding-box centre, m), by default the centres of ``objects``' geometry
            (``ObjectInfo.bbox_min`` / ``extents``, e.g. from ``ycbvideo.formats.bop.models.model_set_geometry``).
    """
    from ycbvideo.formats.bop.models import pose_from_bop

    path = existing_file(path)
    rows: list[tuple[str, PredictedObject, str]] = []
    projected, largest = 0, 0.0
    lines = _read_text(path).splitlines()
    cells_of = [[c.strip() for c in line.split(",")] if line.strip() else None for line in lines]
    if cells_of and cells_of[0] is not None and cells_of[0][0] == "scene_id":
        cells_of[0] = None  # the header
    for where, cells in _csv_rows(path, cells_of, 1, len(BOP_COLUMNS), f" ({','.join(BOP_COLUMNS)})"):
        try:
            scene, im = int(cells[0]), int(cells[1])
        except ValueError:
            raise BadInputError(where, f"scene_id and im_id must be integers, got {cells[0]!r}, {cells[1]!r}") from None
        cid = _parse_class(cells[2], where, objects)
        score = _floats([cells[3]], 1, where, "score")[0]
        R = _floats(cells[4].split(), 9, where, "R (9 values, row-major)").reshape(3, 3)
        t_mm = _floats(cells[5].split(), 3, where, "t (3 values, mm)")
        R, correction = nearest_rotation(R, f"{where}: R", rotation_tol)
        projected += correction > 1e-9
        largest = max(largest, correction)
        T = make_pose(R, t_mm / 1000.0)
        rows.append((f"{scene:04d}/{im:06d}",
                     PredictedObject(cid, float(score), T, None, None if objects is None else objects.name_of(cid)), where))
    if stats is not None:
        stats.update(rotations_projected=projected, max_rotation_correction=largest)
    centres = _bop_offsets(frame, objects, offsets, sorted({o.class_id for _, o, _ in rows}), str(path))
    preds = _by_frame(rows)
    if centres is None:
        return preds
    return {key: [PredictedObject(o.class_id, o.score, pose_from_bop(o.T_cam_from_obj, centres[o.class_id]), o.box,
                                  o.object_name) for o in objs] for key, objs in preds.items()}


# ----------------------------------------------------------------------------- toolbox / DenseFusion MAT


def toolbox_result_file(folder: str | Path, index: int) -> Path:
    """The result file of keyframe ``index`` (0-based): ``%06d.mat`` (PoseCNN) or ``%04d.mat`` (DenseFusion)."""
    folder = Path(folder)
    for name in (f"{index:06d}.mat", f"{index:04d}.mat"):
        if (folder / name).is_file():
            return folder / name
    raise MissingFileError(folder / f"{index:06d}.mat", f"no result file for keyframe index {index} (nor {index:04d}.mat)")


def _load_mat(path: Path, fields: list[str]) -> dict[str, np.ndarray]:
    """The variables ``fields`` of the MAT file ``path`` (those it holds; BadInputError naming the file where
    it cannot be read): ycbvideo.formats.native.read_mat_variables, 0.07 against 0.14 ms a result file for
    scipy's loadmat."""
    from ycbvideo.formats.native import read_mat_variables

    return read_mat_variables(path, set(fields))


def _mat_rows(path: Path, m: Mapping[str, np.ndarray], field: str, widths: tuple[int, ...]) -> np.ndarray:
    if field not in m:
        raise BadInputError(path, f"no '{field}' field")
    arr = np.asarray(m[field], dtype=np.float64)
    if arr.size == 0:
        return np.zeros((0, widths[0]))
    if arr.ndim == 1:
        arr = arr[None]
    if arr.ndim != 2 or arr.shape[1] not in widths:
        raise BadInputError(f"{path}: {field}", f"expected N x {' or '.join(map(str, widths))}, got {'x'.join(map(str, arr.shape))}")
    return arr


def read_toolbox_frame(path: str | Path, poses_field: str = "poses", rois_path: str | Path | None = None) -> list[PredictedObject]:
    """The predictions in one toolbox/PoseCNN/DenseFusion result MAT file.

    Args:
        path: the result file (``poses`` N x 7; ``rois`` N x 6/7 where present).
        poses_field: which poses to take (``poses``; PoseCNN files also hold ``poses_icp``).
        rois_path: the PoseCNN file whose ``rois`` give the classes when ``path`` has none (DenseFusion).
    """
    path = Path(path)
    m = _load_mat(path, [poses_field, "rois"])
    poses = _mat_rows(path, m, poses_field, (7,))
    if "rois" in m:
        rois_file, rois = path, _mat_rows(path, m, "rois", (6, 7))
    elif rois_path is not None:
        rois_file = Path(rois_path)
        rois = _mat_rows(rois_file, _load_mat(rois_file, ["rois"]), "rois", (6, 7))
    else:
        raise BadInputError(path, "no 'rois' field (the classes); for DenseFusion results give the PoseCNN results folder")
    if rois.shape[0] != poses.shape[0]:
        raise BadInputError(path, f"{poses.shape[0]} poses but {rois.shape[0]} rois in {rois_file.name}")
    rows = np.flatnonzero(np.any(poses[:, :4] != 0, axis=1))  # an all-zero quaternion: a lost detection
    scores = rois[rows, 6] if rois.shape[1] == 7 else np.ones(rows.size)
    boxes = [tuple(b) for b in rois[rows, 2:6].tolist()]
    classes = [float(v) for v in rois[rows, 1]]
    where = [f"{path}: {poses_field} row {i + 1}" for i in rows]
    class_where = [f"{rois_file}: rois row {i + 1}" for i in rows]
    return _objects_from_columns(classes, scores, poses[rows], boxes, None, where, class_where)  # type: ignore[arg-type]


def read_toolbox_results(
    folder: str | Path,
    keys: Sequence[str],
    poses_field: str = "poses",
    rois_folder: str | Path | None = None,
) -> Predictions:
    """Read a folder of per-keyframe result files, file ``i`` belonging to ``keys[i]``.

    The folder must hold exactly one file per key (checked), as the toolbox's ``evaluate_poses_keyframe``
    reads them: ``results_PoseCNN_RSS2018/%06d.mat`` and ``Densefusion_*_result/%04d.mat`` for
    ``i - 1`` of keyframe ``i`` (1-based) of image_sets/keyframe.txt.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise MissingFileError(folder, "result folder does not exist")
    n_files = len([p for p in folder.glob("*.mat") if p.stem.isdigit()])
    if n_files != len(keys):
        raise BadInputError(folder, f"{n_files} result files but the keyframe list has {len(keys)} frames; "
                                    "files are matched to the list by their 0-based index")
    preds: Predictions = {}
    for i, key in enumerate(keys):
        rois_path = None if rois_folder is None else toolbox_result_file(rois_folder, i)
        preds[key] = read_toolbox_frame(toolbox_result_file(folder, i), poses_field, rois_path)
    return preds


# ----------------------------------------------------------------------------- by file type


def _read_text(path: Path) -> str:
    """A predictions file's text (UTF-8); BadInputError naming the file where it is not text."""
    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError as e:
        raise BadInputError(path, f"not a UTF-8 text file (byte {e.start}: {e.reason})") from None


def read_predictions(path: str | Path, keys: Sequence[str] | None = None, rois_folder: str | Path | None = None,
                     poses_field: str = "poses", objects: ObjectSet | None = None, bop_frame: str = "ycbv",
                     stats: dict[str, float] | None = None) -> Predictions:
    """Read predictions by type: a folder is toolbox/DenseFusion results (needs ``keys``), ``.jsonl``/``.json``
    JSON lines, ``.csv`` our CSV or, when its first cell is ``scene_id``, a BOP results CSV (keyed by obj_id,
    in the model frame ``bop_frame``: see read_bop_csv). Classes are names or ids of ``objects`` (default:
    the YCB-Video set). ``stats``: see read_bop_csv (filled for a BOP results CSV only)."""
    path = Path(path)
    if path.is_dir():
        if keys is None:
            raise BadInputError(path, "a folder of result files needs the keyframe list they were made for")
        return read_toolbox_results(path, keys, poses_field, rois_folder)
    path = existing_file(path)
    suffix = path.suffix.lower()
    if suffix in (".jsonl", ".json"):
        return read_jsonl(path, objects)
    if suffix == ".csv":
        with path.open(encoding="utf-8", errors="replace") as f:
            first = f.readline()
        if first.split(",")[0].strip() == "scene_id":
            return read_bop_csv(path, objects=objects, frame=bop_frame, stats=stats)
        return read_csv(path, objects)
    raise BadInputError(path, "unknown predictions type: expected .jsonl, .csv (ours or BOP) or a folder of .mat files")


def write_predictions(path: str | Path, preds: Mapping[str, Iterable[PredictedObject]]) -> Path:
    """Write predictions in our format chosen by suffix: ``.jsonl`` or ``.csv``."""
    suffix = Path(path).suffix.lower()
    if suffix == ".jsonl":
        return write_jsonl(path, preds)
    if suffix == ".csv":
        return write_csv(path, preds)
    raise BadInputError(path, "predictions are written as .jsonl or .csv")
