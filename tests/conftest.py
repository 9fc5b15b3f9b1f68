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
"""The real data: ../shared/data beside the clone, or the folder YCBV_SHARED_DATA names: either such a shared
folder (ycbv_sample/, ycb_meshes/) or a YCB-Video root (any copy of the dataset's files: data/0000/000001-*,
data_syn/, models/<name>/points.xyz, image_sets/), whose tests then skip what it lacks."""


def sample_root_of(folder: Path) -> Path | None:
    """The YCB-Video root the real-data tests read in ``folder``: its ycbv_sample/, else ``folder`` itself
    where it holds a YCB-Video root's data/, models/ or image_sets/; None where neither."""
    if (folder / "ycbv_sample").is_dir():
        return folder / "ycbv_sample"
    return folder if any((folder / d).is_dir() for d in ("data", "models", "image_sets")) else None


SAMPLE_ROOT = sample_root_of(SHARED_DATA)


def _external_root() -> bool:
    """Whether the real-data tests read a user's YCB-Video root (not the shared folder's sample)."""
    return SAMPLE_ROOT is not None and SAMPLE_ROOT == SHARED_DATA


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """On a user's YCB-Video root, a test that fails for want of a file under it is skipped, naming the file."""
    outcome = yield
    report = outcome.get_result()
    if call.excinfo is None or not _external_root() or "sample_root" not in getattr(item, "fixturenames", ()):
        return
    from ycbvideo.errors import MissingFileError

    err: BaseException | None = call.excinfo.value
    while err is not None:  # the error or one it was raised from (scipy's loadmat: OSError from FileNotFoundError)
        if isinstance(err, (FileNotFoundError, MissingFileError)) and str(SAMPLE_ROOT) in str(err):
            report.outcome = "skipped"
            report.longrepr = (str(item.path), item.location[1] or 0, f"Skipped: {SAMPLE_ROOT} lacks a file: {err}")
            return
        err = err.__cause__ or err.__context__


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The shared folder (../shared/data or YCBV_SHARED_DATA) with ycbv_sample/ and ycb_meshes/; skips the
    test where it is absent (a YCB-Video root named by YCBV_SHARED_DATA has no ycb_meshes/)."""
    if not (SHARED_DATA / "ycbv_sample").is_dir():
        pytest.skip(f"real sample data not found at {SHARED_DATA}")
    return SHARED_DATA


@pytest.fixture(scope="session")
def sample_root() -> Path:
    """The YCB-Video root of the real-data tests (data/, data_syn/, models/, image_sets/, cameras/): the shared
    folder's ycbv_sample/ or the YCB-Video root YCBV_SHARED_DATA names; skips the test where neither exists."""
    if SAMPLE_ROOT is None:
        pytest.skip(f"real sample data not found at {SHARED_DATA} (set YCBV_SHARED_DATA to a YCB-Video root)")
    return SAMPLE_ROOT


@pytest.fixture(scope="session")
def real_frame_prefix(sample_root: Path) -> Path:
    """Prefix of the real frame data/0000/000001 (append -color.png, -meta.mat, ...)."""
    if not (sample_root / "data" / "0000" / "000001-meta.mat").is_file():
        pytest.skip(f"{sample_root} has no data/0000/000001-meta.mat")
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
