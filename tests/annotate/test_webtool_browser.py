"""The pose tool's page in a real headless browser (Debian chromium over the DevTools protocol): mouse
clicks on the frame and the model views give the pose, keys nudge it, the Save button writes init.json,
and a screenshot shows the model outline over the frame. Skips where chromium is not installed."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest
from scipy import ndimage

from annotate.correspondences import read_init_json
from annotate.webtool import ToolConfig, open_pose_tool
from ycbvideo.eval.metrics import add_distance
from ycbvideo.models.classes import class_id
from ycbvideo.models.model_set import ModelSet
from ycbvideo.vis.overlay import class_color

from tests.helpers.cdp_client import CHROMIUM, Browser
from tests.helpers.webtool_video import CLICK_OBJECTS, OBJECTS, VIEW_SIZE, make_click_video, make_test_video, pick_pairs

pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (apt-get install chromium)")
BOX, BOTTLE = OBJECTS
IDLE = "window.ycbvTool && ycbvTool.ready && ycbvTool.pending === 0"


def rect(browser: Browser, selector: str) -> dict:
    """The content box (inside the border) of an element, in CSS pixels of the viewport."""
    return browser.evaluate(f"(() => {{ const e = document.querySelector({json.dumps(selector)}); "
                            "const r = e.getBoundingClientRect(); return {left: r.left + e.clientLeft, "
                            "top: r.top + e.clientTop, width: e.clientWidth, height: e.clientHeight}; })()")


def click_pixel(browser: Browser, selector: str, u: float, v: float, size: tuple[int, int]) -> None:
    """Click image pixel (u, v) (pixel centres at integers) of a canvas of ``size`` (w, h) pixels shown at
    any CSS size, and wait until the page is idle."""
    r = rect(browser, selector)
    browser.click(r["left"] + (u + 0.5) * r["width"] / size[0], r["top"] + (v + 0.5) * r["height"] / size[1])
    browser.wait_for(IDLE)


def set_click_mode(browser: Browser, mode: str) -> None:
    """Choose what a click on the frame does ("capture", "point" or "place"), as the select does."""
    browser.evaluate(f"(document.getElementById('clickmode').value = {json.dumps(mode)}, "
                     "document.getElementById('clickmode').dispatchEvent(new Event('change')))")


def pose(browser: Browser, name: str) -> np.ndarray | None:
    p = browser.evaluate(f"JSON.stringify(ycbvTool.state.objects.find(o => o.name === {json.dumps(name)}).pose)")
    return None if p == "null" else np.array(json.loads(p))


def test_page_clicks_nudges_saves_and_shows_the_overlay(tmp_path):
    from PIL import Image

    tv = make_test_video(tmp_path / "video")
    init_path = tmp_path / "init.json"
    config = ToolConfig(view_size=VIEW_SIZE)
    with open_pose_tool(tv.video, tv.models_dir, OBJECTS, init_path=init_path, config=config, port=0).start() as srv, \
            Browser(srv.url, tmp_path / "profile") as browser:
        browser.wait_for(IDLE)
        assert browser.evaluate("ycbvTool.selected") == BOX
        assert browser.evaluate("document.getElementById('frame').width") == 320
        assert browser.evaluate("document.querySelectorAll('#views canvas').length") == 8
        assert browser.evaluate("document.getElementById('clickmode').value") == "capture"  # the default
        set_click_mode(browser, "point")
        # four pairs, clicked with the mouse: a frame point, then the same point on a model view
        for i, pair in enumerate(pick_pairs(tv, BOX, 4)):
            click_pixel(browser, "#frame", *pair.frame_uv, (320, 240))
            click_pixel(browser, f"#views canvas[data-view='{pair.view}']", *pair.view_uv, (VIEW_SIZE, VIEW_SIZE))
            assert browser.evaluate("ycbvTool.state.objects[0].pairs") == i + 1
        assert browser.evaluate("ycbvTool.lastError") is None
        fitted = pose(browser, BOX)
        points = ModelSet.load(tv.models_dir)[BOX].points
        assert add_distance(fitted, tv.truth[BOX], points)[0] < 0.002
        # keys: d = +1 mm along camera x; Shift+E = +1 cm along z; Shift+O then Shift+U: +10 and -10 degrees
        browser.key("d", "KeyD", 68)
        browser.wait_for(IDLE)
        np.testing.assert_allclose(pose(browser, BOX)[:3, 3] - fitted[:3, 3], [0.001, 0.0, 0.0], atol=1e-12)
        browser.key("E", "KeyE", 69, shift=True)
        browser.wait_for(IDLE)
        np.testing.assert_allclose(pose(browser, BOX)[:3, 3] - fitted[:3, 3], [0.001, 0.0, 0.01], atol=1e-12)
        before_turn = pose(browser, BOX)
        browser.key("O", "KeyO", 79, shift=True)
        browser.wait_for(IDLE)
        turned = pose(browser, BOX)
        assert np.isclose(np.degrees(np.arccos((np.trace(turned[:3, :3] @ before_turn[:3, :3].T) - 1) / 2)), 10.0)
        browser.key("U", "KeyU", 85, shift=True)
        browser.wait_for(IDLE)
        np.testing.assert_allclose(pose(browser, BOX), before_turn, atol=1e-12)
        browser.key("S", "KeyS", 83, shift=True)  # -1 cm along y: back above the true pose's height
        browser.key("w", "KeyW", 87)
        browser.wait_for(IDLE)
        final = pose(browser, BOX)
        np.testing.assert_allclose(final[:3, 3] - fitted[:3, 3], [0.001, 0.009, 0.01], atol=1e-12)
        # Save refuses while the bottle has no pose, then writes init.json once it has one
        browser.click(rect(browser, "#save")["left"] + 5, rect(browser, "#save")["top"] + 5)
        browser.wait_for("ycbvTool.pending === 0")
        assert "no pose yet for 006_mustard_bottle" in browser.evaluate("ycbvTool.lastError")
        assert not init_path.exists()
        browser.key("2", "Digit2", 50)
        assert browser.evaluate("ycbvTool.selected") == BOTTLE
        set_click_mode(browser, "place")
        click_pixel(browser, "#frame", 240.0, 120.0, (320, 240))
        assert pose(browser, BOTTLE) is not None
        browser.key("s", "KeyS", 83, ctrl=True)
        browser.wait_for(IDLE)
        assert browser.evaluate("document.getElementById('saved').textContent") == "saved"
        init = read_init_json(init_path)
        assert init.names == list(OBJECTS)
        np.testing.assert_allclose(init.objects[0].T_cam_from_obj, final, atol=1e-12)
        assert len(init.objects[0].correspondences.model_points) == 4
        # the screenshot shows the box's outline, in its class colour, where the box is (BOTTLE is
        # selected, so no click markers are drawn over the box)
        browser.evaluate("(document.getElementById('style').value = 'edges', document.getElementById('style')"
                         ".dispatchEvent(new Event('change')))")
        browser.wait_for(IDLE)
        shot = np.asarray(Image.open(io.BytesIO(browser.screenshot())).convert("RGB"))
        f = rect(browser, "#frame")
    assert f["width"] == 320 and f["height"] == 240  # shown at its pixel size: the crop is the canvas
    x0, y0 = round(f["left"]), round(f["top"])
    canvas = shot[y0:y0 + 240, x0:x0 + 320].astype(np.int64)
    outline = np.all(np.abs(canvas - class_color(class_id(BOX))) <= 2, axis=2)
    mask = tv.instance == 1
    near = ndimage.binary_dilation(mask, iterations=12) & ~ndimage.binary_erosion(mask, iterations=12)
    assert outline.sum() > 300, outline.sum()
    assert (outline & near).sum() > 0.8 * outline.sum()
    assert np.all(np.abs(tv.rgb.astype(np.int64) - class_color(class_id(BOX))) <= 2, axis=2).sum() < 20


def test_one_click_per_object_then_annotate(tmp_path):
    """The one-click workflow on a 4-frame simulated video of three objects: for each, pick it (key 1..3),
    click once at its visible centre, accept the proposed pose (Enter); save init.json (Ctrl+S), and
    annotate the video from it: every object ends below 3 mm ADD-S against the truth, none flagged."""
    from annotate.pipeline import AnnotateConfig, run_annotate
    from ycbvideo.eval.metrics import adds_distance

    cv = make_click_video(tmp_path / "sim")
    sim, init_path = cv.sim, tmp_path / "clicks.json"
    points = {n: ModelSet.load(sim.models)[n].points for n in CLICK_OBJECTS}
    with open_pose_tool(sim.video, sim.models, CLICK_OBJECTS, init_path=init_path, port=0).start() as srv, \
            Browser(srv.url, tmp_path / "profile") as browser:
        browser.wait_for(IDLE)
        for i, name in enumerate(CLICK_OBJECTS):
            browser.key(str(i + 1), f"Digit{i + 1}", 49 + i)
            assert browser.evaluate("ycbvTool.selected") == name
            click_pixel(browser, "#frame", *cv.clicks[name], (320, 240))
            proposal = browser.evaluate(f"ycbvTool.state.objects[{i}].proposal")
            assert proposal and proposal["found"], browser.evaluate("ycbvTool.lastError")
            assert proposal["others"] == list(CLICK_OBJECTS[:i])  # the objects placed before own their pixels
            assert "pose proposed" in browser.evaluate("document.getElementById('status').textContent")
            assert adds_distance(pose(browser, name), cv.truth[name], points[name])[0] < 0.005, name
            browser.key("Enter", "Enter", 13)
            browser.wait_for(IDLE)
            assert browser.evaluate(f"ycbvTool.state.objects[{i}].proposal") is None
        browser.key("s", "KeyS", 83, ctrl=True)
        browser.wait_for(IDLE)
        assert browser.evaluate("document.getElementById('saved').textContent") == "saved"
        assert browser.evaluate("ycbvTool.lastError") is None
    init = read_init_json(init_path)
    assert init.names == list(CLICK_OBJECTS) and init.frame == "000001"
    cfg = AnnotateConfig(video=str(sim.video), models=str(sim.models), out=str(tmp_path / "out"), init=str(init_path),
                         truth=str(sim.truth))
    res = run_annotate(cfg, progress=False)
    per_object = res.errors["global"]["per_object"]
    assert set(per_object) == set(CLICK_OBJECTS)
    for name in CLICK_OBJECTS:
        assert per_object[name]["adds_mm"] < 3.0, (name, per_object)
    assert res.flagged == {}, res.flagged
