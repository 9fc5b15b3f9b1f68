"""Tiny scenes for the BOP tests: three procedural objects that are not YCB-Video classes, 160 x 120 frames
rendered by the project renderer, and an independent ray caster (open3d) for reference masks/depths."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ycbvideo.formats.frame import Frame, ObjectAnnotation
from ycbvideo.formats.image_sets import write_frame_list
from ycbvideo.geometry import axis_angle_to_matrix, make_pose
from ycbvideo.geometry.camera import Camera
from ycbvideo.geometry.points import points_diameter
from ycbvideo.models.model_set import write_points_xyz
from ycbvideo.models.objects import ContinuousSymmetry, ObjectInfo, ObjectSet, Symmetry, object_info_from_points

W, H = 160, 120
K = np.array([[200.0, 0.0, 79.5], [0.0, 200.0, 59.5], [0.0, 0.0, 1.0]])
CAMERA = Camera.from_K(K, W, H, "bop test")


def meshes() -> dict[str, "object"]:
    """name -> trimesh in metres; no model is centred on its bounding box (the BOP frame differs)."""
    import trimesh

    box = trimesh.creation.box((0.06, 0.04, 0.10))
    box.apply_translation((0.01, -0.005, 0.02))
    can = trimesh.creation.cylinder(radius=0.03, height=0.08, sections=48)
    can.apply_translation((0.0, 0.0, 0.04))  # origin at the bottom, as YCB-Video's cans
    wedge = trimesh.util.concatenate([trimesh.creation.box((0.08, 0.03, 0.03)),
                                      trimesh.creation.box((0.02, 0.02, 0.06), make_pose(np.eye(3), (0.03, 0.0, 0.045)))])
    wedge.apply_translation((-0.01, 0.02, 0.0))
    return {"tall_box": box, "tin_can": can, "l_bracket": wedge}


def object_set(ids: dict[str, int] | None = None) -> ObjectSet:
    """The three objects with ids (default 1, 2, 3), their geometry (metres) and symmetries."""
    ids = ids or {"tall_box": 1, "tin_can": 2, "l_bracket": 3}
    ms = meshes()
    half_turns = []
    for axis in np.eye(3):
        T = make_pose(axis_angle_to_matrix(axis * np.pi), (0, 0, 0))
        c = np.array([0.01, -0.005, 0.02])
        T[:3, 3] = c - T[:3, :3] @ c
        half_turns.append(tuple(float(v) for v in T.reshape(-1)))
    sym = {"tall_box": Symmetry(tuple(half_turns)),
           "tin_can": Symmetry((), (ContinuousSymmetry((0.0, 0.0, 1.0), (0.0, 0.0, 0.04)),)),
           "l_bracket": Symmetry()}
    infos = []
    for name, mesh in ms.items():
        geo = object_info_from_points(ids[name], name, np.asarray(mesh.vertices), sym[name])
        infos.append(ObjectInfo(ids[name], name, sym[name], bool(sym[name]), geo.diameter, geo.extents, geo.bbox_min))
    return ObjectSet(infos, source="bop test objects")


def write_models(models_dir: Path, objects: ObjectSet) -> None:
    """``models_dir/<name>/textured.ply`` + ``points.xyz`` (500 surface points, seed 0) + objects.json."""
    import trimesh

    for name, mesh in meshes().items():
        folder = models_dir / name
        folder.mkdir(parents=True, exist_ok=True)
        mesh.export(folder / "textured.ply")
        pts, _ = trimesh.sample.sample_surface(mesh, 500, seed=0)
        write_points_xyz(folder / "points.xyz", pts)
    objects.save(models_dir / "objects.json")


def scene_poses() -> list[list[tuple[str, np.ndarray]]]:
    """Two frames of three objects; in the second the can is partly outside the image and the box hides
    part of the bracket."""
    R = axis_angle_to_matrix
    return [
        [("tall_box", make_pose(R([0.3, 0.2, 0.1]), (-0.06, 0.0, 0.55))),
         ("tin_can", make_pose(R([1.2, 0.0, 0.3]), (0.07, 0.02, 0.6))),
         ("l_bracket", make_pose(R([0.2, -0.4, 0.9]), (0.0, -0.05, 0.7)))],
        [("tall_box", make_pose(R([-0.2, 0.5, 0.0]), (0.0, 0.0, 0.5))),
         ("tin_can", make_pose(R([1.5, 0.4, 0.0]), (0.19, 0.0, 0.55))),
         ("l_bracket", make_pose(R([0.1, 0.1, 0.3]), (0.01, 0.01, 0.62)))],
    ]


def write_root(root: Path) -> tuple[ObjectSet, list[str]]:
    """A YCB-Video root of the three objects: models/, two frames of video 0001 with colour, depth, label,
    instance mask and camera pose; image_sets/classes.txt and keyframe.txt. Returns (set, keys)."""
    from ycbvideo.formats.image_sets import write_classes
    from ycbvideo.formats.native import write_frame
    from ycbvideo.models.model_set import ModelSet
    from ycbvideo.render import Renderer

    objects = object_set()
    write_models(root / "models", objects)
    write_classes(root / "image_sets" / "classes.txt", objects)
    keys = []
    with Renderer(ModelSet.load(root / "models")) as r:
        for i, placed in enumerate(scene_poses()):
            res = r.render(CAMERA, placed, depth=True, label=True, color=True)
            anns = [ObjectAnnotation(n, T, class_id=objects.id_of(n)) for n, T in placed]
            T_cw = make_pose(axis_angle_to_matrix([0.0, 0.1 * i, 0.0]), (0.1, 0.0, 0.5 + 0.01 * i))
            key = f"0001/{i + 1:06d}"
            write_frame(root / "data" / key, Frame(res.color, res.depth, res.label, K, anns, T_cam_from_world=T_cw,
                                                   instance_label=res.instance.astype(np.uint8)))
            keys.append(key)
    write_frame_list(root / "image_sets" / "keyframe.txt", keys)
    return objects, keys


PLAIN_IDS = {"tall_box": 1, "tin_can": 2, "l_bracket": 5}  # BOP obj_ids with a gap, as LM-O's


def write_plain_bop(ds: Path, decimals: int | None = None) -> list[list[tuple[str, np.ndarray]]]:
    """A BOP dataset as BOP's tools write one: trimesh PLYs in mm, a hand-written models_info.json (mm),
    test/000003 with rgb, depth (depth_scale 1: mm) and mask_visib from open3d ray casting.

    ``decimals``: cam_R_m2c rounded to so many decimals as BOP's releases store them (2: off orthonormal by
    up to ~1e-2, as LM-O's); None: full precision. Returns the exact poses."""
    import cv2

    by_name = meshes()
    (ds / "models").mkdir(parents=True)
    info = {}
    for name, mesh in by_name.items():
        mm = mesh.copy()
        mm.apply_scale(1000.0)
        mm.export(ds / "models" / f"obj_{PLAIN_IDS[name]:06d}.ply")
        lo, size = mm.vertices.min(0), mm.vertices.max(0) - mm.vertices.min(0)
        info[str(PLAIN_IDS[name])] = {"diameter": float(points_diameter(mm.vertices)), **{f"min_{a}": float(v) for a, v in zip("xyz", lo)},
                                **{f"size_{a}": float(v) for a, v in zip("xyz", size)}}
    c = [10.0, -5.0, 20.0]  # the box turns half about each axis through its centre (mm)
    info["1"]["symmetries_discrete"] = [[1, 0, 0, 0, 0, -1, 0, 2 * c[1], 0, 0, -1, 2 * c[2], 0, 0, 0, 1],
                                        [-1, 0, 0, 2 * c[0], 0, 1, 0, 0, 0, 0, -1, 2 * c[2], 0, 0, 0, 1]]
    info["2"]["symmetries_continuous"] = [{"axis": [0, 0, 1], "offset": [0, 0, 0]}]
    (ds / "models" / "models_info.json").write_text(json.dumps(info))
    sdir = ds / "test" / "000003"
    for sub in ("rgb", "depth", "mask_visib"):
        (sdir / sub).mkdir(parents=True)
    poses = scene_poses()
    cams, gts = {}, {}
    rng = np.random.default_rng(0)
    for im, placed in enumerate(poses):
        dist, nearest = ray_cast(by_name, placed)
        u, v = np.meshgrid(np.arange(W), np.arange(H))
        ray_z = 1.0 / np.sqrt(((u - K[0, 2]) / 200) ** 2 + ((v - K[1, 2]) / 200) ** 2 + 1)
        depth_mm = np.where(nearest > 0, np.min(dist, axis=0) * ray_z * 1000, 0)
        cv2.imwrite(str(sdir / "depth" / f"{im:06d}.png"), np.round(depth_mm).astype(np.uint16))
        cv2.imwrite(str(sdir / "rgb" / f"{im:06d}.png"), rng.integers(0, 255, (H, W, 3), dtype=np.uint8))
        for gt_id in range(len(placed)):
            cv2.imwrite(str(sdir / "mask_visib" / f"{im:06d}_{gt_id:06d}.png"), (nearest == gt_id + 1).astype(np.uint8) * 255)
        cams[str(im)] = {"cam_K": K.reshape(-1).tolist(), "depth_scale": 1.0}
        gts[str(im)] = [{"cam_R_m2c": rounded(T[:3, :3], decimals).reshape(-1).tolist(), "cam_t_m2c": (T[:3, 3] * 1000).tolist(),
                         "obj_id": PLAIN_IDS[n]} for n, T in placed]
    (sdir / "scene_camera.json").write_text(json.dumps(cams))
    (sdir / "scene_gt.json").write_text(json.dumps(gts))
    return poses


def rounded(R: np.ndarray, decimals: int | None) -> np.ndarray:
    """``R`` with its entries rounded to ``decimals`` (None: as it is)."""
    return np.asarray(R, dtype=np.float64) if decimals is None else np.round(R, decimals)


def ray_cast(mesh_by_name: dict, placed: list[tuple[str, np.ndarray]], K: np.ndarray = K, width: int = W,
             height: int = H) -> tuple[np.ndarray, np.ndarray]:
    """Independent reference (open3d ray casting through pixel centres): (N x H x W distance from the camera
    centre of each object alone, inf where missed; H x W index i + 1 of the nearest object, 0 for none)."""
    import open3d as o3d

    u, v = np.meshgrid(np.arange(width), np.arange(height))
    d = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u, float)], -1).reshape(-1, 3)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    dists = []
    for name, T in placed:
        mesh = mesh_by_name[name]
        scene = o3d.t.geometry.RaycastingScene()
        scene.add_triangles(o3d.core.Tensor(np.asarray(mesh.vertices, np.float32)),
                            o3d.core.Tensor(np.asarray(mesh.faces, np.uint32)))
        R, t = T[:3, :3], T[:3, 3]
        origin = np.broadcast_to(-R.T @ t, d.shape)
        rays = np.concatenate([origin, d @ R], axis=1).astype(np.float32)
        hit = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()
        dists.append(hit.reshape(height, width))
    dist = np.stack(dists) if dists else np.full((0, height, width), np.inf)
    nearest = np.where(np.isfinite(dist).any(0), np.argmin(dist, axis=0) + 1, 0) if len(dists) else np.zeros((height, width), int)
    return dist, nearest
