"""Small synthetic RGB-D scenes for the annotate tests: proxy boxes and a cylinder on a table plane,
depth ray-cast with open3d along a smooth camera orbit, with Gaussian depth noise.

World frame: the table is z = 0, z up. Object model frames are centred on each object.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import trimesh

from ycbvideo.geometry import axis_angle_to_matrix, inverse, make_pose
from ycbvideo.models.sdf import SdfGrid, compute_sdf_grid

K_SMALL = np.array([[240.0, 0.0, 79.5], [0.0, 240.0, 59.5], [0.0, 0.0, 1.0]])  # 160 x 120
SIZE_SMALL = (120, 160)


@dataclass
class Scene:
    """Meshes (object frames), their world poses, the table half-size and SDF grids."""

    meshes: list[trimesh.Trimesh]
    T_world_from_obj: list[np.ndarray]
    grids: list[SdfGrid] = field(default_factory=list)
    table_half: float = 0.5

    def sample_points(self, n: int = 500, seed: int = 0) -> list[np.ndarray]:
        """Surface samples per object (object frame), for ADD."""
        return [np.asarray(trimesh.sample.sample_surface(m, n, seed=seed)[0]) for m in self.meshes]


def proxy_scene(voxel_size: float = 0.003, n_objects: int = 4) -> Scene:
    """Three boxes of distinct sizes and one cylinder standing on the table, a few cm apart."""
    shapes = [
        trimesh.creation.box(extents=[0.09, 0.06, 0.12]),
        trimesh.creation.box(extents=[0.05, 0.11, 0.04]),
        trimesh.creation.cylinder(radius=0.035, height=0.10, sections=48),
        trimesh.creation.box(extents=[0.07, 0.04, 0.08]),
    ][:n_objects]
    places = [(-0.08, 0.05, 0.3), (0.07, 0.07, -0.6), (0.0, -0.08, 0.0), (0.09, -0.06, 1.1)]
    poses = []
    for m, (x, y, yaw) in zip(shapes, places):
        h = m.extents[2] / 2
        poses.append(make_pose(axis_angle_to_matrix([0, 0, yaw]), [x, y, h]))
    grids = [compute_sdf_grid(m.vertices, m.faces, voxel_size, margin=0.03) for m in shapes]
    return Scene(shapes, poses, grids)


def look_at(eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    """T_world_from_cam of an OpenCV camera at ``eye`` looking at ``target``, world z up."""
    z = target - eye
    z = z / np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x = x / np.linalg.norm(x)
    y = np.cross(z, x)
    return make_pose(np.stack([x, y, z], axis=1), eye)


def orbit(n_frames: int, radius: float = 0.45, height: float = 0.35, sweep: float = 1.2, wobble: float = 0.03) -> list[np.ndarray]:
    """T_world_from_cam of a smooth orbit over ``sweep`` radians of azimuth with a vertical wobble."""
    out = []
    for k in range(n_frames):
        s = k / max(n_frames - 1, 1)
        a = -0.5 * sweep + sweep * s
        eye = np.array([radius * np.cos(a), radius * np.sin(a), height + wobble * np.sin(2 * np.pi * s)])
        out.append(look_at(eye, np.array([0.0, 0.0, 0.04])))
    return out


def render_depth(scene: Scene, T_world_from_cam: np.ndarray, K: np.ndarray = K_SMALL, size: tuple[int, int] = SIZE_SMALL,
                 noise: float = 0.0, rng: np.random.Generator | None = None) -> np.ndarray:
    """H x W float32 depth (m, 0 = no hit) of the table and objects, plus N(0, noise) per pixel."""
    import open3d as o3d

    rs = o3d.t.geometry.RaycastingScene()
    a = scene.table_half
    table = trimesh.Trimesh([[-a, -a, 0], [a, -a, 0], [a, a, 0], [-a, a, 0]], [[0, 1, 2], [0, 2, 3]])
    for m, T in [(table, np.eye(4))] + list(zip(scene.meshes, scene.T_world_from_obj)):
        v = np.asarray(m.vertices) @ T[:3, :3].T + T[:3, 3]
        rs.add_triangles(o3d.core.Tensor(v.astype(np.float32)), o3d.core.Tensor(np.asarray(m.faces, dtype=np.uint32)))
    h, w = size
    vv, uu = np.mgrid[0:h, 0:w]
    dirs_cam = np.stack([(uu - K[0, 2]) / K[0, 0], (vv - K[1, 2]) / K[1, 1], np.ones_like(uu, dtype=float)], axis=-1)
    R, t = T_world_from_cam[:3, :3], T_world_from_cam[:3, 3]
    rays = np.concatenate([np.broadcast_to(t, dirs_cam.shape), dirs_cam @ R.T], axis=-1).astype(np.float32)
    hit = rs.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()  # along z = 1 directions: the depth itself
    depth = np.where(np.isfinite(hit), hit, 0.0).astype(np.float32)
    if noise > 0:
        rng = rng if rng is not None else np.random.default_rng(0)
        depth = np.where(depth > 0, depth + rng.normal(scale=noise, size=depth.shape), 0.0).astype(np.float32)
    return depth


def cam_poses(scene: Scene, T_world_from_cam: np.ndarray) -> list[np.ndarray]:
    """T_cam_from_obj of every object seen from one camera pose."""
    T_cam_from_world = inverse(T_world_from_cam)
    return [T_cam_from_world @ T for T in scene.T_world_from_obj]
