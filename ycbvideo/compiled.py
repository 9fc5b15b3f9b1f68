"""The optional compiled kernels: modules of numba functions and libdeflate's binding (the ``fast`` extra),
each imported only where it is installed; without them their callers take their plain-numpy, torch or
OpenCV path, with the same results."""

from __future__ import annotations

import importlib
from types import ModuleType


def kernels_module(name: str, package: str | None = None) -> ModuleType | None:
    """The kernels module ``name`` (absolute, or relative to ``package``), or None where it cannot be imported
    (numba or the module itself not installed)."""
    try:
        return importlib.import_module(name, package)
    except ImportError:
        return None
