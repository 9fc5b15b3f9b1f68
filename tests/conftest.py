"""Shared fixtures: the real sample data in ../shared/data (tests using it skip where it is absent)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = Path(os.environ.get("YCBV_SHARED_DATA", REPO.parent / "shared" / "data"))


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """../shared/data; skips the test where it is absent."""
    if not (SHARED_DATA / "ycbv_sample").is_dir():
        pytest.skip(f"real sample data not found at {SHARED_DATA}")
    return SHARED_DATA


@pytest.fixture(scope="session")
def sample_root(shared_data: Path) -> Path:
    """The YCB-Video sample root (data/, data_syn/, models/, image_sets/, cameras/)."""
    return shared_data / "ycbv_sample"


@pytest.fixture(scope="session")
def real_frame_prefix(sample_root: Path) -> Path:
    """Prefix of the real frame data/0000/000001 (append -color.png, -meta.mat, ...)."""
    return sample_root / "data" / "0000" / "000001"


@pytest.fixture(scope="session")
def mesh_offsets(shared_data: Path) -> dict[str, np.ndarray]:
    """Translation (m) per class taking the original YCB scan meshes into the YCB-Video model frame."""
    data = json.loads((shared_data / "ycb_meshes" / "offsets_to_ycbv_frame.json").read_text())
    return {k: np.array(v["t_google16k_to_ycbv_m"]) for k, v in data["offsets"].items()}


@pytest.fixture(scope="session")
def real_models(sample_root: Path, shared_data: Path, mesh_offsets):
    """ModelSet of the sample's three objects: points.xyz from the sample, meshes from ycb_meshes
    shifted into the model frame."""
    from ycbvideo.models.model_set import ModelSet

    return ModelSet.load(sample_root / "models", mesh_root=shared_data / "ycb_meshes", mesh_translations=mesh_offsets)
