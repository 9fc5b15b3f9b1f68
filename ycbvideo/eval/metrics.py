"""Pose-error metrics and their area under the accuracy-threshold curve, as published for YCB-Video.

Functional and vectorised: every distance function takes stacks of poses and returns one value per pose.

- ADD (Hinterstoisser et al., ACCV 2012; PoseCNN Sec. VI-B): mean distance between corresponding model
  points under the estimated and the ground-truth pose.
- ADD-S: mean over the ground-truth-posed points of the distance to the *closest* estimated-posed point
  (the toolbox's ``adi``: nearest neighbour of each ground-truth point among the estimated points).
  It is computed in the estimated pose's model frame, ``q = T_est^-1 T_gt x``, so one KD-tree over the
  model points per class serves every pose of that class (distances are invariant under a rigid map).
- Rotation error (degrees) ``acos((trace(R_est R_gt^T) - 1) / 2)`` and translation error (m), as the
  toolbox's ``re`` and ``te``.
- AUC exactly as the YCB-Video toolbox (``plot_accuracy_keyframe.m``, ``VOCap``): distances above
  ``max_distance`` (0.1 m) become infinite, a missed object is infinite, the list is sorted, accuracy is
  rank / n, and the area under the running-max accuracy over [0, max_distance] is normalised by
  ``max_distance`` (the toolbox's ``* 10``) and given in percent.

A missed object is represented by an infinite distance (and NaN poses give infinite distances).
Poses are 4x4 ``T_cam_from_obj`` (metres).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from ycbvideo.errors import BadInputError
from ycbvideo.models.classes import SymmetryConvention, default_objects
from ycbvideo.models.objects import ObjectSet
from ycbvideo.validate import check_array

#: The YCB-Video toolbox's maximum threshold (m) for the AUC.
AUC_MAX_DISTANCE = 0.1
#: DenseFusion's fixed threshold (m) for "ADD-S < 2 cm".
ACCURACY_THRESHOLD = 0.02
#: LINEMOD / LM-O: a pose is correct when its ADD(-S) is below this share of the object's diameter.
DIAMETER_SHARE = 0.1
# Points transformed per chunk: bounds the temporary arrays to about 150 MB.
_CHUNK_POINTS = 2_000_000


def _pose_stack(where: str, T: np.ndarray) -> np.ndarray:
    """``T`` (4x4 or N x 4 x 4) as an N x 4 x 4 float64 array."""
    arr = np.asarray(T, dtype=np.float64)
    if arr.shape == (4, 4):
        arr = arr[None]
    return check_array(where, arr, shape=(None, 4, 4))


def _pose_pair(T_est: np.ndarray, T_gt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    est, gt = _pose_stack("T_est", T_est), _pose_stack("T_gt", T_gt)
    if est.shape[0] != gt.shape[0]:
        raise BadInputError("T_est", f"{est.shape[0]} poses but T_gt has {gt.shape[0]}")
    if not np.all(np.isfinite(gt)):
        raise BadInputError("T_gt", "contains NaN or infinite values")
    return est, gt


def _model_points(points: np.ndarray) -> np.ndarray:
    pts = check_array("points", np.asarray(points, dtype=np.float64), shape=(None, 3), finite=True)
    if pts.shape[0] == 0:
        raise BadInputError("points", "no model points")
    return pts


def _chunk_slices(n_poses: int, n_points: int) -> list[slice]:
    """Slices over the poses so that each chunk transforms at most ``_CHUNK_POINTS`` points."""
    step = max(1, _CHUNK_POINTS // n_points)
    return [slice(s, min(s + step, n_poses)) for s in range(0, n_poses, step)]


def _rotate(A: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """(n, m, 3) array ``A_k x_i`` for n matrices A (n x 3 x 3) and m points (m x 3)."""
    return np.matmul(pts[None], np.transpose(A, (0, 2, 1)))


def _finite_rows(est: np.ndarray) -> np.ndarray:
    """(N,) bool: poses without NaN/inf (the others are misses)."""
    return np.all(np.isfinite(est.reshape(est.shape[0], -1)), axis=1)


def add_distance(T_est: np.ndarray, T_gt: np.ndarray, points: np.ndarray) -> np.ndarray:
    """ADD (m) of each pose pair: ``mean_i |T_est x_i - T_gt x_i|``.

    Args:
        T_est, T_gt: 4x4 or N x 4 x 4 poses ``T_cam_from_obj`` (metres); a non-finite T_est is a miss.
        points: M x 3 model points (metres, model frame).
    Returns:
        (N,) float64 distances in metres (inf for a miss).
    """
    est, gt = _pose_pair(T_est, T_gt)
    pts = _model_points(points)
    out = np.full(est.shape[0], np.inf)
    ok = np.flatnonzero(_finite_rows(est))
    # T_est x - T_gt x = (R_est - R_gt) x + (t_est - t_gt)
    dR = est[ok, :3, :3] - gt[ok, :3, :3]
    dt = est[ok, :3, 3] - gt[ok, :3, 3]
    for s in _chunk_slices(len(ok), len(pts)):
        diff = _rotate(dR[s], pts) + dt[s, None, :]
        out[ok[s]] = np.linalg.norm(diff, axis=-1).mean(axis=1)
    return out


def add_and_adds(
    T_est: np.ndarray, T_gt: np.ndarray, points: np.ndarray, workers: int = -1
) -> tuple[np.ndarray, np.ndarray]:
    """ADD and ADD-S (m) of each pose pair, from one transform of the points.

    ADD-S is ``mean_i min_j |T_gt x_i - T_est x_j|`` (closest point). Both are computed on
    ``q_i = T_est^-1 T_gt x_i`` (the ground-truth-posed points in the estimate's model frame, as
    ycbvideo.geometry.nearest.moved_points computes them): ADD's per-point distance is ``|q_i - x_i|`` and
    ADD-S's is the distance from ``q_i`` to the nearest model point, found exactly (scipy's cKDTree
    distances, bit for bit) by one NearestIndex over the points for every pose, in one compiled pass where
    numba is installed.

    Args:
        T_est, T_gt: 4x4 or N x 4 x 4 poses ``T_cam_from_obj`` (metres); a non-finite T_est is a miss.
        points: M x 3 model points (metres, model frame).
        workers: threads for the nearest-point search (-1: all cores).
    Returns:
        (ADD, ADD-S): two (N,) float64 arrays in metres (inf for a miss).
    """
    from ycbvideo.geometry.nearest import NearestIndex

    est, gt = _pose_pair(T_est, T_gt)
    pts = _model_points(points)
    add = np.full(est.shape[0], np.inf)
    adds = np.full(est.shape[0], np.inf)
    ok = np.flatnonzero(_finite_rows(est))
    if ok.size == 0:
        return add, adds
    R_est_T = np.transpose(est[ok, :3, :3], (0, 2, 1))
    A = R_est_T @ gt[ok, :3, :3]
    b = np.einsum("nij,nj->ni", R_est_T, gt[ok, :3, 3] - est[ok, :3, 3])
    add[ok], adds[ok] = NearestIndex(pts).moved_means(A, b, workers=workers)
    return add, adds


def adds_distance(T_est: np.ndarray, T_gt: np.ndarray, points: np.ndarray, workers: int = -1) -> np.ndarray:
    """ADD-S (m) of each pose pair: ``mean_i min_j |T_gt x_i - T_est x_j|`` (closest point); see add_and_adds.

    Returns (N,) float64 distances in metres (inf for a miss).
    """
    return add_and_adds(T_est, T_gt, points, workers)[1]


def rotation_error_deg(T_est: np.ndarray, T_gt: np.ndarray) -> np.ndarray:
    """(N,) rotation errors in degrees, ``acos(clip((trace(R_est R_gt^T) - 1) / 2))``; inf for a miss."""
    est, gt = _pose_pair(T_est, T_gt)
    tr = np.einsum("nij,nij->n", est[:, :3, :3], gt[:, :3, :3])  # trace(R_est R_gt^T)
    with np.errstate(invalid="ignore"):
        ang = np.degrees(np.arccos(np.clip(0.5 * (tr - 1.0), -1.0, 1.0)))
    return np.where(_finite_rows(est), ang, np.inf)


def translation_error(T_est: np.ndarray, T_gt: np.ndarray) -> np.ndarray:
    """(N,) translation errors ``|t_est - t_gt|`` in metres; inf for a miss."""
    est, gt = _pose_pair(T_est, T_gt)
    d = np.linalg.norm(est[:, :3, 3] - gt[:, :3, 3], axis=1)
    return np.where(_finite_rows(est), d, np.inf)


def _distances(where: str, distances: np.ndarray) -> np.ndarray:
    d = check_array(where, np.asarray(distances, dtype=np.float64).reshape(-1), shape=(None,))
    if np.any(np.isnan(d)) or np.any(d < 0):
        raise BadInputError(where, "distances must be >= 0 (inf for a miss), without NaN")
    return d


def accuracy_under(distances: np.ndarray, threshold: float = ACCURACY_THRESHOLD) -> float:
    """Percentage of ``distances`` strictly below ``threshold`` (the toolbox's ``d < 0.02``); NaN if empty."""
    d = _distances("distances", distances)
    return float(np.mean(d < threshold) * 100.0) if d.size else float("nan")


def accuracy_curve(
    distances: np.ndarray, max_distance: float = AUC_MAX_DISTANCE
) -> tuple[np.ndarray, np.ndarray]:
    """The toolbox's accuracy-threshold curve: (sorted distances, accuracy = rank / n).

    Distances above ``max_distance`` become inf (and stay in n). Returns two (n,) arrays; the curve is
    the step function that reaches accuracy ``k / n`` at threshold ``d_k``.
    """
    d = _distances("distances", distances)
    d = np.sort(np.where(d > max_distance, np.inf, d))
    return d, np.arange(1, d.size + 1) / max(d.size, 1)


def auc(distances: np.ndarray, max_distance: float = AUC_MAX_DISTANCE) -> float:
    """Area under the accuracy-threshold curve on [0, max_distance], percent, as the toolbox's ``VOCap``.

    ``mrec = [0, d_finite, max_distance]``, ``mpre = [0, acc_finite, acc_last]`` made non-decreasing,
    area ``sum (mrec_i - mrec_{i-1}) mpre_i`` divided by ``max_distance``, times 100.
    As in the toolbox, the accuracy k / n already counts on (d_{k-1}, d_k], so the value exceeds the exact
    integral of ``#{d <= t} / n`` by at most 100 / n (e.g. a single distance of 0.05 m scores 100).
    An empty list or one with no distance within ``max_distance`` gives 0.
    """
    if max_distance <= 0:
        raise BadInputError("max_distance", f"must be > 0, got {max_distance}")
    d, acc = accuracy_curve(distances, max_distance)
    keep = np.isfinite(d)
    rec, prec = d[keep], acc[keep]
    if rec.size == 0:
        return 0.0
    mrec = np.concatenate([[0.0], rec, [max_distance]])
    mpre = np.maximum.accumulate(np.concatenate([[0.0], prec, [prec[-1]]]))
    return float(np.sum(np.diff(mrec) * mpre[1:]) / max_distance * 100.0)


@dataclass(frozen=True)
class InstanceErrors:
    """Errors of n evaluated ground-truth instances, by metric name (parallel arrays; inf marks a miss).

    Attributes:
        class_ids: (n,) int 1-based class ids.
        errors: metric name -> (n,) or (n, k) array, one row per instance. The names and units are those of
            ``ERRORS`` ("add", "adds", "add_or_adds", "translation_m": metres; "rotation_deg": degrees;
            "mssd": metres, "mspd": pixels, "vsd": (n, taus) fraction) and, for the BOP'19 recalls, "<name>_correct":
            (n, thresholds) bool, whether the instance is matched correctly at each threshold (see
            ycbvideo.eval.bop). Read one as ``errors.errors["add"]`` or ``errors.add``.
        convention: which symmetries chose ``add_or_adds`` (the convention, or the object set's source).
        diameter: (n,) the instance's object diameter, metres (LINEMOD's 10 % criterion); NaN where unknown.
    """

    class_ids: np.ndarray
    errors: Mapping[str, np.ndarray]
    convention: str = "ycbv"
    diameter: np.ndarray | None = None

    def __getattr__(self, name: str) -> np.ndarray:
        errors = self.__dict__.get("errors")
        if errors is not None and name in errors:
            return errors[name]
        raise AttributeError(f"InstanceErrors has no {name!r} (errors held: {sorted(errors or {})})")

    def __len__(self) -> int:
        return int(self.class_ids.size)

    def __contains__(self, name: object) -> bool:
        return name in self.errors

    @property
    def missed(self) -> np.ndarray:
        """(n,) bool: instances without a matched prediction."""
        return ~np.isfinite(self.errors["translation_m"])

    def select(self, mask: np.ndarray) -> "InstanceErrors":
        """The instances where ``mask`` (bool (n,) or index array) selects."""
        return InstanceErrors(self.class_ids[mask], {k: v[mask] for k, v in self.errors.items()}, self.convention,
                              None if self.diameter is None else self.diameter[mask])

    def with_errors(self, more: Mapping[str, np.ndarray]) -> "InstanceErrors":
        """A copy holding ``more`` (name -> array with n rows) beside the errors it has."""
        for k, v in more.items():
            if np.shape(v)[:1] != (len(self),):
                raise BadInputError(f"errors[{k!r}]", f"expected {len(self)} rows, got shape {np.shape(v)}")
        return InstanceErrors(self.class_ids, {**self.errors, **more}, self.convention, self.diameter)


def instance_errors(
    class_ids: np.ndarray,
    T_est: np.ndarray,
    T_gt: np.ndarray,
    model_points: Mapping[int, np.ndarray],
    convention: SymmetryConvention | ObjectSet = "ycbv",
    workers: int = -1,
) -> InstanceErrors:
    """Every metric for n instances, grouped by class (one KD-tree per class).

    Args:
        class_ids: (n,) 1-based class ids.
        T_est: n x 4 x 4 estimated poses; NaN-filled for a missed instance.
        T_gt: n x 4 x 4 ground-truth poses.
        model_points: class id -> M x 3 model points (metres), for every class in ``class_ids``.
        convention: the object set whose ADD-S flags and diameters apply, or for the YCB-Video set its
            symmetry convention ("ycbv" or "bop"). Diameters missing from the set are those of the points.
    """
    objects = convention if isinstance(convention, ObjectSet) else default_objects(convention)
    label = convention if isinstance(convention, str) else (objects.source or "object set")
    cls = check_array("class_ids", np.asarray(class_ids, dtype=np.int64).reshape(-1), shape=(None,))
    if cls.size == 0:
        empty = np.zeros(0)
        return InstanceErrors(cls, {k: empty for k in POSE_ERRORS}, label, empty)
    est, gt = _pose_pair(T_est, T_gt)
    if est.shape[0] != cls.size:
        raise BadInputError("class_ids", f"{cls.size} ids but {est.shape[0]} poses")
    add = np.full(cls.size, np.inf)
    adds = np.full(cls.size, np.inf)
    chosen = np.full(cls.size, np.inf)
    diameter = np.full(cls.size, np.nan)
    for c in np.unique(cls):
        info = objects.info(int(c))  # UnknownObjectError for an id outside the set
        if int(c) not in model_points:
            raise BadInputError("model_points", f"no model points for class {int(c)} ({info.name})")
        idx = np.flatnonzero(cls == c)
        pts = model_points[int(c)]
        add[idx], adds[idx] = add_and_adds(est[idx], gt[idx], pts, workers=workers)
        chosen[idx] = adds[idx] if info.symmetric else add[idx]
        if info.diameter is not None:
            diameter[idx] = info.diameter
        else:
            from ycbvideo.geometry.points import points_diameter

            diameter[idx] = points_diameter(np.asarray(pts, dtype=np.float64))
    return InstanceErrors(cls, {"add": add, "adds": adds, "add_or_adds": chosen, "rotation_deg": rotation_error_deg(est, gt),
                                "translation_m": translation_error(est, gt)}, label, diameter)


@dataclass(frozen=True)
class ErrorColumn:
    """One per-instance error of ``InstanceErrors.errors``: where errors.csv and curves.png show it.

    Attributes:
        key: its name in ``InstanceErrors.errors``.
        csv: its errors.csv column (with the unit); a 2-D error (VSD: one value per tau) gives one column
            per entry of ``sub``.
        label: its name in plots and tables.
        curve: whether curves.png draws its accuracy-threshold curve (metres, 0..max_distance).
        sub: names of the columns of a 2-D error (``csv`` + "_" + each), empty for a 1-D one.
    """

    key: str
    csv: str
    label: str
    curve: bool = False
    sub: tuple[str, ...] = ()

    def csv_columns(self) -> list[str]:
        """errors.csv header cells of this error."""
        return [f"{self.csv}_{s}" for s in self.sub] if self.sub else [self.csv]


#: The per-instance errors, in errors.csv order. An error is reported where an evaluation computed it.
ERRORS: tuple[ErrorColumn, ...] = (
    ErrorColumn("add", "add_m", "ADD", curve=True),
    ErrorColumn("adds", "adds_m", "ADD-S", curve=True),
    ErrorColumn("add_or_adds", "add_or_adds_m", "ADD(-S)", curve=True),
    ErrorColumn("rotation_deg", "rotation_deg", "rotation error"),
    ErrorColumn("translation_m", "translation_m", "translation error"),
    ErrorColumn("mssd", "mssd_m", "MSSD"),
    ErrorColumn("mspd", "mspd_px", "MSPD"),
    ErrorColumn("vsd", "vsd", "VSD", sub=tuple(f"tau{t:.2f}" for t in np.arange(0.05, 0.51, 0.05))),
)
#: The errors instance_errors computes for every instance (the ADD family and the rotation/translation errors).
POSE_ERRORS = ("add", "adds", "add_or_adds", "rotation_deg", "translation_m")


@dataclass(frozen=True)
class ScoreParams:
    """The thresholds the scores are computed with: ``max_distance`` (AUC upper limit, m), ``threshold``
    (the accuracy threshold, m)."""

    max_distance: float = AUC_MAX_DISTANCE
    threshold: float = ACCURACY_THRESHOLD


@dataclass(frozen=True)
class ScoreColumn:
    """One column of the per-class table.

    Attributes:
        key: its name in ``ClassScores.scores`` (and the attribute ``row.<key>``).
        column: its table.csv / table.md header (``{cm}`` is replaced by the accuracy threshold in cm in table.md).
        needs: the ``InstanceErrors.errors`` entry whose presence puts the column in a table.
        compute: (the instances' errors, the thresholds) -> the score in percent (NaN where not defined).
    """

    key: str
    column: str
    needs: str
    compute: Callable[[InstanceErrors, ScoreParams], float]


def under_diameter_share(errors: InstanceErrors, share: float = DIAMETER_SHARE) -> float:
    """Percentage of the instances whose ADD(-S) is below ``share`` x their object's diameter (LINEMOD's
    criterion, Hinterstoisser et al. 2012; 0.1 as LM-O results report it); NaN where diameters are unknown."""
    if len(errors) == 0 or errors.diameter is None or np.isnan(errors.diameter).any():
        return float("nan")
    return float(np.mean(errors.add_or_adds < share * errors.diameter) * 100.0)


def average_recall(correct: np.ndarray | None) -> float:
    """BOP'19 average recall, percent, of (n, T) booleans (instance i correctly matched at threshold j):
    the recall at each threshold is (correct instances) / (targets), averaged over the thresholds, i.e.
    ``100 * mean(correct)``. NaN for no instance or where the error was not computed (None)."""
    if correct is None or correct.size == 0:
        return float("nan")
    return float(np.mean(correct) * 100.0)


def _bop_ar(errors: InstanceErrors, _: ScoreParams) -> float:
    """BOP'19 AR: the mean of AR_VSD, AR_MSSD and AR_MSPD (NaN where one of them is)."""
    return float(np.mean([average_recall(errors.errors.get(f"{m}_correct")) for m in ("vsd", "mssd", "mspd")]))


#: The table's score columns, in order: each is one entry here, and table.csv, table.md and ClassScores follow.
SCORES: tuple[ScoreColumn, ...] = (
    ScoreColumn("auc_add", "ADD", "add", lambda e, p: auc(e.add, p.max_distance)),
    ScoreColumn("auc_adds", "ADD-S", "adds", lambda e, p: auc(e.adds, p.max_distance)),
    ScoreColumn("auc_add_or_adds", "ADD(-S)", "add_or_adds", lambda e, p: auc(e.add_or_adds, p.max_distance)),
    ScoreColumn("adds_under", "ADD-S<2cm", "adds", lambda e, p: accuracy_under(e.adds, p.threshold)),
    ScoreColumn("add_or_adds_under", "ADD(-S)<2cm", "add_or_adds", lambda e, p: accuracy_under(e.add_or_adds, p.threshold)),
    ScoreColumn("add_or_adds_under_diameter", "ADD(-S)<0.1d", "add_or_adds", lambda e, p: under_diameter_share(e)),
    ScoreColumn("ar_vsd", "AR_VSD", "mssd_correct", lambda e, p: average_recall(e.errors.get("vsd_correct"))),
    ScoreColumn("ar_mssd", "AR_MSSD", "mssd_correct", lambda e, p: average_recall(e.errors.get("mssd_correct"))),
    ScoreColumn("ar_mspd", "AR_MSPD", "mspd_correct", lambda e, p: average_recall(e.errors.get("mspd_correct"))),
    ScoreColumn("ar", "AR", "mssd_correct", _bop_ar),
)


@dataclass(frozen=True)
class ClassScores:
    """One row of the per-class table, percent.

    Attributes:
        name: class name, ``"ALL"`` for every instance pooled, or ``OBJECT_MEAN`` for the mean of the
            per-class rows.
        instances: number of ground-truth instances.
        misses: instances without a prediction.
        scores: ``ScoreColumn.key`` -> percent, for the columns of ``SCORES`` whose errors were computed:
            auc_add, auc_adds, auc_add_or_adds (AUC of ADD, ADD-S, ADD(-S) up to max_distance),
            adds_under / add_or_adds_under (percent below the accuracy threshold, 2 cm),
            add_or_adds_under_diameter (percent with ADD(-S) below 10 % of the diameter, LINEMOD / LM-O),
            ar_vsd, ar_mssd, ar_mspd, ar (BOP'19 average recalls). Read one as ``row.scores["auc_add"]`` or
            ``row.auc_add``.
    """

    name: str
    instances: int
    misses: int
    scores: Mapping[str, float]

    def __getattr__(self, name: str) -> float:
        scores = self.__dict__.get("scores")
        if scores is not None and name in scores:
            return scores[name]
        raise AttributeError(f"ClassScores has no {name!r} (scores held: {sorted(scores or {})})")

    def to_json(self) -> dict[str, Any]:
        """``{"name", "instances", "misses", <score key>: percent, ...}`` (JSON-ready)."""
        return {"name": self.name, "instances": self.instances, "misses": self.misses,
                **{k: float(v) for k, v in self.scores.items()}}


#: Name of the row holding the mean of the per-class rows (the table's "ALL" pools the instances).
OBJECT_MEAN = "ALL (mean over objects)"


def score_columns(errors: InstanceErrors) -> list[ScoreColumn]:
    """The entries of ``SCORES`` that ``errors`` can fill, in table order."""
    return [c for c in SCORES if c.needs in errors.errors]


def class_scores(
    errors: InstanceErrors,
    name: str,
    max_distance: float = AUC_MAX_DISTANCE,
    threshold: float = ACCURACY_THRESHOLD,
) -> ClassScores:
    """Scores of the instances in ``errors`` (all of them) as one table row named ``name``."""
    params = ScoreParams(max_distance, threshold)
    return ClassScores(name, len(errors), int(np.sum(errors.missed)),
                       {c.key: float(c.compute(errors, params)) for c in score_columns(errors)})


def object_mean(rows: Sequence[ClassScores]) -> ClassScores:
    """The mean of per-class rows, score by score (each object weighs the same), as one row named
    ``OBJECT_MEAN``; instances and misses are the totals."""
    keys = rows[0].scores.keys()
    return ClassScores(OBJECT_MEAN, sum(r.instances for r in rows), sum(r.misses for r in rows),
                       {k: float(np.mean([r.scores[k] for r in rows])) for k in keys})


def score_table(
    errors: InstanceErrors,
    max_distance: float = AUC_MAX_DISTANCE,
    threshold: float = ACCURACY_THRESHOLD,
    objects: ObjectSet | None = None,
    mean_row: bool = False,
) -> list[ClassScores]:
    """Per-class rows in class-id order (classes present in ``errors`` only, named by ``objects``, default
    the YCB-Video set), then with ``mean_row`` and two classes or more ``OBJECT_MEAN`` (their mean, as BOP
    users report beside the pooled figure), then ``"ALL"`` (every instance pooled; last)."""
    objects = objects or default_objects()
    rows = [
        class_scores(errors.select(errors.class_ids == c), objects.name_of(int(c)), max_distance, threshold)
        for c in np.unique(errors.class_ids)
    ]
    mean = [object_mean(rows)] if mean_row and len(rows) > 1 else []
    return rows + mean + [class_scores(errors, "ALL", max_distance, threshold)]
