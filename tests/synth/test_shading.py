"""Synthetic frames in both shadings: one pass ("phong", the default) and two passes ("pbr") give the same
labels, depth and vertex maps at 640 x 480, the same scene and background; only the objects' colour differs."""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import replace
from typing import Iterator

import numpy as np
import pytest

from synth.compose import FrameConfig, SceneRenderer, frame_seed
from synth.scene import SceneConfig
from ycbvideo.errors import BadInputError
from ycbvideo.geometry.camera import YCBV_CAMERA_UW
from ycbvideo.models.model_set import ModelSet


@pytest.fixture(scope="module")
def scene_renderer(primitive_models, tmp_path_factory):
    cfg = FrameConfig(YCBV_CAMERA_UW, SceneConfig(max_distractors=3), vertmap=True, min_visible_pixels=1)
    sr = SceneRenderer(ModelSet.load(primitive_models), cfg, cache_dir=str(tmp_path_factory.mktemp("cache")))
    yield sr
    sr.close()


@contextmanager
def configured(sr: SceneRenderer, **changes) -> Iterator[None]:
    """``sr`` with these FrameConfig options changed (the renderer has both pipelines), restored after."""
    before = sr.cfg
    sr.cfg = replace(before, **changes)
    try:
        yield
    finally:
        sr.cfg = before


def render_both(sr: SceneRenderer, seed: int):
    """The frame of ``seed`` made with each shading (same scene, same render stream)."""
    scene = sr.scene(seed)
    frames = {}
    for shading in ("pbr", "phong"):
        with configured(sr, shading=shading):
            frames[shading] = sr.render_scene(scene, np.random.default_rng([seed, 1]))
    return frames["pbr"], frames["phong"]


def test_both_shadings_give_the_same_annotation_at_640x480(scene_renderer):
    for i in range(2):
        two, one = render_both(scene_renderer, frame_seed(11, i))
        assert one.rgb.shape == (480, 640, 3) and len(one.objects) >= 3
        assert [o.name for o in one.objects] == [o.name for o in two.objects]
        for a, b in zip(one.objects, two.objects):
            np.testing.assert_array_equal(a.T_cam_from_obj, b.T_cam_from_obj)
            assert a.box == b.box
        la, lb = one.label > 0, two.label > 0
        iou = ((one.label == two.label) & la).sum() / (la | lb).sum()
        assert iou >= 0.999, iou
        both = la & lb & (one.label == two.label)
        # off the silhouettes (see tests/ycbvideo/render/test_onepass.py): depth to 1e-5 m, vertex map to 0.1 mm
        inner = both.copy()
        for axis in (0, 1):
            for shift in (1, -1):
                inner &= np.roll(one.label, shift, axis=axis) == one.label
        d_depth = np.abs(one.depth - two.depth)
        d_vert = np.linalg.norm(one.vertmap - two.vertmap, axis=-1)
        assert d_depth[inner].max() <= 1e-5 and d_vert[inner].max() <= 1e-4
        assert np.mean((d_depth[both] <= 1e-5) & (d_vert[both] <= 1e-4)) >= 0.9995
        assert np.mean(d_depth <= 1e-5) >= 0.999  # the table and distractors too
        # the background image is the same one; only what was rendered is shaded differently
        shown = one.depth > 0
        np.testing.assert_array_equal(one.rgb[~shown & (two.depth == 0)], two.rgb[~shown & (two.depth == 0)])
        assert np.abs(one.rgb[la].astype(float).mean() - two.rgb[la].astype(float).mean()) < 25


def test_phong_frames_vary_their_specular_per_scene_and_keep_their_seed(scene_renderer):
    sr = scene_renderer
    assert sr.cfg.specular == (0.0, 0.0)  # the default: no Blinn-Phong lobe, the look of "pbr"
    with configured(sr, specular=(0.0, 0.1)):
        looks = [sr.shading_of(sr.scene(frame_seed(11, i))) for i in range(6)]
        again = sr.make_frame(frame_seed(11, 0))
        np.testing.assert_array_equal(again.rgb, sr.make_frame(frame_seed(11, 0)).rgb)  # one seed, one frame
    assert all(look.shading == "phong" for look in looks)
    specular = [look.specular for look in looks]
    assert len(set(specular)) == 6 and all(0.0 <= s <= 0.1 for s in specular)
    assert all(8.0 <= look.shininess <= 64.0 for look in looks)


def _colour_against_pbr(sr: SceneRenderer, seeds: range) -> tuple[float, float, float]:
    """Over the frames of ``seeds``, on the objects away from their silhouettes: phong minus pbr mean grey
    level, their mean absolute difference (grey levels, per channel) and phong minus pbr share of pixels
    with a clipped channel."""
    from scipy.ndimage import binary_erosion

    grey, absolute, clipped = [], [], []
    for i in seeds:
        two, one = render_both(sr, frame_seed(23, i))
        on = binary_erosion((one.label > 0) & (two.label > 0), iterations=2)
        a, b = two.rgb[on].astype(float), one.rgb[on].astype(float)
        grey.append(b.mean() - a.mean())
        absolute.append(np.abs(b - a).mean())
        clipped.append((b >= 254).any(axis=1).mean() - (a >= 254).any(axis=1).mean())
    return float(np.mean(grey)), float(np.mean(absolute)), float(np.mean(clipped))


def test_default_phong_colour_matches_pbr_and_strong_specular_washes_it_out(scene_renderer):
    """By default the one-pass colour is pyrender's matte dielectric without multisampling: within a few
    grey levels of "pbr" pixel by pixel (away from silhouettes, where only multisampling differs), as bright,
    as often clipped. The optional Blinn-Phong lobe at 0.2 (the default until 2026-12-22 reached it) washes
    the objects out: brighter, more clipped pixels."""
    sr = scene_renderer
    grey, absolute, clipped = _colour_against_pbr(sr, range(6))
    assert abs(grey) < 1.5 and absolute < 3.0 and abs(clipped) < 0.01, (grey, absolute, clipped)
    with configured(sr, specular=(0.15, 0.2)):
        strong_grey, _, strong_clipped = _colour_against_pbr(sr, range(6))
    assert strong_grey > grey + 6 and strong_clipped > clipped + 0.03, (strong_grey, strong_clipped)


def test_frame_config_checks_the_shading_options():
    with pytest.raises(BadInputError, match="shading"):
        FrameConfig(YCBV_CAMERA_UW, shading="flat")
    with pytest.raises(BadInputError, match="antialias"):
        FrameConfig(YCBV_CAMERA_UW, antialias=2)
    with pytest.raises(BadInputError, match="antialias"):
        FrameConfig(YCBV_CAMERA_UW, shading="pbr", antialias=3)
    with pytest.raises(BadInputError, match="specular"):
        FrameConfig(YCBV_CAMERA_UW, specular=(0.3, 0.1))
