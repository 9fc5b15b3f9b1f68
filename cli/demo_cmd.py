"""``ycbv demo OUT``: the whole pipeline on the procedural proxies (no downloads)."""

import click


@click.command("demo")
@click.argument("out", type=click.Path(path_type=str))
@click.option("--video-frames", type=click.IntRange(min=1), default=90, show_default=True, help="Frames of the simulated video.")
@click.option("--train-frames", type=click.IntRange(min=1), default=300, show_default=True, help="Synthetic training frames.")
@click.option("--test-frames", type=click.IntRange(min=1), default=24, show_default=True, help="Held-out synthetic frames to evaluate on.")
@click.option("--train-steps", type=click.IntRange(min=1), default=1000, show_default=True, help="Training steps of the CPU network.")
@click.option("--workers", type=click.IntRange(min=1), default=2, show_default=True, help="Synthesis worker processes.")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--models", type=click.Path(path_type=str),
              help="Run the story on this models folder (e.g. from `ycbv models import`); default: the procedural proxies.")
@click.option("--objects", default="", help="Comma-separated objects of the scenes; default: 5 demo classes, or the first 6 of --models.")
@click.option("--keep-checkpoints", type=click.Choice(["last", "all"]), default="last", show_default=True,
              help="Training checkpoints kept: last (latest.pt and best.pt) or all (every step_NNNNNNN.pt as well).")
@click.option("--vertmaps", is_flag=True,
              help="Write the vertex map into every meta.mat of sim/ and annotation/ (about 1 MB a frame each; left out by default).")
@click.option("--quiet", is_flag=True, help="No progress bars.")
def demo(out, video_frames, train_frames, test_frames, train_steps, workers, seed, models, objects, keep_checkpoints,
         vertmaps, quiet) -> None:
    """Models -> simulated video -> annotation (errors per stage) -> synthetic frames -> training -> predictions
    with and without ICP -> the evaluation table, AUC curves and overlays."""
    from cli.demo import DemoConfig, run_demo

    cfg = DemoConfig(out=out, video_frames=video_frames, train_frames=train_frames, test_frames=test_frames,
                     train_steps=train_steps, workers=workers, seed=seed, models=models,
                     keep_checkpoints=-1 if keep_checkpoints == "last" else 0, vertmaps=vertmaps,
                     objects=tuple(n.strip() for n in objects.split(",") if n.strip()))
    res = run_demo(cfg, say=click.echo, progress=not quiet)
    click.echo("")
    click.echo("Annotation error against the simulated truth (ADD, mm):")
    for stage, e in res.annotation_errors.items():
        click.echo(f"  {stage:<9} mean {e['mean_add_mm']:6.2f}  median {e['median_add_mm']:6.2f}  p99 {e['p99_add_mm']:6.2f}")
    for name, md in res.markdown.items():
        click.echo("")
        click.echo(f"PoseCNN on {test_frames} held-out synthetic frames, {'with ICP' if name == 'icp' else 'network only'} (AUC, %):")
        click.echo(md)
    click.echo("")
    click.echo(f"pictures ({len(res.pictures)}): AUC curves, prediction overlays, annotation report in {res.out} "
               "(listed in demo_summary.json, relative to it)")
    click.echo("time per step (s): " + ", ".join(f"{k} {v:.0f}" for k, v in res.seconds.items()))
