"""Benchmark: the wall time of ``ycbv demo`` at its defaults against its budget of 20 minutes.

Runs the demo (the README's main job) in a fresh folder, as ``bash scripts/run.sh`` would after set-up,
and prints the seconds of each step (from ``demo_summary.json``), the whole wall time, its ratio to the
20-minute budget, the megabytes written per folder (hard links counted once), and the load average before and after (the figure only means something on an otherwise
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


def bytes_written(out: Path) -> dict[str, int]:
    """Bytes of the files under ``out`` per top-level entry (``sim``, ``annotation``, ...; files at the top
    count as ``.``), each file counted once however many hard links name it (at its first name in sorted
    order), symbolic links not followed."""
    seen: set[tuple[int, int]] = set()
    per: dict[str, int] = {}
    for p in sorted(out.rglob("*")):
        if p.is_symlink() or not p.is_file():
            continue
        st = p.stat()
        if (st.st_dev, st.st_ino) in seen:
            continue
        seen.add((st.st_dev, st.st_ino))
        top = p.relative_to(out).parts[0] if len(p.relative_to(out).parts) > 1 else "."
        per[top] = per.get(top, 0) + st.st_size
    return per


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
    per_folder = bytes_written(out)
    ckpts = sorted((out / "training" / "checkpoints").glob("*.pt"))
    print(f"written: {sum(per_folder.values()) / 1e6:.0f} MB in OUT (a hard-linked file counted once): "
          + ", ".join(f"{k} {v / 1e6:.1f}" for k, v in sorted(per_folder.items(), key=lambda kv: -kv[1]))
          + f"; checkpoints: {', '.join(p.name for p in ckpts)}"
          + (" (best.pt a link of latest.pt)" if len({p.stat().st_ino for p in ckpts}) < len(ckpts) else ""))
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
