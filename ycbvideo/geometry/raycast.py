"""The one ray-casting scene builder: an open3d ``RaycastingScene`` of a triangle mesh.

Every package that casts rays at a model or asks for (signed) distances to its surface (SDF grids, ICP,
annotation scoring, collision checks) builds its scene here. open3d is imported on first use.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ycbvideo.errors import BadInputError
from ycbvideo.validate import check_array


def triangle_scene(vertices: np.ndarray, faces: np.ndarray) -> Any:
    """An ``open3d.t.geometry.RaycastingScene`` holding one mesh.

    Args:
        vertices: (V, 3) float vertex positions (metres, the caller's frame).
        faces: (F, 3) int vertex indices.
    Raises:
        BadInputError for no triangles, non-finite vertices or indices out of range.
    """
    import open3d as o3d

    v = check_array("mesh vertices", vertices, (None, 3), "fiu", finite=True)
    f = check_array("mesh faces", faces, (None, 3), "iu")
    if len(v) == 0 or len(f) == 0:
        raise BadInputError("mesh", "no triangles")
    if f.min() < 0 or f.max() >= len(v):
        raise BadInputError("mesh faces", f"vertex index out of range 0..{len(v) - 1}")
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(np.ascontiguousarray(v, dtype=np.float32)),
                        o3d.core.Tensor(np.ascontiguousarray(f, dtype=np.uint32)))
    return scene
