"""Many videos: each one its own resumable ``run_annotate`` job, in local worker processes or as Ray tasks,
and a summary table of every video's fit quality.

Layout: the input root holds ``data/NNNN/`` (frames) with each video's ``init.json`` in its folder (or
``--init-dir/NNNN.json``); the output root gets ``data/NNNN/`` (the annotated frames, one YCB-Video root for
all videos), ``work/NNNN/`` (each video's stages and report) and ``summary.csv`` / ``summary.md``.
"""

from __future__ import annotations

import multiprocessing as mp
import re
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ycbvideo.atomic import write_text_atomic
from ycbvideo.errors import BadInputError, MissingFileError

from .pipeline import AnnotateConfig


def parse_videos(spec: str) -> list[str]:
    """``"0000-0003,0007"`` -> ["0000", "0001", "0002", "0003", "0007"]."""
    out: list[str] = []
    for part in spec.split(","):
        part = part.strip()
        if m := re.fullmatch(r"(\d{1,4})-(\d{1,4})", part):
            a, b = int(m.group(1)), int(m.group(2))
            if b < a:
                raise BadInputError("--videos", f"empty range {part!r}")
            out += [f"{v:04d}" for v in range(a, b + 1)]
        elif part.isdigit() and len(part) <= 4:
            out.append(f"{int(part):04d}")
        else:
            raise BadInputError("--videos", f"expected ranges like 0000-0091 or ids like 0007, got {part!r}")
    return sorted(set(out))


@dataclass(frozen=True)
class VideoJob:
    """One video's job: its config, and where its init.json / truth come from."""

    video_id: str
    config: AnnotateConfig


def plan_jobs(root: str | Path, out: str | Path, videos: list[str], template: AnnotateConfig,
              init_dir: str | Path | None = None, truth_dir: str | Path | None = None) -> list[VideoJob]:
    """Jobs for ``videos`` of ``root``; errors name the first video whose folder or init.json is missing."""
    root, out = Path(root), Path(out)
    jobs = []
    for v in videos:
        folder = root / "data" / v
        if not folder.is_dir():
            raise MissingFileError(folder, "video folder does not exist")
        init = Path(init_dir) / f"{v}.json" if init_dir else folder / "init.json"
        truth = str(Path(truth_dir) / f"{v}.npz") if truth_dir else None
        cfg = replace(template, video=str(folder), out=str(out / "work" / v), init=str(init), truth=truth,
                      data_dir=str(out / "data" / v))
        jobs.append(VideoJob(v, cfg))
    return jobs


def run_job(job: VideoJob) -> dict:
    """Run one video (in whatever process); returns its summary row (status "ok" or "failed: ...")."""
    from ycbvideo.errors import YcbvError

    from .pipeline import run_annotate

    row = {"video": job.video_id, "status": "ok"}
    try:
        res = run_annotate(job.config, progress=False)
    except YcbvError as e:
        return {**row, "status": f"failed: {e}"}
    row.update(frames=len(res.T_world_from_cam), objects=len(res.names), mean_rms_mm=float(np.nanmean(res.rms) * 1000),
               max_rms_mm=float(np.nanmax(res.rms) * 1000), poor_frames=len(res.poor_frames),
               flagged=" ".join(res.flagged))
    if "global" in res.errors:
        row.update(mean_add_mm=res.errors["global"]["mean_add_mm"], p99_add_mm=res.errors["global"]["p99_add_mm"])
    return row


COLUMNS = ("video", "status", "frames", "objects", "mean_rms_mm", "max_rms_mm", "poor_frames", "flagged", "mean_add_mm",
           "p99_add_mm")


def summary_table(rows: list[dict]) -> tuple[str, str]:
    """(CSV, Markdown) of the per-video rows."""
    def cell(r, c):
        v = r.get(c, "")
        return f"{v:.2f}" if isinstance(v, float) else str(v)

    csv = ",".join(COLUMNS) + "\n" + "".join(",".join(cell(r, c).replace(",", ";") for c in COLUMNS) + "\n" for r in rows)
    md = "| " + " | ".join(COLUMNS) + " |\n|" + "---|" * len(COLUMNS) + "\n"
    md += "".join("| " + " | ".join(cell(r, c) for c in COLUMNS) + " |\n" for r in rows)
    return csv, md


def annotate_videos(jobs: list[VideoJob], out: str | Path, workers: int = 2, ray_address: str | None = None,
                    progress: bool = True) -> list[dict]:
    """Run every job (each resumable on its own), write summary.csv/.md into ``out``; returns the rows."""
    from ycbvideo.progress import progress_bar

    if workers < 1:
        raise BadInputError("--workers", f"must be at least 1, got {workers}")
    rows: list[dict] = []
    bar = progress_bar(total=len(jobs), desc="videos", unit="video", disable=not progress)
    if ray_address is not None:
        from ycbvideo.ray_session import ray_session

        with ray_session(ray_address) as ray:
            task = ray.remote(num_cpus=1)(run_job)
            pending = [task.remote(j) for j in jobs]
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                rows.append(ray.get(done[0]))
                bar.update(1)
    else:
        # a fresh spawned process per video: each holds one EGL context at a time and never forks after it
        with mp.get_context("spawn").Pool(min(workers, len(jobs)), maxtasksperchild=1) as pool:
            for row in pool.imap_unordered(run_job, jobs):
                rows.append(row)
                bar.update(1)
    bar.close()
    rows.sort(key=lambda r: r["video"])
    csv, md = summary_table(rows)
    Path(out).mkdir(parents=True, exist_ok=True)
    write_text_atomic(Path(out) / "summary.csv", csv)
    write_text_atomic(Path(out) / "summary.md", md)
    return rows
