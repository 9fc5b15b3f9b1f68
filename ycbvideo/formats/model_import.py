"""``ycbv models import``: any folder of meshes becomes a models folder in the YCB-Video layout.

Input: mesh files (OBJ, PLY, GLB/GLTF, STL, OFF; textured, vertex-coloured or plain) directly in the folder
(the object's name is the file stem) or one per sub-folder (the name is the folder's). Output, per object:
``OUT/<name>/textured.obj`` (+ material and texture; ``textured.ply`` where the mesh has vertex colours),
``points.xyz`` (a fixed-seed area-uniform surface sample, metres), a ``preview.png``; and for the set
``OUT/objects.json`` (ours, metres) and ``OUT/models_info.json`` (BOP's form, millimetres).

Ids: a BOP models folder (``obj_NNNNNN.ply``) keeps BOP's obj_ids (NNNNNN) and takes the symmetries
(``symmetries_discrete``, ``symmetries_continuous`` with axis and offset) and diameters of its
``models_info.json`` (millimetres) for every mesh it lists; symmetry detection is the fallback for meshes it
does not list. Other folders number their objects 1..N in name order.

Units: meshes are converted to metres. With ``units`` None, a mesh whose largest extent is only plausible in
one unit (0.01-2 as metres, 10-2000 as millimetres) is read in that unit and the report says so; any other
size is refused, naming the mesh and its extent. Never a silent guess.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import numpy as np

from ycbvideo.errors import BadInputError, MissingFileError
from ycbvideo.geometry.points import points_diameter
from ycbvideo.models.model_set import POINTS_FILE, load_mesh, write_points_xyz
from ycbvideo.models.objects import (MODELS_INFO_FILE, ObjectInfo, ObjectSet, Symmetry, bop_name_id, read_models_info,
                                     write_models_info)

if TYPE_CHECKING:
    import trimesh

Units = Literal["m", "mm"]
MESH_SUFFIXES = (".obj", ".ply", ".glb", ".gltf", ".stl", ".off")
#: plausible largest extents of a hand-held-to-furniture object: metres, and the same sizes in millimetres
METRE_RANGE = (0.01, 2.0)
MILLIMETRE_RANGE = (10.0, 2000.0)
DEFAULT_POINTS = 2620  # as the YCB-Video models' points.xyz (2,620 points)
SYMMETRY_REFERENCE_POINTS = 20000  # the dense sample symmetry candidates are measured against
DIAMETER_AGREEMENT = 0.02  # models_info.json's diameter and the mesh's agree to this share (BOP's: 0.1 %)


@dataclass(frozen=True)
class ImportConfig:
    """What ``ycbv models import`` does.

    Attributes:
        meshes: folder of mesh files, or of one sub-folder per object.
        out: the models folder to write.
        units: the meshes' length unit ("m" or "mm"); None: decided per mesh from its size, or refused.
        n_points: surface points sampled into points.xyz.
        seed: seed of that sample (fixed, so points.xyz and ADD are reproducible).
        detect_symmetry: propose geometric symmetries (discrete and continuous) into the set's files.
        symmetry_tolerance: a candidate symmetry is kept when the turned surface lies within this share of
            the diameter of the original (mean closest-point distance).
        preview: write a preview.png per object (needs the renderer).
    """

    meshes: str
    out: str
    units: Units | None = None
    n_points: int = DEFAULT_POINTS
    seed: int = 0
    detect_symmetry: bool = False
    symmetry_tolerance: float = 0.01
    preview: bool = True

    def __post_init__(self) -> None:
        if self.units not in (None, "m", "mm"):
            raise BadInputError("--units", f"must be m or mm, got {self.units!r}")
        if self.n_points < 1:
            raise BadInputError("--points", f"must be >= 1, got {self.n_points}")
        if not 0 < self.symmetry_tolerance < 0.2:
            raise BadInputError("--symmetry-tolerance", f"must be in (0, 0.2), got {self.symmetry_tolerance}")


@dataclass
class ImportedObject:
    """One imported object: its record, where its mesh came from, and the unit decision in words."""

    info: ObjectInfo
    source: Path
    units: Units
    units_note: str
    files: list[str] = field(default_factory=list)


def find_meshes(folder: str | Path) -> list[tuple[str, Path]]:
    """(name, mesh file) of every object in ``folder``: mesh files directly in it, or one per sub-folder.

    Raises MissingFileError for a missing folder, BadInputError for no meshes, two meshes of one name or a
    sub-folder with several meshes.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise MissingFileError(folder, "mesh folder does not exist")
    found: dict[str, Path] = {}

    def add(name: str, path: Path) -> None:
        if name in found:
            raise BadInputError(path, f"a second mesh named {name!r} (first: {found[name]})")
        found[name] = path

    for p in sorted(folder.iterdir()):
        if p.name.startswith("."):
            continue
        if p.is_file() and p.suffix.lower() in MESH_SUFFIXES:
            add(p.stem, p)
        elif p.is_dir():
            inner = sorted(f for f in p.iterdir() if f.is_file() and f.suffix.lower() in MESH_SUFFIXES)
            if len(inner) > 1:
                preferred = [f for f in inner if f.stem in ("textured", "mesh", "model", p.name)]
                if len(preferred) != 1:
                    raise BadInputError(p, f"{len(inner)} meshes ({', '.join(f.name for f in inner)}): keep one per object folder")
                inner = preferred
            if inner:
                add(p.name, inner[0])
    if not found:
        raise BadInputError(folder, f"no mesh files ({', '.join(MESH_SUFFIXES)}) in it or its sub-folders")
    return sorted(found.items())


def decide_units(name: str, path: Path, largest_extent: float, units: Units | None) -> tuple[Units, str]:
    """The unit of a mesh and a sentence saying how it was decided.

    Raises BadInputError naming the mesh and its extent where ``units`` is None and the size is plausible
    in neither or both units, or where a given unit makes the object implausibly large or small.
    """
    in_m = METRE_RANGE[0] <= largest_extent <= METRE_RANGE[1]
    in_mm = MILLIMETRE_RANGE[0] <= largest_extent <= MILLIMETRE_RANGE[1]
    if units is not None:
        size_m = largest_extent / (1000.0 if units == "mm" else 1.0)
        if not METRE_RANGE[0] / 10 <= size_m <= METRE_RANGE[1] * 5:
            raise BadInputError(path, f"largest extent {largest_extent:g} read in {units} is {size_m:g} m: "
                                      "implausible for an object; check --units")
        return units, f"{name}: units {units} as given (largest extent {size_m * 100:.1f} cm)"
    if in_m and not in_mm:
        return "m", f"{name}: largest extent {largest_extent:g}: plausible only in metres ({largest_extent * 100:.1f} cm): read as m"
    if in_mm and not in_m:
        return "mm", f"{name}: largest extent {largest_extent:g}: plausible only in millimetres ({largest_extent / 10:.1f} cm): read as mm"
    raise BadInputError(path, f"largest extent {largest_extent:g} (mesh units) is not a plausible object size in "
                              f"metres ({METRE_RANGE[0]:g}-{METRE_RANGE[1]:g}) or millimetres "
                              f"({MILLIMETRE_RANGE[0]:g}-{MILLIMETRE_RANGE[1]:g}): give --units m or --units mm")


def sample_surface(mesh: "trimesh.Trimesh", n: int, seed: int) -> np.ndarray:
    """(n, 3) float64 points sampled area-uniformly on ``mesh`` with a fixed seed."""
    import trimesh

    points, _ = trimesh.sample.sample_surface(mesh, n, seed=seed)
    return np.asarray(points, dtype=np.float64)


def detect_symmetry(mesh: "trimesh.Trimesh", points: np.ndarray, diameter: float, tolerance: float) -> Symmetry:
    """Proposed symmetries of a mesh (metres) from its N x 3 surface points, measured against a dense
    fixed-seed sample of the surface: see ycbvideo.geometry.symmetry.find_symmetries."""
    from ycbvideo.geometry.symmetry import find_symmetries

    dense = sample_surface(mesh, SYMMETRY_REFERENCE_POINTS, seed=1)
    discrete, continuous = find_symmetries(points, tolerance=tolerance * diameter, reference=dense)
    from ycbvideo.models.objects import ContinuousSymmetry

    return Symmetry(
        tuple(tuple(float(v) for v in np.asarray(T, dtype=np.float64).reshape(-1)) for T in discrete),
        tuple(ContinuousSymmetry(tuple(float(a) for a in c["axis"]), tuple(float(o) for o in c["offset"]))  # type: ignore[arg-type]
              for c in continuous),
    )


def _has_vertex_colours(mesh: "trimesh.Trimesh") -> bool:
    visual = mesh.visual
    return getattr(visual, "kind", None) == "vertex" and hasattr(visual, "vertex_colors")


def _write_mesh(mesh: "trimesh.Trimesh", folder: Path) -> str:
    """Write the mesh (metres) into ``folder``: textured.obj with its material and texture, or textured.ply
    for vertex colours (OBJ has no standard vertex colours). Every file goes through a temporary name
    (the OBJ last), so a full disk leaves no truncated mesh. Returns the mesh's file name."""
    from trimesh.exchange.obj import export_obj

    from ycbvideo.atomic import write_atomic

    if _has_vertex_colours(mesh):
        files: dict[str, bytes] = {"textured.ply": mesh.export(file_type="ply")}
    else:
        text, beside = export_obj(mesh, return_texture=True)  # the .mtl and texture it names
        files = {**beside, "textured.obj": text.encode("utf-8")}
    for name, data in files.items():
        write_atomic(folder / name, lambda tmp, data=data: tmp.write_bytes(data))
    return name


def _load_any(path: Path) -> "trimesh.Trimesh":
    """One triangle mesh from any supported file (a GLB/GLTF scene is merged with its transforms)."""
    import trimesh

    if path.suffix.lower() in (".glb", ".gltf"):
        try:
            scene = trimesh.load(path, force="scene")
        except Exception as e:  # trimesh raises many types for bad files
            raise BadInputError(path, f"cannot read mesh ({e})") from None
        meshes = [g for g in scene.dump() if isinstance(g, trimesh.Trimesh) and len(g.faces)]
        if not meshes:
            raise BadInputError(path, "no triangles in mesh")
        return meshes[0] if len(meshes) == 1 else trimesh.util.concatenate(meshes)
    return load_mesh(path)


def object_ids(sources: list[tuple[str, Path]], folder: str | Path) -> list[int]:
    """The id of each (name, mesh) of :func:`find_meshes`: a BOP models folder's ``obj_NNNNNN`` keeps its
    obj_id NNNNNN; any other names get 1..N in name order. BadInputError for a folder that mixes the two,
    and for a ``models_info.json`` (keyed by obj_id) beside meshes not named by obj_id."""
    ids = [bop_name_id(name) for name, _ in sources]
    if all(i is not None for i in ids):
        return ids  # type: ignore[return-value]
    bop = [name for (name, _), i in zip(sources, ids) if i is not None]
    if bop:
        other = next(name for (name, _), i in zip(sources, ids) if i is None)
        raise BadInputError(folder, f"mixes BOP model names ({bop[0]}: obj_id {int(bop[0][4:])}) with other names "
                                    f"({other}): their ids would collide; import them as two folders")
    if (Path(folder) / MODELS_INFO_FILE).is_file():
        raise BadInputError(f"{Path(folder) / MODELS_INFO_FILE} vs {sources[0][1]}",
                            "models_info.json is keyed by obj_id, but the meshes are not named obj_NNNNNN")
    return list(range(1, len(sources) + 1))


def bop_records(folder: str | Path) -> ObjectSet | None:
    """A BOP models folder's ``models_info.json`` (symmetries, diameters; mm -> m), or None without one."""
    path = Path(folder) / MODELS_INFO_FILE
    return read_models_info(path) if path.is_file() else None


def _diameter(mesh: "trimesh.Trimesh", points: np.ndarray) -> float:
    """Largest distance between two points of the mesh (its hull's vertices), metres."""
    return points_diameter(np.asarray(mesh.convex_hull.vertices) if len(mesh.vertices) > 3 else points)


def check_record(cfg: ImportConfig, name: str, path: Path, mesh: "trimesh.Trimesh", record: ObjectInfo | None) -> None:
    """BadInputError naming models_info.json and the mesh where the record's diameter and the mesh's (metres)
    differ by more than ``DIAMETER_AGREEMENT``: not the same model, or not the same units."""
    if record is None or record.diameter is None:
        return
    diameter = _diameter(mesh, np.asarray(mesh.vertices))
    if abs(record.diameter - diameter) > DIAMETER_AGREEMENT * record.diameter:
        raise BadInputError(f"{Path(cfg.meshes) / MODELS_INFO_FILE} vs {path}",
                            f"{name}: diameter {record.diameter * 1000:.1f} mm in models_info.json, "
                            f"{diameter * 1000:.1f} mm from the mesh: not the same model (or not the same units)")


def _symmetry_and_diameter(cfg: ImportConfig, name: str, mesh: "trimesh.Trimesh", points: np.ndarray,
                           record: ObjectInfo | None, log) -> tuple[Symmetry, float]:
    """(symmetry, diameter (m)) of one mesh: models_info.json's where it has an entry for the mesh (BOP
    defines them: an entry without symmetries is an asymmetric object), else the mesh's diameter and, with
    ``detect_symmetry``, the proposed symmetries."""
    diameter = _diameter(mesh, points)
    if record is None:
        return (detect_symmetry(mesh, points, diameter, cfg.symmetry_tolerance) if cfg.detect_symmetry else Symmetry()), diameter
    diameter = record.diameter or diameter
    log(f"{name}: obj_id {record.id}; symmetries ({describe_symmetry(record.symmetry)}) and diameter "
        f"({diameter * 1000:.1f} mm) from models_info.json")
    return record.symmetry, diameter


def import_models(cfg: ImportConfig, log=print) -> list[ImportedObject]:
    """Import every mesh of ``cfg.meshes`` into ``cfg.out`` (see the module docstring); ids by
    :func:`object_ids`, symmetries and diameters from a BOP ``models_info.json`` where it has the mesh's
    obj_id (detection, where asked, only for meshes without an entry).

    Everything is read and checked before the first file is written, so a bad mesh writes nothing.
    """
    sources = find_meshes(cfg.meshes)
    out = Path(cfg.out)
    if out.exists() and not out.is_dir():
        raise BadInputError(out, "output exists and is not a folder")
    records = bop_records(cfg.meshes)
    loaded = []
    for obj_id, (name, path) in zip(object_ids(sources, cfg.meshes), sources):
        mesh = _load_any(path)
        check_geometry(path, mesh)
        extent = float(np.max(mesh.extents))
        units, note = decide_units(name, path, extent, cfg.units)
        if units == "mm":
            mesh.apply_scale(0.001)
        record = records.info(obj_id) if records is not None and obj_id in records else None
        check_record(cfg, name, path, mesh, record)
        loaded.append((obj_id, name, path, mesh, units, note, record))
    ObjectSet([ObjectInfo(i, n) for i, n, *_ in loaded], str(cfg.meshes))  # names valid as folder names, unique
    from ycbvideo.resume import output_lock, remove_temporaries

    with output_lock(out, "ycbv models import"):
        remove_temporaries(out)
        return _write_imported(cfg, out, loaded, log)


def check_geometry(path: Path, mesh: "trimesh.Trimesh") -> None:
    """BadInputError naming the mesh file where a vertex is NaN or infinite (named by its index), or where
    the triangles enclose no area (every face degenerate): neither has a size, a unit or a diameter."""
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    bad = np.flatnonzero(~np.isfinite(vertices).all(axis=1))
    if bad.size:
        raise BadInputError(path, f"vertex {int(bad[0])} (0-based) has a NaN or infinite coordinate "
                                  f"({bad.size} such vertices)")
    extent = float(np.ptp(vertices, axis=0).max()) if len(vertices) else 0.0
    if not float(mesh.area) > 1e-12 * max(extent, 1e-9) ** 2:
        raise BadInputError(path, f"the mesh's {len(mesh.faces)} triangles have zero area (all degenerate): "
                                  "not a surface")


def _write_imported(cfg: ImportConfig, out: Path, loaded: list[tuple], log) -> list[ImportedObject]:
    """import_models' writing, with ``out``'s lock held: each object's mesh and points, then the records."""
    imported = []
    for obj_id, name, path, mesh, units, note, record in loaded:
        log(note)
        folder = out / name
        folder.mkdir(exist_ok=True)
        mesh_file = _write_mesh(mesh, folder)
        points = sample_surface(mesh, cfg.n_points, cfg.seed)
        write_points_xyz(folder / POINTS_FILE, points)
        symmetry, diameter = _symmetry_and_diameter(cfg, name, mesh, points, record, log)
        lo, hi = mesh.bounds
        info = ObjectInfo(obj_id, name, symmetry, bool(symmetry), diameter,
                          tuple(float(v) for v in hi - lo), tuple(float(v) for v in lo))  # type: ignore[arg-type]
        if symmetry and record is None:
            log(f"{name}: proposed symmetries: {describe_symmetry(symmetry)} (kept in objects.json and "
                "models_info.json: edit or delete them there to override)")
        imported.append(ImportedObject(info, path, units, note, [mesh_file, POINTS_FILE]))
    objects = ObjectSet([o.info for o in imported], str(out / "objects.json"))
    objects.save(out / "objects.json")
    write_models_info(out / "models_info.json", objects)
    if cfg.preview:
        _write_previews(out, objects, imported)
    from ycbvideo.atomic import write_text_atomic

    write_text_atomic(out / "import_report.json", json.dumps(
        {"config": cfg.__dict__, "objects": [{"id": o.info.id, "name": o.info.name, "source": str(o.source),
                                              "units": o.units, "note": o.units_note, "files": o.files} for o in imported]},
        indent=1) + "\n")
    return imported


def describe_symmetry(symmetry: Symmetry) -> str:
    """A short text: continuous axes and the number of discrete symmetries."""
    parts = [f"continuous about axis ({', '.join(f'{a:+.2f}' for a in c.axis)})" for c in symmetry.continuous]
    if symmetry.discrete:
        parts.append(f"{len(symmetry.discrete)} discrete")
    return "; ".join(parts) or "none"


def _write_previews(out: Path, objects: ObjectSet, imported: list[ImportedObject]) -> None:
    """preview.png per object: the model rendered from an oblique view, filling about two thirds of 256 px."""
    from PIL import Image

    from ycbvideo.geometry import axis_angle_to_matrix, make_pose
    from ycbvideo.geometry.camera import Camera
    from ycbvideo.models.model_set import ModelSet
    from ycbvideo.render import Renderer

    models = ModelSet.load(out, objects=objects)
    size = 256
    with Renderer(models, width=size, height=size) as renderer:
        for o in imported:
            d = float(o.info.diameter or 0.1)
            centre = np.asarray(o.info.bbox_min) + np.asarray(o.info.extents) / 2
            R = axis_angle_to_matrix(np.array([0.9, 0.0, 0.0])) @ axis_angle_to_matrix(np.array([0.0, 0.0, 0.6]))
            dist = 1.6 * d
            f = size * 0.7 * dist / d
            camera = Camera(f, f, size / 2 - 0.5, size / 2 - 0.5, size, size, "preview")
            T = make_pose(R, -R @ centre + np.array([0.0, 0.0, dist]))
            res = renderer.render(camera, [(o.info.name, T)], color=True, znear=max(0.01, dist - d), zfar=dist + d)
            Image.fromarray(res.color).save(out / o.info.name / "preview.png")
            o.files.append("preview.png")
