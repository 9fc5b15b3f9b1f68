"""``ycbv export-keyframes``: choose test keyframes from an annotated root and export them with their ground truth."""

import click


@click.command("export-keyframes")
@click.argument("root", type=click.Path(path_type=str))
@click.argument("out", type=click.Path(path_type=str))
@click.option("--list", "list_path", type=click.Path(path_type=str),
              help="Take this frame list (e.g. keyframe.txt; NNNN/FFFFFF or DenseFusion's data/NNNN/FFFFFF lines).")
@click.option("--every", type=click.IntRange(min=1), help="Take every K-th frame of each video.")
@click.option("--motion-cm", type=click.FloatRange(min=0, min_open=True), help="New keyframe once the camera has moved more than D cm since the last.")
@click.option("--motion-deg", type=click.FloatRange(min=0, min_open=True), help="New keyframe once the camera has turned more than R degrees since the last.")
@click.option("--bop", is_flag=True, help="Also write a BOP test split (OUT/bop) with test_targets_bop19.json.")
@click.option("--no-models", is_flag=True, help="Do not copy the models of the classes present.")
@click.option("--densefusion-lists", type=click.Path(path_type=str), default=None,
              help="Also write DenseFusion-style train_data_list.txt / test_data_list.txt (data/NNNN/FFFFFF lines, "
                   "paths under ROOT) and classes.txt to this folder, e.g. ROOT/dataset_config.")
def export_keyframes_cmd(root: str, out: str, list_path: str | None, every: int | None, motion_cm: float | None,
                         motion_deg: float | None, bop: bool, no_models: bool, densefusion_lists: str | None) -> None:
    """Choose keyframes of ROOT (a list, every K-th frame, or by camera motion) and export them to OUT
    as a YCB-Video root; the list used is OUT/image_sets/keyframe.txt."""
    from ycbvideo.formats.keyframes import KeyframeSelection, export_keyframes

    selection = KeyframeSelection(list_path=list_path, every=every, motion_cm=motion_cm, motion_deg=motion_deg)
    res = export_keyframes(root, out, selection, bop=bop, copy_models=not no_models, densefusion_lists=densefusion_lists)
    click.echo(f"{len(res.keys)} keyframes ({res.n_objects} objects; {res.n_copied} frames copied, "
               f"{len(res.keys) - res.n_copied} already there) -> {res.root}")
    if res.bop_dir is not None:
        click.echo(f"BOP test split and test_targets_bop19.json in {res.bop_dir}")
    if res.densefusion_dir is not None:
        click.echo(f"DenseFusion lists in {res.densefusion_dir}: {res.n_train} training frames, {len(res.keys)} test frames")
