"""``ycbv synth``: synthetic training frames in the data_syn layout."""

import click

from ycbvideo.formats.camera_files import load_camera
from ycbvideo.geometry.camera import YCBV_CAMERA_UW


@click.command("synth")
@click.option("--n", "n", type=click.IntRange(min=0), required=True, help="Number of frames in the set (indices 0..N-1).")
@click.option("--out", type=click.Path(path_type=str), required=True, help="Output root (data_syn/ goes inside).")
@click.option("--models", type=click.Path(path_type=str), help="Models folder; default: procedural proxies made in OUT/models.")
@click.option("--workers", type=click.IntRange(min=1), default=2, show_default=True, help="Parallel worker processes, each with its own renderer.")
@click.option("--seed", type=int, default=0, show_default=True, help="Base seed; frame i has its own seed from (seed, i).")
@click.option("--only", type=click.IntRange(min=0), help="Regenerate exactly this frame index (overwriting it).")
@click.option("--mode", type=click.Choice(["clutter", "flying"]), default="clutter", show_default=True,
              help="clutter: objects resting on a table, touching; flying: PoseCNN's random poses in front of the camera.")
@click.option("--shading", type=click.Choice(["phong", "pbr"]), default="phong", show_default=True,
              help="phong: every output of a frame from one render pass (pbr's matte look, not multisampled); "
                   "pbr: pyrender's physically based multisampled colour plus a second pass (slower).")
@click.option("--antialias", type=click.IntRange(min=1), default=1, show_default=True,
              help="phong: supersample the colour NxN per pixel (odd N; labels, depth, vertex map unblended).")
@click.option("--specular", type=(click.FloatRange(min=0.0), click.FloatRange(min=0.0)), default=(0.0, 0.0),
              show_default=True, metavar="MIN MAX",
              help="phong: each frame's extra Blinn-Phong highlight drawn from [MIN, MAX] (0 0: none, the look of pbr).")
@click.option("--duplicates", type=click.FloatRange(0.0, 1.0), default=0.0, show_default=True,
              help="Chance that each object of a scene gets a second instance (repeated cls_indexes, -instance.png).")
@click.option("--noise/--no-noise", default=False, show_default=True, help="Structured-light depth noise.")
@click.option("--vertmap", is_flag=True, help="Write the vertex map into meta.mat (about 0.9 MB a frame).")
@click.option("--backgrounds", type=click.Path(path_type=str), help="A folder of images for the backgrounds; default procedural.")
@click.option("--distractors", "distractor_models", type=click.Path(path_type=str),
              help="A models folder of other objects drawn as unlabelled distractors, beside the procedural ones.")
@click.option("--camera", type=click.Path(path_type=str), help="Camera JSON (fx, fy, cx, cy, width, height); default YCB-Video asus-uw.")
@click.option("--bop", "bop_out", type=click.Path(path_type=str),
              help="Also write the set as a BOP split BOP_OUT/train_synt (scenes of 1,000 images) with BOP_OUT/models.")
@click.option("--ray", "ray_address", help="Run on a Ray cluster at this address ('local' starts one here); OUT must be shared.")
@click.option("--force", is_flag=True, help="Where the options or input files changed since OUT's frames were made: "
                                            "discard them and make the set again (without it such a rerun is refused).")
@click.option("--quiet", is_flag=True, help="No progress bar.")
def synth(n, out, models, workers, seed, only, mode, shading, antialias, specular, duplicates, noise, vertmap, backgrounds,
          distractor_models, camera, bop_out, ray_address, force, quiet) -> None:
    """Render N random cluttered scenes of the object models as YCB-Video data_syn frames (resumable)."""
    from synth.compose import FrameConfig
    from synth.noise import DepthNoise
    from synth.run import SynthConfig, run_synth
    from synth.scene import SceneConfig

    frame = FrameConfig(camera=load_camera(camera) if camera else YCBV_CAMERA_UW, scene=SceneConfig(mode=mode, duplicates=duplicates),
                        depth_noise=DepthNoise() if noise else None, vertmap=vertmap, backgrounds=backgrounds,
                        shading=shading, antialias=antialias, specular=tuple(specular),
                        distractor_models=distractor_models)
    cfg = SynthConfig(n=n, out=out, frame=frame, models=models, seed=seed, workers=workers)
    made = run_synth(cfg, only=only, progress=not quiet, ray_address=ray_address, force=force)
    click.echo(f"made {len(made)} frames; {out}/data_syn holds the set of {n}")
    if bop_out:
        from ycbvideo.formats.bop.dataset import export_bop
        from ycbvideo.formats.index import DatasetIndex

        from ycbvideo.models.model_set import ModelSet

        res = export_bop(out, bop_out, keys=DatasetIndex(out).syn_frames(), split="train_synt",
                         models=ModelSet.load(models or f"{out}/models"))
        click.echo(f"BOP: {res.n_images} images, {res.n_instances} instances in {res.split_dir}")
