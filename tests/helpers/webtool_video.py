"""A tiny recorded video for the pose-tool tests: one 320 x 240 RGB-D frame of two procedural proxy
objects standing on a table, written in the YCB-Video layout, with its ground truth (poses, the
scene's vertex map and instance image) and the vertex maps of the tool's model views."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import ndimage

from ycbvideo.geometry.camera import Camera

OBJECTS = ("003_cracker_box", "006_mustard_bottle")
WIDTH, HEIGHT = 320, 240
# the YCB-Video asus-uw colour camera at half resolution
K = np.array([[1066.778 / 2, 0.0, 312.9869 / 2], [0.0, 1067.487 / 2, 241.3109 / 2], [0.0, 0.0, 1.0]])
CAMERA = Camera(K[0, 0], K[1, 1], K[0, 2], K[1, 2], WIDTH, HEIGHT, "half-uw")
VIEW_SIZE = 160


def _pose(yaw_deg: float, t: tuple[float, float, float]) -> np.ndarray:
    a = np.deg2rad(yaw_deg)
    T = np.eye(4)
    T[:3, :3] = [[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]]
    T[:3, 3] = t
    return T


@dataclass
class RenderedVideo:
    """The written video and its truth.

    Attributes:
        video: the folder (holds 000001-color.png, -depth.png, -label.png, -box.txt, -meta.mat).
        models_dir: the proxy models (YCB layout).
        truth: T_cam_from_obj per object.
        instance: H x W int32, i + 1 where OBJECTS[i] is seen.
        vertmap: H x W x 3 model-frame point seen at each pixel.
        rgb: the frame's colour image.
        views: per object, per model view, (instance S x S, vertmap S x S x 3) as the tool renders them.
    """

    video: Path
    models_dir: Path
    truth: dict[str, np.ndarray]
    instance: np.ndarray
    vertmap: np.ndarray
    rgb: np.ndarray
    views: dict[str, list[tuple[np.ndarray, np.ndarray]]]


def make_test_video(root: Path) -> RenderedVideo:
    """Render and write the test video under ``root`` (its renderer is closed on return)."""
    import trimesh

    from annotate.webtool.poses import look_at, model_view_cameras
    from ycbvideo.formats.frame import Frame, ObjectAnnotation
    from ycbvideo.formats.native import write_frame
    from ycbvideo.models.proxies import make_proxies
    from ycbvideo.render import Renderer

    models = make_proxies(root / "models", names=OBJECTS)
    T_cam_from_world = look_at(np.array([0.05, -0.75, 0.55]), np.array([0.0, 0.0, 0.07]), np.array([0.0, 0.0, 1.0]))
    world = {"003_cracker_box": _pose(20.0, (-0.07, 0.0, 0.105)), "006_mustard_bottle": _pose(-30.0, (0.1, 0.04, 0.0875))}
    truth = {n: T_cam_from_world @ world[n] for n in OBJECTS}
    table = trimesh.creation.box(extents=(1.2, 1.2, 0.02))
    T_table = T_cam_from_world @ _pose(0.0, (0.0, 0.0, -0.01))
    with Renderer(models, scenery={"table": table}, width=WIDTH, height=HEIGHT) as r:
        placed = [(n, truth[n]) for n in OBJECTS]
        res = r.render(CAMERA, placed, scenery=[("table", T_table)], depth=True, label=True, vertmap=True, color=True)
        views = {}
        for n in OBJECTS:
            views[n] = []
            for cam in model_view_cameras(*models[n].mesh.bounds, VIEW_SIZE):
                v = r.render(cam.camera, [(n, cam.T_cam_from_obj)], vertmap=True, znear=cam.znear, zfar=cam.zfar)
                views[n].append((v.instance, v.vertmap))
    video = root / "data" / "0000"
    frame = Frame(rgb=res.color, depth=res.depth, label=res.label, K=K,
                  objects=[ObjectAnnotation(n, truth[n]) for n in OBJECTS], T_cam_from_world=T_cam_from_world)
    write_frame(video / "000001", frame)
    return RenderedVideo(video, root / "models", truth, res.instance, res.vertmap, res.color, views)


def spread_pixels(mask: np.ndarray, n: int) -> np.ndarray:
    """n pixels (u, v) of ``mask`` eroded by 4 pixels, far apart (farthest-point order from the one
    farthest from the centroid)."""
    v, u = np.nonzero(ndimage.binary_erosion(mask, iterations=4))
    pts = np.stack([u, v], axis=1).astype(np.float64)
    chosen = [int(np.argmax(np.linalg.norm(pts - pts.mean(axis=0), axis=1)))]
    d = np.linalg.norm(pts - pts[chosen[0]], axis=1)
    while len(chosen) < n:
        chosen.append(int(np.argmax(d)))
        d = np.minimum(d, np.linalg.norm(pts - pts[chosen[-1]], axis=1))
    return pts[chosen]


def matching_view_pixel(tv: RenderedVideo, name: str, p_obj: np.ndarray) -> tuple[int, int, int, float]:
    """(view, u, v, distance m) of the model-view pixel whose surface point is nearest ``p_obj``."""
    best = (0, 0, 0, np.inf)
    for i, (inst, vm) in enumerate(tv.views[name]):
        vv, uu = np.nonzero(inst > 0)
        d = np.linalg.norm(vm[vv, uu] - p_obj, axis=1)
        j = int(np.argmin(d))
        if d[j] < best[3]:
            best = (i, int(uu[j]), int(vv[j]), float(d[j]))
    return best


@dataclass
class Pair:
    """A point to click on the frame and the same point on a model view.

    Attributes:
        frame_uv: frame pixel (u, v) on the object.
        p_obj: the model point seen there (the scene's vertex map).
        view, view_uv: the model view and its pixel whose surface point is nearest ``p_obj``.
        view_point: that surface point (the view's vertex map).
    """

    frame_uv: tuple[float, float]
    p_obj: np.ndarray
    view: int
    view_uv: tuple[int, int]
    view_point: np.ndarray


def pick_pairs(tv: RenderedVideo, name: str, n: int) -> list[Pair]:
    """n well-spread point pairs of object ``name``, each model point within 2 mm of its frame point."""
    out = []
    for u, v in spread_pixels(tv.instance == OBJECTS.index(name) + 1, n):
        p_obj = tv.vertmap[int(v), int(u)].astype(np.float64)
        view, vu, vv, dist = matching_view_pixel(tv, name, p_obj)
        assert dist < 0.002, f"no model view shows {p_obj} (nearest {dist * 1000:.1f} mm)"
        out.append(Pair((float(u), float(v)), p_obj, view, (vu, vv), tv.views[name][view][1][vv, vu].astype(np.float64)))
    return out


#: The objects of the simulated video that the one-click browser test annotates (procedural proxies).
CLICK_OBJECTS = ("003_cracker_box", "006_mustard_bottle", "010_potted_meat_can")


@dataclass
class ClickVideo:
    """A simulated video for the one-click workflow.

    Attributes:
        sim: the video (tests.helpers.annotate_videos.SimulatedVideo: frames, truth, models).
        clicks: per object, the frame pixel (u, v) to click in the first frame: the pixel of its visible
            mask (label.png) nearest the mask's centroid.
        truth: per object, its true T_cam_from_obj in the first frame.
    """

    sim: object
    clicks: dict[str, tuple[float, float]]
    truth: dict[str, np.ndarray]


def visible_centre(mask: np.ndarray) -> tuple[float, float]:
    """The pixel (u, v) of a non-empty H x W bool mask nearest its centroid."""
    v, u = np.nonzero(mask)
    j = int(np.argmin((u - u.mean()) ** 2 + (v - v.mean()) ** 2))
    return float(u[j]), float(v[j])


def make_click_video(root: Path, frames: int = 4, seed: int = 3) -> ClickVideo:
    """``frames`` simulated 320 x 240 frames of CLICK_OBJECTS on a table (synth-video, seeded) under
    ``root``, with the pixel to click per object (see ClickVideo)."""
    from PIL import Image

    from annotate.truth import read_truth
    from tests.helpers.annotate_videos import simulated_video
    from ycbvideo.models.proxies import make_proxies

    models = make_proxies(root / "models", names=list(CLICK_OBJECTS))
    sim = simulated_video(root, models, CLICK_OBJECTS, CAMERA, frames=frames, seed=seed)
    label = np.asarray(Image.open(sim.video / "000001-label.png"))
    truth = read_truth(sim.truth)
    clicks, poses = {}, {}
    for n in CLICK_OBJECTS:
        mask = label == models.objects.id_of(n)
        assert mask.sum() > 200, f"{n} is hardly visible in the first frame ({mask.sum()} pixels)"
        clicks[n] = visible_centre(mask)
        poses[n] = truth["T_cam_from_world"][0] @ truth["T_world_from_obj"][truth["names"].index(n)]
    return ClickVideo(sim, clicks, poses)
