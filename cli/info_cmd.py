"""``ycbv info PATH``: describe a models folder or a YCB-Video dataset root."""

import click

from ycbvideo.formats.describe import describe


@click.command("info")
@click.argument("path", type=click.Path(path_type=str))
def info(path: str) -> None:
    """Describe PATH: a models folder (sizes, points, meshes, symmetry) or a dataset root (videos, frames, image sets)."""
    click.echo(describe(path))
