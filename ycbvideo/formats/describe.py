"""Human-readable summaries of a models folder or a dataset root (``ycbv info``)."""

from __future__ import annotations

from pathlib import Path

from ycbvideo.errors import BadInputError, MissingFileError
from ycbvideo.formats.open import open_dataset
from ycbvideo.models.model_set import ModelSet
from ycbvideo.models.objects import OBJECTS_FILE, MODELS_INFO_FILE, model_folder_names


def is_models_folder(path: Path) -> bool:
    """Whether ``path`` is a models folder: objects.json / models_info.json, or ``<name>/`` folders holding
    points.xyz or a mesh (and no data/ or data_syn/ of a dataset root)."""
    if not path.is_dir() or (path / "data").is_dir() or (path / "data_syn").is_dir():
        return False
    return (path / OBJECTS_FILE).is_file() or (path / MODELS_INFO_FILE).is_file() or bool(model_folder_names(path))


def is_watertight_solid(mesh) -> bool:
    """Watertightness of the surface, with vertices welded by position (textured meshes duplicate
    vertices along UV seams, which alone would make every seam an open edge)."""
    import trimesh

    welded = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)
    welded.merge_vertices(merge_tex=True, merge_norm=True)
    return bool(welded.is_watertight)


def describe_models(root: str | Path, check_meshes: bool = True) -> list[dict]:
    """One row per model: name, id, points, extents (m), diameter (m), faces, watertight, symmetry (the
    set's ADD-S flag; for the YCB-Video classes, each published convention).

    ``check_meshes`` loads each mesh (face count, watertightness, texture).
    """
    models = ModelSet.load(root)
    rows = []
    for m in models:
        sym = m.info.symmetry  # type: ignore[union-attr]
        row = {"id": m.class_id, "name": m.name, "points": len(m.points), "extents_m": m.extents.tolist(),
               "diameter_m": m.diameter, "sym_ycbv": m.is_symmetric("ycbv"), "sym_bop": m.is_symmetric("bop"),
               "symmetry": (f"{len(sym.continuous)} continuous, {len(sym.discrete)} discrete" if sym else "")}
        if check_meshes and m.mesh_path is not None and m.mesh_path.is_file():
            mesh = m.mesh
            row.update(faces=len(mesh.faces), watertight=is_watertight_solid(mesh),
                       textured=getattr(mesh.visual, "kind", None) == "texture")
        rows.append(row)
    return rows


def format_models_table(rows: list[dict]) -> str:
    """A fixed-width text table of describe_models rows (sizes in cm)."""
    head = f"{'id':>3}  {'name':<22} {'points':>6}  {'extents (cm)':<20} {'diam cm':>7}  {'faces':>6}  watertight  textured  symmetric"
    lines = [head, "-" * len(head)]
    for r in rows:
        ext = " x ".join(f"{e * 100:.1f}" for e in r["extents_m"])
        sym = r["symmetry"] or ("ycbv+bop" if r["sym_ycbv"] else ("bop" if r["sym_bop"] else "-"))
        lines.append(
            f"{r['id']:>3}  {r['name']:<22} {r['points']:>6}  {ext:<20} {r['diameter_m'] * 100:>7.1f}  "
            f"{r.get('faces', '-'):>6}  {str(r.get('watertight', '-')):<10}  {str(r.get('textured', '-')):<8}  {sym}")
    return "\n".join(lines)


def describe_dataset(root: str | Path) -> str:
    """Summary of a YCB-Video style root (or its packed shards): videos and their frame counts, data_syn,
    image sets, the object set, models."""
    index = open_dataset(root)
    lines = [f"dataset {index.root}"]
    n_real = 0
    for v in index.videos:
        n = len(index.frames(v))
        n_real += n
        lines.append(f"  video {v}: {n} frames")
    lines.append(f"  real frames: {n_real} in {len(index.videos)} videos")
    lines.append(f"  data_syn frames: {len(index.syn_frames())}")
    for name in index.image_sets:
        lines.append(f"  image set {name}: {len(index.image_set(name))} keys")
    objects = index.objects
    lines.append(f"  object set: {len(objects)} objects (ids {objects.ids[0]}..{objects.max_id})"
                 f"{' (YCB-Video)' if objects.is_ycbv else ': ' + ', '.join(objects.names)}")
    if is_models_folder(index.models_dir):
        lines.append(f"  models: {', '.join(ModelSet.load(index.models_dir, objects=objects).names)}")
    return "\n".join(lines)


def describe(path: str | Path) -> str:
    """Summary of ``path``: a models folder or a dataset root."""
    path = Path(path)
    if not path.exists():
        raise MissingFileError(path)
    if is_models_folder(path):
        rows = describe_models(path)
        return f"models {path}: {len(rows)} objects\n" + format_models_table(rows)
    if (path / "data").is_dir() or (path / "data_syn").is_dir() or (path / "index.json").is_file():
        return describe_dataset(path)
    raise BadInputError(path, "neither a models folder (objects.json, models_info.json or <name>/ folders with "
                              "points.xyz or a mesh) nor a dataset root (data/ or data_syn/) or a pack (index.json)")
