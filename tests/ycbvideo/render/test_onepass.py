"""The one-pass pipeline (shading="phong") against the two-pass one ("pbr"): the same labels, depth and
vertex maps at 640 x 480; its colour (textures the right way round, lights, specular, supersampling);
back-face culling with its flipped rows; bad options.

One Renderer serves the module (see test_render.py); culling needs its own, made in a child process.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
import trimesh

from ycbvideo.errors import BadInputError
from ycbvideo.geometry import axis_angle_to_matrix, make_pose
from ycbvideo.geometry.camera import Camera
from ycbvideo.render import Light, Look, Renderer

BOX = "003_cracker_box"
CAN = "005_tomato_soup_can"
QUAD = "040_large_marker"  # a textured square (2 triangles), 10 cm (a class not in the real sample)
K640 = np.array([[1066.778, 0.0, 312.9869], [0.0, 1067.487, 241.3109], [0.0, 0.0, 1.0]])
CAM640 = Camera.from_K(K640, 640, 480)
CAM320 = Camera.from_K(K640, 320, 240)  # the 640 x 480 intrinsics on a 320 x 240 image: a narrower view


def quadrant_texture() -> np.ndarray:
    """8 x 8 RGB: top-left red, top-right green, bottom-left blue, bottom-right white (row 0 = top)."""
    tex = np.zeros((8, 8, 3), np.uint8)
    tex[:4, :4] = (255, 0, 0)
    tex[:4, 4:] = (0, 255, 0)
    tex[4:, :4] = (0, 0, 255)
    tex[4:, 4:] = (255, 255, 255)
    return tex


def textured_quad(size: float = 0.1) -> trimesh.Trimesh:
    """A square in the model's z = 0 plane, uv (0, 0) at model (-s, -s) and (1, 1) at (s, s)."""
    from PIL import Image

    s = size / 2
    v = np.array([[-s, -s, 0], [s, -s, 0], [s, s, 0], [-s, s, 0]], float)
    mesh = trimesh.Trimesh(v, [[0, 1, 2], [0, 2, 3]], process=False)
    mesh.visual = trimesh.visual.TextureVisuals(uv=(v[:, :2] / size + 0.5), image=Image.fromarray(quadrant_texture()))
    return mesh


@pytest.fixture(scope="module")
def renderer(request):
    meshes = {BOX: trimesh.creation.box((0.10, 0.06, 0.04)), CAN: trimesh.creation.cylinder(0.035, 0.1, sections=48),
              QUAD: textured_quad()}
    try:
        meshes.update({m.name: m.mesh for m in request.getfixturevalue("real_models")})
    except pytest.skip.Exception:
        pass
    table = trimesh.creation.box((3.0, 3.0, 0.01))
    table.apply_translation((0, 0, -0.005))
    with Renderer(meshes, scenery={"table": table}, shading="phong") as r:
        yield r


def pose(t, rotvec=(0.0, 0.0, 0.0)) -> np.ndarray:
    return make_pose(axis_angle_to_matrix(np.asarray(rotvec, dtype=float)), np.asarray(t, dtype=float))


def interior(instance: np.ndarray) -> np.ndarray:
    """Pixels of an object whose four neighbours show the same object (off the silhouettes)."""
    same = instance > 0
    for axis in (0, 1):
        for shift in (1, -1):
            same &= np.roll(instance, shift, axis=axis) == instance
    return same


def agreement(a, b) -> tuple[float, float, float, float]:
    """Of two renders of one scene: (label IoU over the labelled pixels; the largest depth difference (m)
    and vertex-map difference (m) off the silhouettes where both show the same object; the fraction of all
    pixels showing the same object whose depth agrees to 1e-5 m and vertex map to 0.1 mm).

    On a silhouette the surface is seen edge-on, and there the depth changes by millimetres within a
    thousandth of a pixel: both pipelines transform vertices in float32, and an exact ray cast lies a
    millimetre from either at such a pixel. So those pixels are counted in the fraction only."""
    la, lb = a.label > 0, b.label > 0
    iou = ((a.label == b.label) & la).sum() / (la | lb).sum()
    same = (a.instance == b.instance) & (a.instance > 0)
    inner = same & interior(a.instance)
    d_depth = np.abs(a.depth - b.depth)
    d_vert = np.linalg.norm(a.vertmap - b.vertmap, axis=-1)
    close = ((d_depth <= 1e-5) & (d_vert <= 1e-4))[same].mean()
    return float(iou), float(d_depth[inner].max()), float(d_vert[inner].max()), float(close)


def random_scene(rng: np.random.Generator, names: list[str]) -> list[tuple[str, np.ndarray]]:
    """Objects 0.5-1.2 m in front of the camera, random orientations, overlapping in the view."""
    out = []
    for name in names:
        z = rng.uniform(0.5, 1.2)
        t = [rng.uniform(-0.12, 0.12) * z, rng.uniform(-0.09, 0.09) * z, z]
        out.append((name, pose(t, rng.normal(size=3))))
    return out


def test_one_pass_agrees_with_two_passes_at_640x480(renderer):
    """The issue's agreement bounds: label IoU >= 0.999, depth to 1e-5 m, vertex map to 0.1 mm, on scenes
    with occlusions, a repeated class and a table; the visible and full masks and the scenery mask too."""
    rng = np.random.default_rng(3)
    names = [n for n in renderer.names if n != QUAD]
    T_table = pose([0, 0.1, 1.4], (-2.2, 0, 0))  # a tilted table behind, filling the lower image
    for _ in range(2):
        objects = random_scene(rng, names + [BOX])
        kw = dict(depth=True, label=True, vertmap=True, visible_masks=True, full_masks=True, scenery=[("table", T_table)])
        two = renderer.render(CAM640, objects, look=Look("pbr"), **kw)
        one = renderer.render(CAM640, objects, look=Look("phong"), **kw)
        assert (two.label > 0).sum() > 20000 and two.scenery_mask.sum() > 20000  # the scene is not empty
        iou, depth_err, vert_err, close = agreement(one, two)
        assert iou >= 0.999 and depth_err <= 1e-5 and vert_err <= 1e-4 and close >= 0.9995, (iou, depth_err, vert_err, close)
        # the table as well: depth everywhere it shows, and nowhere else
        assert np.mean(np.abs(one.depth - two.depth) <= 1e-5) >= 0.999
        assert np.mean(one.scenery_mask == two.scenery_mask) >= 0.999
        for i in range(len(objects)):
            for mine, theirs in ((one.visible_masks[i], two.visible_masks[i]), (one.full_masks[i], two.full_masks[i])):
                if theirs.sum():
                    assert (mine & theirs).sum() / (mine | theirs).sum() >= 0.99
        assert not one.vertmap[one.scenery_mask].any() and not one.label[one.scenery_mask].any()


def test_real_frame_in_one_pass_matches_two_passes(renderer, real_frame_prefix):
    from ycbvideo.formats.native import read_frame

    frame = read_frame(real_frame_prefix)
    kw = dict(depth=True, label=True, vertmap=True)
    two = renderer.render(frame.camera, frame.objects, look=Look("pbr"), **kw)
    one = renderer.render(frame.camera, frame.objects, look=Look("phong"), **kw)
    iou, depth_err, vert_err, close = agreement(one, two)
    assert iou >= 0.999 and depth_err <= 1e-5 and vert_err <= 1e-4 and close >= 0.9995, (iou, depth_err, vert_err, close)


def test_textures_face_the_same_way_as_in_pbr(renderer):
    """The quad's four texture quadrants land on the same pixels in both pipelines (and the image's top-left
    quadrant, with the model's +y pointing up in the image, is the texture's top-left: red)."""
    T = pose([0, 0, 0.5], (np.pi, 0, 0))  # model +y -> camera -y (up), model +z towards the camera
    lights = [Light("ambient", 1.0)]
    imgs = [renderer.render(CAM640, [(QUAD, T)], color=True, look=Look(s, lights)).color.astype(int)
            for s in ("pbr", "phong")]
    half = 1066.778 * 0.05 / 0.5  # the quad's half-width in pixels
    cu, cv = 312.9869, 241.3109
    expected = {(-1, -1): (255, 0, 0), (1, -1): (0, 255, 0), (-1, 1): (0, 0, 255), (1, 1): (255, 255, 255)}
    for (du, dv), rgb in expected.items():
        u, v = int(round(cu + du * half / 2)), int(round(cv + dv * half / 2))
        for img in imgs:
            np.testing.assert_array_less(np.abs(img[v, u] - np.array(rgb)), 40)


def test_phong_looks_about_as_bright_as_pbr(renderer):
    rng = np.random.default_rng(5)
    objects = random_scene(rng, [BOX, CAN])
    lights = [Light("ambient", 0.3), Light("directional", 2.5), Light("point", 2.0, position=(0.3, -0.3, 0.0))]
    a = renderer.render(CAM640, objects, color=True, label=True, look=Look("pbr", lights))
    b = renderer.render(CAM640, objects, color=True, label=True, look=Look("phong", lights))
    on = (a.label > 0) & (b.label > 0)
    mean_a, mean_b = a.color[on].mean(), b.color[on].mean()
    assert mean_a > 30 and abs(mean_b - mean_a) < 0.15 * mean_a, (mean_a, mean_b)
    corr = np.corrcoef(a.color[on].astype(float).ravel(), b.color[on].astype(float).ravel())[0, 1]
    assert corr > 0.9


def test_specular_adds_a_highlight_where_light_mirrors_into_the_camera(renderer):
    T = pose([0, 0, 0.6])
    lights = [Light("directional", 2.0, direction=(0, 0, 1))]  # a headlight: the box face mirrors it back
    matte = renderer.render(CAM640, [(BOX, T)], color=True, label=True, look=Look(lights=lights))
    shiny = renderer.render(CAM640, [(BOX, T)], color=True, label=True, look=Look(lights=lights, specular=0.5, shininess=16))
    on = matte.label > 0
    centre = matte.color[240, 313].astype(int)  # the front face, seen head-on: n = h
    assert 60 < centre.min() and np.all(shiny.color[240, 313] >= centre + 80)
    assert np.all(shiny.color[on] >= matte.color[on])
    np.testing.assert_array_equal(shiny.label, matte.label)
    with pytest.raises(BadInputError, match="specular"):
        renderer.render(CAM640, [(BOX, T)], color=True, look=Look(specular=-1.0))


def test_supersampling_blends_colour_edges_not_labels(renderer):
    objects = random_scene(np.random.default_rng(7), [BOX, CAN])
    kw = dict(color=True, label=True, depth=True, vertmap=True)
    one = renderer.render(CAM320, objects, look=Look(background=(0.0, 0.0, 1.0)), **kw)
    aa = renderer.render(CAM320, objects, look=Look(background=(0.0, 0.0, 1.0), antialias=3), **kw)
    assert np.mean(aa.label == one.label) >= 0.999  # the centre sample of each pixel: the same labels
    same = (aa.instance == one.instance) & (one.instance > 0)
    assert np.abs(aa.depth - one.depth)[same].max() <= 1e-5
    # edge pixels mix the object with the blue background: neither pure background nor as without antialiasing
    edge = (one.label > 0) & (np.roll(one.label, 1, axis=1) == 0)
    assert edge.sum() > 20
    changed = np.abs(aa.color[edge].astype(int) - one.color[edge].astype(int)).sum(axis=1) > 10
    assert changed.mean() > 0.5
    from scipy.ndimage import binary_erosion

    away = binary_erosion(one.label == 0, iterations=2)  # background two pixels from any object: pure blue
    assert away.sum() > 1000 and np.all(aa.color[away] == [0, 0, 255])
    with pytest.raises(BadInputError, match="antialias"):
        renderer.render(CAM320, objects, color=True, look=Look(antialias=2))
    with pytest.raises(BadInputError, match="antialias"):
        renderer.render(CAM320, objects, color=True, look=Look("pbr", antialias=3))


def test_unknown_shading_is_refused(renderer):
    with pytest.raises(BadInputError, match="shading"):
        renderer.render(Camera.from_K(K640, 64, 48), [(BOX, pose([0, 0, 1]))], label=True, look=Look("raytraced"))


def test_unlit_scenery_keeps_the_objects_and_paints_the_scenery_in_the_background(renderer):
    """Look.shade_scenery=False: the objects' pixels bit for bit as with lit scenery (colour included), the
    depth, ids and vertex map everywhere, and the table's pixels in the background colour (lit: not)."""
    objects = random_scene(np.random.default_rng(11), [BOX, CAN, BOX])
    lights = [Light("ambient", 0.4), Light("directional", 2.0), Light("point", 2.0, position=(0.2, -0.2, 0.0))]
    kw = dict(color=True, depth=True, label=True, vertmap=True, scenery=[("table", pose([0, 0.1, 1.4], (-2.2, 0, 0)))])
    lit = renderer.render(CAM320, objects, look=Look(lights=lights, background=(0.0, 0.0, 1.0)), **kw)
    unlit = renderer.render(CAM320, objects, look=Look(lights=lights, background=(0.0, 0.0, 1.0), shade_scenery=False), **kw)
    on = lit.instance > 0
    assert on.sum() > 2000 and lit.scenery_mask.sum() > 5000  # objects and table both in view
    for a, b in ((lit.instance, unlit.instance), (lit.depth, unlit.depth), (lit.vertmap, unlit.vertmap),
                 (lit.scenery_mask, unlit.scenery_mask), (lit.color[on], unlit.color[on])):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(unlit.color[unlit.scenery_mask], [[0, 0, 255]] * int(unlit.scenery_mask.sum()))
    assert (lit.color[lit.scenery_mask] != [0, 0, 255]).any(axis=1).mean() > 0.9  # lit, the table is shaded
    with pytest.raises(BadInputError, match="shade_scenery"):
        renderer.render(CAM320, objects, color=True, look=Look("pbr", shade_scenery=False))


_CHILD_CULL = textwrap.dedent(
    """
    import sys, numpy as np, trimesh
    from ycbvideo.geometry import axis_angle_to_matrix, make_pose
    from ycbvideo.geometry.camera import Camera
    from ycbvideo.render import Renderer
    cam = Camera.from_K(np.array({K}), 160, 120)
    T = make_pose(axis_angle_to_matrix(np.array([0.4, 0.7, 0.1])), np.array([0.0, 0.0, 0.6]))
    out = []
    for cull in (False, True):
        with Renderer({{"003_cracker_box": trimesh.creation.box((0.1, 0.06, 0.04))}}, cull_back_faces=cull,
                      shading="phong") as r:
            out.append(r.render(cam, [("003_cracker_box", T)], depth=True, color=True).depth)
    np.save(sys.argv[1], np.stack(out))
    """
)


def test_back_face_culling_keeps_the_front_faces(tmp_path):
    """The one-pass projection flips the rows (so the winding on screen is mirrored): culling must still
    remove the back faces only, i.e. a closed box renders the same depth with and without it."""
    K = (K640 / 4).copy()
    K[2, 2] = 1.0
    proc = subprocess.run([sys.executable, "-c", _CHILD_CULL.format(K=K.tolist()), str(tmp_path / "d.npy")],
                          env=dict(os.environ), capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    plain, culled = np.load(tmp_path / "d.npy")
    assert (plain > 0).sum() > 200
    np.testing.assert_array_equal(plain, culled)


def test_reused_across_sizes_without_reupload(renderer):
    """Models are uploaded once; framebuffers follow the image size (the last two kept) and the same scene
    renders the same after other sizes."""
    objects = random_scene(np.random.default_rng(9), [BOX, CAN])
    first = renderer.render(CAM320, objects, label=True, depth=True, color=True)
    vaos = {name: [p.vao for p in prims] for name, prims in renderer._gl._onepass._uploaded.items()}
    for w, h in ((160, 120), (320, 240), (64, 48), (200, 100)):
        renderer.render(Camera.from_K(K640 * [[w / 320], [h / 240], [1]], w, h), objects, label=True, color=True)
    again = renderer.render(CAM320, objects, label=True, depth=True, color=True)
    np.testing.assert_array_equal(again.label, first.label)
    np.testing.assert_array_equal(again.depth, first.depth)
    np.testing.assert_array_equal(again.color, first.color)
    assert {name: [p.vao for p in prims] for name, prims in renderer._gl._onepass._uploaded.items()} == vaos
    assert len(renderer._gl._onepass._targets) == 2
