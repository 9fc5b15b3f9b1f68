"""The object set: which objects a dataset holds, their 1-based ids, symmetries and sizes, as data.

Every layer receives an :class:`ObjectSet` instead of importing a list of names. The 21 YCB-Video
classes are one set among others (:meth:`ObjectSet.ycbv`, the default), with both published symmetry
conventions; any other set is read from the data:

- a dataset root: ``image_sets/classes.txt`` (names, ids by line order) with ``models/`` beside it;
- a models folder: ``objects.json`` (ours), or BOP's ``models_info.json`` (keyed by ``obj_id``, mm), or
  class folders ``<name>/`` with ``points.xyz`` / a mesh;
- a BOP dataset: ``models/models_info.json`` (or ``models_eval/``).

Units: diameters, extents and symmetry offsets in metres; BOP's millimetres are converted at the edge.
Symmetry is geometry (:class:`Symmetry`: discrete 4x4 transforms, continuous axes), in the model frame.
``ObjectInfo.symmetric`` says whether ADD-S (closest point) is the metric for the object.
"""

from __future__ import annotations

import hashlib
import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Iterator, Literal, Sequence

import numpy as np

from ycbvideo.errors import BadInputError, MissingFileError, UnknownObjectError
from ycbvideo.validate import existing_file, float_array, read_json_file

SymmetryConvention = Literal["ycbv", "bop"]
SYMMETRY_CONVENTIONS: tuple[str, ...] = ("ycbv", "bop")

OBJECTS_FILE = "objects.json"
MODELS_INFO_FILE = "models_info.json"
MAX_OBJECT_ID = 255  # label PNGs are 8-bit
BOP_NAME = re.compile(r"obj_(\d{6})")  # BOP's model file stems: the number is the obj_id

# The YCB-Video classes in image_sets/classes.txt order (the dataset's own file; ids are line numbers).
YCBV_NAMES: tuple[str, ...] = (
    "002_master_chef_can", "003_cracker_box", "004_sugar_box", "005_tomato_soup_can", "006_mustard_bottle",
    "007_tuna_fish_can", "008_pudding_box", "009_gelatin_box", "010_potted_meat_can", "011_banana",
    "019_pitcher_base", "021_bleach_cleanser", "024_bowl", "025_mug", "035_power_drill", "036_wood_block",
    "037_scissors", "040_large_marker", "051_large_clamp", "052_extra_large_clamp", "061_foam_brick",
)
# ADD-S objects of the two published conventions: PoseCNN / DenseFusion tables, and BOP's models_info.
YCBV_SYMMETRIC: dict[str, frozenset[str]] = {
    "ycbv": frozenset({"024_bowl", "036_wood_block", "051_large_clamp", "052_extra_large_clamp", "061_foam_brick"}),
    "bop": frozenset({"024_bowl", "036_wood_block", "051_large_clamp", "052_extra_large_clamp", "061_foam_brick",
                      "002_master_chef_can", "025_mug", "040_large_marker"}),
}


def check_convention(convention: str) -> SymmetryConvention:
    """``convention`` where it is "ycbv" or "bop"; BadInputError naming the option otherwise."""
    if convention not in SYMMETRY_CONVENTIONS:
        raise BadInputError("symmetric", f"must be one of {', '.join(SYMMETRY_CONVENTIONS)}, got {convention!r}")
    return convention  # type: ignore[return-value]


@dataclass(frozen=True)
class ContinuousSymmetry:
    """Rotation by any angle about ``axis`` (unit, model frame) through ``offset`` (m, model frame)."""

    axis: tuple[float, float, float]
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Symmetry:
    """An object's symmetries in its model frame.

    Attributes:
        discrete: 4x4 transforms (rotation + translation in metres, row-major 16-tuples) that map the
            model onto itself; the identity is implied and not listed.
        continuous: axes of continuous rotational symmetry.
    """

    discrete: tuple[tuple[float, ...], ...] = ()
    continuous: tuple[ContinuousSymmetry, ...] = ()

    def __bool__(self) -> bool:
        return bool(self.discrete or self.continuous)

    def discrete_matrices(self) -> np.ndarray:
        """(M, 4, 4) float64 discrete symmetry transforms, metres."""
        return np.array(self.discrete, dtype=np.float64).reshape(-1, 4, 4)

    def to_bop(self) -> dict[str, Any]:
        """BOP models_info fields (millimetres): ``symmetries_discrete`` / ``symmetries_continuous``."""
        out: dict[str, Any] = {}
        if self.discrete:
            mats = self.discrete_matrices().copy()
            mats[:, :3, 3] *= 1000.0
            out["symmetries_discrete"] = [[float(v) for v in m.reshape(-1)] for m in mats]
        if self.continuous:
            out["symmetries_continuous"] = [
                {"axis": [float(a) for a in c.axis], "offset": [float(o) * 1000.0 for o in c.offset]}
                for c in self.continuous
            ]
        return out

    @classmethod
    def from_bop(cls, entry: dict[str, Any], where: str, mm_per_unit: float = 1000.0) -> "Symmetry":
        """From a BOP models_info entry; translations / offsets divided by ``mm_per_unit`` into metres."""
        discrete = []
        for i, m in enumerate(entry.get("symmetries_discrete", []) or []):
            arr = _finite_array(m, f"{where}: symmetries_discrete[{i}]", (16,)).reshape(4, 4).copy()
            if not np.allclose(arr[3], [0, 0, 0, 1], atol=1e-6):
                raise BadInputError(f"{where}: symmetries_discrete[{i}]", "last row of a 4x4 transform must be 0 0 0 1")
            R = arr[:3, :3]
            if not np.allclose(R @ R.T, np.eye(3), atol=1e-3) or np.linalg.det(R) < 0:
                raise BadInputError(f"{where}: symmetries_discrete[{i}]", "rotation part is not a rotation")
            arr[:3, 3] /= mm_per_unit
            discrete.append(tuple(float(v) for v in arr.reshape(-1)))
        continuous = []
        for i, c in enumerate(entry.get("symmetries_continuous", []) or []):
            if not isinstance(c, dict) or "axis" not in c:
                raise BadInputError(f"{where}: symmetries_continuous[{i}]", "expected {'axis': [x, y, z], 'offset': [...]}")
            axis = _finite_array(c["axis"], f"{where}: symmetries_continuous[{i}].axis", (3,))
            n = float(np.linalg.norm(axis))
            if n < 1e-9:
                raise BadInputError(f"{where}: symmetries_continuous[{i}].axis", "axis has zero length")
            offset = _finite_array(c.get("offset", [0, 0, 0]), f"{where}: symmetries_continuous[{i}].offset", (3,))
            continuous.append(ContinuousSymmetry(tuple(float(a) for a in axis / n),  # type: ignore[arg-type]
                                                 tuple(float(o) / mm_per_unit for o in offset)))  # type: ignore[arg-type]
        return cls(tuple(discrete), tuple(continuous))


def _finite_array(value: Any, where: str, shape: tuple[int, ...]) -> np.ndarray:
    """``value`` as a float64 array of ``shape``, every number finite; BadInputError naming ``where``
    otherwise."""
    arr = float_array(value, where, f"expected numbers, got {value!r}")
    if arr.shape != shape or not np.all(np.isfinite(arr)):
        raise BadInputError(where, f"expected {shape[0]} finite numbers, got {value!r}")
    return arr


@dataclass(frozen=True)
class ObjectInfo:
    """One object of a set.

    Attributes:
        id: 1-based id (0 is the background); the class index in labels and meta ``cls_indexes``.
        name: the object's name; its model folder is ``models/<name>/``.
        symmetry: its geometric symmetries (model frame, metres); empty where none or unknown.
        symmetric: whether ADD-S (closest point) is its metric; for a set read from data, whether it has
            any symmetry; for the YCB-Video set, the chosen published convention.
        diameter: largest distance between two model points, metres, or None where not known.
        extents: (3,) size of the model's axis-aligned bounding box, metres, or None.
        bbox_min: (3,) minimum corner of that box in the model frame, metres, or None.
    """

    id: int
    name: str
    symmetry: Symmetry = field(default_factory=Symmetry)
    symmetric: bool = False
    diameter: float | None = None
    extents: tuple[float, float, float] | None = None
    bbox_min: tuple[float, float, float] | None = None

    def to_json(self) -> dict[str, Any]:
        """Our objects.json entry (metres)."""
        out: dict[str, Any] = {"id": self.id, "name": self.name, "symmetric": self.symmetric}
        if self.diameter is not None:
            out["diameter"] = self.diameter
        if self.extents is not None:
            out["extents"] = list(self.extents)
        if self.bbox_min is not None:
            out["bbox_min"] = list(self.bbox_min)
        if self.symmetry.discrete:
            out["symmetries_discrete"] = [list(m) for m in self.symmetry.discrete]
        if self.symmetry.continuous:
            out["symmetries_continuous"] = [{"axis": list(c.axis), "offset": list(c.offset)} for c in self.symmetry.continuous]
        return out


class ObjectSet:
    """An ordered set of objects with unique names and unique 1-based ids.

    Immutable after construction. Look objects up by name (:meth:`id_of`) or id (:meth:`name_of`);
    both raise UnknownObjectError naming the set's objects for anything else.
    """

    def __init__(self, objects: Iterable[ObjectInfo], source: str = "") -> None:
        objs = tuple(sorted(objects, key=lambda o: o.id))
        if not objs:
            raise BadInputError(source or "object set", "no objects")
        by_name: dict[str, ObjectInfo] = {}
        by_id: dict[int, ObjectInfo] = {}
        for o in objs:
            where = f"{source or 'object set'}: object {o.name!r}"
            if not isinstance(o.id, (int, np.integer)) or not 1 <= int(o.id) <= MAX_OBJECT_ID:
                raise BadInputError(where, f"id must be an integer in 1..{MAX_OBJECT_ID} (0 is the background), got {o.id!r}")
            if not o.name or any(c.isspace() for c in o.name) or "/" in o.name or "\\" in o.name:
                raise BadInputError(where, "names must be non-empty, without spaces or slashes (they name folders and box.txt entries)")
            if o.name in by_name:
                raise BadInputError(where, "name appears twice")
            if int(o.id) in by_id:
                raise BadInputError(where, f"id {o.id} is also {by_id[int(o.id)].name!r}")
            by_name[o.name] = o
            by_id[int(o.id)] = o
        self._objects = objs
        self._by_name = by_name
        self._by_id = by_id
        self.source = source

    # ---------------------------------------------------------------- construction

    @classmethod
    def ycbv(cls, symmetric: str = "ycbv") -> "ObjectSet":
        """The 21 YCB-Video classes, ids as in classes.txt, ADD-S objects of ``symmetric`` ("ycbv"/"bop")."""
        convention = check_convention(symmetric)
        sym = YCBV_SYMMETRIC[convention]
        return cls((ObjectInfo(i + 1, n, symmetric=n in sym) for i, n in enumerate(YCBV_NAMES)),
                   source=f"ycbv ({convention} symmetries)")

    @classmethod
    def from_names(cls, names: Sequence[str], source: str = "", symmetric: str = "ycbv") -> "ObjectSet":
        """Names with ids 1..N in order. The 21 YCB-Video names in order give :meth:`ycbv`."""
        names = list(names)
        if tuple(names) == YCBV_NAMES:
            return cls.ycbv(symmetric)
        return cls((ObjectInfo(i + 1, n) for i, n in enumerate(names)), source=source)

    def with_info(self, infos: dict[str, ObjectInfo]) -> "ObjectSet":
        """A copy where each object named in ``infos`` takes that record's geometry (ids kept)."""
        out = []
        for o in self._objects:
            new = infos.get(o.name)
            out.append(o if new is None else ObjectInfo(o.id, o.name, new.symmetry, new.symmetric or o.symmetric,
                                                       new.diameter, new.extents, new.bbox_min))
        return ObjectSet(out, self.source)

    def subset(self, names: Iterable[str]) -> "ObjectSet":
        """The objects named (ids kept), in id order; UnknownObjectError for a name not in the set."""
        return ObjectSet([self.info(n) for n in dict.fromkeys(names)], self.source)

    # ---------------------------------------------------------------- look-ups

    @property
    def names(self) -> list[str]:
        """Names in id order."""
        return [o.name for o in self._objects]

    @property
    def ids(self) -> list[int]:
        """1-based ids, ascending."""
        return [o.id for o in self._objects]

    @property
    def max_id(self) -> int:
        """The largest id; label images hold 0..max_id."""
        return self._objects[-1].id

    @property
    def num_classes(self) -> int:
        """Output channels a segmentation head needs: max_id + 1 (the background is class 0)."""
        return self.max_id + 1

    @property
    def is_ycbv(self) -> bool:
        """Whether this is the 21-class YCB-Video set (names and ids)."""
        return tuple(self.names) == YCBV_NAMES and self.ids == list(range(1, 22))

    def __len__(self) -> int:
        return len(self._objects)

    def __iter__(self) -> Iterator[ObjectInfo]:
        return iter(self._objects)

    def __contains__(self, item: object) -> bool:
        if isinstance(item, str):
            return item in self._by_name
        if isinstance(item, (int, np.integer)):
            return int(item) in self._by_id
        return False

    def _describe(self) -> str:
        names = self.names
        shown = ", ".join(names) if len(names) <= 6 else f"{', '.join(names[:3])}, ..., {', '.join(names[-2:])}"
        return f"{len(names)} objects of {self.source or 'the object set'}: {shown}"

    def info(self, key: str | int) -> ObjectInfo:
        """The record of a name or a 1-based id; UnknownObjectError otherwise."""
        if isinstance(key, str):
            if key in self._by_name:
                return self._by_name[key]
            raise UnknownObjectError(key, f"unknown object (known: {self._describe()})")
        try:
            k = int(key)
        except (TypeError, ValueError):
            raise UnknownObjectError(repr(key), f"not an object name or id ({self._describe()})") from None
        if k in self._by_id and k == key:
            return self._by_id[k]
        span = f"not in {self.ids[0]}..{self.max_id}" if len(self) == self.max_id - self.ids[0] + 1 else "not an id of the set"
        raise UnknownObjectError(f"object id {key}", f"{span} ({self._describe()})")

    def id_of(self, name: str) -> int:
        """1-based id of ``name``."""
        return self.info(name).id

    def name_of(self, obj_id: int) -> str:
        """Name of a 1-based id."""
        return self.info(obj_id).name

    def is_symmetric(self, key: str | int) -> bool:
        """Whether ADD-S is the metric for the object ``key`` (name or id)."""
        return self.info(key).symmetric

    def symmetric_mask(self) -> np.ndarray:
        """(num_classes,) bool: entry c True where id c is an ADD-S object (0, the background, False)."""
        mask = np.zeros(self.num_classes, dtype=bool)
        for o in self._objects:
            mask[o.id] = o.symmetric
        return mask

    # ---------------------------------------------------------------- identity and files

    def identity(self) -> list[list[Any]]:
        """[[id, name, symmetric], ...]: what must match between a checkpoint, a dataset and a config."""
        return [[o.id, o.name, bool(o.symmetric)] for o in self._objects]

    def digest(self) -> str:
        """A short hash of :meth:`identity`."""
        return hashlib.sha256(json.dumps(self.identity()).encode()).hexdigest()[:16]

    def same_ids(self, other: "ObjectSet") -> bool:
        """Whether both sets give every object the same id (symmetry flags may differ)."""
        return [(o.id, o.name) for o in self] == [(o.id, o.name) for o in other]

    def require_same_ids(self, other: "ObjectSet", mine: str, theirs: str) -> None:
        """BadInputError naming both sides where ``other`` numbers its objects differently."""
        if self.same_ids(other):
            return
        a = {o.name: o.id for o in self}
        b = {o.name: o.id for o in other}
        diffs = [f"{n}: {a.get(n)} vs {b.get(n)}" for n in sorted(set(a) | set(b), key=lambda n: (a.get(n) or b.get(n) or 0))
                 if a.get(n) != b.get(n)]
        raise BadInputError(
            f"{mine} vs {theirs}",
            f"the object sets differ ({len(self)} against {len(other)} objects; id by name: {'; '.join(diffs[:6])}"
            f"{' ...' if len(diffs) > 6 else ''}); never renumbered silently",
        )

    def require_agreement(self, other: "ObjectSet", mine: str, theirs: str) -> None:
        """BadInputError naming both sides where the two sets give an id they share different names, or a
        name they share different ids (sets may cover different objects); never a silent renaming."""
        b_ids = {o.name: o.id for o in other}
        diffs = [f"id {o.id}: {o.name} vs {other.name_of(o.id)}" for o in self if o.id in other and other.name_of(o.id) != o.name]
        diffs += [f"{o.name}: id {o.id} vs {b_ids[o.name]}" for o in self if o.name in b_ids and b_ids[o.name] != o.id]
        if diffs:
            raise BadInputError(f"{mine} vs {theirs}", f"the object records disagree ({'; '.join(diffs[:6])}"
                                                       f"{' ...' if len(diffs) > 6 else ''}); never renamed silently")

    def to_json(self) -> dict[str, Any]:
        """Our objects.json (metres)."""
        return {"units": "m", "objects": [o.to_json() for o in self._objects]}

    @classmethod
    def from_json(cls, data: Any, where: str) -> "ObjectSet":
        """From :meth:`to_json`'s form."""
        if not isinstance(data, dict) or not isinstance(data.get("objects"), list):
            raise BadInputError(where, "expected {'objects': [{'id': 1, 'name': ...}, ...]}")
        units = data.get("units", "m")
        scale = {"m": 1.0, "mm": 1000.0}.get(units)
        if scale is None:
            raise BadInputError(f"{where}: units", f"must be 'm' or 'mm', got {units!r}")
        objs = []
        for i, e in enumerate(data["objects"]):
            w = f"{where}: objects[{i}]"
            if not isinstance(e, dict) or "name" not in e or "id" not in e:
                raise BadInputError(w, "each object needs 'id' and 'name'")
            if not isinstance(e["id"], int) or isinstance(e["id"], bool):
                raise BadInputError(f"{w}.id", f"expected an integer, got {e['id']!r}")
            objs.append(_info_from_entry(int(e["id"]), str(e["name"]), e, w, scale))
        return cls(objs, source=where)

    def save(self, path: str | Path) -> None:
        """Write objects.json atomically."""
        from ycbvideo.atomic import write_text_atomic

        write_text_atomic(path, json.dumps(self.to_json(), indent=1) + "\n")


def _info_from_entry(obj_id: int, name: str, e: dict[str, Any], where: str, units_per_m: float) -> ObjectInfo:
    """An ObjectInfo from a JSON entry in our or BOP's field names, lengths in 1/units_per_m metres."""
    symmetry = Symmetry.from_bop(e, where, units_per_m)

    def length3(key: str) -> tuple[float, float, float] | None:
        return tuple(float(v) / units_per_m for v in _finite_array(e[key], f"{where}.{key}", (3,))) if key in e else None  # type: ignore[return-value]

    extents = length3("extents")
    bbox_min = length3("bbox_min")
    if extents is None and all(k in e for k in ("size_x", "size_y", "size_z")):
        extents = tuple(float(_finite_array(e[k], f"{where}.{k}", ())) / units_per_m for k in ("size_x", "size_y", "size_z"))  # type: ignore[assignment]
    if bbox_min is None and all(k in e for k in ("min_x", "min_y", "min_z")):
        bbox_min = tuple(float(_finite_array(e[k], f"{where}.{k}", ())) / units_per_m for k in ("min_x", "min_y", "min_z"))  # type: ignore[assignment]
    diameter = None
    if "diameter" in e:
        diameter = float(_finite_array(e["diameter"], f"{where}.diameter", ())) / units_per_m
        if not diameter > 0:
            raise BadInputError(f"{where}.diameter", f"must be positive, got {e['diameter']!r}")
    symmetric = e.get("symmetric", bool(symmetry))
    if not isinstance(symmetric, bool):
        raise BadInputError(f"{where}.symmetric", f"expected true or false, got {symmetric!r}")
    return ObjectInfo(obj_id, name, symmetry, symmetric or bool(symmetry), diameter, extents, bbox_min)


# ----------------------------------------------------------------------------- reading from data


def bop_name_id(name: str) -> int | None:
    """The obj_id a BOP-style name ``obj_NNNNNN`` carries, or None for any other name."""
    m = BOP_NAME.fullmatch(name)
    return int(m.group(1)) if m else None


def check_bop_names(objects: ObjectSet, where: str, data: str) -> None:
    """BadInputError naming ``where`` (the set's file) and ``data`` (the BOP files) where an object named
    ``obj_NNNNNN`` has an id other than NNNNNN: BOP's names carry their obj_id, so such a set would rename
    BOP's objects silently (an import that numbered obj_000005 as id 2)."""
    wrong = [f"{o.name} has id {o.id}" for o in objects if bop_name_id(o.name) not in (None, o.id)]
    if wrong:
        raise BadInputError(f"{where} vs {data}", f"{'; '.join(wrong[:4])}{' ...' if len(wrong) > 4 else ''}: a BOP "
                                                  "name obj_NNNNNN is obj_id NNNNNN; re-import the models (ycbv models "
                                                  "import keeps BOP's obj_ids) or name the objects otherwise")


def read_classes_txt(path: str | Path) -> list[str]:
    """Names of a classes.txt, one per line (ids are line numbers from 1); blank lines ignored."""
    path = existing_file(path)
    try:
        names = [line.strip() for line in path.read_text().splitlines() if line.strip()]
    except UnicodeDecodeError:
        raise BadInputError(path, "not a text file") from None
    if not names:
        raise BadInputError(path, "lists no classes")
    return names


def read_models_info(path: str | Path, names: dict[int, str] | None = None) -> ObjectSet:
    """A BOP ``models_info.json`` (keyed by obj_id, millimetres) as an ObjectSet.

    Names are ``names[obj_id]`` where given, else BOP's ``obj_000001`` form.
    """
    path = Path(path)
    data = read_json_file(path)
    if not isinstance(data, dict) or not data:
        raise BadInputError(path, "expected {obj_id: {diameter, min_x, ..., symmetries_*}, ...}")
    objs = []
    for key, e in data.items():
        try:
            oid = int(key)
        except ValueError:
            raise BadInputError(path, f"keys must be obj_ids, got {key!r}") from None
        if not isinstance(e, dict):
            raise BadInputError(f"{path}: {key}", "expected an object")
        name = (names or {}).get(oid, f"obj_{oid:06d}")
        objs.append(_info_from_entry(oid, name, e, f"{path}: {key}", 1000.0))
    return ObjectSet(objs, source=str(path))


def models_info_entry(o: ObjectInfo) -> dict[str, Any]:
    """BOP models_info.json entry (millimetres) of one object."""
    out: dict[str, Any] = {}
    if o.diameter is not None:
        out["diameter"] = o.diameter * 1000.0
    if o.bbox_min is not None and o.extents is not None:
        for ax, lo, size in zip("xyz", o.bbox_min, o.extents):
            out[f"min_{ax}"] = lo * 1000.0
            out[f"size_{ax}"] = size * 1000.0
            out[f"max_{ax}"] = (lo + size) * 1000.0
    out.update(o.symmetry.to_bop())
    return out


def write_models_info(path: str | Path, objects: ObjectSet) -> None:
    """Write BOP's models_info.json (keyed by obj_id, millimetres) atomically."""
    from ycbvideo.atomic import write_text_atomic

    write_text_atomic(path, json.dumps({str(o.id): models_info_entry(o) for o in objects}, indent=1) + "\n")


def model_folder_names(folder: Path) -> list[str]:
    """Sub-folders of a models folder that hold a model (points.xyz or a mesh file), sorted."""
    exts = (".obj", ".ply", ".stl", ".glb", ".gltf", ".off")
    out = []
    for p in sorted(folder.iterdir()):
        if p.is_dir() and not p.name.startswith(".") and (
                (p / "points.xyz").is_file() or any(f.suffix.lower() in exts for f in p.iterdir() if f.is_file())):
            out.append(p.name)
    return out


def load_models_folder_set(folder: str | Path, symmetric: str = "ycbv") -> ObjectSet:
    """The object set a models folder defines.

    ``objects.json`` where present; else ``models_info.json`` (BOP: objects named ``obj_000001`` ..., which
    the model files must be; other folder names need an objects.json naming each id); else the class folders
    themselves: folders named only with YCB-Video classes give the 21-class YCB-Video set (ids as
    classes.txt, convention ``symmetric``), any other folders ids 1..N in sorted name order.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise MissingFileError(folder, "models folder does not exist")
    names = model_folder_names(folder)
    if (folder / OBJECTS_FILE).is_file():
        objects = ObjectSet.from_json(read_json_file(folder / OBJECTS_FILE), str(folder / OBJECTS_FILE))
        check_bop_names(objects, str(folder / OBJECTS_FILE), f"{folder}/obj_NNNNNN")
        if (folder / MODELS_INFO_FILE).is_file():  # keyed by id only: its ids must be the set's
            unknown = [o.id for o in read_models_info(folder / MODELS_INFO_FILE) if o.id not in objects]
            if unknown:
                raise BadInputError(f"{folder / MODELS_INFO_FILE} vs {folder / OBJECTS_FILE}",
                                    f"obj_ids {unknown[:6]} of models_info.json are not in objects.json")
        return _with_ycbv_convention(objects, symmetric)
    if (folder / MODELS_INFO_FILE).is_file():
        info = read_models_info(folder / MODELS_INFO_FILE)
        bop_names = {o.id: o.name for o in info}
        if all(n in names for n in bop_names.values()) or not names:
            return info  # BOP layout: obj_000001.ply files or obj_000001/ folders
        raise BadInputError(folder / MODELS_INFO_FILE,
                            f"keyed by obj_id but the folders are named ({', '.join(names[:4])}...): add {OBJECTS_FILE} "
                            "naming each id (ycbv models import writes one)")
    if not names:
        bop_files = sorted(p.stem for p in folder.glob("obj_*.ply"))
        if bop_files:
            return ObjectSet.from_names(bop_files, source=str(folder))
        raise BadInputError(folder, f"no object models in it (no {OBJECTS_FILE}, {MODELS_INFO_FILE}, or <name>/ folders "
                                    "with points.xyz or a mesh)")
    if set(names) <= set(YCBV_NAMES):  # some of the YCB-Video classes: the whole set, ids as classes.txt
        return ObjectSet.ycbv(symmetric)
    return ObjectSet.from_names(names, source=str(folder))


def _with_ycbv_convention(objects: ObjectSet, symmetric: str) -> ObjectSet:
    """For YCB-Video names, the ADD-S flags of ``symmetric``; other sets unchanged."""
    check_convention(symmetric)
    ycbv = ObjectSet.ycbv(symmetric)
    if not all(o.name in ycbv and ycbv.id_of(o.name) == o.id for o in objects):
        return objects
    return ObjectSet([ObjectInfo(o.id, o.name, o.symmetry, ycbv.is_symmetric(o.name), o.diameter, o.extents, o.bbox_min)
                      for o in objects], objects.source)


def load_root_set(root: str | Path, symmetric: str = "ycbv") -> ObjectSet:
    """The object set of a dataset root: ``image_sets/classes.txt`` (names and ids), geometry from ``models/``.

    A root without classes.txt takes its set from ``models/``; one with neither is the YCB-Video set
    (the default), with the convention ``symmetric``.
    """
    root = Path(root)
    classes = root / "image_sets" / "classes.txt"
    models = root / "models"
    if classes.is_file():
        names = read_classes_txt(classes)
        objects = ObjectSet.from_names(names, source=str(classes), symmetric=symmetric)
        if models.is_dir() and ((models / OBJECTS_FILE).is_file() or (models / MODELS_INFO_FILE).is_file()):
            from_models = load_models_folder_set(models, symmetric)
            # the models' records may cover some of the classes, but must give each the same id
            if any(o.name not in objects or objects.id_of(o.name) != o.id for o in from_models):
                objects.subset([o.name for o in from_models if o.name in objects]).require_same_ids(
                    from_models, str(classes), str(models / OBJECTS_FILE))
            objects = objects.with_info({o.name: o for o in from_models})
        return _with_ycbv_convention(objects, symmetric)
    if models.is_dir() and ((models / OBJECTS_FILE).is_file() or (models / MODELS_INFO_FILE).is_file()
                            or model_folder_names(models) or any(models.glob("obj_*.ply"))):
        return load_models_folder_set(models, symmetric)  # a bad record is an error, never the default set
    return ObjectSet.ycbv(symmetric)


def load_object_set(path: str | Path, symmetric: str = "ycbv") -> ObjectSet:
    """The object set of whatever ``path`` is: an objects.json / models_info.json / classes.txt file,
    a models folder, a BOP dataset (``models/models_info.json``), or a YCB-Video style root."""
    path = Path(path)
    if path.is_file():
        if path.name == MODELS_INFO_FILE:
            return read_models_info(path)
        if path.suffix == ".txt":
            return ObjectSet.from_names(read_classes_txt(path), source=str(path), symmetric=symmetric)
        return _with_ycbv_convention(ObjectSet.from_json(read_json_file(path), str(path)), symmetric)
    if not path.is_dir():
        raise MissingFileError(path)
    if (path / "image_sets").is_dir() or (path / "data").is_dir() or (path / "data_syn").is_dir():
        return load_root_set(path, symmetric)
    if (path / "models").is_dir() and not (path / OBJECTS_FILE).is_file():
        if (path / "models" / MODELS_INFO_FILE).is_file() or (path / "models" / OBJECTS_FILE).is_file():
            return load_models_folder_set(path / "models", symmetric)
    return load_models_folder_set(path, symmetric)


def object_info_from_points(obj_id: int, name: str, points: np.ndarray, symmetry: Symmetry | None = None) -> ObjectInfo:
    """An ObjectInfo whose diameter, extents and bbox_min come from N x 3 model points (metres)."""
    from ycbvideo.geometry.points import points_diameter

    pts = np.asarray(points, dtype=np.float64)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    symmetry = symmetry or Symmetry()
    return ObjectInfo(obj_id, name, symmetry, bool(symmetry), points_diameter(pts),
                      tuple(float(v) for v in hi - lo), tuple(float(v) for v in lo))  # type: ignore[arg-type]
