"""``ycbv pack ROOT OUT``: a YCB-Video root's frames into chunked, compressed HDF5 shards."""

import click


@click.command("pack")
@click.argument("root", type=click.Path(path_type=str))
@click.argument("out", type=click.Path(path_type=str))
@click.option("--frames-per-shard", type=click.IntRange(min=1), default=256, show_default=True, help="Frames per HDF5 shard.")
@click.option("--vertmap", is_flag=True, help="Also pack each frame's vertmap (about 3.7 MB a frame before compression).")
@click.option("--compression", type=click.Choice(["gzip", "lzf", "none"]), default="gzip", show_default=True,
              help="gzip (level 4): smallest; lzf: faster to write and read; none: fastest to read, largest.")
@click.option("--models", "models", type=click.Choice(["link", "copy", "record"]), default="link", show_default=True,
              help="OUT/models as a link to ROOT/models, a copy of it, or only its path recorded in the index.")
@click.option("--workers", type=click.IntRange(min=1), default=1, show_default=True, help="Processes writing shards in parallel.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
def pack(root, out, frames_per_shard, vertmap, compression, models, workers, quiet) -> None:
    """Pack ROOT's frames (real videos and data_syn) into OUT/shard_*.h5 and OUT/index.json (resumable)."""
    from ycbvideo.formats.packed.writer import PackConfig, pack_dataset

    cfg = PackConfig(root=root, out=out, frames_per_shard=frames_per_shard, compression=compression,
                     vertmap=vertmap, models=models, workers=workers)
    s = pack_dataset(cfg, progress=not quiet)
    click.echo(f"packed {s.frames} frames into {s.shards} shards ({s.shards_written} written, {s.shards_kept} kept), "
               f"{s.bytes / 2**20:.1f} MiB in {out}")
