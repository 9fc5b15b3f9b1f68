"""Report helpers for the annotation stages: which frames fit poorly, which objects lack support (flags),
per-frame residual/inlier plots, and report.json.

Plots are drawn with matplotlib's Agg backend (no display needed) and written atomically as PNG.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from ycbvideo.atomic import atomic_path
from ycbvideo.errors import BadInputError


def poor_fit_frames(rms: np.ndarray, inliers: np.ndarray, max_rms: float = 0.003, min_inlier_ratio: float = 0.5) -> np.ndarray:
    """Indices of frames that fit poorly: RMS residual (m) above ``max_rms``, fewer claimed points than
    ``min_inlier_ratio`` x the median frame's, or no fit at all (NaN RMS)."""
    rms = np.asarray(rms, dtype=np.float64)
    inliers = np.asarray(inliers, dtype=np.float64)
    if rms.shape != inliers.shape or rms.ndim != 1:
        raise BadInputError("rms/inliers", f"expected two equal 1-D arrays, got {rms.shape} and {inliers.shape}")
    if rms.size == 0:
        return np.zeros(0, dtype=np.int64)
    few = inliers < min_inlier_ratio * np.median(inliers)
    bad = ~np.isfinite(rms) | (np.nan_to_num(rms, nan=np.inf) > max_rms) | few
    return np.flatnonzero(bad)


def plot_fit_curves(
    path: str | Path,
    curves: Mapping[str, tuple[np.ndarray, np.ndarray]],
    poor: Sequence[int] = (),
    title: str = "",
) -> Path:
    """Write a PNG with per-frame RMS residual (mm, top) and claimed points (bottom) of each stage.

    Args:
        path: the PNG to write.
        curves: stage name -> (rms (F,) metres, inliers (F,)), e.g. {"tracking": ..., "global": ...}.
        poor: frame indices to mark (e.g. :func:`poor_fit_frames` of the last stage).
        title: figure title.
    """
    if not curves:
        raise BadInputError("curves", "no stages to plot")
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9, 5))  # Agg canvas, no pyplot: no global backend state is touched
    FigureCanvasAgg(fig)
    ax_r, ax_n = fig.subplots(2, 1, sharex=True)
    for name, (rms, inliers) in curves.items():
        frames = np.arange(len(rms))
        ax_r.plot(frames, 1000.0 * np.asarray(rms, dtype=np.float64), label=name, lw=1)
        ax_n.plot(frames, np.asarray(inliers), label=name, lw=1)
    for k in poor:
        for ax in (ax_r, ax_n):
            ax.axvline(k, color="red", alpha=0.25, lw=0.8)
    ax_r.set_ylabel("RMS residual (mm)")
    ax_n.set_ylabel("claimed points")
    ax_n.set_xlabel("frame")
    ax_r.legend(loc="upper right", fontsize=8)
    ax_r.grid(alpha=0.3)
    ax_n.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=100)
    return Path(path)


def support_summary(records: Sequence[dict], frame_ids: Sequence[str], config) -> dict:
    """One object's final-stage support over the video: frames per status, the unsupported frames, and
    medians (over the frames where it is seen) of visible fraction, agreement, depth RMS (mm), IoU."""
    status = [r["status"] for r in records]
    seen = [r for r in records if r["status"] in ("supported", "unsupported")]

    def med(key: str, scale: float = 1.0) -> float | None:
        vals = [r[key] * scale for r in seen if r[key] is not None and np.isfinite(r[key])]
        return float(np.median(vals)) if vals else None

    unsupported = [f for f, st in zip(frame_ids, status) if st == "unsupported"]
    return {"supported_frames": status.count("supported"), "unsupported_frames": unsupported,
            "hidden_frames": status.count("hidden"), "out_of_view_frames": status.count("out_of_view"),
            "unsupported_share": len(unsupported) / len(seen) if seen else None,
            "median_visible_fraction": med("visible_fraction"), "median_agree_fraction": med("agree_fraction"),
            "median_depth_rms_mm": med("depth_rms_m", 1000.0), "median_silhouette_iou": med("silhouette_iou"),
            "median_edge_agreement": med("edge_agreement")}


def _frames_and_checks(records: Sequence[dict], frame_ids: Sequence[str], limit: int = 6) -> str:
    """'000004, 000005 and 3 more: silhouette in 4, depth_rms in 1': the unsupported frames and how often
    each check failed there (records: the per-frame Support JSON, ``failed`` naming the checks)."""
    frames = [f for f, r in zip(frame_ids, records) if r["status"] == "unsupported"]
    counts: dict[str, int] = {}
    for r in records:
        if r["status"] == "unsupported":
            for c in r.get("failed") or ["unknown"]:
                counts[c] = counts.get(c, 0) + 1
    shown = ", ".join(frames[:limit]) + (f" and {len(frames) - limit} more" if len(frames) > limit else "")
    checks = ", ".join(f"{c} in {n}" for c, n in sorted(counts.items(), key=lambda cn: -cn[1]))
    return f"{shown}: {checks}" if checks else shown


def flag_objects(keys: Sequence[str], frame_ids: Sequence[str], refine: Mapping[str, dict], global_moves: Mapping[str, dict],
                 support: Mapping[str, Sequence[dict]], config) -> dict[str, dict]:
    """Per object: ``flagged``, the ``reasons`` and ``notes``, with its final support summary.

    Flags follow the final poses: an object is flagged when no frame supports it, or when it is unsupported
    in more than ``config.max_unsupported_share`` of the frames where it is seen (the reason names those
    frames and the checks that failed there). A refused refinement or global move (the object kept an
    earlier pose) flags it only where the final poses lack that support; otherwise it is a note."""
    out = {}
    for k in keys:
        reasons, notes = [], []
        summary = support_summary(support[k], frame_ids, config)
        n_bad = len(summary["unsupported_frames"])
        if summary["supported_frames"] == 0:
            reasons.append("no frame's depth supports its pose" + (f" (unsupported in {n_bad}: "
                                                                   f"{_frames_and_checks(support[k], frame_ids)})" if n_bad else
                                                                   " (hidden or out of view in every frame)"))
        elif summary["unsupported_share"] is not None and summary["unsupported_share"] > config.max_unsupported_share:
            reasons.append(f"unsupported in {n_bad} of {n_bad + summary['supported_frames']} frames where it is seen "
                           f"({_frames_and_checks(support[k], frame_ids)})")
        earlier = []
        r = refine.get(k, {})
        if r and not r.get("accepted", True):
            earlier.append(f"refinement refused ({r['reason']}): kept the manual pose")
        g = global_moves.get(k, {})
        if g and not g.get("accepted", True):
            earlier.append(g["reason"])
        (reasons if reasons else notes).extend(earlier)
        out[k] = {"flagged": bool(reasons), "reasons": reasons, "notes": notes, **summary}
    return out


@dataclass(frozen=True)
class RunFindings:
    """What an annotation run found, as its report shows it.

    Attributes:
        keys: the objects' instance keys, in meta order.
        objects: the ObjectSet.
        tracked, final: per-frame fit records of tracking and of the final fit ({"rms_m", "inliers", "lost",
            "object_inliers", ...}).
        errors: annotate.truth.ground_truth_errors output, or {}.
        poor: indices of the frames that fit poorly.
        init_frame: the init frame's id.
        units: the depth-units check (annotate.units.check_depth_units).
        refine, global_moves: per object, the records of its refinement and of its global move.
        flags: per object, :func:`flag_objects` output.
    """

    keys: Sequence[str]
    objects: Any
    tracked: Sequence[dict]
    final: Sequence[dict]
    errors: Mapping[str, dict]
    poor: Sequence[int]
    init_frame: str
    units: Mapping[str, Any]
    refine: Mapping[str, dict]
    global_moves: Mapping[str, dict]
    flags: Mapping[str, dict]


def write_report(out: str | Path, video, annotated_dir: Path, found: RunFindings, n_overlays: int = 6) -> Path:
    """The run's report folder: ``fit.png`` (per-frame RMS and inliers of tracking and the final fit, poor
    frames marked), ``errors.png`` (per-frame ADD against the truth, where known), ``poor_frames.txt``,
    ``unsupported_frames.txt`` (frame and object, one pair a line), ``overlays/FFFFFF.png`` (the
    annotation's outlines over ``n_overlays`` evenly spaced frames) and ``report.json``: per object and
    stage the support (refine: inliers, support at the refined and manual pose, jump, accepted; tracking:
    claimed points per frame; global: the move and whether it was accepted; final: frames per support
    status, the unsupported frames, medians of visible fraction, depth RMS and silhouette IoU), the
    flagged objects and why.

    Args:
        video: the annotate.video.VideoInput; annotated_dir: the written YCB-Video frames.
        found: what the run found.
    """
    import json

    import cv2

    from ycbvideo.atomic import write_text_atomic
    from ycbvideo.vis.overlay import annotation_overlay
    from ycbvideo.formats.frame import instance_model_name
    from ycbvideo.formats.native import frame_file, read_instance_label

    keys, objects, tracked, final, errors, poor = found.keys, found.objects, found.tracked, found.final, found.errors, found.poor
    out = Path(out)
    (out / "overlays").mkdir(parents=True, exist_ok=True)
    series = {name: (np.array([d["rms_m"] for d in recs]), np.array([d["inliers"] for d in recs]))
              for name, recs in (("tracking", tracked), ("final", final))}
    plot_fit_curves(out / "fit.png", series, poor, "Depth fit per frame")
    per_frame = {k: np.array(v["per_frame_mean_mm"]) for k, v in errors.items() if len(v["per_frame_mean_mm"]) > 1}
    if per_frame:
        _plot_errors(out / "errors.png", per_frame)
    ids = np.array([objects.id_of(instance_model_name(k)) for k in keys])
    picks = np.unique(np.linspace(0, len(video.frame_ids) - 1, min(n_overlays, len(video.frame_ids))).round().astype(int))
    for i in picks:
        f = video.frame_ids[i]
        inst = read_instance_label(frame_file(annotated_dir / f, "instance.png"), len(keys))
        img = annotation_overlay(video.rgb(f), inst[None] == np.arange(1, len(keys) + 1)[:, None, None], ids, "edges",
                                 objects=objects)
        with atomic_path(out / "overlays" / f"{f}.png") as tmp:
            cv2.imwrite(str(tmp), img[:, :, ::-1])
    poor_ids = [video.frame_ids[i] for i in poor]
    write_text_atomic(out / "poor_frames.txt", "".join(f"{f}\n" for f in poor_ids))
    flags = found.flags
    write_text_atomic(out / "unsupported_frames.txt",
                      "".join(f"{f} {k}\n" for k in keys for f in flags[k]["unsupported_frames"]))
    rms_final = series["final"][0] * 1000
    per_object = {}
    for j, k in enumerate(keys):
        n_track = np.array([d["object_inliers"][j] if len(d.get("object_inliers", [])) > j else 0 for d in tracked])
        per_object[k] = {
            "refine": found.refine.get(k), "global": found.global_moves.get(k),
            "tracking": {"median_inliers": float(np.median(n_track)), "min_inliers": int(n_track.min()),
                         "frames_without_points": [video.frame_ids[i] for i in np.flatnonzero(n_track == 0)]},
            "final": {m: v for m, v in flags[k].items() if m not in ("flagged", "reasons", "notes")},
            "notes": flags[k]["notes"],
            "flagged": flags[k]["flagged"], "reasons": flags[k]["reasons"],
        }
    camera = video.camera.to_json()
    camera["factor_depth_used"] = camera.pop("factor_depth")  # the depth PNGs were read with it
    camera["factor_source"] = video.factor_source
    summary = {
        "frames": len(video.frame_ids), "objects": list(keys), "init_frame": found.init_frame,
        "object_set": objects.to_json(),
        "camera": camera,
        "depth_units_check": found.units,
        "final_rms_mm": {"mean": float(np.nanmean(rms_final)), "max": float(np.nanmax(rms_final))},
        "poor_frames": poor_ids,
        "lost_frames_tracking": [video.frame_ids[i] for i, d in enumerate(tracked) if d["lost"]],
        "per_object": per_object,
        "flagged": [k for k in keys if flags[k]["flagged"]],
        "errors_vs_truth": {k: {m: v for m, v in s.items() if m != "per_frame_mean_mm"} for k, s in errors.items()},
    }
    write_text_atomic(out / "report.json", json.dumps(summary, indent=1, default=_json_default))
    return out


def _json_default(v: Any) -> Any:
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    raise TypeError(f"not JSON serialisable: {type(v).__name__}")


def _plot_errors(path: Path, per_frame: Mapping[str, np.ndarray]) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9, 3.2))
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    for name, y in per_frame.items():
        ax.plot(np.arange(len(y)), y, label=name, lw=1)
    ax.set_xlabel("frame")
    ax.set_ylabel("mean ADD over objects (mm)")
    ax.set_title("Pose error against the ground truth, per stage")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=100)
