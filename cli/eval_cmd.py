"""``ycbv eval``: score pose predictions on a YCB-Video root (ADD, ADD-S and their AUC, per class and ALL)."""

import click


@click.command("eval")
@click.option("--dataset", "dataset", required=True, type=click.Path(path_type=str),
              help="YCB-Video root (data/, models/, image_sets/).")
@click.option("--predictions", "predictions", required=True, type=click.Path(path_type=str),
              help="Predictions: .jsonl or .csv (ycbv format), BOP results .csv, or a folder of toolbox/DenseFusion .mat files.")
@click.option("--keyframes", type=click.Path(path_type=str),
              help="Frame list to evaluate on (NNNN/FFFFFF lines, or DenseFusion's data/NNNN/FFFFFF); "
                   "default DATASET/image_sets/keyframe.txt.")
@click.option("--symmetric", type=click.Choice(["ycbv", "bop"]), default="ycbv", show_default=True,
              help="Which classes ADD(-S) treats as symmetric.")
@click.option("--out", type=click.Path(path_type=str), help="Report folder (table.csv, table.md, errors.csv, curves.png, eval_config.json).")
@click.option("--rois", "rois_folder", type=click.Path(path_type=str),
              help="PoseCNN result folder whose rois give the classes of DenseFusion result files.")
@click.option("--poses-field", default="poses", show_default=True, help="Poses field of toolbox .mat files (e.g. poses_icp).")
@click.option("--bop-frame", type=click.Choice(["ycbv", "bop"]), default="ycbv", show_default=True,
              help="Model frame of a BOP results CSV: ycbv (the models' own frame) or bop (BOP's YCB-V release, "
                   "models re-centred on their bounding box).")
def eval_cmd(dataset: str, predictions: str, keyframes: str | None, symmetric: str, out: str | None,
             rois_folder: str | None, poses_field: str, bop_frame: str) -> None:
    """Evaluate PREDICTIONS against the ground truth of DATASET and print the per-class table."""
    from ycbvideo.eval.evaluate import EvalConfig, run_evaluation

    config = EvalConfig(dataset=dataset, predictions=predictions, keyframes=keyframes, symmetric=symmetric,  # type: ignore[arg-type]
                        out=out, rois_folder=rois_folder, poses_field=poses_field, bop_frame=bop_frame)
    result = run_evaluation(config)
    c = result.counts
    click.echo(f"{c['frames']} frames, {c['instances']} objects, {c['misses']} without a prediction "
               f"({c['predicted_frames_in_list']} of {c['predicted_frames']} predicted frames in the list)")
    click.echo(result.table_markdown(config), nl=False)
    if result.files:
        click.echo(f"report written to {out}")
