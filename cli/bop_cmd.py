"""``ycbv bop export|import``: convert between the YCB-Video layout and BOP."""

import click

from ycbvideo.formats.image_sets import read_frame_list


@click.group("bop")
def bop() -> None:
    """BOP format: export a YCB-Video root to a BOP split, or import BOP scenes."""


@bop.command("export")
@click.argument("root", type=click.Path(path_type=str))
@click.argument("out", type=click.Path(path_type=str))
@click.option("--split", default="test", show_default=True, help="BOP split folder name.")
@click.option("--keys", "keys_file", type=click.Path(path_type=str), help="A frame list (NNNN/FFFFFF lines) to export; default all.")
@click.option("--models", "models_dir", type=click.Path(path_type=str), help="Models folder with meshes; default ROOT/models.")
@click.option("--frame", type=click.Choice(["ycbv", "bop"]), default="ycbv", show_default=True,
              help="Model frame of poses and models: the model files' (ycbv) or re-centred on each bounding box (bop, as BOP's YCB-V).")
@click.option("--delta-mm", type=click.FloatRange(min=0), default=15.0, show_default=True, help="Visibility tolerance of visib_fract and mask_visib (mm).")
@click.option("--no-models", is_flag=True, help="Do not write OUT/models.")
def export_cmd(root: str, out: str, split: str, keys_file: str | None, models_dir: str | None, frame: str,
               delta_mm: float, no_models: bool) -> None:
    """Export frames of ROOT as the BOP split OUT/SPLIT (masks, gt info, OUT/models in mm, camera.json)."""
    from ycbvideo.errors import BadInputError
    from ycbvideo.formats.bop.dataset import export_bop
    from ycbvideo.models.model_set import ModelSet

    if not delta_mm > 0:
        raise BadInputError("--delta-mm", f"must be positive, got {delta_mm}")
    keys = read_frame_list(keys_file) if keys_file else None
    models = ModelSet.load(models_dir) if models_dir else None
    res = export_bop(root, out, keys=keys, split=split, models=models, export_models=not no_models, frame=frame,
                     delta=delta_mm / 1000.0)
    click.echo(f"wrote {res.n_images} images, {res.n_instances} object instances to {res.split_dir} "
               f"(model frame: {res.frame}; {res.targets} test targets)")
    if res.hull_masks:
        click.echo(f"masks of {', '.join(res.hull_masks)} from the convex hull of points.xyz (no mesh)")


@bop.command("import")
@click.argument("split_dir", type=click.Path(path_type=str))
@click.argument("out", type=click.Path(path_type=str))
@click.option("--models", "models_dir", type=click.Path(path_type=str),
              help="BOP models folder (mm) to convert; default the dataset's models/ where it exists.")
@click.option("--objects", "objects_path", type=click.Path(path_type=str),
              help="Names for the obj_ids (classes.txt, objects.json, a root or models folder) where the dataset has no objects.json of ycbv.")
@click.option("--ycbv-models", type=click.Path(path_type=str),
              help="Move BOP-frame poses and models into the frame of these model files (e.g. YCB-Video's models/ for BOP's YCB-V).")
def import_cmd(split_dir: str, out: str, models_dir: str | None, objects_path: str | None, ycbv_models: str | None) -> None:
    """Import the BOP scenes in SPLIT_DIR as YCB-Video videos OUT/data/NNNN."""
    from ycbvideo.formats.bop.dataset import import_bop
    from ycbvideo.models.objects import load_object_set

    objects = load_object_set(objects_path) if objects_path else None
    res = import_bop(split_dir, out, models_dir=models_dir, objects=objects, ycbv_models=ycbv_models)
    gt_only = f", {res.gt_only} of them ground truth only" if res.gt_only else ""
    click.echo(f"wrote {len(res.keys)} frames to {out}/data{gt_only}; {len(res.objects)} objects, "
               f"{len(res.models)} models; model frame of the poses: {res.frame}")
    if res.rotations.summary():
        click.echo(res.rotations.summary())
