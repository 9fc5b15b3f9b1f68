"""One helper to check arrays at public entry points, with messages naming what is wrong."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ycbvideo.errors import BadInputError, MissingFileError


def check_array(
    where: str,
    value: Any,
    shape: tuple[int | None, ...] | None = None,
    dtype_kind: str | None = None,
    finite: bool = False,
) -> np.ndarray:
    """Return ``value`` as an ndarray after checking it.

    Args:
        where: what the array is (a field, an argument, a file), used in the error message.
        shape: expected shape; ``None`` entries match any length. ``-1`` is not used.
        dtype_kind: allowed numpy dtype kinds, e.g. ``"fiu"`` for numbers, ``"u"`` for unsigned.
        finite: require every element to be finite.
    Raises:
        BadInputError naming ``where`` and the problem.
    """
    arr = np.asarray(value)
    if shape is not None:
        ok = arr.ndim == len(shape) and all(s is None or s == a for s, a in zip(shape, arr.shape))
        if not ok:
            want = "x".join("N" if s is None else str(s) for s in shape)
            raise BadInputError(where, f"expected shape {want}, got {'x'.join(map(str, arr.shape)) or 'scalar'}")
    if dtype_kind is not None and arr.dtype.kind not in dtype_kind:
        raise BadInputError(where, f"unexpected dtype {arr.dtype}")
    if finite and arr.dtype.kind in "fc" and not np.all(np.isfinite(arr)):
        raise BadInputError(where, "contains NaN or infinite values")
    return arr


def float_array(value: Any, where: str, problem: str, shape: tuple[int, ...] | None = None) -> np.ndarray:
    """``value`` (numbers, nested lists of them, numeric text) as a float64 array, reshaped to ``shape`` where
    given; BadInputError naming ``where`` with ``problem`` where it is not numbers (or not of that size)."""
    try:
        arr = np.asarray(value, dtype=np.float64)
        return arr if shape is None else arr.reshape(shape)
    except (TypeError, ValueError):
        raise BadInputError(where, problem) from None


def existing_file(path: str | Path, problem: str = "does not exist") -> Path:
    """``path`` as a Path where it is a file; MissingFileError naming it (with ``problem``) otherwise."""
    path = Path(path)
    if not path.is_file():
        raise MissingFileError(path, problem)
    return path


def read_json_file(path: str | Path, what: str = "") -> Any:
    """The parsed JSON of ``path``: MissingFileError where it is absent (``what`` names the file's role, e.g.
    "extrinsic file"), BadInputError naming it where it is not valid UTF-8 JSON."""
    import json

    path = existing_file(path, f"{what} does not exist" if what else "does not exist")
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise BadInputError(path, f"not valid JSON ({e})") from None


def check_known_fields(record_type: type, data: dict, where: str) -> None:
    """Raise BadInputError naming ``where`` where ``data`` has a key that is not a field of the dataclass
    ``record_type`` (a config read back from JSON or a checkpoint: a typo must not pass silently)."""
    from dataclasses import fields

    known = {f.name for f in fields(record_type)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise BadInputError(where, f"unknown fields {unknown} (known: {sorted(known)})")
