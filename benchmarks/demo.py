"""Benchmark: the wall time of ``ycbv demo`` at its defaults against its budget of 20 minutes.

Runs the demo (the README's main job) in a fresh folder, as ``bash scripts/run.sh`` would after set-up,
and prints the seconds of each step (from ``demo_summary.json``), the whole wall time, its ratio to the
20-minute budget, the megabytes written (the checkpoints' share), and the load average before and after (the figure only means something on an otherwise
idle machine; the load says whether it was).

Run: python benchmarks/demo.py [--keep DIR] [--budget-min 20] [-- extra demo options]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--keep", type=Path, help="run in this folder and keep it (default: a temporary one)")
    ap.add_argument("--budget-min", type=float, default=20.0)
    ap.add_argument("demo_args", nargs="*", help="extra `ycbv demo` options, after --")
    args = ap.parse_args(argv)
    out = args.keep or Path(tempfile.mkdtemp(prefix="ycbv-demo-bench-")) / "demo"
    if out.exists():
        shutil.rmtree(out)
    load_before = os.getloadavg()
    t0 = time.perf_counter()
    res = subprocess.run([sys.executable, "-m", "cli.main", "demo", str(out), "--quiet", *args.demo_args],
                         cwd=REPO, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    load_after = os.getloadavg()
    if res.returncode != 0:
        print(res.stdout[-2000:], res.stderr[-3000:], sep="\n")
        return res.returncode
    summary = json.loads((out / "demo_summary.json").read_text())
    if args.keep is not None:  # what the demo printed, for docs/cmd-demo.md
        (out.parent / f"{out.name}_stdout.txt").write_text(res.stdout)
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores; load average before {load_before[0]:.1f}, after {load_after[0]:.1f}")
    print("seconds per step: " + ", ".join(f"{k} {v:.0f}" for k, v in summary["seconds"].items()))
    print(f"wall time {wall / 60:.1f} min; budget {args.budget_min:.0f} min; ratio {wall / 60 / args.budget_min:.2f}")
    written = sum(p.stat().st_size for p in out.rglob("*") if p.is_file() and not p.is_symlink())
    ckpts = sorted((out / "training" / "checkpoints").glob("*.pt"))
    print(f"written: {written / 1e6:.0f} MB in OUT, of it {sum(p.stat().st_size for p in ckpts) / 1e6:.0f} MB in "
          f"{len(ckpts)} checkpoints ({', '.join(p.name for p in ckpts)})")
    g = summary["annotation_errors"]["global"]
    print(f"annotation ADD after global refinement: mean {g['mean_add_mm']:.2f} mm, p99 {g['p99_add_mm']:.2f} mm")
    for name, rows in summary["tables"].items():
        a = next(r for r in rows if r["name"] == "ALL")
        print(f"PoseCNN {name}: ALL AUC ADD {a['auc_add']:.1f}, ADD-S {a['auc_adds']:.1f}, ADD(-S) {a['auc_add_or_adds']:.1f}; "
              f"{a['misses']} of {a['instances']} missed")
    if args.keep is None:
        shutil.rmtree(out.parent, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
