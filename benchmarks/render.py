"""Benchmark: the headless renderer on a 6-object scene at 640 x 480.

- frames/s for label-only, depth-only, vertex-map, and colour+depth renders (the two-pass "pbr" pipeline),
  and colour+depth+label and all four outputs from the one-pass "phong" pipeline, with one renderer reused
  (each frame new random poses), against a renderer created, used for one frame and closed per frame
  (what code that does not keep its renderer pays); the ratio in the same run;
- label-only with back-face culling on, against the default (off);
- resident memory (RSS) over 1,000 frames cycling through the four kinds and through scenes of 3-6
  objects (with a repeated class now and then): start and end RSS, and every 250 frames.

Models: the three real meshes of ../shared/data/ycb_meshes (16k triangles each) where present, and
trimesh primitives of similar triangle counts for the rest (all six where the data is absent).

Run: python benchmarks/render.py [--frames 40] [--per-frame 4] [--memory-frames 1000]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

from ycbvideo.geometry import axis_angle_to_matrix, make_pose  # noqa: E402
from ycbvideo.geometry.camera import YCBV_CAMERA_UW  # noqa: E402
from ycbvideo.render import Look, Renderer  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
MESHES = REPO.parent / "shared" / "data" / "ycb_meshes"
CAMERA = YCBV_CAMERA_UW  # 640 x 480
KINDS = {
    "label-only": dict(label=True),
    "depth-only": dict(depth=True),
    "vertex-map": dict(vertmap=True),
    "colour+depth": dict(color=True, depth=True),
    # the one-pass pipeline: colour, depth and label (or all four outputs) from one draw
    "1-pass c+d+l": dict(color=True, depth=True, label=True, look=Look("phong")),
    "1-pass all": dict(color=True, depth=True, label=True, vertmap=True, look=Look("phong")),
}


def scene_meshes() -> dict:
    """Six class name -> trimesh (model frame, metres)."""
    import trimesh

    meshes = {}
    offsets_file = MESHES / "offsets_to_ycbv_frame.json"
    if offsets_file.is_file():
        offsets = json.loads(offsets_file.read_text())["offsets"]
        for name, off in offsets.items():
            m = trimesh.load(MESHES / name / "textured.obj", force="mesh", process=False)
            m.apply_translation(off["t_google16k_to_ycbv_m"])
            meshes[name] = m
    primitives = {
        "002_master_chef_can": lambda: trimesh.creation.cylinder(radius=0.05, height=0.14, sections=256),
        "004_sugar_box": lambda: trimesh.creation.box((0.09, 0.17, 0.04)).subdivide_to_size(0.005),
        "024_bowl": lambda: trimesh.creation.icosphere(subdivisions=5, radius=0.07),
        "005_tomato_soup_can": lambda: trimesh.creation.cylinder(radius=0.033, height=0.1, sections=256),
        "006_mustard_bottle": lambda: trimesh.creation.capsule(height=0.12, radius=0.04, count=[96, 96]),
        "003_cracker_box": lambda: trimesh.creation.box((0.16, 0.21, 0.06)).subdivide_to_size(0.008),
    }
    for name, make in primitives.items():
        if len(meshes) == 6:
            break
        meshes[name] = make()
    return meshes


def random_scene(names: list[str], rng: np.random.Generator, n: int | None = None) -> list:
    """(name, T_cam_from_obj) for n objects (all six by default) spread over the view at 0.6-1.1 m."""
    chosen = names if n is None else list(rng.choice(names, size=n, replace=True))
    out = []
    for i, name in enumerate(chosen):
        angle = 2 * np.pi * i / len(chosen)
        t = np.array([0.14 * np.cos(angle), 0.1 * np.sin(angle), rng.uniform(0.6, 1.1)])
        out.append((name, make_pose(axis_angle_to_matrix(rng.normal(size=3)), t)))
    return out


def rss_mib() -> float:
    """Current resident set size of this process, MiB (Linux /proc)."""
    with open("/proc/self/statm") as f:
        pages = int(f.read().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def time_reused(renderer: Renderer, names, rng, frames: int, kind: dict) -> float:
    renderer.render(CAMERA, random_scene(names, rng), **kind)  # warm (shader compilation)
    t0 = time.perf_counter()
    for _ in range(frames):
        renderer.render(CAMERA, random_scene(names, rng), **kind)
    return frames / (time.perf_counter() - t0)


def time_per_frame(meshes, names, rng, frames: int, kind: dict) -> float:
    t0 = time.perf_counter()
    for _ in range(frames):
        with Renderer(meshes, shading=kind.get("look", Look("pbr")).shading) as r:  # uploads for that pipeline only
            r.render(CAMERA, random_scene(names, rng), **kind)
    return frames / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=40, help="timed frames per kind, reused renderer")
    ap.add_argument("--per-frame", type=int, default=4, help="timed frames per kind, renderer per frame")
    ap.add_argument("--memory-frames", type=int, default=1000)
    args = ap.parse_args()
    load0 = os.getloadavg()[0]
    rng = np.random.default_rng(0)
    meshes = scene_meshes()
    names = list(meshes)
    print(f"scene: {len(names)} objects ({', '.join(names)}), "
          f"{sum(len(m.faces) for m in meshes.values())} triangles, {CAMERA.width}x{CAMERA.height}; {platform.node()}")

    t0 = time.perf_counter()
    renderer = Renderer(meshes)
    print(f"renderer creation with upload: {time.perf_counter() - t0:.2f} s (platform {renderer.platform})")
    reused = {name: time_reused(renderer, names, rng, args.frames, kind) for name, kind in KINDS.items()}

    # memory: 1,000 frames, cycling kinds and scene sizes
    kinds = list(KINDS.values())
    for i in range(20):  # warm up every kind and pool size first
        renderer.render(CAMERA, random_scene(names, rng, 3 + i % 4), **kinds[i % 4])
    rss = [(0, rss_mib())]
    t0 = time.perf_counter()
    for i in range(1, args.memory_frames + 1):
        renderer.render(CAMERA, random_scene(names, rng, 3 + i % 4), **kinds[i % 4])
        if i % 250 == 0 or i == args.memory_frames:
            rss.append((i, rss_mib()))
    mem_s = time.perf_counter() - t0
    renderer.close()

    per_frame = {name: time_per_frame(meshes, names, rng, args.per_frame, kind) for name, kind in KINDS.items()}
    culling = {False: [], True: []}  # label-only, alternating fresh renderers without and with culling
    for cull in (False, True, False, True):
        with Renderer(meshes, cull_back_faces=cull) as r:
            culling[cull].append(time_reused(r, names, rng, args.frames, KINDS["label-only"]))
    culled_fps, unculled_fps = np.mean(culling[True]), np.mean(culling[False])

    print(f"\n{'render':<14} {'reused fps':>11} {'ms/frame':>9} {'per-frame fps':>14} {'ratio':>7}")
    for name in KINDS:
        print(f"{name:<14} {reused[name]:>11.1f} {1000 / reused[name]:>9.1f} {per_frame[name]:>14.2f} "
              f"{reused[name] / per_frame[name]:>6.0f}x")
    print(f"label-only, back-face culling on vs off (default), alternated: {culled_fps:.1f} vs {unculled_fps:.1f} fps "
          f"({culled_fps / unculled_fps:.2f}x)")
    print(f"\nRSS over {args.memory_frames} frames ({args.memory_frames / mem_s:.1f} fps, all kinds, 3-6 objects): "
          + ", ".join(f"{i}: {m:.1f} MiB" for i, m in rss))
    print(f"RSS start {rss[0][1]:.1f} MiB, end {rss[-1][1]:.1f} MiB, change {rss[-1][1] - rss[0][1]:+.1f} MiB")
    print(f"load average at start {load0:.1f}, at end {os.getloadavg()[0]:.1f} ({time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())})")


if __name__ == "__main__":
    main()
