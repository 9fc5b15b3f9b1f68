"""Object models: the object set (``objects``: names, ids, symmetries, sizes, read from the data), the YCB-Video
default set (``classes``), meshes and model points (``model_set``), signed distance fields (``sdf``) and the
procedural proxy meshes (``proxies``).

The names below are the wing's everyday API (and the former ``ycbvideo.models`` module's).
"""

from ycbvideo.geometry.points import points_diameter
from ycbvideo.models.model_set import (MESH_FILE, MESH_SUFFIXES, POINTS_FILE, TEXTURE_FILE, ModelSet, ObjectModel,
                                       find_mesh_file, load_mesh, read_points_xyz, write_points_xyz)
from ycbvideo.models.objects import ObjectInfo, ObjectSet, Symmetry

__all__ = ["MESH_FILE", "MESH_SUFFIXES", "POINTS_FILE", "TEXTURE_FILE", "ModelSet", "ObjectInfo", "ObjectModel",
           "ObjectSet", "Symmetry", "find_mesh_file", "load_mesh", "points_diameter", "read_points_xyz",
           "write_points_xyz"]
