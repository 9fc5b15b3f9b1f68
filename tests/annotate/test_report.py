"""Report helpers: poor-fit frames and the per-frame plot."""

from __future__ import annotations

import numpy as np
import pytest

from annotate.report import plot_fit_curves, poor_fit_frames
from ycbvideo.errors import BadInputError


def test_poor_fit_frames():
    rms = np.array([0.001, 0.001, 0.004, np.nan, 0.001, 0.0012])
    inliers = np.array([1000, 980, 1010, 0, 300, 990])
    np.testing.assert_array_equal(poor_fit_frames(rms, inliers), [2, 3, 4])
    np.testing.assert_array_equal(poor_fit_frames(rms, inliers, max_rms=0.005, min_inlier_ratio=0.2), [3])
    assert poor_fit_frames(np.zeros(0), np.zeros(0)).size == 0
    with pytest.raises(BadInputError):
        poor_fit_frames(rms, inliers[:2])


def test_plot_fit_curves_writes_png(tmp_path):
    rng = np.random.default_rng(0)
    curves = {"tracking": (rng.uniform(0.001, 0.002, 50), rng.integers(900, 1100, 50)),
              "global": (rng.uniform(0.0005, 0.001, 50), rng.integers(1000, 1200, 50))}
    out = plot_fit_curves(tmp_path / "fit.png", curves, poor=[3, 17], title="video 0000")
    from PIL import Image

    img = Image.open(out)
    assert img.format == "PNG" and img.size == (900, 500)
    assert len(np.unique(np.asarray(img.convert("RGB")).reshape(-1, 3), axis=0)) > 10  # something was drawn
    assert not list(tmp_path.glob(".*tmp*"))
    with pytest.raises(BadInputError):
        plot_fit_curves(tmp_path / "x.png", {})
