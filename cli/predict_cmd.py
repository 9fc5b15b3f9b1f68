"""``ycbv predict``: PoseCNN poses for the frames of a YCB-Video root or a pack, in the ycbv predictions
format: every instance Hough voting finds, with the ids and names of the checkpoint's object set (which
must be the data's)."""

import click


@click.command("predict")
@click.option("--checkpoint", required=True, type=click.Path(path_type=str), help="A training checkpoint (.pt).")
@click.option("--data", required=True, type=click.Path(path_type=str),
              help="YCB-Video root or packed dataset; its object set must be the checkpoint's.")
@click.option("--out", required=True, type=click.Path(path_type=str), help="Predictions file (.jsonl or .csv).")
@click.option("--image-set", help="Predict the frames of image_sets/<name>.txt (e.g. keyframe); default every frame.")
@click.option("--keys", "keys_file", type=click.Path(path_type=str), help="Predict the frames listed in this file (one key a line).")
@click.option("--refine", type=click.Choice(["none", "icp"]), default="none", show_default=True,
              help="icp: refine each pose with the depth (needs the models' meshes).")
@click.option("--max-instances", type=click.IntRange(min=1), default=5, show_default=True,
              help="At most this many instances of one object per frame (Hough voting).")
@click.option("--min-inliers", type=click.IntRange(min=0), default=20, show_default=True,
              help="Pixels whose rays must agree on a centre for it to be an instance.")
@click.option("--batch-size", type=click.IntRange(min=1), default=4, show_default=True, help="Frames per forward pass.")
@click.option("--icp-workers", type=click.IntRange(min=0), default=0, show_default=True,
              help="Processes refining objects at once with --refine icp (0: one per core; 1: none). Same results.")
@click.option("--device", default="cpu", show_default=True, help="torch device.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
def predict(checkpoint, data, out, image_set, keys_file, refine, max_instances, min_inliers, batch_size, icp_workers,
            device, quiet) -> None:
    """Predict object poses with a trained PoseCNN and write them to OUT."""
    import logging
    from pathlib import Path

    from posecnn.hough import HoughConfig
    from posecnn.predict import PredictConfig, run_predict
    from ycbvideo.errors import MissingFileError

    logging.basicConfig(format="ycbv: %(message)s", level=logging.WARNING)

    keys = None
    if keys_file:  # real ("0048/000001") or synthetic ("data_syn/000000") keys, one a line
        if not Path(keys_file).is_file():
            raise MissingFileError(keys_file)
        keys = [line.strip() for line in Path(keys_file).read_text().splitlines() if line.strip()]
    path = run_predict(checkpoint, data, out, keys=keys, image_set=image_set,
                       config=PredictConfig(hough=HoughConfig(max_instances=max_instances, min_inliers=min_inliers),
                                            refine=refine, batch_size=batch_size, icp_workers=icp_workers),
                       device=device, progress=not quiet)
    click.echo(f"predictions written to {path}")
