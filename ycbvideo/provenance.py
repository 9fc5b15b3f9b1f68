"""What is saved beside every output: the resolved config, the seed and the versions of what made it."""

from __future__ import annotations

import dataclasses
import json
import platform
import sys
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from ycbvideo.atomic import write_text_atomic

TRACKED_PACKAGES = ("ycbv", "numpy", "scipy", "opencv-python-headless", "trimesh", "pyrender-maintained",
                    "open3d-cpu", "torch", "h5py")


def versions() -> dict[str, str]:
    """Python, platform and the installed versions of the packages ycbv's outputs depend on."""
    out = {"python": sys.version.split()[0], "platform": platform.platform()}
    for name in TRACKED_PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            pass
    return out


def to_jsonable(value: Any) -> Any:
    """Dataclasses, paths, numpy values and tuples as plain JSON values."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: to_jsonable(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, dict):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v) for v in value]
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    return value


def write_provenance(path: str | Path, config: Any, **extra: Any) -> dict:
    """Write ``{"config": ..., "versions": ..., **extra}`` as JSON (atomically); returns the dict."""
    data = {"config": to_jsonable(config), "versions": versions(), **{k: to_jsonable(v) for k, v in extra.items()}}
    write_text_atomic(path, json.dumps(data, indent=2, sort_keys=True))
    return data
