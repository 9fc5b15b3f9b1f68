"""Fixtures for synth tests: a small models folder of textured primitives (fast to load and render)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest


def write_primitive_models(out: Path, names: list[str]) -> Path:
    """Boxes and cylinders of 4-15 cm with procedural textures, in the YCB model layout."""
    import trimesh

    from synth.scenery import _textured, noise_texture
    from ycbvideo.models.model_set import write_points_xyz

    rng = np.random.default_rng(0)
    for i, name in enumerate(names):
        if i % 2:
            m = trimesh.creation.box(rng.uniform(0.04, 0.15, 3))
        else:
            m = trimesh.creation.cylinder(rng.uniform(0.02, 0.05), rng.uniform(0.06, 0.15), sections=24)
        d = m.vertices / np.linalg.norm(m.vertices, axis=1, keepdims=True)
        uv = np.stack([0.5 + np.arctan2(d[:, 1], d[:, 0]) / (2 * np.pi), 0.5 + np.arcsin(d[:, 2]) / np.pi], 1)
        m = _textured(m, noise_texture(rng, 64, 4), uv)
        (out / name).mkdir(parents=True, exist_ok=True)
        m.export(out / name / "textured.obj")
        pts, _ = trimesh.sample.sample_surface(m, 2620, seed=0)
        write_points_xyz(out / name / "points.xyz", pts)
    return out


@pytest.fixture(scope="session")
def primitive_models(tmp_path_factory) -> Path:
    from ycbvideo.models.classes import CLASS_NAMES

    return write_primitive_models(tmp_path_factory.mktemp("prim_models"), list(CLASS_NAMES[:10]))


@pytest.fixture(scope="session")
def small_camera(tmp_path_factory) -> Path:
    """A 160 x 120 camera with the YCB-Video field of view (quarter-size intrinsics)."""
    path = tmp_path_factory.mktemp("cam") / "camera.json"
    path.write_text(json.dumps({"fx": 266.69, "fy": 266.87, "cx": 78.12, "cy": 60.2, "width": 160, "height": 120}))
    return path
