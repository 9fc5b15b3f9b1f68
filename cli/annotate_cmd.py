"""``ycbv annotate VIDEO`` (one video) or ``ycbv annotate ROOT --videos 0000-0091`` (many): annotate recorded
RGB-D videos (first-frame poses -> every frame's labels and meta)."""

from pathlib import Path

import click


@click.command("annotate")
@click.argument("video", type=click.Path(path_type=str))
@click.option("--models", required=True, type=click.Path(path_type=str), help="Object models folder.")
@click.option("--init", "init_path", type=click.Path(path_type=str),
              help="init.json with the first frame's poses (from `ycbv annotate-tool` or by hand).")
@click.option("--out", type=click.Path(path_type=str), help="Output root; default VIDEO_annotated beside VIDEO.")
@click.option("--camera", type=click.Path(path_type=str),
              help="Camera file: ycbv/BOP camera.json, JSON with a 3x3 K, ROS camera_info YAML or OpenCV calibration "
                   "(its factor_depth / depth_scale is used); default VIDEO/camera.json or the first meta.mat.")
@click.option("--depth-scale", help="Depth PNG units per metre (10000: 0.1 mm as YCB-Video, 1000 or 'mm': millimetres), "
                                    "overriding the camera files.")
@click.option("--strict", is_flag=True, help="Exit with status 1 when any object is flagged (its pose lacks support).")
@click.option("--truth", type=click.Path(path_type=str),
              help="Ground truth of a simulated video (with --videos: a folder of NNNN.npz): report the ADD error after each stage.")
@click.option("--init-from-truth", is_flag=True, help="With --truth and no init.json: first-frame poses = truth perturbed (benchmarks).")
@click.option("--perturb-cm", type=click.FloatRange(min=0), default=2.0, show_default=True, help="Largest translation error of --init-from-truth, cm.")
@click.option("--perturb-deg", type=click.FloatRange(min=0, max=180), default=10.0, show_default=True, help="Largest rotation error of --init-from-truth, degrees.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of --init-from-truth.")
@click.option("--key-every", type=click.IntRange(min=1), default=3, show_default=True, help="Every k-th frame is a key frame of the global refinement.")
@click.option("--no-vertmap", is_flag=True, help="Leave the vertex map out of meta.mat (smaller files).")
@click.option("--videos", help="VIDEO is a root with data/NNNN/: annotate these videos, e.g. 0000-0091 or 0001,0007.")
@click.option("--init-dir", type=click.Path(path_type=str), help="With --videos: init files DIR/NNNN.json (default data/NNNN/init.json).")
@click.option("--workers", type=click.IntRange(min=1), default=2, show_default=True, help="With --videos: videos annotated in parallel.")
@click.option("--ray", "ray_address", help="With --videos: run each video as a Ray task at this address ('local' starts one).")
@click.option("--force", is_flag=True, help="Where the frames, camera, init, models or settings changed since OUT's stages "
                                            "were made: redo the stages they affect (without it such a rerun is refused).")
@click.option("--quiet", is_flag=True, help="No progress bars.")
def annotate(video, models, init_path, out, camera, depth_scale, strict, truth, init_from_truth, perturb_cm, perturb_deg,
             seed, key_every, no_vertmap, videos, init_dir, workers, ray_address, force, quiet) -> None:
    """Refine the init frame's poses on the depth, track the camera forward and backward, refine globally,
    write every frame's annotation; objects whose poses the depth does not support are flagged."""
    import numpy as np

    from annotate.pipeline import AnnotateConfig, run_annotate
    from annotate.video import parse_depth_scale
    from ycbvideo.errors import BadInputError

    out = out or str(Path(video).resolve().parent / f"{Path(video).name}_annotated")
    perturb = (perturb_cm / 100, np.deg2rad(perturb_deg), seed)
    template = AnnotateConfig(video=video, models=models, out=out, init=init_path or "", camera=camera, truth=truth,
                              key_every=key_every, vertmap=not no_vertmap,
                              depth_scale=parse_depth_scale(depth_scale) if depth_scale else None)
    if videos and force:
        raise BadInputError("--force", "redoes the stages of one video; with --videos remove OUT/work/NNNN of the "
                                       "videos to redo instead")
    if videos:
        _annotate_many(video, out, videos, template, init_dir, truth, init_from_truth, perturb, workers, ray_address, quiet,
                       strict)
        return
    if init_path is None:
        if not (init_from_truth and truth):
            raise BadInputError("--init", "give init.json, or --truth with --init-from-truth for a simulated video")
        init_path = _perturbed_init(Path(out) / "init_from_truth.json", truth, perturb)
    from dataclasses import replace

    res = run_annotate(replace(template, init=init_path), progress=not quiet, force=force)
    click.echo(f"annotated {len(res.T_world_from_cam)} frames of {len(res.names)} objects (init frame {res.init_frame}) "
               f"-> {res.video_dir}")
    _echo_support(Path(out) / "report" / "report.json")
    click.echo(f"final depth fit: mean RMS {np.nanmean(res.rms) * 1000:.2f} mm; poor frames: {len(res.poor_frames)}")
    for stage, e in res.errors.items():
        for label, m in (("ADD", "add"), ("ADD-S", "adds"), ("ADD(-S)", "addsym")):
            click.echo(f"  {label:<7} after {stage:<9} mean {e[f'mean_{m}_mm']:6.2f} mm  median {e[f'median_{m}_mm']:6.2f}  "
                       f"p99 {e[f'p99_{m}_mm']:6.2f}  max {e[f'max_{m}_mm']:6.2f}  ({e['poses']} poses)")
    if res.errors:
        click.echo("  ADD-S: distance to the model surface; ADD(-S): ADD-S for the set's symmetric objects (YCB-Video: BOP's), ADD otherwise")
    click.echo(f"report: {Path(out) / 'report'}")
    _final_line(res.flagged, strict)


def _echo_support(report_json: Path) -> None:
    """Per object: the support of its refinement and of the final poses (from report.json)."""
    import json

    data = json.loads(report_json.read_text())
    click.echo("support per object (refine: inliers, accepted; final: frames supported/unsupported/hidden/out of view, "
               "median visible fraction, depth RMS, silhouette IoU):")
    for key, o in data["per_object"].items():
        r, f = o["refine"], o["final"]

        def num(v, fmt):
            return "-" if v is None else format(v, fmt)

        click.echo(f"  {key:<24} refine {r['inliers']:>5} pts {'ok' if r['accepted'] else 'REFUSED':<7} "
                   f"final {f['supported_frames']}/{len(f['unsupported_frames'])}/{f['hidden_frames']}/{f['out_of_view_frames']} "
                   f"vis {num(f['median_visible_fraction'], '.2f')} rms {num(f['median_depth_rms_mm'], '.1f')} mm "
                   f"IoU {num(f['median_silhouette_iou'], '.2f')}{'  FLAGGED' if o['flagged'] else ''}")


def _final_line(flagged: dict, strict: bool) -> None:
    """The last line: every flagged object and why, or that none is; exit 1 with ``strict`` when any is."""
    if not flagged:
        click.echo("flagged objects: none (every pose is supported by the depth)")
        return
    click.echo("flagged objects: " + "; ".join(f"{k} ({', '.join(r)})" for k, r in flagged.items()))
    if strict:
        raise SystemExit(1)


def _perturbed_init(path: Path, truth: str, perturb: tuple[float, float, int]) -> str:
    from annotate.simulated_init import write_perturbed_init

    if not path.is_file():
        write_perturbed_init(path, truth, *perturb)
    return str(path)


def _annotate_many(root, out, videos, template, init_dir, truth, init_from_truth, perturb, workers, ray_address, quiet,
                   strict=False):
    from dataclasses import replace

    from annotate.batch import annotate_videos, parse_videos, plan_jobs, summary_table

    jobs = plan_jobs(root, out, parse_videos(videos), template, init_dir, truth)
    if init_from_truth:
        jobs = [j if Path(j.config.init).is_file() else
                replace(j, config=replace(j.config, init=_perturbed_init(Path(j.config.out) / "init_from_truth.json",
                                                                        j.config.truth, perturb)))
                for j in jobs]
    rows = annotate_videos(jobs, out, workers=workers, ray_address=ray_address, progress=not quiet)
    click.echo(summary_table(rows)[1])
    failed = [r for r in rows if r["status"] != "ok"]
    click.echo(f"{len(rows) - len(failed)} of {len(rows)} videos annotated; summary in {Path(out) / 'summary.md'}")
    flagged = {f"{r['video']}/{k}": ["see its report"] for r in rows for k in r.get("flagged", "").split() if k}
    if failed:
        raise SystemExit(2)
    _final_line(flagged, strict)
