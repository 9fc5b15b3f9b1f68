"""``ycbv render DIR``: draw a folder's annotations over its RGB images, to check poses by eye."""

import click


@click.command("render")
@click.argument("folder", metavar="DIR", type=click.Path(path_type=str))
@click.option("--out", type=click.Path(path_type=str), default=None,
              help="Output folder for the PNGs [default: ./overlays/<DIR name>].")
@click.option("--models", type=click.Path(path_type=str), default=None,
              help="Models folder with <class>/textured.obj [default: the dataset root's models/].")
@click.option("--style", type=click.Choice(["silhouette", "edges"]), default="silhouette", show_default=True,
              help="Blended model silhouettes or their outlines.")
@click.option("--every", type=click.IntRange(min=1), default=1, show_default=True,
              help="Draw every K-th frame only.")
def render(folder: str, out: str | None, models: str | None, style: str, every: int) -> None:
    """Render the annotated models of DIR (ROOT/data/NNNN, ROOT/data_syn or a pack) at their poses over DIR's
    images, in each class's colour with the class names: OUT/<frame>-overlay.png, one per frame. Frames without a
    colour image (ground truth only) are skipped and counted."""
    from ycbvideo.vis.overlay import write_folder_overlays

    res = write_folder_overlays(folder, out=out, models=models, style=style, every=every)  # type: ignore[arg-type]
    skipped = (f"; skipped {len(res.skipped)} ground-truth-only frames without a colour image (first: {res.skipped[0]})"
               if res.skipped else "")
    click.echo(f"wrote {len(res.written)} overlays to {res.written[0].parent}{skipped}")
