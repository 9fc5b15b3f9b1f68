"""Scenery meshes (support planes, distractors): they occlude objects and fill depth, but label as background."""

import numpy as np
import pytest
import trimesh

from ycbvideo.errors import BadInputError
from ycbvideo.geometry.camera import Camera


@pytest.fixture(scope="module")
def renderer():
    from ycbvideo.render import Renderer

    models = {"003_cracker_box": trimesh.creation.box([0.1, 0.1, 0.1])}
    plane = trimesh.creation.box([1.0, 1.0, 0.001])
    with Renderer(models, scenery={"wall": plane}, width=64, height=48) as r:
        yield r


def test_scenery_occludes_and_labels_as_background(renderer):
    cam = Camera(60.0, 60.0, 31.5, 23.5, 64, 48)
    T_obj = np.eye(4)
    T_obj[2, 3] = 1.0
    T_wall = np.eye(4)
    T_wall[:3, 3] = [0.25, 0.0, 0.8]  # covers the right half of the view, in front of the box
    res = renderer.render(cam, [("003_cracker_box", T_obj)], scenery=[("wall", T_wall)],
                          depth=True, label=True, visible_masks=True, full_masks=True)
    # the wall's left edge at x = -0.25 m, z = 0.8 m projects to u = 31.5 - 60 * 0.25 / 0.8 = 12.75
    assert res.scenery_mask[24, 20] and not res.scenery_mask[24, 5]
    assert res.depth[24, 40] == pytest.approx(0.8 - 0.0005, abs=1e-4)
    assert res.label[res.scenery_mask].max() == 0 and res.instance[res.scenery_mask].max() == 0
    # the box (u in 31.5 +- 3) is hidden behind the wall, yet its full mask is there
    assert res.visible_masks[0].sum() == 0 and res.full_masks[0].sum() > 0


def test_unknown_scenery_key(renderer):
    cam = Camera(60.0, 60.0, 31.5, 23.5, 64, 48)
    with pytest.raises(BadInputError, match="unknown scenery key 'table'"):
        renderer.render(cam, [], scenery=[("table", np.eye(4))], depth=True)
