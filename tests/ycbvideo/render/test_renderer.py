"""The headless renderer: metric depth, pixel-centre projection, occlusion, masks, vertex maps, the real
frame's label and vertmap, colour, platform choice, and rendering in spawned worker processes.

One Renderer serves the whole module (closing an EGL renderer terminates the display every renderer of
the process shares, so tests do not make a second one beside it).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
import trimesh

from ycbvideo.errors import BadInputError, ResourceError, UnknownObjectError
from ycbvideo.geometry import axis_angle_to_matrix, make_pose, nearest_rotation, project
from ycbvideo.models.classes import class_id
from ycbvideo.geometry.camera import Camera
from ycbvideo.render import Light, Look, Renderer, choose_gl_platform, default_lights, opengl_camera, probe_gl_platform
from ycbvideo.render.maps import decode_instances, instance_colors

PLANE = "036_wood_block"  # a 6 m x 6 m x 1 cm slab
BOX = "003_cracker_box"  # 10 x 6 x 4 cm
BOX2 = "004_sugar_box"  # 30 x 20 x 2 cm
BOX_SIZE = np.array([0.10, 0.06, 0.04])
BOX2_SIZE = np.array([0.30, 0.20, 0.02])
PLANE_THICKNESS = 0.01
W, H = 96, 72
# Focal lengths and principal point chosen so that no silhouette edge below falls near a pixel centre.
K_SMALL = np.array([[101.3, 0.0, 47.3], [0.0, 98.7, 35.6], [0.0, 0.0, 1.0]])
CAM_SMALL = Camera.from_K(K_SMALL, W, H)


def synthetic_meshes() -> dict[str, trimesh.Trimesh]:
    return {
        PLANE: trimesh.creation.box((6.0, 6.0, PLANE_THICKNESS)),
        BOX: trimesh.creation.box(BOX_SIZE),
        BOX2: trimesh.creation.box(BOX2_SIZE),
    }


@pytest.fixture(scope="module")
def renderer(request):
    """One renderer with the synthetic boxes, plus the real sample meshes where the shared data exists."""
    meshes = synthetic_meshes()
    try:
        real = request.getfixturevalue("real_models")
        meshes.update({m.name: m.mesh for m in real})
    except pytest.skip.Exception:
        pass
    r = Renderer(meshes)
    yield r
    r.close()


@pytest.fixture(params=["pbr", "phong"])
def shading(request) -> str:
    """Both pipelines: the two-pass pyrender one and the one-pass one must meet the same conventions."""
    return request.param


def pose(t, rotvec=(0.0, 0.0, 0.0)) -> np.ndarray:
    return make_pose(axis_angle_to_matrix(np.asarray(rotvec, dtype=float)), np.asarray(t, dtype=float))


def covered_range(lo: float, hi: float) -> tuple[int, int]:
    """First and last integer pixel centre inside the projected interval [lo, hi]."""
    return int(np.ceil(lo)), int(np.ceil(hi)) - 1


def box_rect_prediction(K, size, centre_z):
    """Pixel columns/rows covered by an axis-aligned box centred on the optical axis: its silhouette is its
    front face (z = centre_z - depth / 2) projected by the pinhole model."""
    zf = centre_z - size[2] / 2
    u = covered_range(K[0, 2] - K[0, 0] * size[0] / 2 / zf, K[0, 2] + K[0, 0] * size[0] / 2 / zf)
    v = covered_range(K[1, 2] - K[1, 1] * size[1] / 2 / zf, K[1, 2] + K[1, 1] * size[1] / 2 / zf)
    return u, v


def distance_to_polygon_edges(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """(N,) distance of each point to the nearest edge of a closed polygon (M x 2 vertices)."""
    a, b = polygon, np.roll(polygon, -1, axis=0)
    ab = b - a
    t = np.clip(np.einsum("nmk,mk->nm", points[:, None] - a[None], ab) / np.sum(ab * ab, axis=1), 0, 1)
    closest = a[None] + t[..., None] * ab[None]
    return np.linalg.norm(points[:, None] - closest, axis=-1).min(axis=1)


def rect_mask(u, v) -> np.ndarray:
    m = np.zeros((H, W), dtype=bool)
    m[v[0] : v[1] + 1, u[0] : u[1] + 1] = True
    return m


# ----------------------------------------------------------------------------- camera conversion


def test_projection_matrix_puts_opencv_pixel_centres_at_opengl_sample_points():
    K = np.array([[500.0, 3.0, 311.2], [0.0, 480.0, 243.7], [0.0, 0.0, 1.0]])  # with skew
    width, height, zn, zf = 640, 480, 0.1, 5.0
    P, T_cv_from_gl = opengl_camera(K, width, height, zn, zf)
    rng = np.random.default_rng(0)
    pts = np.c_[rng.uniform(-0.3, 0.3, (50, 2)), rng.uniform(0.2, 4.0, 50)]
    uv = project(K, pts)
    gl = (np.linalg.inv(T_cv_from_gl) @ np.c_[pts, np.ones(50)].T).T
    clip = (P @ gl.T).T
    ndc = clip[:, :3] / clip[:, 3:]
    # OpenGL samples column i at window x = i + 0.5; image row r (pyrender flips rows) at y = H - r - 0.5
    np.testing.assert_allclose((ndc[:, 0] + 1) * width / 2, uv[:, 0] + 0.5, atol=1e-9)
    np.testing.assert_allclose((ndc[:, 1] + 1) * height / 2, height - uv[:, 1] - 0.5, atol=1e-9)
    # the depth range [znear, zfar] maps to NDC [-1, 1]
    for z, want in ((zn, -1.0), (zf, 1.0)):
        c = P @ np.array([0.0, 0.0, -z, 1.0])
        assert c[2] / c[3] == pytest.approx(want)
    np.testing.assert_array_equal(T_cv_from_gl, np.diag([1.0, -1.0, -1.0, 1.0]))


def test_projection_rejects_bad_cameras():
    with pytest.raises(BadInputError, match="K"):
        opengl_camera(np.eye(3) * -1, 10, 10, 0.1, 1.0)
    with pytest.raises(BadInputError, match="znear"):
        opengl_camera(K_SMALL, W, H, 1.0, 0.5)
    with pytest.raises(BadInputError, match="image size"):
        opengl_camera(K_SMALL, 0, H, 0.1, 1.0)


# ----------------------------------------------------------------------------- metric depth, silhouettes


@pytest.mark.parametrize("z, znear", [(0.35, None), (1.0, None), (2.7, None), (0.06, 0.02)])
def test_plane_depth_reads_its_distance(renderer, shading, z, znear):
    # the slab's front face at distance z, filling the view (default znear 0.1 m, or closer)
    T = pose([0, 0, z + PLANE_THICKNESS / 2])
    res = renderer.render(CAM_SMALL, [(PLANE, T)], depth=True, label=True, znear=znear, look=Look(shading))
    assert res.depth.dtype == np.float32 and res.depth.shape == (H, W)
    assert np.all(res.label == class_id(PLANE))
    assert np.abs(res.depth - z).max() < 1e-5


def test_depth_is_zero_where_empty_and_clipped_beyond_zfar(renderer, shading):
    T = pose([0, 0, 0.8])
    res = renderer.render(CAM_SMALL, [(BOX, T)], depth=True, look=Look(shading))
    assert res.depth[0, 0] == 0 and res.depth[H // 2, W // 2] == pytest.approx(0.8 - BOX_SIZE[2] / 2, abs=1e-5)
    far = renderer.render(CAM_SMALL, [(BOX, T)], depth=True, zfar=0.7, look=Look(shading))
    assert not far.depth.any()


def test_box_silhouette_matches_pinhole_extent(renderer, shading):
    z = 0.6
    res = renderer.render(CAM_SMALL, [(BOX, pose([0, 0, z]))], label=True, depth=True, look=Look(shading))
    (u0, u1), (v0, v1) = box_rect_prediction(K_SMALL, BOX_SIZE, z)
    cols = np.nonzero(res.label.any(axis=0))[0]
    rows = np.nonzero(res.label.any(axis=1))[0]
    # exact (so within 1 px): a half-pixel convention error would move at least one edge
    assert (cols[0], cols[-1], rows[0], rows[-1]) == (u0, u1, v0, v1)
    np.testing.assert_array_equal(res.label > 0, rect_mask((u0, u1), (v0, v1)))


def test_rotated_box_silhouette_is_the_projected_hull_at_pixel_centres(renderer, shading):
    from matplotlib.path import Path as MplPath
    from scipy.spatial import ConvexHull

    T = pose([0.02, -0.015, 0.4], rotvec=(0.5, -0.7, 0.3))
    res = renderer.render(CAM_SMALL, [(BOX, T)], visible_masks=True, look=Look(shading))
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * BOX_SIZE / 2
    uv = project(K_SMALL, corners @ T[:3, :3].T + T[:3, 3])
    polygon = uv[ConvexHull(uv).vertices]
    vv, uu = np.mgrid[0:H, 0:W]
    centres = np.c_[uu.ravel(), vv.ravel()].astype(float)
    inside = MplPath(polygon).contains_points(centres).reshape(H, W)
    near_edge = (distance_to_polygon_edges(centres, polygon) < 0.02).reshape(H, W)
    mask = res.visible_masks[0]
    assert mask.sum() > 300
    # every pixel whose centre is clearly inside (outside) the projected hull is (is not) covered
    assert not np.any((mask != inside) & ~near_edge)


def test_vertmap_points_lie_on_the_model_surface_in_its_frame(renderer, shading):
    T = pose([-0.01, 0.01, 0.45], rotvec=(0.4, 0.9, -0.2))
    res = renderer.render(CAM_SMALL, [(BOX, T)], vertmap=True, depth=True, look=Look(shading))
    on = res.instance > 0
    assert on.sum() > 300 and res.vertmap.dtype == np.float32
    assert not res.vertmap[~on].any()
    p = res.vertmap[on].astype(np.float64)
    # a point on the box surface: inside the box, with one coordinate at a face
    excess = np.abs(p) - BOX_SIZE / 2
    assert excess.max() < 2e-5
    assert np.abs(excess.max(axis=1)).max() < 2e-5
    # and mapped back through the pose, it reproduces the rendered depth
    cam = p @ T[:3, :3].T + T[:3, 3]
    np.testing.assert_allclose(cam[:, 2], res.depth[on], atol=1e-6)


# ----------------------------------------------------------------------------- occlusion and masks


def two_box_scene():
    near = (BOX, pose([0.0, 0.0, 0.5]))
    far = (BOX2, pose([0.0, 0.0, 0.8]))
    return near, far


def test_label_occlusion_and_visible_vs_full_masks(renderer, shading):
    near, far = two_box_scene()
    res = renderer.render(CAM_SMALL, [far, near], label=True, visible_masks=True, full_masks=True, depth=True,
                          look=Look(shading))
    near_rect = rect_mask(*box_rect_prediction(K_SMALL, BOX_SIZE, 0.5))
    far_rect = rect_mask(*box_rect_prediction(K_SMALL, BOX2_SIZE, 0.8))
    assert far_rect.sum() > near_rect.sum() > 100 and np.all(far_rect[near_rect])  # the far box is partly hidden
    np.testing.assert_array_equal(res.label == class_id(BOX), near_rect)
    np.testing.assert_array_equal(res.label == class_id(BOX2), far_rect & ~near_rect)
    np.testing.assert_array_equal(res.full_masks[0], far_rect)
    np.testing.assert_array_equal(res.full_masks[1], near_rect)
    np.testing.assert_array_equal(res.visible_masks[0], far_rect & ~near_rect)
    np.testing.assert_array_equal(res.visible_masks[1], near_rect)
    np.testing.assert_allclose(res.visible_fraction(), [(far_rect & ~near_rect).sum() / far_rect.sum(), 1.0])
    np.testing.assert_array_equal(res.class_ids, [class_id(BOX2), class_id(BOX)])
    # depth: the near box's front face where it shows, the far box's elsewhere
    assert np.allclose(res.depth[near_rect], 0.5 - BOX_SIZE[2] / 2, atol=1e-5)
    assert np.allclose(res.depth[far_rect & ~near_rect], 0.8 - BOX2_SIZE[2] / 2, atol=1e-5)
    # the caller's order changes the instance numbering, not the picture
    swapped = renderer.render(CAM_SMALL, [near, far], label=True, look=Look(shading))
    np.testing.assert_array_equal(swapped.label, res.label)


def test_two_instances_of_one_class(renderer, shading):
    a = (BOX, pose([-0.07, 0.0, 0.6]))
    b = (BOX, pose([0.07, 0.0, 0.6]))
    res = renderer.render(CAM_SMALL, [a, b], label=True, visible_masks=True, look=Look(shading))
    m0, m1 = res.visible_masks
    assert m0.sum() > 100 and m1.sum() > 100 and not (m0 & m1).any()
    assert np.nonzero(m0.any(axis=0))[0].max() < np.nonzero(m1.any(axis=0))[0].min()  # a left of b
    np.testing.assert_array_equal(res.label > 0, m0 | m1)
    assert set(np.unique(res.label)) == {0, class_id(BOX)}


def test_look_is_one_frozen_record_checked_when_made():
    """Look: the renderer's defaults (its pipeline, default lights, black, no highlight, no supersampling),
    its lights kept as a tuple, bad values refused at construction naming the field."""
    look = Look()
    assert (look.shading, look.lights, look.background, look.specular, look.shininess, look.antialias) == (
        None, None, (0.0, 0.0, 0.0), 0.0, 32.0, 1)
    assert look.resolved_lights() == default_lights()
    lights = [Light("directional", 2.0)]
    given = Look("phong", lights)
    lights.append(Light("ambient", 0.3))  # the record keeps what it was given
    assert given.lights == (Light("directional", 2.0),) and given.resolved_lights() == given.lights
    with pytest.raises(BadInputError, match="antialias"):
        Look(antialias=2)
    with pytest.raises(BadInputError, match="shading"):
        Look("raytraced")
    with pytest.raises(AttributeError):
        look.specular = 1.0  # type: ignore[misc]


def test_instance_codes_round_trip():
    codes = instance_colors(70000)
    ids = decode_instances(codes.reshape(1, -1, 3))
    np.testing.assert_array_equal(ids[0], np.arange(1, 70001))


def test_reused_across_frames_without_reupload(renderer):
    near, far = two_box_scene()
    first = renderer.render(CAM_SMALL, [near, far], label=True, depth=True)
    buffers = {name: [p._vaid for p in mesh.primitives] for name, mesh in renderer._gl._meshes.items()}
    # frames with a different set of objects, more instances, another image size and camera
    renderer.render(CAM_SMALL, [(BOX2, pose([0.05, 0, 0.7])), (BOX2, pose([-0.05, 0, 0.9]))], label=True)
    renderer.render(CAM_SMALL.scaled(2, 2), [(PLANE, pose([0, 0, 1.0]))], depth=True, color=True)
    renderer.render(CAM_SMALL, [], depth=True)
    again = renderer.render(CAM_SMALL, [near, far], label=True, depth=True)
    np.testing.assert_array_equal(again.label, first.label)
    np.testing.assert_array_equal(again.depth, first.depth)
    assert {name: [p._vaid for p in mesh.primitives] for name, mesh in renderer._gl._meshes.items()} == buffers


def test_empty_scene(renderer, shading):
    res = renderer.render(CAM_SMALL, [], depth=True, label=True, vertmap=True, visible_masks=True, look=Look(shading))
    assert not res.depth.any() and not res.label.any() and not res.vertmap.any()
    assert res.visible_masks.shape == (0, H, W)


# ----------------------------------------------------------------------------- colour


def test_color_follows_the_lights_and_background(renderer, shading):
    T = pose([0, 0, 0.6])
    from scipy.ndimage import binary_erosion

    interior = binary_erosion(rect_mask(*box_rect_prediction(K_SMALL, BOX_SIZE, 0.6)))  # off the blended edge
    dark = renderer.render(CAM_SMALL, [(BOX, T)], color=True, look=Look(shading, [], background=(0.0, 0.0, 1.0)))
    assert dark.color.shape == (H, W, 3) and dark.color.dtype == np.uint8
    assert not dark.color[interior].any()
    np.testing.assert_array_equal(dark.color[0, 0], [0, 0, 255])
    lit = renderer.render(CAM_SMALL, [(BOX, T)], color=True, look=Look(shading, [Light("directional", 3.0)]))
    brighter = renderer.render(CAM_SMALL, [(BOX, T)], color=True, look=Look(shading, [Light("directional", 6.0)]))
    red = renderer.render(CAM_SMALL, [(BOX, T)], color=True, look=Look(shading, [Light("ambient", 0.5, color=(1, 0, 0))]))
    default = renderer.render(CAM_SMALL, [(BOX, T)], color=True, look=Look(shading))
    assert lit.color[interior].min() > 40 and not lit.color[0, 0].any()
    assert brighter.color[interior].mean() > lit.color[interior].mean() + 20
    assert red.color[interior][:, 0].min() > 40 and not red.color[interior][:, 1:].any()
    assert default.color[interior].min() > 40


def test_bad_light_specs():
    with pytest.raises(BadInputError, match="Light.kind"):
        Light("spot")
    with pytest.raises(BadInputError, match="Light.color"):
        Light(color=(2.0, 0.0, 0.0))
    with pytest.raises(BadInputError, match="Light.direction"):
        Light("directional", direction=(0.0, 0.0, 0.0))


# ----------------------------------------------------------------------------- bad input


def test_render_errors_name_the_problem(renderer):
    T = pose([0, 0, 0.5])
    with pytest.raises(UnknownObjectError):
        renderer.render(CAM_SMALL, [("999_nothing", T)], label=True)
    with pytest.raises(BadInputError, match=r"objects\[1\].*no model"):
        renderer.render(CAM_SMALL, [(BOX, T), ("011_banana", T)], label=True)
    with pytest.raises(BadInputError, match=r"objects\[0\] T_cam_from_obj.*rigid"):
        renderer.render(CAM_SMALL, [(BOX, T * 2)], label=True)
    with pytest.raises(BadInputError, match=r"objects\[0\] T_cam_from_obj.*shape"):
        renderer.render(CAM_SMALL, [(BOX, T[:3])], label=True)
    with pytest.raises(BadInputError, match="no output"):
        renderer.render(CAM_SMALL, [(BOX, T)])
    mirrored = T.copy()
    mirrored[:3, 0] *= -1.0  # a reflection
    with pytest.raises(BadInputError, match=r"objects\[1\] T_cam_from_obj.*not a rotation"):
        renderer.render(CAM_SMALL, [(BOX, T), (BOX, mirrored)], label=True)
    # a rotation within rounding is drawn as its nearest rotation (all of a scene's found in one call)
    rounded = pose([0.02, 0, 0.6], (0.3, 0.2, 0.1))
    rounded[:3, :3] += 1e-3 * np.array([[1.0, -2.0, 0.5], [0.0, 1.0, 2.0], [-1.0, 0.5, 0.0]])
    exact = rounded.copy()
    exact[:3, :3] = nearest_rotation(rounded[:3, :3])[0]
    both = renderer.render(CAM_SMALL, [(BOX2, pose([0, 0, 0.9])), (BOX, rounded)], depth=True)
    nearest = renderer.render(CAM_SMALL, [(BOX2, pose([0, 0, 0.9])), (BOX, exact)], depth=True)
    np.testing.assert_array_equal(both.depth, nearest.depth)
    assert (both.instance == 2).sum() > 100
    # a class id works like its name
    by_id = renderer.render(CAM_SMALL, [(class_id(BOX), T)], label=True)
    by_name = renderer.render(CAM_SMALL, [(BOX, T)], label=True)
    np.testing.assert_array_equal(by_id.label, by_name.label)


def test_models_are_checked():
    with pytest.raises(UnknownObjectError):
        Renderer({"not_a_class": trimesh.creation.box((0.1, 0.1, 0.1))})
    with pytest.raises(BadInputError, match="no object models"):
        Renderer({})


# ----------------------------------------------------------------------------- the real frame


def test_real_frame_label_and_vertmap_match_the_dataset(renderer, shading, real_frame_prefix):
    from ycbvideo.formats.native import read_frame

    frame = read_frame(real_frame_prefix)
    res = renderer.render(frame.camera, frame.objects, label=True, vertmap=True, look=Look(shading))
    assert len(frame.objects) == 3
    for obj in frame.objects:
        ours, theirs = res.label == obj.class_id, frame.label == obj.class_id
        iou = (ours & theirs).sum() / (ours | theirs).sum()
        assert iou >= 0.97, (obj.name, iou)
    both = (res.label > 0) & (res.label == frame.label) & frame.vertmap.any(axis=-1)
    assert both.sum() > 0.9 * (frame.label > 0).sum()
    diff = np.linalg.norm(res.vertmap[both] - frame.vertmap[both], axis=-1)
    assert np.median(diff) < 1e-3
    for obj in frame.objects:  # per object too
        sel = both & (res.label == obj.class_id)
        assert np.median(np.linalg.norm(res.vertmap[sel] - frame.vertmap[sel], axis=-1)) < 1e-3, obj.name


# ----------------------------------------------------------------------------- platforms and processes


def test_platform_choice_respects_the_user_and_falls_back():
    calls = []

    def probe(works):
        def run(name):
            calls.append(name)
            return None if name in works else f"{name} broken"

        return run

    assert choose_gl_platform({"PYOPENGL_PLATFORM": "osmesa"}, probe(set())) == "osmesa" and calls == []
    assert choose_gl_platform({}, probe({"egl", "osmesa"})) == "egl" and calls == ["egl"]
    calls.clear()
    assert choose_gl_platform({}, probe({"osmesa"})) == "osmesa" and calls == ["egl", "osmesa"]
    with pytest.raises(ResourceError, match="egl: egl broken; osmesa: osmesa broken"):
        choose_gl_platform({}, probe(set()))


def test_probe_reports_working_and_broken_platforms():
    assert probe_gl_platform("egl") is None
    assert "Unsupported" in probe_gl_platform("no_such_platform")


_CHILD_RENDER = textwrap.dedent(
    """
    import sys, numpy as np, trimesh
    from ycbvideo.geometry import make_pose
    from ycbvideo.geometry.camera import Camera
    from ycbvideo.render import Look, Renderer
    cam = Camera.from_K(np.array({K}), {W}, {H})
    with Renderer({{"003_cracker_box": trimesh.creation.box({size})}}) as r:
        T = make_pose(np.eye(3), np.array([0.01, 0.0, 0.6]))
        res = r.render(cam, [("003_cracker_box", T)], label=True, depth=True)
        phong = r.render(cam, [("003_cracker_box", T)], depth=True, color=True, look=Look("phong"))
        print(r.platform)
        np.save(sys.argv[1], res.depth)
        np.save(sys.argv[1] + ".phong.npy", phong.depth)
    """
)


def run_child(code: str, env: dict, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code, *args], env=env, capture_output=True, text=True, timeout=120)


def test_osmesa_fallback_renders_like_egl(renderer, tmp_path):
    code = _CHILD_RENDER.format(K=K_SMALL.tolist(), size=BOX_SIZE.tolist(), W=W, H=H)
    env = dict(os.environ, PYOPENGL_PLATFORM="osmesa")
    proc = run_child(code, env, str(tmp_path / "d.npy"))
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "osmesa"
    ours = renderer.render(CAM_SMALL, [(BOX, pose([0.01, 0.0, 0.6]))], depth=True).depth
    theirs = np.load(tmp_path / "d.npy")
    np.testing.assert_array_equal(theirs > 0, ours > 0)
    assert np.abs(theirs - ours).max() < 1e-5
    one_pass = np.load(tmp_path / "d.npy.phong.npy")  # the one-pass pipeline works on OSMesa's 3.3 core too
    np.testing.assert_array_equal(one_pass > 0, ours > 0)
    assert np.abs(one_pass - ours).max() < 1e-5


def test_automatic_choice_without_platform_set_and_clear_error_after_opengl_import(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "PYOPENGL_PLATFORM"}
    code = _CHILD_RENDER.format(K=K_SMALL.tolist(), size=BOX_SIZE.tolist(), W=W, H=H)
    proc = run_child(code, env, str(tmp_path / "d.npy"))
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "egl"
    late = "import OpenGL.GL\n" + code
    proc = run_child(late, env, str(tmp_path / "e.npy"))
    assert proc.returncode != 0 and "ResourceError" in proc.stderr and "PYOPENGL_PLATFORM" in proc.stderr


def _render_in_worker(z: float) -> np.ndarray:
    """Worker: its own renderer (created after the process started), one label image."""
    with Renderer(synthetic_meshes()) as r:
        return r.render(CAM_SMALL, [(BOX, pose([0.0, 0.0, z])), (PLANE, pose([0, 0, 1.5]))], label=True).label


def test_rendering_in_two_spawned_workers(renderer):
    zs = [0.5, 0.7, 0.9, 1.1]
    expected = [renderer.render(CAM_SMALL, [(BOX, pose([0, 0, z])), (PLANE, pose([0, 0, 1.5]))], label=True).label
                for z in zs]
    # this process holds an EGL context: workers must be spawned, not forked
    with mp.get_context("spawn").Pool(2) as pool:
        labels = pool.map(_render_in_worker, zs, chunksize=1)
    for got, want in zip(labels, expected):
        np.testing.assert_array_equal(got, want)
    assert len({int((lab == class_id(BOX)).sum()) for lab in labels}) == 4
