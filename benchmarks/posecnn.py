"""Benchmark: PoseCNN's Hough voting, training steps and inference, on this machine's CPU (or a GPU).

- Hough voting (posecnn.hough.hough_voting) on a 640 x 480 frame with all 21 classes (random discs,
  ideal directions and depths, 2 degrees of direction noise): ms per frame, against a baseline in the
  same run that scores every 4 x 4 cell of the image by counting the (same subsample of) class pixels
  whose direction points at it within the same cosine (the "score a grid of candidates" alternative,
  vectorised, chunked; its centres stay cell centres), and both methods' centre errors.
- Training iterations/s (forward, losses, backward, SGD step; batch 2, ground-truth boxes) and inference
  frames/s (network + Hough voting + rotation, batch 1) of the CPU configuration and the paper's
  configuration, on random images and targets at each configuration's input size (the network's random
  weights seeded: the same draw every run). The ratio is CPU configuration / paper configuration.

With ``--baseline REV`` the Hough timing runs that revision's posecnn/hough.py beside this tree's, in turns,
and says whether the detections are identical; the inference timing runs, in turns, this tree's inference,
the same with REV's Hough voting, and REV's whole inference (its posecnn package: its network with the same
weights, its run_network), and compares their labels, detections and quaternions. ``--checkpoint PT --data
ROOT`` first times a trained network's inference as ``ycbv predict`` runs it on ROOT's first frames (with
``--baseline``, REV's too, in turns). ``--skip-grid`` leaves out the grid baseline (about 30 s on 2 cores).

Run: python benchmarks/posecnn.py [--repeats 5] [--iters 3] [--skip-paper] [--device cpu] [--threads N]
     [--baseline REV] [--hough-only] [--skip-grid] [--checkpoint PT --data ROOT [--frames 20]]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

# this file is named like the package it measures: keep its own folder off the import path
_HERE = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _HERE]
sys.path.insert(0, str(_HERE.parent))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from posecnn.hough import HoughConfig, hough_voting  # noqa: E402
from posecnn.losses import posecnn_losses  # noqa: E402
from posecnn.network import NetworkConfig, PoseCNN  # noqa: E402
from posecnn.predict import run_network  # noqa: E402

H, W, N_CLASSES = 480, 640, 22
K = np.array([[1066.778, 0.0, 312.9869], [0.0, 1067.487, 241.3109], [0.0, 0.0, 1.0]])


def hough_frame(rng: np.random.Generator) -> tuple[torch.Tensor, torch.Tensor, np.ndarray]:
    """(label, centre map, true centres (21, 2)): 21 discs of radius 25-70 px, later ones on top."""
    label = np.zeros((H, W), np.int64)
    center = np.zeros((3 * N_CLASSES, H, W), np.float32)
    vv, uu = np.mgrid[0:H, 0:W]
    truth = np.zeros((21, 2))
    for c in range(1, 22):
        cu, cv, r = rng.uniform(60, W - 60), rng.uniform(60, H - 60), rng.uniform(25, 70)
        m = (uu - cu) ** 2 + (vv - cv) ** 2 < r * r
        ang = np.arctan2(cv - vv[m], cu - uu[m]) + np.radians(rng.normal(0, 2.0, m.sum()))
        label[m] = c
        center[3 * c, m], center[3 * c + 1, m], center[3 * c + 2, m] = np.cos(ang), np.sin(ang), rng.uniform(0.5, 1.5)
        truth[c - 1] = (cu, cv)
    return torch.from_numpy(label), torch.from_numpy(center), truth


@torch.no_grad()
def grid_baseline(label: torch.Tensor, center: torch.Tensor, cell: int, cos: float, voters: int) -> dict[int, np.ndarray]:
    """Best cell centre per class, scoring every cell by the (at most ``voters``, evenly spread) class
    pixels whose direction points at it within ``cos`` (chunked)."""
    gv, gu = torch.meshgrid(torch.arange(cell / 2 - 0.5, H, cell), torch.arange(cell / 2 - 0.5, W, cell), indexing="ij")
    cand = torch.stack([gu.reshape(-1), gv.reshape(-1)], 1)  # (C, 2)
    out = {}
    for c in torch.unique(label).tolist():
        if c == 0:
            continue
        v, u = torch.nonzero(label == c, as_tuple=True)
        pick = torch.linspace(0, len(v) - 1, min(len(v), voters)).round().long()
        v, u = v[pick], u[pick]
        p = torch.stack([u, v], 1).float()
        n = center[3 * c: 3 * c + 2, v, u].T
        n = n / n.norm(dim=1, keepdim=True).clamp_min(1e-6)
        score = torch.zeros(len(cand))
        for s in range(0, len(p), 512):
            d = cand[:, None, :] - p[None, s: s + 512]  # (C, P, 2)
            cs = (d * n[None, s: s + 512]).sum(2) / d.norm(dim=2).clamp_min(1e-6)
            score += (cs > cos).sum(1)
        out[c] = cand[int(score.argmax())].numpy()
    return out


def baseline_posecnn(rev: str, into: Path):
    """The package posecnn/ of git revision ``rev``, imported as ``baseline_posecnn`` beside the working
    tree's (its own modules relative to it; ycbvideo the working tree's), with ``REVISION`` set."""
    import importlib
    import subprocess
    import tarfile

    archive = subprocess.run(["git", "-C", str(_HERE.parent), "archive", rev, "posecnn"], check=True,
                             capture_output=True).stdout
    with tarfile.open(fileobj=__import__("io").BytesIO(archive)) as tar:
        tar.extractall(into, filter="data")
    (into / "posecnn").rename(into / "baseline_posecnn")
    sys.path.insert(0, str(into))
    try:
        package = importlib.import_module("baseline_posecnn")
        for name in ("hough", "network", "predict"):
            importlib.import_module(f"baseline_posecnn.{name}")
    finally:
        sys.path.remove(str(into))
    package.REVISION = rev
    return package


def time_alternating(calls: dict, repeats: int) -> dict[str, tuple[float, object, float]]:
    """{name: (median seconds, last result, median CPU seconds of this process)} of each no-argument call,
    run in turns ``repeats`` times (after one warm-up each), so that the machine's load falls on all of
    them alike (the CPU time is the steadier figure on a shared machine)."""
    times: dict[str, list[tuple[float, float]]] = {name: [] for name in calls}
    out = {name: f() for name, f in calls.items()}
    for _ in range(repeats):
        for name, f in calls.items():
            t, c = time.perf_counter(), time.process_time()
            out[name] = f()
            times[name].append((time.perf_counter() - t, time.process_time() - c))
    return {name: (float(np.median([w for w, _ in times[name]])), out[name],
                   float(np.median([c for _, c in times[name]]))) for name in calls}


def same_detections(a, b) -> tuple[bool, float]:
    """(every field equal, the largest centre difference in px; inf where the counts differ)."""
    same = len(a) == len(b) and all(torch.equal(getattr(a, f), getattr(b, f)) for f in a.__dataclass_fields__)
    shift = float((a.centers - b.centers).abs().max()) if len(a) == len(b) and len(a) else 0.0 if len(a) == len(b) else float("inf")
    return same, shift


def bench_hough(repeats: int, old, skip_grid: bool) -> None:
    """Hough voting on the 21-disc frame; ``old``: a baseline posecnn package or None."""
    rng = np.random.default_rng(0)
    label, center, truth = hough_frame(rng)
    cfg = HoughConfig()
    calls = {"now": lambda: hough_voting(label, center, K, cfg)}
    if old is not None:
        old_cfg = old.hough.HoughConfig()
        calls["baseline"] = lambda: old.hough.hough_voting(label, center, K, old_cfg)
    timed = time_alternating(calls, repeats)
    ms, det = 1000 * timed["now"][0], timed["now"][1]
    if old is not None:
        old_ms = 1000 * timed["baseline"][0]
        same, shift = same_detections(det, timed["baseline"][1])
        old_cpu, cpu = 1000 * timed["baseline"][2], 1000 * timed["now"][2]
        print(f"  posecnn.hough at {old.REVISION} (same run, alternating): {old_ms:.1f} ms/frame; this tree {ms:.1f} ms/frame "
              f"({old_ms / ms:.2f}x); CPU {old_cpu:.1f} and {cpu:.1f} ms ({old_cpu / cpu:.2f}x); detections identical: "
              f"{same} (largest centre difference {shift:.3g} px)")
    visible = {c: int((label == c).sum()) for c in range(1, 22)}
    detectable = sum(v >= cfg.min_pixels for v in visible.values())
    found = {int(c): det.centers[k].numpy() for k, c in enumerate(det.class_ids)}
    err = [np.linalg.norm(found[c] - truth[c - 1]) for c in found]
    print(f"hough voting 640x480, {sum(v > 0 for v in visible.values())} classes visible, "
          f"{int((label > 0).sum())} labelled pixels, {detectable} classes with >= {cfg.min_pixels} pixels:")
    print(f"  ray voting (posecnn.hough): {ms:.1f} ms/frame (median of {repeats}); {len(det)} detections; "
          f"centre error median {np.median(err):.2f} px, max {np.max(err):.2f} px")
    if skip_grid:
        return
    t = time.perf_counter()
    base = grid_baseline(label, center, cfg.cell, cfg.inlier_cos, cfg.max_voting_pixels)
    base_ms = 1000 * (time.perf_counter() - t)
    base = {c: xy for c, xy in base.items() if visible[c] >= cfg.min_pixels}
    base_err = [np.linalg.norm(base[c] - truth[c - 1]) for c in base]
    print(f"  baseline, every 4x4 cell scored by the same {cfg.max_voting_pixels} voters per class: "
          f"{base_ms:.0f} ms/frame (1 run); "
          f"centre error median {np.median(base_err):.2f} px, max {np.max(base_err):.2f} px")
    print(f"  ratio baseline / ray voting: {base_ms / ms:.1f}x")


def random_batch(net: NetworkConfig, batch: int, device: str, rng: np.random.Generator) -> tuple:
    Hn, Wn, n = net.input_height, net.input_width, net.num_classes
    images = torch.randn(batch, 3, Hn, Wn, device=device)
    targets = {"label": torch.randint(0, n, (batch, Hn, Wn), device=device),
               "center_target": torch.randn(batch, 3 * n, Hn, Wn, device=device),
               "center_weight": (torch.rand(batch, 3 * n, Hn, Wn, device=device) > 0.9).float()}
    R = 5 * batch  # five objects per image
    b = torch.arange(batch, device=device).repeat_interleave(5)
    x1 = torch.from_numpy(rng.uniform(0, Wn * 0.6, R)).float()
    y1 = torch.from_numpy(rng.uniform(0, Hn * 0.6, R)).float()
    boxes = torch.stack([x1, y1, x1 + Wn * 0.3, y1 + Hn * 0.3], 1).to(device)
    cls = torch.randint(1, n, (R,), device=device)
    q = torch.nn.functional.normalize(torch.randn(R, 4, device=device), dim=1)
    pts = torch.randn(R, 500, 3, device=device) * 0.05
    return images, targets, b, boxes, cls, q, pts


def sync(device: str) -> None:
    if device.startswith("cuda"):
        torch.cuda.synchronize()


def bench_network(name: str, net: NetworkConfig, iters: int, device: str, old=None,
                  repeats: int = 3) -> tuple[float, float]:
    """Training it/s and inference frames/s of ``net``; with ``old`` (a baseline posecnn package) also the
    comparisons of ``compare_inference`` (``repeats`` turns; ``iters`` also sets the training steps taken
    before the inference, so the network's weights: keep it the same for figures to be compared)."""
    rng = np.random.default_rng(1)
    # the same random network and inputs every run: random weights label every class everywhere, and how
    # many instances Hough voting then searches (so the inference rate) depends on the draw
    torch.manual_seed(1)
    model = PoseCNN(net).to(device)
    opt = torch.optim.SGD(model.parameters(), lr=1e-4, momentum=0.9)
    images, targets, b, boxes, cls, q, pts = random_batch(net, 2, device, rng)

    def step() -> None:
        out = model(images, b, boxes, cls)
        loss = posecnn_losses(out, targets, cls, q, pts)["total"]
        opt.zero_grad()
        loss.backward()
        opt.step()

    model.train()
    step()  # warm-up
    sync(device)
    t = time.perf_counter()
    for _ in range(iters):
        step()
    sync(device)
    train_its = iters / (time.perf_counter() - t)
    model.eval()
    K_net = torch.tensor([[net.input_width * 1.67, 0, net.input_width / 2], [0, net.input_width * 1.67, net.input_height / 2],
                          [0, 0, 1]], device=device)
    one = images[:1]
    pred = run_network(model, one, K_net[None])
    sync(device)
    t = time.perf_counter()
    for _ in range(iters):
        pred = run_network(model, one, K_net[None])
    sync(device)
    fps = iters / (time.perf_counter() - t)
    classes = len(torch.unique(pred.detections.class_ids))
    if old is not None:
        compared = compare_inference(name, model, one, K_net[None], device, old, max(repeats, 3))
    params = sum(p.numel() for p in model.parameters())
    print(f"{name} configuration ({net.input_width}x{net.input_height}, width x{net.width_multiplier}, "
          f"fc {net.fc_width}, {params / 1e6:.1f} M parameters): training {train_its:.3f} it/s (batch 2), "
          f"inference {fps:.3f} frames/s (batch 1, random weights: {len(pred.detections)} detections of {classes} "
          f"classes)")
    if old is not None:
        print(compared)
    return train_its, fps


def compare_inference(name: str, model: PoseCNN, one: torch.Tensor, Ks: torch.Tensor, device: str, old,
                      repeats: int) -> str:
    """A line: the inference of ``model`` on the (1, 3, H, W) image ``one`` timed in turns (``repeats``
    times) as this tree runs it, with the Hough voting of ``old`` (a baseline posecnn package) on this tree's
    full dense outputs, and as ``old`` runs it whole (its network with the same weights, its run_network),
    with the network's dense part; the detections compared (this tree's and its with old's Hough voting,
    then the two trees')."""
    import posecnn.predict as predict

    old_model = old.network.PoseCNN(old.network.NetworkConfig.from_dict(model.config.to_dict())).to(device)
    old_model.load_state_dict(model.state_dict())
    old_model.eval()

    def synced(f):
        def call():
            out = f()
            sync(device)
            return out
        return call

    def with_hough(voting):
        """This tree's network (every centre channel: the baseline's Hough voting takes the full map), labels
        and rotation around ``voting``."""
        @torch.no_grad()
        def call():
            semantic, center, f8, f16 = model.dense(one.contiguous(memory_format=torch.channels_last))
            labels = predict.allowed_labels(semantic, None)
            det = voting(labels, center, Ks)
            quats = model.rotation(f8, f16, det.batch_index, det.boxes, det.class_ids) if len(det) else one.new_zeros((0, 4))
            return predict.NetworkPrediction(labels, det, quats)
        return call

    # the dense part as run_network feeds it (channels last)
    dense = synced(lambda: model.dense(one.contiguous(memory_format=torch.channels_last)))
    timed = time_alternating({"now": synced(lambda: run_network(model, one, Ks)),
                              "old hough": synced(with_hough(old.hough.hough_voting_batch)),
                              "baseline": synced(lambda: old.predict.run_network(old_model, one, Ks)),
                              "network": dense}, repeats)
    now, base = timed["now"][1], timed["baseline"][1]
    same, shift = same_detections(now.detections, timed["old hough"][1].detections)
    same_tree, shift_tree = same_detections(now.detections, base.detections)
    quats = (f"{float((now.quaternions - base.quaternions).abs().max()):.2g}"
             if now.quaternions.shape == base.quaternions.shape and len(now.detections) else "-")
    ms = {k: (1000 * v[0], 1000 * v[2]) for k, v in timed.items()}
    return (f"  {name} inference at {old.REVISION} (its network with the same weights and its run_network) and this tree's "
            f"(alternating, median of {repeats}): {1000 / ms['baseline'][0]:.3f} and {1000 / ms['now'][0]:.3f} frames/s "
            f"({ms['baseline'][0]:.0f} and {ms['now'][0]:.0f} ms, {ms['baseline'][0] / ms['now'][0]:.2f}x; CPU "
            f"{ms['baseline'][1]:.0f} and {ms['now'][1]:.0f} ms, {ms['baseline'][1] / ms['now'][1]:.2f}x); labels identical: "
            f"{torch.equal(now.labels, base.labels)}; detections {len(base.detections)} and {len(now.detections)}, identical: "
            f"{same_tree} (largest centre difference {shift_tree:.3g} px, quaternions {quats})\n"
            f"  of which this tree's network's dense part {ms['network'][0]:.0f} ms (CPU {ms['network'][1]:.0f}); this tree with "
            f"posecnn.hough at {old.REVISION}: {ms['old hough'][0]:.0f} ms (CPU {ms['old hough'][1]:.0f}), detections "
            f"identical: {same} (largest centre difference {shift:.3g} px)")


def bench_trained(checkpoint: Path, data: Path, n_frames: int, repeats: int, old=None) -> None:
    """Inference of a trained checkpoint on the first ``n_frames`` frames of the dataset ``data`` (read once
    before timing), as ``ycbv predict`` runs it (posecnn.predict.predict_frames, its default batch size, no
    ICP): ms per frame, median of ``repeats`` passes; with ``old`` (a baseline posecnn package) its
    inference in turns, and the two trees' predictions compared."""
    from posecnn.predict import PredictConfig, load_checkpoint, predict_frames
    from ycbvideo.formats.open import open_dataset

    index = open_dataset(data)
    keys = index.keys()[:n_frames]
    frames = [index.read(k, vertmap=False) for k in keys]
    step = PredictConfig().batch_size

    def runner(predict, loaded):
        model, objects = loaded
        return lambda: [o for s in range(0, len(frames), step)
                        for o in predict.predict_frames(model, frames[s: s + step], objects=objects)]

    import posecnn.predict as predict

    calls = {"now": runner(predict, load_checkpoint(checkpoint))}
    if old is not None:
        calls["baseline"] = runner(old.predict, old.predict.load_checkpoint(checkpoint))
    timed = time_alternating(calls, repeats)
    ms, cpu = (1000 * timed["now"][i] / len(frames) for i in (0, 2))
    preds = timed["now"][1]
    print(f"trained network {checkpoint} on {len(frames)} frames of {data} (batch {step}, no ICP, median of {repeats} "
          f"passes): {ms:.1f} ms/frame, {1000 / ms:.2f} frames/s (CPU {cpu:.1f} ms/frame); "
          f"{sum(len(p) for p in preds)} objects predicted")
    if old is not None:
        base_ms, base_cpu = (1000 * timed["baseline"][i] / len(frames) for i in (0, 2))
        base = timed["baseline"][1]
        same_count = [len(a) == len(b) for a, b in zip(preds, base)]
        shift = max((float(np.abs(a.T_cam_from_obj - b.T_cam_from_obj).max()) for pa, pb in zip(preds, base)
                     if len(pa) == len(pb) for a, b in zip(pa, pb)), default=0.0)
        print(f"  at {old.REVISION} (same run, alternating): {base_ms:.1f} ms/frame, {1000 / base_ms:.2f} frames/s (CPU "
              f"{base_cpu:.1f}); ratio {base_ms / ms:.2f}x (CPU {base_cpu / cpu:.2f}x); frames with the same objects: "
              f"{sum(same_count)}/{len(frames)}, largest pose entry difference {shift:.2g}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5, help="Hough voting repetitions, and turns of the --baseline comparisons")
    ap.add_argument("--iters", type=int, default=3, help="timed training steps / inference frames per configuration")
    ap.add_argument("--skip-paper", action="store_true", help="leave out the paper configuration")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    ap.add_argument("--baseline", default=None, help="git revision whose posecnn/hough.py the Hough timing compares against")
    ap.add_argument("--hough-only", action="store_true", help="time Hough voting only")
    ap.add_argument("--skip-grid", action="store_true", help="leave out the grid baseline of the Hough timing")
    ap.add_argument("--checkpoint", type=Path, default=None, help="also time this trained checkpoint's inference")
    ap.add_argument("--data", type=Path, default=None, help="the dataset root whose frames --checkpoint predicts")
    ap.add_argument("--frames", type=int, default=20, help="frames of --data predicted per pass")
    ap.add_argument("--trained-only", action="store_true", help="time the --checkpoint inference only")
    args = ap.parse_args()
    if (args.checkpoint is None) != (args.data is None) or args.trained_only and args.checkpoint is None:
        ap.error("--checkpoint and --data go together (and --trained-only needs them)")
    if args.threads:
        torch.set_num_threads(args.threads)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, device {args.device}, "
          f"load average {os.getloadavg()[0]:.1f}")
    import tempfile

    # the baseline's files stay until the end: its kernels modules are imported at their first call
    with tempfile.TemporaryDirectory() as tmp:
        old = baseline_posecnn(args.baseline, Path(tmp)) if args.baseline else None
        run(args, old)
    print(f"load average at the end {os.getloadavg()[0]:.1f}")


def run(args: argparse.Namespace, old) -> None:
    """The timings ``args`` ask for; ``old``: the baseline posecnn package or None."""
    if args.checkpoint is not None:
        bench_trained(args.checkpoint, args.data, args.frames, args.repeats, old)
        if args.trained_only:
            return
    bench_hough(args.repeats, old, args.skip_grid)
    if args.hough_only:
        return
    cpu = bench_network("cpu", NetworkConfig.cpu(), args.iters, args.device, old, args.repeats)
    if not args.skip_paper:
        paper = bench_network("paper", NetworkConfig.paper(), max(1, args.iters // 2), args.device, old, args.repeats)
        print(f"ratio cpu / paper configuration: training {cpu[0] / paper[0]:.1f}x, inference {cpu[1] / paper[1]:.1f}x")


if __name__ == "__main__":
    main()
