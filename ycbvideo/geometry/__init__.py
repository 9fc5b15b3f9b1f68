"""Geometry: rigid transforms and quaternions (``transforms``), the pinhole camera with projection and
depth <-> points (``camera``), ray casting against meshes (``raycast``) and symmetry groups (``symmetry``).

Frames and units as in docs/conventions.md: 4x4 ``T_a_from_b`` poses, (w, x, y, z) quaternions, metres,
OpenCV cameras with pixel centres at integer coordinates. The names below are the wing's everyday API
(and the former ``ycbvideo.geometry`` module's); open3d loads only inside ``raycast``'s functions.
"""

from ycbvideo.geometry.camera import (Camera, DepthSampler, backproject, depth_to_points, pixel_rays, points_to_depth,
                                      project)
from ycbvideo.geometry.transforms import (axis_angle_to_matrix, canonical_quat, compose, inverse, is_rotation,
                                          make_pose, matrix_to_quat, nearest_rotation, perturb_pose, pose_from_quat_t,
                                          quat_angle_between, quat_to_matrix, quats_equal, rotation_angle,
                                          transform_points)

__all__ = ["Camera", "DepthSampler", "axis_angle_to_matrix", "backproject", "canonical_quat", "compose", "depth_to_points",
           "inverse", "is_rotation", "make_pose", "matrix_to_quat", "nearest_rotation", "perturb_pose", "pixel_rays", "points_to_depth",
           "pose_from_quat_t", "project", "quat_angle_between", "quat_to_matrix", "quats_equal", "rotation_angle",
           "transform_points"]
