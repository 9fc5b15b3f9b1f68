"""The import paths of ycbv 0.1's flat ``ycbvideo`` modules, kept working for one release.

``import ycbvideo.ycbv_format`` (and every other former path below) gives the module's new home under
its wing, with a DeprecationWarning naming it; nothing inside ycbv imports an old path
(tests/test_architecture.py checks). ``ycbvideo.geometry`` and ``ycbvideo.models`` are packages now whose
``__init__`` re-exports the former modules' names. Remove after the 0.2 release.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
import warnings
from types import ModuleType

#: former module -> its home now (both under ``ycbvideo.``)
MOVED: dict[str, str] = {
    "cameras": "geometry.camera", "raycast": "geometry.raycast", "symmetry": "geometry.symmetry",
    "objects": "models.objects", "classes": "models.classes", "sdf": "models.sdf", "proxies": "models.proxies",
    "model_import": "formats.model_import", "frame": "formats.frame", "ycbv_format": "formats.native",
    "image_sets": "formats.image_sets", "keyframes": "formats.keyframes", "dataset_index": "formats.index",
    "datasets": "formats.open", "dataset_root": "formats.root", "describe": "formats.describe",
    "pack": "formats.packed.writer", "packed_index": "formats.packed.reader",
    "bop": "formats.bop.dataset", "bop_info": "formats.bop.info", "bop_models": "formats.bop.models",
    "predictions": "eval.predictions", "matching": "eval.matching", "metrics": "eval.metrics",
    "evaluation": "eval.evaluate", "overlay": "vis.overlay",
}


def new_home(fullname: str) -> str | None:
    """The current module path of a former ``ycbvideo.X[.sub]`` path, or None where it did not move."""
    parts = fullname.split(".")
    if len(parts) < 2 or parts[0] != "ycbvideo" or parts[1] not in MOVED:
        return None
    return ".".join(["ycbvideo", MOVED[parts[1]], *parts[2:]])


class _Alias(importlib.abc.Loader):
    def __init__(self, target: str) -> None:
        self.target = target

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType:
        warnings.warn(f"{spec.name} moved to {self.target}; the old path goes after ycbv 0.2",
                      DeprecationWarning, stacklevel=3)
        return importlib.import_module(self.target)

    def exec_module(self, module: ModuleType) -> None:  # the target module is already executed
        pass


class LegacyFinder(importlib.abc.MetaPathFinder):
    """Finds former ``ycbvideo`` module paths and hands out the moved module under the old name."""

    def find_spec(self, fullname: str, path: object = None, target: object = None):
        new = new_home(fullname)
        if new is None:
            return None
        return importlib.machinery.ModuleSpec(fullname, _Alias(new))


def install() -> None:
    """Put one LegacyFinder first on ``sys.meta_path`` (idempotent), ahead of the path finder that would
    otherwise load a second copy of a moved package's submodule under its old name."""
    if not any(isinstance(f, LegacyFinder) for f in sys.meta_path):
        sys.meta_path.insert(0, LegacyFinder())
