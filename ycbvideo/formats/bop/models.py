"""BOP object models: PLY files in millimetres, ``models_info.json``, and the two model frames.

Model frames (``MODEL_FRAMES``):

- ``"ycbv"``: the frame of the model files themselves (YCB-Video's ``points.xyz`` / ``textured.obj``);
- ``"bop"``: BOP's convention, which BOP's release of YCB-Video follows: the same model re-centred on its
  3D bounding box (``p_bop = p_ycbv - c``, ``c`` = the box centre in the model files' frame).

The per-object offset ``c`` (metres) is the centre of ``ObjectInfo.bbox_min + extents / 2`` of a set whose
geometry is in the ``"ycbv"`` frame (read from models_info ``min_*`` / ``size_*`` of such a set, or from
the model points). A pose changes frame as ``T_cam_from_bop = T_cam_from_ycbv @ [I | c]``; everything
attached to the model (vertices, bounding box, symmetries) moves by ``-c``.

PLY files are written as ``binary_little_endian`` with ``float x y z nx ny nz``, ``uchar red green blue``
and faces ``list uchar int vertex_indices``: the properties bop_toolkit's ``inout.load_ply`` reads.
Millimetres appear only in files; every value returned is in metres.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Iterable, Mapping

import numpy as np

from ycbvideo.atomic import atomic_path
from ycbvideo.errors import BadInputError, MissingFileError
from ycbvideo.models.objects import ContinuousSymmetry, ObjectInfo, ObjectSet, Symmetry, object_info_from_points, write_models_info

if TYPE_CHECKING:
    from ycbvideo.models.model_set import ModelSet

MM = 1000.0
MODEL_FRAMES: tuple[str, ...] = ("ycbv", "bop")


def check_frame(frame: str, where: str = "frame") -> str:
    """``frame`` where it is "ycbv" or "bop"; BadInputError naming ``where`` otherwise."""
    if frame not in MODEL_FRAMES:
        raise BadInputError(where, f"must be one of {', '.join(MODEL_FRAMES)}, got {frame!r}")
    return frame


# ----------------------------------------------------------------------------- frames


def bbox_centres(objects: ObjectSet) -> dict[int, np.ndarray]:
    """id -> (3,) centre (m) of each object's bounding box, for the objects whose box is known."""
    return {o.id: np.asarray(o.bbox_min, float) + np.asarray(o.extents, float) / 2.0
            for o in objects if o.bbox_min is not None and o.extents is not None}


def offsets_for(ids: Iterable[int], offsets: Mapping[int, np.ndarray], objects: ObjectSet | None, where: str) -> None:
    """BadInputError naming the first id of ``ids`` with no offset (the BOP frame cannot be undone for it)."""
    for i in ids:
        if int(i) not in offsets:
            name = objects.name_of(int(i)) if objects is not None and int(i) in objects else f"obj_id {i}"
            raise BadInputError(where, f"no bounding box for {name}: converting between the BOP and the YCB-Video "
                                       "model frame needs the models (points.xyz) or a models_info.json of the "
                                       "YCB-Video frame")


def pose_to_bop(T_cam_from_obj: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """4x4 ``T_cam_from_bop`` of a pose in the model files' frame; ``centre`` (m) the bounding-box centre."""
    T = np.array(T_cam_from_obj, dtype=np.float64)
    T[:3, 3] = T[:3, 3] + T[:3, :3] @ np.asarray(centre, float)
    return T


def pose_from_bop(T_cam_from_bop: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """4x4 pose in the model files' frame of a BOP-frame pose (inverse of :func:`pose_to_bop`)."""
    T = np.array(T_cam_from_bop, dtype=np.float64)
    T[:3, 3] = T[:3, 3] - T[:3, :3] @ np.asarray(centre, float)
    return T


def shift_info(o: ObjectInfo, shift: np.ndarray) -> ObjectInfo:
    """``o`` with its model moved by ``shift`` (m): ``p_new = p + shift`` (box and symmetries follow)."""
    s = np.asarray(shift, dtype=np.float64)
    T, T_inv = np.eye(4), np.eye(4)
    T[:3, 3], T_inv[:3, 3] = s, -s
    discrete = tuple(tuple(float(v) for v in (T @ np.reshape(m, (4, 4)) @ T_inv).reshape(-1)) for m in o.symmetry.discrete)
    continuous = tuple(ContinuousSymmetry(c.axis, tuple(float(v) for v in np.asarray(c.offset) + s))  # type: ignore[arg-type]
                       for c in o.symmetry.continuous)
    bbox_min = None if o.bbox_min is None else tuple(float(v) for v in np.asarray(o.bbox_min) + s)
    return ObjectInfo(o.id, o.name, Symmetry(discrete, continuous), o.symmetric, o.diameter, o.extents, bbox_min)  # type: ignore[arg-type]


def objects_in_frame(objects: ObjectSet, offsets: Mapping[int, np.ndarray], frame: str) -> ObjectSet:
    """The set with its geometry in ``frame``, from geometry in the model files' frame ("ycbv")."""
    if check_frame(frame) == "ycbv":
        return objects
    return ObjectSet([shift_info(o, -offsets[o.id]) if o.id in offsets else o for o in objects], objects.source)


# ----------------------------------------------------------------------------- geometry of a model set


def symmetry_of(model, info: ObjectInfo) -> Symmetry:
    """The object's symmetry geometry: the set's where it has one; for an ADD-S object without geometry,
    the turns found in its points (ycbvideo.geometry.symmetry, tolerance 2% of the diameter)."""
    if info.symmetry or not info.symmetric:
        return info.symmetry
    from ycbvideo.geometry.symmetry import find_symmetries

    pts = model.points
    discrete, continuous = find_symmetries(pts, tolerance=0.02 * model.diameter)
    return Symmetry(tuple(tuple(float(v) for v in T.reshape(-1)) for T in discrete),
                    tuple(ContinuousSymmetry(tuple(float(a) for a in c["axis"]), tuple(float(v) for v in c["offset"]))  # type: ignore[arg-type]
                          for c in continuous))


def model_set_geometry(models: "ModelSet") -> ObjectSet:
    """The models' object set restricted to the models present, each with its diameter, box and symmetry
    (the set's values where it has them, else computed from the model points), model files' frame."""
    infos = []
    for m in models:
        info = m.info
        geo = object_info_from_points(info.id, info.name, m.points, symmetry_of(m, info))
        infos.append(ObjectInfo(info.id, info.name, geo.symmetry, info.symmetric or bool(geo.symmetry),
                                info.diameter or geo.diameter, info.extents or geo.extents,
                                info.bbox_min if info.bbox_min is not None and info.extents is not None else geo.bbox_min))
    return ObjectSet(infos, models.objects.source)


# ----------------------------------------------------------------------------- PLY


def write_ply(path: str | Path, vertices_mm: np.ndarray, faces: np.ndarray | None = None,
              normals: np.ndarray | None = None, colors: np.ndarray | None = None) -> None:
    """Write a binary little-endian PLY as bop_toolkit reads it.

    Args:
        vertices_mm: V x 3 vertex positions, millimetres.
        faces: F x 3 int vertex indices (triangles), or None for a point cloud.
        normals: V x 3 unit vertex normals, or None.
        colors: V x 3 uint8 RGB, or None.
    """
    v = np.asarray(vertices_mm, dtype=np.float64)
    fields = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    if normals is not None:
        fields += [("nx", "<f4"), ("ny", "<f4"), ("nz", "<f4")]
    if colors is not None:
        fields += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
    rec = np.zeros(len(v), dtype=fields)
    for i, ax in enumerate("xyz"):
        rec[ax] = v[:, i]
        if normals is not None:
            rec["n" + ax] = np.asarray(normals)[:, i]
    if colors is not None:
        for i, ch in enumerate(("red", "green", "blue")):
            rec[ch] = np.asarray(colors)[:, i]
    names = {"<f4": "float", "u1": "uchar"}
    header = ["ply", "format binary_little_endian 1.0", "comment units mm", f"element vertex {len(v)}"]
    header += [f"property {names[t]} {n}" for n, t in fields]
    body = rec.tobytes()
    if faces is not None and len(faces):
        f = np.asarray(faces, dtype=np.int64)
        frec = np.zeros(len(f), dtype=[("n", "u1"), ("i", "<i4", (3,))])
        frec["n"] = 3
        frec["i"] = f
        header += [f"element face {len(f)}", "property list uchar int vertex_indices"]
        body += frec.tobytes()
    header.append("end_header")
    with atomic_path(path) as tmp:
        tmp.write_bytes(("\n".join(header) + "\n").encode("ascii") + body)


def _mesh_colors(mesh) -> np.ndarray | None:
    """V x 3 uint8 vertex colours of a trimesh (texture sampled at the vertices), or None."""
    visual = mesh.visual
    try:
        if getattr(visual, "kind", None) == "texture":
            visual = visual.to_color()
        if getattr(visual, "kind", None) == "vertex":
            return np.asarray(visual.vertex_colors)[:, :3].astype(np.uint8)
    except Exception:  # a texture that cannot be sampled: write the mesh without colour
        return None
    return None


def write_model_ply(model, path: Path, shift: np.ndarray) -> bool:
    """``obj_NNNNNN.ply`` of one model in mm, moved by ``shift`` (m); the mesh where it has one, else its
    points. Returns whether a mesh (with faces) was written."""
    mesh = None
    if model.mesh_path is not None and Path(model.mesh_path).is_file():
        mesh = model.mesh
    if mesh is None:
        write_ply(path, (model.points + shift) * MM)
        return False
    write_ply(path, (np.asarray(mesh.vertices) + shift) * MM, np.asarray(mesh.faces),
              np.asarray(mesh.vertex_normals), _mesh_colors(mesh))
    return True


def export_models(models: "ModelSet", out: str | Path, frame: str = "ycbv",
                  objects: ObjectSet | None = None) -> tuple[ObjectSet, dict[int, np.ndarray]]:
    """Write ``out/obj_NNNNNN.ply`` (mm, in ``frame``), ``models_info.json`` (mm, with symmetries, the
    models present) and our ``objects.json`` (every object of ``objects``, default the models' set: names
    and ids, geometry in metres in ``frame``).

    Returns (the models' set with its geometry in ``frame``, id -> bounding-box centre (m) in the model
    files' frame: the offset between the two frames).
    """
    out = Path(out)
    geometry = model_set_geometry(models)
    offsets = bbox_centres(geometry)
    in_frame = objects_in_frame(geometry, offsets, check_frame(frame))
    for m in models:
        shift = -offsets[m.class_id] if frame == "bop" else np.zeros(3)
        write_model_ply(m, out / f"obj_{m.class_id:06d}.ply", shift)
    write_models_info(out / "models_info.json", in_frame)
    named = (objects or models.objects).with_info({o.name: o for o in in_frame})
    named.save(out / "objects.json")
    return in_frame, offsets


def read_model_ply(path: Path):
    """A BOP model PLY (mm) as a trimesh (Trimesh with faces, or PointCloud), metres."""
    import trimesh

    try:
        geom = trimesh.load(path, process=False)
    except Exception as e:  # trimesh raises many types for bad files
        raise BadInputError(path, f"cannot read PLY ({e})") from None
    if not hasattr(geom, "vertices") or len(geom.vertices) == 0:
        raise BadInputError(path, "no vertices")
    geom.apply_scale(1.0 / MM)
    return geom


def model_files(models_dir: Path) -> dict[int, Path]:
    """obj_id -> ``obj_NNNNNN.ply`` of a BOP models folder."""
    if not models_dir.is_dir():
        raise MissingFileError(models_dir, "BOP models folder does not exist")
    out = {}
    for p in sorted(models_dir.glob("obj_*.ply")):
        digits = p.stem[4:]
        if digits.isdigit():
            out[int(digits)] = p
    return out
