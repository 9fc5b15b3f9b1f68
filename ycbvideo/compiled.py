"""The optional compiled kernels: modules of numba functions (the ``fast`` extra), each imported only where
numba is installed; without it their callers take their plain-numpy (or torch) path, with the same results."""

from __future__ import annotations

import importlib
from types import ModuleType


def kernels_module(name: str, package: str | None = None) -> ModuleType | None:
    """The kernels module ``name`` (absolute, or relative to ``package``), or None where it cannot be imported
    (numba not installed)."""
    try:
        return importlib.import_module(name, package)
    except ImportError:
        return None
