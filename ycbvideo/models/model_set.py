"""Object models in the YCB-Video layout: ``models/<name>/{points.xyz, textured.obj, texture_map.png}``.

``points.xyz`` (N x 3, metres, model frame) is what ADD and ADD-S are computed on; the textured mesh is
what the renderer draws. Meshes load lazily, on first use of ``ObjectModel.mesh``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Iterable, Iterator

import numpy as np

from ycbvideo.errors import BadInputError, MissingFileError
from ycbvideo.validate import existing_file
from ycbvideo.geometry.points import points_diameter
from ycbvideo.models.classes import SymmetryConvention, default_objects
from ycbvideo.models.objects import ObjectInfo, ObjectSet, load_models_folder_set

if TYPE_CHECKING:  # trimesh is imported lazily
    import trimesh

POINTS_FILE = "points.xyz"
MESH_FILE = "textured.obj"
TEXTURE_FILE = "texture_map.png"
MESH_SUFFIXES = (".obj", ".ply", ".glb", ".gltf", ".stl", ".off")


def find_mesh_file(folder: Path) -> Path:
    """The mesh of a model folder: ``textured.obj`` (YCB-Video), else ``textured.*`` / ``mesh.*`` of another
    format (ycbv models import keeps vertex-coloured PLY as ``textured.ply``), else ``textured.obj``."""
    for stem in ("textured", "mesh"):
        for suffix in MESH_SUFFIXES:
            if (folder / f"{stem}{suffix}").is_file():
                return folder / f"{stem}{suffix}"
    return folder / MESH_FILE


def read_points_xyz(path: str | Path) -> np.ndarray:
    """Read a ``points.xyz`` file: N x 3 float64 metres, one ``x y z`` line per point."""
    path = existing_file(path)
    try:
        pts = np.loadtxt(path, dtype=np.float64, ndmin=2)
    except ValueError as e:
        raise BadInputError(path, f"not a list of 'x y z' lines ({e})") from None
    if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] == 0:
        raise BadInputError(path, f"expected N x 3 points, got shape {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise BadInputError(path, "contains NaN or infinite coordinates")
    if np.abs(pts).max() > 2.0:
        raise BadInputError(path, f"coordinates up to {np.abs(pts).max():.1f}: expected metres, not millimetres")
    return pts


def write_points_xyz(path: str | Path, points: np.ndarray) -> None:
    """Write N x 3 points (metres) as ``points.xyz``, six decimals as the dataset does (temporary name, then
    renamed: a full disk leaves no truncated file)."""
    from ycbvideo.atomic import write_atomic

    write_atomic(path, lambda tmp: np.savetxt(tmp, np.asarray(points, dtype=np.float64), fmt="%.6f"))


def load_mesh(path: str | Path, translation: np.ndarray | None = None) -> "trimesh.Trimesh":
    """Load a (textured) mesh file as one trimesh.Trimesh, optionally shifted by ``translation`` (m)."""
    import trimesh

    path = existing_file(path)
    try:
        mesh = trimesh.load(path, force="mesh", process=False)
    except Exception as e:  # trimesh raises many types for bad files
        raise BadInputError(path, f"cannot read mesh ({e})") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise BadInputError(path, "no triangles in mesh")
    if translation is not None:
        mesh.apply_translation(np.asarray(translation, dtype=np.float64))
    return mesh


@dataclass
class ObjectModel:
    """One object's model.

    Attributes:
        name: object name, e.g. ``"025_mug"``.
        folder: ``models/<name>``; holds points.xyz and textured.obj.
        mesh_translation: optional shift (m) applied to the mesh on load, for meshes whose frame is
            offset from the YCB-Video model frame (the original YCB scans).
        mesh_path: the mesh file; defaults to ``folder/textured.obj``.
        info: the object's record in its object set (id, symmetry); default: its YCB-Video record
            (UnknownObjectError for a name outside the YCB-Video set when no record is given).
    """

    name: str
    folder: Path
    mesh_translation: np.ndarray | None = None
    mesh_path: Path | None = None
    info: ObjectInfo | None = None
    _points: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        self.folder = Path(self.folder)
        if self.info is None:
            self.info = default_objects().info(self.name)  # UnknownObjectError for an unknown name
        if self.mesh_path is None:
            self.mesh_path = find_mesh_file(self.folder)

    @property
    def class_id(self) -> int:
        """1-based id in the object set."""
        return self.info.id  # type: ignore[union-attr]

    @property
    def points(self) -> np.ndarray:
        """N x 3 float64 model points (metres, model frame), from points.xyz, or mesh samples."""
        if self._points is None:
            path = self.folder / POINTS_FILE
            if path.is_file():
                self._points = read_points_xyz(path)
            else:
                import trimesh  # a fixed seed: ADD / ADD-S of a model without points.xyz stay the same between runs

                self._points = np.asarray(trimesh.sample.sample_surface(self.mesh, 2620, seed=0)[0], dtype=np.float64)
        return self._points

    @cached_property
    def mesh(self) -> "trimesh.Trimesh":
        """The textured triangle mesh (metres, model frame), loaded on first use."""
        return load_mesh(self.mesh_path, self.mesh_translation)

    @cached_property
    def extents(self) -> np.ndarray:
        """(3,) size of the points' axis-aligned bounding box in the model frame, metres."""
        return self.points.max(axis=0) - self.points.min(axis=0)

    @cached_property
    def hull_points(self) -> np.ndarray:
        """M x 3 float64: the model points that are vertices of their convex hull (all of them where the hull
        is flat or cannot be made), metres, model frame. A pose that puts them in front of a camera puts
        every point inside their projection's hull (a perspective projection keeps convex hulls), so they
        give the points' projected box (``ycbvideo.formats.frame.model_box``) from fewer points (83-1,165 of
        2,620 on the procedural proxies, ~300 on the sample's YCB-Video models)."""
        from scipy.spatial import ConvexHull, QhullError

        try:
            return self.points[np.sort(ConvexHull(self.points).vertices)]
        except (QhullError, ValueError):  # coplanar, collinear or fewer than 4 points
            return self.points

    @cached_property
    def diameter(self) -> float:
        """Largest distance between two model points, metres."""
        return points_diameter(self.points)

    def is_symmetric(self, convention: SymmetryConvention | None = None) -> bool:
        """Whether ADD-S is used for this object: its set's flag, or for a YCB-Video class the published
        ``convention`` ("ycbv" or "bop") where one is given."""
        if convention is not None and self.name in default_objects():
            return default_objects(convention).is_symmetric(self.name)
        return bool(self.info.symmetric)  # type: ignore[union-attr]


class ModelSet:
    """The object models of a ``models/`` folder, by object name, with the object set they belong to.

    ``ModelSet.load(root)`` finds every object of the folder's set (see ycbvideo.models.objects); ``names``
    restricts (and requires) some.
    """

    def __init__(self, models: Iterable[ObjectModel], root: Path | None = None, objects: ObjectSet | None = None) -> None:
        self._models = {m.name: m for m in models}
        self.root = root
        self.objects = objects if objects is not None else ObjectSet([m.info for m in self._models.values()],  # type: ignore[misc]
                                                                     str(root or "models"))

    @classmethod
    def load(
        cls,
        root: str | Path,
        names: Iterable[str] | None = None,
        mesh_translations: dict[str, np.ndarray] | None = None,
        mesh_root: str | Path | None = None,
        objects: ObjectSet | None = None,
    ) -> "ModelSet":
        """Models under ``root`` (a ``models/`` folder), of the object set ``objects`` (default: the set
        the folder defines: objects.json, models_info.json, or its class folders).

        ``mesh_root`` takes the meshes from ``mesh_root/<name>/textured.obj`` instead (e.g. the original
        YCB scans), each shifted by ``mesh_translations[name]`` (m) into the model frame where given.

        Raises MissingFileError naming the folder when ``root`` or a requested class folder is
        missing, and UnknownObjectError for an unknown class name.
        """
        root = Path(root)
        if not root.is_dir():
            raise MissingFileError(root, "models folder does not exist")
        mesh_translations = mesh_translations or {}
        objects = objects if objects is not None else load_models_folder_set(root)
        if names is None:
            wanted = [n for n in objects.names if (root / n).is_dir()]
            if not wanted:
                raise BadInputError(root, f"no model folders of its {len(objects)} objects (e.g. {objects.names[0]}/) in it")
        else:
            wanted = list(names)
            for n in wanted:
                objects.info(n)  # UnknownObjectError naming the set
                if not (root / n).is_dir():
                    raise MissingFileError(root / n, "model folder does not exist")
        models = []
        for n in wanted:
            folder = root / n
            if not (folder / POINTS_FILE).is_file() and not find_mesh_file(folder).is_file():
                raise MissingFileError(folder / POINTS_FILE, f"model folder has neither {POINTS_FILE} nor a mesh ({MESH_FILE})")
            mesh_path = find_mesh_file(Path(mesh_root) / n) if mesh_root is not None else None
            models.append(ObjectModel(n, folder, mesh_translation=mesh_translations.get(n), mesh_path=mesh_path,
                                      info=objects.info(n)))
        return cls(models, root, objects)

    def __getitem__(self, name: str) -> ObjectModel:
        if name not in self._models:
            self.objects.info(name)  # unknown name -> UnknownObjectError
            raise MissingFileError(
                (self.root / name) if self.root else name, "no model for this class in the model set"
            )
        return self._models[name]

    def by_id(self, cls_id: int) -> ObjectModel:
        """Model of a 1-based class id of the set."""
        return self[self.objects.name_of(cls_id)]

    def __contains__(self, name: object) -> bool:
        return name in self._models

    def __iter__(self) -> Iterator[ObjectModel]:
        return iter(self._models.values())

    def __len__(self) -> int:
        return len(self._models)

    @property
    def names(self) -> list[str]:
        """Object names in id order."""
        return sorted(self._models, key=lambda n: self._models[n].class_id)
