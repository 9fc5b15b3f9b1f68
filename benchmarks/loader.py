"""Benchmark the loader: frames/s into training batches from the PNG layout and from `ycbv pack` shards.

  python benchmarks/loader.py [--frames 300] [--workers 0 2] [--batch 8] [--repeats 2] [--work DIR]

1. Writes --frames 640 x 480 frames in the YCB-Video layout with ycbvideo.formats.native.write_frame, 80 %
   in real videos of 100 frames and 20 % in data_syn: each is the real sample frame (data/0000/000001, or
   data_syn/000000 with its RGBA background) rolled by a random offset, so colour, depth and label compress
   like real data (without the sample: smooth random images with noise). No vertmap (the pack's default).
2. Packs them with `ycbv pack --frames-per-shard 50 --workers 2` (gzip, lzf and uncompressed), timing it and comparing sizes.
3. Times one pass over all frames with a torch DataLoader (batch --batch, 0 and 2 workers) over
   - a minimal Dataset: Frame records through the index, rgb/depth/label stacked into tensors;
   - posecnn.dataset.PoseCNNDataset (no augmentation, CPU network size) where posecnn is present, on
     --posecnn-frames of the frames (it is slow: its targets, not the reading, dominate),
   the index coming from ycbvideo.formats.open.open_dataset(path) either way. Frames/s is the best of
   --repeats passes; all files are read once before timing, so both layouts come from the page cache:
   this measures decoding, not disk or network file system latency (where the PNG layout's 5 files a
   frame cost more still).
Prints a table (and Markdown rows) with the shards' speed-up over PNG at each setting.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

REPO = Path(__file__).resolve().parents[1]
SAMPLE = REPO.parent / "shared" / "data" / "ycbv_sample"
FRAMES_PER_VIDEO = 100


def source_frames():
    """(real, syn) template Frames of 640 x 480: the sample's, or smooth random ones."""
    from ycbvideo.formats.index import DatasetIndex

    if (SAMPLE / "data").is_dir() and (SAMPLE / "data_syn").is_dir():
        index = DatasetIndex(SAMPLE)
        return index.read("0000/000001", vertmap=False), index.read("data_syn/000000", vertmap=False)
    import cv2

    from ycbvideo.formats.frame import Frame

    rng = np.random.default_rng(0)

    def smooth(shape, lo, hi):
        small = rng.uniform(lo, hi, size=(12, 16, *shape[2:])).astype(np.float32)
        return cv2.resize(small, (640, 480), interpolation=cv2.INTER_CUBIC).reshape(shape)

    rgb = np.clip(smooth((480, 640, 3), 0, 255) + rng.normal(0, 3, (480, 640, 3)), 0, 255).astype(np.uint8)
    depth = np.clip(smooth((480, 640), 0.5, 2.0), 0, 6).astype(np.float32)
    label = (smooth((480, 640), 0, 4).astype(np.uint8))
    K = np.array([[1066.778, 0, 312.9869], [0, 1067.487, 241.3109], [0, 0, 1]])
    real = Frame(rgb=rgb, depth=depth, label=label, K=K, T_cam_from_world=np.eye(4))
    syn = Frame(rgb=rgb, depth=depth, label=label, K=K, background_mask=label == 0)
    return real, syn


def write_root(root: Path, n: int) -> list[str]:
    """``n`` frames in root/data/NNNN and root/data_syn, each a rolled copy of a template frame."""
    from dataclasses import replace

    from ycbvideo.formats.native import write_frame

    real, syn = source_frames()
    rng = np.random.default_rng(1)
    n_real = int(round(0.8 * n))
    keys = [f"{i // FRAMES_PER_VIDEO:04d}/{i % FRAMES_PER_VIDEO + 1:06d}" for i in range(n_real)]
    keys += [f"data_syn/{i:06d}" for i in range(n - n_real)]
    for key in keys:
        t = syn if key.startswith("data_syn") else real
        dy, dx = int(rng.integers(0, 480)), int(rng.integers(0, 640))

        def roll(a):
            return None if a is None else np.roll(a, (dy, dx), axis=(0, 1))

        f = replace(t, rgb=roll(t.rgb), depth=roll(t.depth), label=roll(t.label), background_mask=roll(t.background_mask),
                    key=key)
        write_frame(root / ("" if key.startswith("data_syn") else "data") / key, f)
    return keys


def folder_bytes(path: Path) -> int:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file() and not p.is_symlink())


def read_all(path: Path) -> None:
    """Read every file once (page cache), so that neither layout pays for the first read."""
    for p in path.rglob("*"):
        if p.is_file():
            p.read_bytes()


def minimal_dataset(index, keys):
    import torch

    class Frames(torch.utils.data.Dataset):
        """Frame records through the index, as tensors: rgb (3, H, W) uint8, depth (H, W) float32, label (H, W)
        uint8 (as stored: a quarter of the bytes through the workers' queues of int64)."""

        def __len__(self):
            return len(keys)

        def __getitem__(self, i):
            f = index.read(keys[i], vertmap=False)
            return {"rgb": torch.from_numpy(f.rgb).permute(2, 0, 1), "depth": torch.from_numpy(f.depth),
                    "label": torch.from_numpy(f.label)}

    return Frames()


def posecnn_dataset(index, keys):
    from posecnn.dataset import DataConfig, PoseCNNDataset
    from posecnn.network import NetworkConfig
    from ycbvideo.models.model_set import ModelSet

    models = ModelSet.load(index.models_dir) if index.models_dir.is_dir() else None
    return PoseCNNDataset(index, keys, models, NetworkConfig.cpu(), DataConfig(augment=False))


def frames_per_second(dataset, workers: int, batch: int, repeats: int) -> float:
    import torch

    best = float("inf")
    for _ in range(repeats):
        loader = torch.utils.data.DataLoader(dataset, batch_size=batch, shuffle=False, num_workers=workers,
                                             multiprocessing_context="fork" if workers else None)
        t0 = time.perf_counter()
        n = sum(len(b["index"] if "index" in b else b["rgb"]) for b in loader)
        best = min(best, time.perf_counter() - t0)
    return n / best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--workers", type=int, nargs="+", default=[0, 2])
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--posecnn-frames", type=int, default=120, help="frames timed through PoseCNNDataset (slow)")
    ap.add_argument("--work", type=Path, help="working folder (default: a temporary one, removed)")
    args = ap.parse_args()

    import torch

    from ycbvideo.formats.open import open_dataset
    from ycbvideo.formats.packed.writer import PackConfig, pack_dataset

    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory(dir=args.work) as tmp:
        work = Path(tmp)
        root = work / "root"
        t0 = time.perf_counter()
        keys = write_root(root, args.frames)
        if (SAMPLE / "models").is_dir():
            (root / "models").symlink_to(SAMPLE / "models")
        print(f"{datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC, load average {os.getloadavg()[0]:.1f}, "
              f"{os.cpu_count()} CPUs, torch {torch.__version__}")
        print(f"wrote {len(keys)} PNG frames (640 x 480) in {time.perf_counter() - t0:.1f} s: "
              f"{folder_bytes(root) / 2**20:.0f} MiB")
        layouts = {"png": root}
        for compression in ("gzip", "lzf", "none"):
            out = work / f"pack-{compression}"
            t0 = time.perf_counter()
            pack_dataset(PackConfig(root, out, frames_per_shard=50, compression=compression, workers=2), progress=False)
            dt = time.perf_counter() - t0
            print(f"pack {compression} (50 frames a shard, 2 workers): {len(keys) / dt:.1f} frames/s, {folder_bytes(out) / 2**20:.0f} MiB "
                  f"({folder_bytes(out) / folder_bytes(root):.2f} x PNG)")
            layouts[compression] = out
        for path in layouts.values():
            read_all(path)

        datasets = {"minimal": (minimal_dataset, keys)}
        if (REPO / "posecnn" / "dataset.py").is_file():
            # the same share of real and synthetic frames
            step = max(1, len(keys) // args.posecnn_frames)
            datasets["posecnn"] = (posecnn_dataset, keys[::step][: args.posecnn_frames])
        rows = []
        for name, (make, ks) in datasets.items():
            for workers in args.workers:
                fps = {}
                for layout, path in layouts.items():
                    index = open_dataset(path)
                    fps[layout] = frames_per_second(make(index, ks), workers, args.batch, args.repeats)
                rows.append((name, workers, fps))
                print(f"{name:8s} workers={workers}: " + ", ".join(f"{k} {v:6.1f} frames/s" for k, v in fps.items())
                      + "; " + ", ".join(f"{k}/png {fps[k] / fps['png']:.2f}x" for k in fps if k != "png"), flush=True)
        shards = [k for k in layouts if k != "png"]
        print("\n| dataset | workers | PNG frames/s | " + " | ".join(f"{k} shards" for k in shards) + " | "
              + " | ".join(f"{k} / PNG" for k in shards) + " |")
        print("|---|---:|" + "---:|" * (1 + 2 * len(shards)))
        for name, workers, fps in rows:
            print(f"| {name} | {workers} | {fps['png']:.1f} | " + " | ".join(f"{fps[k]:.1f}" for k in shards) + " | "
                  + " | ".join(f"{fps[k] / fps['png']:.2f}x" for k in shards) + " |")


if __name__ == "__main__":
    main()
