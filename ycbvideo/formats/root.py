"""What makes a folder a dataset root beside its frames: ``models/`` and ``image_sets/classes.txt``.

Writers of frames (synth, synth-video, annotate, pack) call :func:`attach_object_set` so that every root
they write names its objects and their models: the loader, ``ycbv eval`` and other tools read the set
from the root alone.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from ycbvideo.errors import BadInputError
from ycbvideo.models.objects import ObjectSet, load_root_set


def place_models(source: Path, out: Path, mode: str) -> str | None:
    """Link or copy ``source`` to ``out/models`` (or do nothing for "record"); returns what the index records:
    "models" (relative to OUT), the absolute source path, or None where the source has no models/."""
    if not source.is_dir():
        return None
    if mode == "record":
        return str(source.resolve())
    target = out / "models"
    if mode == "link":
        if target.is_symlink() and Path(os.readlink(target)) == source.resolve():
            return "models"
        if target.exists() and not target.is_symlink():
            raise BadInputError(target, "exists and is not a link; remove it or pack with models='copy'")
        tmp = out / ".models.tmp-link"
        if tmp.is_symlink() or tmp.exists():
            tmp.unlink()
        tmp.symlink_to(source.resolve(), target_is_directory=True)
        os.replace(tmp, target)
        return "models"
    if target.is_symlink():
        target.unlink()
    if not target.is_dir():
        tmp = out / ".models.tmp-copy"
        shutil.rmtree(tmp, ignore_errors=True)
        shutil.copytree(source, tmp)
        os.replace(tmp, target)
    return "models"


def attach_object_set(out: str | Path, models_dir: str | Path, objects: ObjectSet) -> None:
    """Make ``out`` a root of ``objects``: ``out/models`` links to ``models_dir`` (unless it is that folder,
    or already a models folder of the same set) and ``out/image_sets/classes.txt`` lists the set.

    Raises BadInputError where ``out`` already holds another object set (ids differ): never renumbered.
    """
    from ycbvideo.formats.image_sets import write_classes

    out, models_dir = Path(out), Path(models_dir)
    out.mkdir(parents=True, exist_ok=True)
    classes = out / "image_sets" / "classes.txt"
    if classes.is_file() or (out / "models").exists():
        existing = load_root_set(out)
        if (classes.is_file() or not existing.is_ycbv) and not existing.same_ids(objects):
            existing.require_same_ids(objects, str(out), str(models_dir))
    if (out / "models").resolve() != models_dir.resolve() and not (out / "models").is_dir():
        place_models(models_dir, out, "link")
    if objects.ids == list(range(1, len(objects) + 1)):
        classes.parent.mkdir(parents=True, exist_ok=True)
        write_classes(classes, objects)
