"""Running ``ycbv`` in-process from a test, and predictions that are the ground truth itself."""

from __future__ import annotations

from pathlib import Path

from cli.main import main
from ycbvideo.eval.predictions import PredictedObject
from ycbvideo.formats.index import DatasetIndex


def run(argv: list[str], capsys) -> tuple[int, str, str]:
    """Run ``ycbv argv`` (pytest's ``capsys`` captures it); returns (exit code, stdout, stderr)."""
    try:
        main(argv)
        code = 0
    except SystemExit as e:
        code = int(e.code or 0)
    out = capsys.readouterr()
    return code, out.out, out.err


def ground_truth_predictions(root: str | Path, keys: list[str]) -> dict[str, list[PredictedObject]]:
    """Per key, one prediction (score 0.9) per ground-truth object of the root's meta, at its true pose."""
    index = DatasetIndex(root)
    preds = {}
    for k in keys:
        meta = index.read_meta(k)
        preds[k] = [PredictedObject(int(c), 0.9, T) for c, T in zip(meta["cls_indexes"], meta["poses"])]
    return preds
