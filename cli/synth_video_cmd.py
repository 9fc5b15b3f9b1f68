"""``ycbv synth-video``: a simulated RGB-D video with exact ground truth (to benchmark annotate)."""

import click

from ycbvideo.formats.camera_files import load_camera
from ycbvideo.geometry.camera import YCBV_CAMERA_UW


@click.command("synth-video")
@click.option("--out", type=click.Path(path_type=str), required=True, help="Output root: data/NNNN/ and ground_truth/.")
@click.option("--objects", default="", help="Comma-separated class names in the scene; default 4-6 at random.")
@click.option("--frames", type=click.IntRange(min=2), default=300, show_default=True, help="Number of frames (30 fps; at least 2).")
@click.option("--video-id", type=click.IntRange(0, 9999), default=0, show_default=True, help="NNNN of data/NNNN.")
@click.option("--models", type=click.Path(path_type=str), help="Models folder; default: procedural proxies made in OUT/models.")
@click.option("--camera", type=click.Path(path_type=str), help="Camera JSON; default YCB-Video asus-uw 640 x 480.")
@click.option("--noise/--no-noise", default=True, show_default=True, help="Structured-light depth noise on the video's depth.")
@click.option("--distractors", "distractor_models", type=click.Path(path_type=str),
              help="A models folder of other objects placed in the scene as unlabelled distractors.")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--force", is_flag=True, help="Where the options or models changed since data/NNNN was rendered: render "
                                            "the video again (without it such a rerun is refused).")
@click.option("--quiet", is_flag=True, help="No progress bar.")
def synth_video(out, objects, frames, video_id, models, camera, noise, distractor_models, seed, force, quiet) -> None:
    """Render one static clutter scene seen by a hand-held-like camera as a YCB-Video video."""
    from pathlib import Path

    from synth.noise import DepthNoise
    from synth.video import VideoConfig, synth_video as run
    from ycbvideo.models.model_set import ModelSet

    if models is None:
        from ycbvideo.models.proxies import ensure_proxies

        models = str(ensure_proxies(Path(out) / "models"))
    names = tuple(n.strip() for n in objects.split(",") if n.strip())
    cfg = VideoConfig(frames=frames, objects=names, video_id=video_id,
                      camera=load_camera(camera) if camera else YCBV_CAMERA_UW,
                      depth_noise=DepthNoise() if noise else None, distractor_models=distractor_models, seed=seed)
    vdir = run(ModelSet.load(models), cfg, out, progress=not quiet, force=force)
    click.echo(f"wrote {frames} frames to {vdir}; ground truth in {Path(out) / 'ground_truth'}")
