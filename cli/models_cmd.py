"""``ycbv models ...``: object model tools."""

import click


@click.group("models")
def models() -> None:
    """Object models: import your own meshes, or make the procedural proxies (the embedded default)."""


@models.command("make-proxies")
@click.argument("out", type=click.Path(path_type=str))
@click.option("--only", "names", multiple=True, help="Make only these classes (repeatable), e.g. --only 025_mug.")
def make_proxies_cmd(out: str, names: tuple[str, ...]) -> None:
    """Write the 21 YCB-Video classes as procedural textured proxy models into OUT (the YCB model layout)."""
    from ycbvideo.models.proxies import make_proxies

    made = make_proxies(out, names=list(names) or None)
    click.echo(f"wrote {len(made)} proxy models to {out}")


@models.command("import")
@click.argument("meshes", type=click.Path(path_type=str))
@click.argument("out", type=click.Path(path_type=str))
@click.option("--units", type=click.Choice(["mm", "m"]), default=None,
              help="The meshes' length unit. Default: decided per mesh from its size (said so), ambiguous sizes refused.")
@click.option("--points", "n_points", type=click.IntRange(min=1), default=2620, show_default=True,
              help="Surface points sampled (fixed seed) into each points.xyz, for ADD/ADD-S.")
@click.option("--detect-symmetry", is_flag=True, help="Propose discrete/continuous symmetries into objects.json and models_info.json.")
@click.option("--symmetry-tolerance", type=float, default=0.01, show_default=True,
              help="--detect-symmetry keeps a turn whose surface lies within this share of the diameter of the original.")
@click.option("--no-preview", is_flag=True, help="Skip the preview.png renders.")
def import_cmd(meshes: str, out: str, units: str | None, n_points: int, detect_symmetry: bool, symmetry_tolerance: float,
               no_preview: bool) -> None:
    """Turn a folder of meshes (OBJ, PLY, GLB/GLTF, STL; one file or sub-folder per object) into a models folder
    OUT: <name>/textured.obj (or .ply with vertex colours), points.xyz, preview.png; objects.json; models_info.json.
    A BOP models folder (obj_NNNNNN.ply, models_info.json) keeps its obj_ids, symmetries and diameters."""
    from ycbvideo.formats.model_import import ImportConfig, import_models
    from ycbvideo.models.objects import bop_name_id

    cfg = ImportConfig(meshes, out, units=units, n_points=n_points, detect_symmetry=detect_symmetry,  # type: ignore[arg-type]
                       symmetry_tolerance=symmetry_tolerance, preview=not no_preview)
    imported = import_models(cfg, log=click.echo)
    bop = all(bop_name_id(o.info.name) is not None for o in imported)
    how = f"BOP's obj_ids {', '.join(str(o.info.id) for o in imported)}" if bop else f"ids 1..{len(imported)} in name order"
    click.echo(f"wrote {len(imported)} models to {out} ({how}: objects.json)")
