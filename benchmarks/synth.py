"""Benchmark `ycbv synth`: end to end against the one-pass render bound and the old two-pass bound, in one run.

  python benchmarks/synth.py [--frames 200] [--e2e-frames 400] [--workers 2] [--memory-frames 2000]
  python benchmarks/synth.py --baseline-root DIR [--rounds 2] [--e2e-frames 400] [--cpu-frames N]
                                                          (DIR: git worktree add DIR REV)

All at 640 x 480 (YCB-Video's camera), 5-8 procedural proxy objects and up to 5 distractors on a table.

1. bounds: each of W spawned workers draws its share of --frames scenes first (untimed), then renders them
   (``SceneRenderer.render_scene``: render, background, annotation) as fast as it can, once with
   shading "phong" (one pass: every output from one draw) and once with "pbr" (the old two passes:
   pyrender's 4x multisampled PBR colour, then the geometric pass); frames/s over all workers, same scenes,
   and the rate of the Renderer.render calls alone (summed over the workers).
2. end to end: `run_synth` makes --e2e-frames frames with W workers (scene sampling with collision checks,
   one-pass rendering, background, PNG/MAT writing), timed from the first finished frame to the last
   (steady; worker start-up excluded) and in total.
3. one process, --memory-frames frames made and written (always to the same file names, so the disk use
   stays flat): CPU time per frame of each stage (scene sampling, rendering with compositing, writing;
   ``time.process_time`` counts llvmpipe's threads too; one raster thread, as run_synth's workers have when
   they fill the cores), and RSS every 100 frames (flat = no leak). The CPU
   per frame gives the rate an idle machine with C cores could reach at most: C / CPU-seconds per frame.

With --baseline-root it also names the colour PNG writer each tree used (numba's png_writer or cv2).

Prints each figure and the ratios end to end / old bound (goal >= 2) and end to end frames/s (goal >= 15).
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")


def rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS"):
                return int(line.split()[1]) / 1024
    raise RuntimeError("no VmRSS in /proc/self/status")


def as_a_worker() -> None:
    """The library threads run_synth's workers take on a machine they fill: the tree's own setting
    (synth.run.one_thread_each: one llvmpipe raster thread, one open3d thread) where it has one, else one
    llvmpipe raster thread (what the workers of trees before it set)."""
    try:
        from synth.run import one_thread_each
    except ImportError:
        os.environ.setdefault("LP_NUM_THREADS", "1")
        return
    one_thread_each()


def _frame_config(shading: str):
    from synth.compose import FrameConfig
    from ycbvideo.geometry.camera import YCBV_CAMERA_UW

    return FrameConfig(YCBV_CAMERA_UW, shading=shading)


def _bound_worker(models_dir: str, cache: str, seeds: list[int], shading: str, workers: int, start, out_q) -> None:
    import numpy as np

    if workers >= (os.cpu_count() or 1):  # the threads run_synth's workers have
        as_a_worker()

    from synth.compose import SceneRenderer
    from ycbvideo.models.model_set import ModelSet

    sr = SceneRenderer(ModelSet.load(models_dir), _frame_config(shading), cache_dir=cache)
    scenes = [sr.scene(s) for s in seeds]
    sr.warm_up()
    sr.render_scene(scenes[0], np.random.default_rng(1), noise=False)  # first-use uploads
    rng = np.random.default_rng(0)
    in_renderer = [0.0]
    render = sr.renderer.render

    def timed_render(*a, **k):  # the Renderer.render calls alone, without compositing and annotation
        t = time.perf_counter()
        out = render(*a, **k)
        in_renderer[0] += time.perf_counter() - t
        return out

    sr.renderer.render = timed_render
    start.wait()
    t0 = time.perf_counter()
    for sc in scenes:
        sr.render_scene(sc, rng, noise=False)
    out_q.put((time.perf_counter() - t0, len(scenes) / in_renderer[0]))
    sr.close()


def bound_fps(models_dir: str, cache: str, n: int, workers: int, shading: str) -> tuple[float, float]:
    """(frames/s of ``workers`` processes making the frames of the same ``n`` scenes, drawn beforehand;
    frames/s of their Renderer.render calls alone, summed over the workers)."""
    from synth.compose import frame_seed

    ctx = mp.get_context("spawn")
    start = ctx.Barrier(workers + 1)
    q = ctx.Queue()
    seeds = [frame_seed(0, i) for i in range(n)]
    procs = [ctx.Process(target=_bound_worker, args=(models_dir, cache, seeds[w::workers], shading, workers, start, q))
             for w in range(workers)]
    for p in procs:
        p.start()
    start.wait()
    t0 = time.perf_counter()
    renderer_alone = sum(q.get()[1] for _ in procs)
    wall = time.perf_counter() - t0
    for p in procs:
        p.join()
    return n / wall, renderer_alone


def end_to_end(models_dir: str, n: int, workers: int, out: str) -> tuple[float, float]:
    """(steady frames/s from the first finished frame to the last, frames/s including start-up)."""
    from synth.run import SynthConfig, done_indices, run_synth

    cfg = SynthConfig(n=n, out=out, frame=_frame_config("phong"), models=models_dir, seed=0, workers=workers)
    first: dict[str, float] = {}

    def watch() -> None:
        while not done_indices(out):
            time.sleep(0.01)
        first["t"] = time.perf_counter()

    t0 = time.perf_counter()
    th = threading.Thread(target=watch, daemon=True)
    th.start()
    run_synth(cfg, progress=False)
    t1 = time.perf_counter()
    th.join(timeout=1)
    return (n - 1) / (t1 - first.get("t", t0)), n / (t1 - t0)


def end_to_end_in(root: str | None, models_dir: str, n: int, workers: int, out: str) -> tuple[float, float]:
    """``end_to_end`` in the checkout ``root`` (None: this tree): :func:`in_tree`."""
    return tuple(in_tree(root, f"end_to_end({models_dir!r}, {n}, {workers}, {out!r})"))


def same_frames(a: str, b: str) -> tuple[int, list[str], dict[str, list[int]]]:
    """(frames compared, the files that differ, {file suffix: [bytes in a, bytes in b] summed}) between two
    synth outputs: PNGs pixel for pixel (decoded: the encoder's settings may differ) and box.txt byte for
    byte; meta.mat field by field (names, dtypes, values: its header holds a creation time)."""
    import cv2
    import numpy as np
    from scipy.io import loadmat

    differ, keys = [], sorted(p.name[:6] for p in (Path(a) / "data_syn").glob("*-meta.mat"))
    sizes = {s: [0, 0] for s in ("color.png", "depth.png", "label.png", "box.txt", "meta.mat")}
    for k in keys:
        pa, pb = Path(a) / "data_syn" / k, Path(b) / "data_syn" / k
        for s in sizes:
            sizes[s][0] += Path(f"{pa}-{s}").stat().st_size
            sizes[s][1] += Path(f"{pb}-{s}").stat().st_size
        for s in ("color.png", "depth.png", "label.png"):
            ia, ib = (cv2.imread(f"{p}-{s}", cv2.IMREAD_UNCHANGED) for p in (pa, pb))
            if ia is None or ib is None or ia.dtype != ib.dtype or not np.array_equal(ia, ib):
                differ.append(f"{k}-{s}")
        if Path(f"{pa}-box.txt").read_bytes() != Path(f"{pb}-box.txt").read_bytes():
            differ.append(f"{k}-box.txt")
        ma, mb = loadmat(f"{pa}-meta.mat"), loadmat(f"{pb}-meta.mat")
        fields = {f for f in ma if not f.startswith("__")}
        if fields != {f for f in mb if not f.startswith("__")} or any(
                ma[f].dtype != mb[f].dtype or not np.array_equal(ma[f], mb[f]) for f in fields):
            differ.append(f"{k}-meta.mat")
    return len(keys), differ, sizes


#: the stages of cpu_split, in the order they run for a frame (write_frame's files last)
STAGES = ("scene sampling", "render", "compositing", "color.png", "depth.png", "label.png", "box.txt", "meta.mat")


def cpu_split(models_dir: str, cache: str, n: int, vertmap: bool = False) -> dict[str, float]:
    """CPU ms per frame of each of STAGES over ``n`` frames made and written by one process (as one of
    run_synth's workers on a machine they fill: as_a_worker), after 5 untimed frames.
    "render" is the Renderer.render call (llvmpipe's threads included: time.process_time), "compositing"
    the rest of render_scene (background, annotation); each file's writer is timed in write_frame, its
    checks and conversions with it (depth.png: what write_frame spends beyond the other four)."""
    import numpy as np

    import ycbvideo.formats.native as native
    from synth.compose import FrameConfig, SceneRenderer, frame_seed
    from ycbvideo.geometry.camera import YCBV_CAMERA_UW
    from ycbvideo.models.model_set import ModelSet

    as_a_worker()
    sr = SceneRenderer(ModelSet.load(models_dir), FrameConfig(YCBV_CAMERA_UW, vertmap=vertmap), cache_dir=cache)
    sr.warm_up()
    cpu = dict.fromkeys(STAGES + ("write_frame", "render_scene"), 0.0)

    def timed(fn, key):
        def run(*a, **k):
            t = time.process_time()
            try:
                return fn(*a, **k)
            finally:
                cpu[key] += time.process_time() - t
        return run

    sr.renderer.render = timed(sr.renderer.render, "render")
    for fn, key in (("write_color", "color.png"), ("write_label", "label.png"), ("write_boxes", "box.txt"),
                    ("write_meta", "meta.mat")):
        setattr(native, fn, timed(getattr(native, fn), key))  # write_frame looks them up in its module
    with tempfile.TemporaryDirectory() as tmp:
        prefix = Path(tmp) / "data_syn" / "000000"
        for i in range(n + 5):
            if i == 5:
                cpu = dict.fromkeys(cpu, 0.0)
            seed = frame_seed(1, i)
            scene = timed(sr.scene, "scene sampling")(seed)
            frame = timed(sr.render_scene, "render_scene")(scene, np.random.default_rng([seed, 1]))
            timed(native.write_frame, "write_frame")(prefix, frame)
    sr.close()
    cpu["compositing"] = cpu.pop("render_scene") - cpu["render"]
    cpu["depth.png"] = cpu.pop("write_frame") - sum(cpu[k] for k in ("color.png", "label.png", "box.txt", "meta.mat"))
    return {k: 1000 * v / n for k, v in cpu.items()}


def colour_writer() -> str:
    """Which writer ``write_color`` uses in this interpreter's tree: numba's png_writer, or OpenCV's."""
    try:
        from ycbvideo.formats import png_writer
    except ImportError:  # a tree from before png_writer
        return "cv2"
    return "png_writer (numba)" if png_writer.available() else "cv2"


def in_tree(root: str | None, call: str):
    """The JSON result of ``call`` (an expression over this script's functions, e.g. "cpu_split(...)") in a
    fresh interpreter with the checkout ``root`` first on its path (None: this tree), so that a baseline
    revision's synth/ and ycbvideo/ do the work."""
    import json
    import subprocess

    tree = str(Path(root or Path(__file__).resolve().parents[1]).resolve())
    # the tree goes first after run_path, which puts this script's own checkout first (before 2026-12-23 the
    # "baseline" ran this tree's code); the answer names the synth package that did the work
    code = (f"import sys, json, runpy; m = runpy.run_path({str(Path(__file__).resolve())!r}, run_name='bench'); "
            f"sys.path.insert(0, {tree!r}); out = eval({call!r}, m); import synth; "
            f"print(json.dumps([out, synth.__file__]))")
    res = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True, cwd="/")
    out, used = json.loads(res.stdout.strip().splitlines()[-1])
    if not Path(used).resolve().is_relative_to(tree):
        raise RuntimeError(f"the run for {tree} imported {used}")
    return out


def one_process(models_dir: str, cache: str, n: int, out: str) -> dict:
    """CPU seconds per frame of each stage and RSS (MB) every 100 frames, over ``n`` frames made and written."""
    import numpy as np

    from synth.compose import SceneRenderer, frame_seed
    from ycbvideo.formats.native import write_frame
    from ycbvideo.models.model_set import ModelSet

    as_a_worker()  # as each of run_synth's workers on a machine they fill
    sr = SceneRenderer(ModelSet.load(models_dir), _frame_config("phong"), cache_dir=cache)
    sr.warm_up()
    cpu = {"scene": 0.0, "render": 0.0, "write": 0.0}
    rss = []
    prefix = Path(out) / "data_syn" / "000000"
    skip = min(20, n // 10)  # first frames: lazy surface samples and uploads
    for i in range(n):
        seed = frame_seed(1, i)
        c0 = time.process_time()
        scene = sr.scene(seed)
        c1 = time.process_time()
        frame = sr.render_scene(scene, np.random.default_rng([seed, 1]))
        c2 = time.process_time()
        write_frame(prefix, frame)
        c3 = time.process_time()
        if i >= skip:
            cpu["scene"] += c1 - c0
            cpu["render"] += c2 - c1
            cpu["write"] += c3 - c2
        if (i + 1) % 100 == 0:
            rss.append(rss_mb())
    sr.close()
    return {"cpu": {k: v / (n - skip) for k, v in cpu.items()}, "rss": rss}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=200, help="scenes rendered by each bound")
    ap.add_argument("--e2e-frames", type=int, default=400, help="frames made end to end")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--memory-frames", type=int, default=2000, help="frames of the one-process run (0: skip)")
    ap.add_argument("--baseline-root", default=None,
                    help="a checkout of the previous revision (git worktree add DIR REV): only the end-to-end run, "
                         "this tree and DIR in turns (--rounds each), and their frames compared")
    ap.add_argument("--rounds", type=int, default=2, help="end-to-end runs of each tree with --baseline-root")
    ap.add_argument("--cpu-frames", type=int, default=0,
                    help="with --baseline-root: also the CPU per frame of each stage and file (cpu_split) in one "
                         "process, this many frames, each tree --rounds times in turns")
    args = ap.parse_args()
    from synth.compose import warm_caches
    from ycbvideo.models.model_set import ModelSet
    from ycbvideo.models.proxies import make_proxies

    with tempfile.TemporaryDirectory() as tmp:
        models_dir, cache = str(Path(tmp) / "models"), str(Path(tmp) / "cache")
        make_proxies(models_dir)
        warm_caches(ModelSet.load(models_dir), _frame_config("phong"), cache)
        print(f"workers {args.workers}, 640x480, 5-8 proxy objects, up to 5 distractors, a table; cores {os.cpu_count()}, "
              f"load average at start {os.getloadavg()[0]:.1f}")
        if args.baseline_root:
            rates: dict[str, list] = {"now": [], "baseline": []}
            for r in range(args.rounds):
                for name, root in (("now", None), ("baseline", args.baseline_root)):
                    out = str(Path(tmp) / f"{name}{r}")
                    rates[name].append(end_to_end_in(root, models_dir, args.e2e_frames, args.workers, out))
            for name in rates:
                steady = [x[0] for x in rates[name]]
                print(f"end to end, {name:8s} steady {', '.join(f'{x:.2f}' for x in steady)} frames/s "
                      f"({args.e2e_frames} frames each)")
            n, differ, sizes = same_frames(str(Path(tmp) / "now0"), str(Path(tmp) / "baseline0"))
            print(f"frames compared with the baseline's: {n}, files that differ: {len(differ)} {differ[:5]} (PNGs pixel "
                  "for pixel, box.txt byte for byte, meta.mat field by field)")
            print(f"colour PNG writer, this tree / baseline: {in_tree(None, 'colour_writer()')} / "
                  f"{in_tree(args.baseline_root, 'colour_writer()')}")
            print("kB per frame, this tree / baseline: " + ", ".join(
                f"{s} {a / n / 1000:.1f} / {b / n / 1000:.1f}" for s, (a, b) in sizes.items()))
            if args.cpu_frames:
                split = {"now": [], "baseline": []}
                for r in range(args.rounds):
                    for name, root in (("now", None), ("baseline", args.baseline_root)):
                        split[name].append(in_tree(root, f"cpu_split({models_dir!r}, {cache!r}, {args.cpu_frames})"))
                print(f"one process, CPU ms per frame ({args.cpu_frames} frames, {args.rounds} rounds in turns; "
                      "this tree / baseline, mean of the rounds):")
                for k in STAGES:
                    a, b = (sum(x[k] for x in split[name]) / args.rounds for name in ("now", "baseline"))
                    print(f"  {k:15s} {a:6.1f} / {b:6.1f}")
                a, b = (sum(sum(x.values()) for x in split[name]) / args.rounds for name in ("now", "baseline"))
                print(f"  {'total':15s} {a:6.1f} / {b:6.1f}   (at most {1000 * (os.cpu_count() or 1) / a:.1f} / "
                      f"{1000 * (os.cpu_count() or 1) / b:.1f} frames/s on {os.cpu_count()} idle cores)")
            print(f"load average at the end {os.getloadavg()[0]:.1f}")
            return
        one, one_alone = bound_fps(models_dir, cache, args.frames, args.workers, "phong")
        two, two_alone = bound_fps(models_dir, cache, args.frames, args.workers, "pbr")
        print(f"one-pass render bound (phong)   {one:6.2f} frames/s   ({args.frames} scenes; the renderer calls alone "
              f"{one_alone:.2f})")
        print(f"two-pass render bound (pbr, old) {two:5.2f} frames/s   (the renderer calls alone {two_alone:.2f});"
              f" one-pass / two-pass {one / two:.2f}")
        steady, total = end_to_end(models_dir, args.e2e_frames, args.workers, str(Path(tmp) / "out"))
        print(f"end to end (steady)             {steady:6.2f} frames/s   ({args.e2e_frames} frames)   "
              f"/ one-pass bound {steady / one:.2f}   / old bound {steady / two:.2f} (goal >= 2)")
        print(f"end to end (with start-up)      {total:6.2f} frames/s")
        print(f"80,000 frames at the steady rate: {80000 / steady / 60:.0f} min (goal: under 90; 15 frames/s)")
        print(f"load average at the end {os.getloadavg()[0]:.1f}")
        if args.memory_frames:
            res = one_process(models_dir, cache, args.memory_frames, str(Path(tmp) / "mem"))
            c = res["cpu"]
            per = sum(c.values())
            print(f"one process, {args.memory_frames} frames: CPU per frame {1000 * per:.0f} ms (scene sampling "
                  f"{1000 * c['scene']:.0f}, render + compositing {1000 * c['render']:.0f}, writing {1000 * c['write']:.0f}); "
                  f"at most {os.cpu_count() / per:.1f} frames/s on {os.cpu_count()} idle cores")
            rss = res["rss"]
            if rss:
                print(f"memory: RSS {rss[0]:.0f} MB after 100 frames, {max(rss):.0f} MB at most, {rss[-1]:.0f} MB "
                      f"after {args.memory_frames} (every 100: {', '.join(f'{r:.0f}' for r in rss)})")


if __name__ == "__main__":
    main()
