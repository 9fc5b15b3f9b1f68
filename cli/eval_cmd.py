"""``ycbv eval``: score pose predictions on a YCB-Video root (ADD, ADD-S and their AUC, per class and ALL; BOP'19's
VSD, MSSD, MSPD and average recalls on request or for a BOP import)."""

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
@click.option("--bop/--no-bop", "bop_scores", default=None,
              help="BOP'19 scores (VSD where the frames have depth, MSSD, MSPD, AR_VSD, AR_MSSD, AR_MSPD, AR); "
                   "default: on with --targets or for a dataset made by `ycbv bop import`.")
@click.option("--targets", type=click.Path(path_type=str),
              help="BOP targets file (test_targets_bop19.json): score only its frames and objects "
                   "(inst_count instances each); the keyframe list is then not read.")
def eval_cmd(dataset: str, predictions: str, keyframes: str | None, symmetric: str, out: str | None,
             rois_folder: str | None, poses_field: str, bop_frame: str, bop_scores: bool | None, targets: str | None) -> None:
    """Evaluate PREDICTIONS against the ground truth of DATASET and print the per-class table."""
    from ycbvideo.eval.evaluate import EvalConfig, run_evaluation

    config = EvalConfig(dataset=dataset, predictions=predictions, keyframes=keyframes, symmetric=symmetric,  # type: ignore[arg-type]
                        out=out, rois_folder=rois_folder, poses_field=poses_field, bop_frame=bop_frame,
                        bop_scores=bop_scores, targets=targets)
    result = run_evaluation(config)
    c = result.counts
    click.echo(f"{c['frames']} frames, {c['instances']} objects, {c['misses']} without a prediction "
               f"({c['predicted_frames_in_list']} of {c['predicted_frames']} predicted frames in the list)")
    if "targets" in c:
        click.echo(f"targets: {c['targets']} instances listed, {c['targets_with_ground_truth']} found in the ground truth")
    if c.get("rotations_projected"):
        click.echo(f"{c['rotations_projected']} rotations of the results file projected to the nearest rotation "
                   f"(largest change of an entry {c['max_rotation_correction']:.2g})")
    click.echo(result.table_markdown(config), nl=False)
    if result.files:
        click.echo(f"report written to {out}")
