"""`ycbv demo` on a small run: every step's output, the printed figures, and every promised picture."""

import json
import subprocess
import sys

import cv2
import numpy as np


def test_small_demo_run(tmp_path):
    out = tmp_path / "demo"
    res = subprocess.run([sys.executable, "-m", "cli.main", "demo", str(out), "--video-frames", "10", "--train-frames", "10",
                          "--test-frames", "3", "--train-steps", "4", "--quiet"], capture_output=True, text=True, timeout=900)
    assert res.returncode == 0, res.stderr[-3000:]
    text = res.stdout
    # the annotation error figures after each stage, and both evaluation tables
    for stage in ("init", "refine", "tracking", "global"):
        assert f"  {stage} " in text, stage
    assert text.count("| **ALL** |") == 2 and "with ICP" in text and "network only" in text
    assert "ADD(-S)<0.1d" in text and "(train: " in text and "time per step (s): models" in text
    # the training keeps the last checkpoint only (and the best validation's, where it validated: 10 frames
    # are too few to hold 10 out)
    assert sorted(p.name for p in (out / "training" / "checkpoints").iterdir()) == ["latest.pt"]
    # what nothing in the demo reads is not written: no vertex maps (--vertmaps keeps them), the models'
    # files of train_set/ and test_set/ are links of models_demo/'s
    import scipy.io

    metas = sorted((out / "sim" / "data" / "0000").glob("*-meta.mat")) + sorted((out / "annotation" / "data" / "0000").glob("*-meta.mat"))
    assert len(metas) == 20
    for m in metas:
        names = {name for name, _, _ in scipy.io.whosmat(m)}
        assert "poses" in names and "vertmap" not in names, m
    points = out / "models_demo" / "025_mug" / "points.xyz"
    assert (out / "train_set" / "models" / "025_mug" / "points.xyz").stat().st_ino == points.stat().st_ino
    summary = json.loads((out / "demo_summary.json").read_text())
    errors = summary["annotation_errors"]
    assert errors["global"]["mean_add_mm"] < errors["init"]["mean_add_mm"]
    assert all(not p.startswith("/") for p in summary["pictures"])  # relative to OUT, every one
    pictures = [str(out / p) for p in summary["pictures"]]
    names = {p.split("/")[-1] for p in pictures}
    assert "curves.png" in names and "fit.png" in names and "errors.png" in names
    for p in pictures:
        img = cv2.imread(p)
        assert img is not None and img.size > 0, p
        assert img.std() > 1.0, p  # not a blank image
    # the AUC plot has curves drawn (coloured pixels besides the axes)
    curves = next(p for p in pictures if p.endswith("curves.png"))
    img = cv2.imread(curves)
    colourful = (img.max(axis=2).astype(int) - img.min(axis=2)) > 60
    assert colourful.sum() > 200
    # the annotation overlays show the objects' outlines in class colours over the video
    overlay = next(p for p in pictures if "/report/overlays/" in p)
    video_frame = cv2.imread(str(out / "sim" / "data" / "0000" / (overlay.split("/")[-1].replace(".png", "-color.png"))))
    assert (np.abs(cv2.imread(overlay).astype(int) - video_frame).max(axis=2) > 40).sum() > 100
