"""The procedural proxy models: files in the YCB layout, watertight solids of the catalogue's sizes,
surface points, determinism, the symmetric prisms' exact symmetry, open vessels, loading and rendering."""

from __future__ import annotations

import hashlib
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ycbvideo.errors import UnknownObjectError
from ycbvideo.geometry.points import points_diameter
from ycbvideo.models.classes import CLASS_NAMES
from ycbvideo.models.model_set import ModelSet
from ycbvideo.models.proxies import CATALOGUE, make_proxies, proxy_mesh, proxy_spec

REPO = Path(__file__).resolve().parents[3]

# YCB-Video model diameters (mm), BOP ycbv models_info, class order: an independent reference for sizes
YCBV_DIAMETERS_MM = (
    172.16, 269.58, 198.38, 120.66, 199.79, 90.17, 142.58, 114.39, 129.73, 198.40, 263.60,
    260.76, 162.27, 126.86, 230.44, 237.30, 204.11, 121.46, 183.08, 231.39, 102.92,
)  # fmt: skip
GENUS = {"025_mug": 1, "019_pitcher_base": 1, "037_scissors": 2}  # handles and finger loops


@pytest.fixture(scope="module")
def proxies(tmp_path_factory) -> tuple[Path, ModelSet]:
    root = tmp_path_factory.mktemp("proxies") / "models"
    return root, make_proxies(root)


def load_obj(path: Path):
    import trimesh

    return trimesh.load(path, force="mesh", process=False)


def welded(mesh):
    m = mesh.copy()
    m.merge_vertices(merge_tex=True, merge_norm=True)
    return m


def file_hashes(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(root.rglob("*")) if p.is_file()}


# --- catalogue and layout --------------------------------------------------------------------------


def test_class_names_are_the_ycbv_classes(proxies):
    _, models = proxies
    assert tuple(s.name for s in CATALOGUE) == CLASS_NAMES
    assert models.names == list(CLASS_NAMES)


def test_files_in_ycb_layout(proxies):
    root, _ = proxies
    for name in CLASS_NAMES:
        folder = root / name
        assert sorted(p.name for p in folder.iterdir()) == ["points.xyz", "texture_map.png", "textured.mtl", "textured.obj"]
        assert "map_Kd texture_map.png" in (folder / "textured.mtl").read_text()
        assert (folder / "textured.obj").read_text().splitlines()[1] == "mtllib textured.mtl"
        lines = (folder / "points.xyz").read_text().splitlines()
        assert len(lines) == 2620
        assert all(re.fullmatch(r"-?\d\.\d{6} -?\d\.\d{6} -?\d\.\d{6}", ln) for ln in lines[:50])


# --- geometry --------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", CLASS_NAMES)
def test_mesh_is_a_closed_solid_of_catalogue_size(proxies, name):
    root, _ = proxies
    mesh = load_obj(root / name / "textured.obj")
    solid = welded(mesh)
    assert solid.is_watertight and solid.is_winding_consistent
    assert solid.volume > 0
    # the OBJ stores each surface point once: welding by position recovers exactly its 'v' lines
    n_v = sum(1 for ln in (root / name / "textured.obj").read_text().splitlines() if ln.startswith("v "))
    assert len(solid.vertices) == n_v
    assert solid.euler_number == 2 - 2 * GENUS.get(name, 0)
    dims = np.array(proxy_spec(name).dims)
    np.testing.assert_allclose(mesh.extents, dims, atol=1e-3)
    np.testing.assert_allclose(mesh.bounds.mean(axis=0), 0.0, atol=2e-6)
    assert 700 <= len(mesh.faces) <= 10_000


@pytest.mark.parametrize("name", CLASS_NAMES)
def test_mesh_does_not_intersect_itself(proxies, name):
    o3d = pytest.importorskip("open3d")
    root, _ = proxies
    solid = welded(load_obj(root / name / "textured.obj"))
    mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(solid.vertices), o3d.utility.Vector3iVector(solid.faces))
    assert mesh.is_edge_manifold() and mesh.is_vertex_manifold()
    assert not mesh.is_self_intersecting()


def test_proxy_mesh_in_memory_matches_the_file(proxies):
    root, _ = proxies
    solid = proxy_mesh("025_mug")
    assert solid.is_watertight and solid.volume > 0
    loaded = welded(load_obj(root / "025_mug" / "textured.obj"))
    np.testing.assert_allclose(np.sort(solid.vertices, axis=0), np.sort(loaded.vertices, axis=0), atol=1e-9)
    assert abs(solid.volume - loaded.volume) < 1e-12
    textured = proxy_mesh("025_mug", textured=True)
    assert textured.visual.kind == "texture" and textured.visual.uv.shape == (len(textured.vertices), 2)


@pytest.mark.parametrize("name", CLASS_NAMES)
def test_points_lie_on_the_surface_and_cover_it(proxies, name):
    import trimesh

    root, models = proxies
    pts = models[name].points
    assert pts.shape == (2620, 3)
    mesh = load_obj(root / name / "textured.obj")
    _, dist, _ = trimesh.proximity.closest_point(mesh, pts)
    assert dist.max() < 1e-5
    # spread over the whole object, not bunched in one place
    assert np.all(np.ptp(pts, axis=0) > 0.9 * mesh.extents)


def test_diameters_load_back_and_match_the_real_objects(proxies):
    from scipy.spatial import ConvexHull

    root, models = proxies
    assert len(models) == 21
    for name, published_mm in zip(CLASS_NAMES, YCBV_DIAMETERS_MM):
        v = welded(load_obj(root / name / "textured.obj")).vertices
        hull = v[ConvexHull(v).vertices]
        exact = float(np.linalg.norm(hull[:, None] - hull[None], axis=-1).max())
        d = models[name].diameter
        assert d <= exact + 1e-6
        assert d > 0.96 * exact, name
        assert abs(d - points_diameter(models[name].points)) < 1e-12
        assert abs(exact * 1000 - published_mm) < 0.1 * published_mm, (name, exact * 1000, published_mm)


def first_hits(mesh, origin, direction):
    locs, _, _ = mesh.ray.intersects_location([origin], [direction], multiple_hits=True)
    return locs[np.argsort(-locs[:, 2])]


@pytest.mark.parametrize("name, bottom", [("024_bowl", 0.005), ("025_mug", 0.006)])
def test_bowl_and_mug_are_open(proxies, name, bottom):
    root, _ = proxies
    mesh = welded(load_obj(root / name / "textured.obj"))
    lo, hi = mesh.bounds
    axis_x = lo[0] + 0.5 * proxy_spec(name).dims[1]  # the mug's handle is on +x
    hits = first_hits(mesh, [axis_x, 0.0, hi[2] + 0.05], [0.0, 0.0, -1.0])
    # looking down the axis: the inner bottom, then the outer bottom; no lid
    assert len(hits) == 2
    assert hits[0, 2] == pytest.approx(lo[2] + bottom, abs=5e-4)
    assert hits[1, 2] == pytest.approx(lo[2], abs=1e-4)


def test_a_closed_can_is_not_open(proxies):
    root, _ = proxies
    mesh = welded(load_obj(root / "005_tomato_soup_can" / "textured.obj"))
    hits = first_hits(mesh, [0.0, 0.0, mesh.bounds[1][2] + 0.05], [0.0, 0.0, -1.0])
    assert len(hits) == 2 and hits[0, 2] > mesh.bounds[1][2] - 0.005


# --- determinism -----------------------------------------------------------------------------------


def test_two_runs_write_identical_files(proxies, tmp_path):
    root, _ = proxies
    other = tmp_path / "again"
    env = dict(os.environ, PYTHONHASHSEED="12345")
    code = "import sys; from ycbvideo.models.proxies import make_proxies; make_proxies(sys.argv[1])"
    subprocess.run([sys.executable, "-c", code, str(other)], check=True, cwd=REPO, env=env, timeout=300)
    first, second = file_hashes(root), file_hashes(other)
    assert len(first) == 4 * 21
    assert first == second


# --- symmetry --------------------------------------------------------------------------------------


def rotation(axis: np.ndarray, quarter_turns: int) -> np.ndarray:
    """Exact rotation matrix by quarter_turns x 90 degrees about a unit axis with entries in {0, +-1}
    (or a face diagonal, for half turns)."""
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    angle = quarter_turns * np.pi / 2
    R = np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K
    return np.round(R, 12)


def prism_group(long_axis: int) -> list[np.ndarray]:
    """The 8 rotations of a square prism long along ``long_axis``."""
    e = np.eye(3)
    u, v = e[(long_axis + 1) % 3], e[(long_axis + 2) % 3]
    group = [rotation(e[long_axis], k) for k in range(4)]
    group += [rotation(d, 2) for d in (u, v, u + v, u - v)]
    return group


def surface_uv(mesh, points: np.ndarray) -> np.ndarray:
    """(n, 2) texture coordinates of surface points: barycentric on the nearest triangle's UVs."""
    import trimesh

    _, _, tri = trimesh.proximity.closest_point(mesh, points)
    bary = trimesh.triangles.points_to_barycentric(mesh.triangles[tri], points)
    return (mesh.visual.uv[mesh.faces[tri]] * bary[..., None]).sum(axis=1)


def sample_texture(image: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """(n, 3) bilinear samples of an (H, W, 3) image at (n, 2) UVs (v up, texel centres at +0.5)."""
    h, w = image.shape[:2]
    x, y = uv[:, 0] * w - 0.5, (1.0 - uv[:, 1]) * h - 0.5
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    img = image.astype(np.float64)

    def at(yy, xx):
        return img[np.clip(yy, 0, h - 1), np.clip(xx, 0, w - 1)]

    top = at(y0, x0) * (1 - fx) + at(y0, x0 + 1) * fx
    bot = at(y0 + 1, x0) * (1 - fx) + at(y0 + 1, x0 + 1) * fx
    return top * (1 - fy) + bot * fy


def texture_colours(mesh, image: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(n, 3) texture colours at surface points, through the mesh's UVs."""
    return sample_texture(image, surface_uv(mesh, points))


@pytest.mark.parametrize("name", ["036_wood_block", "061_foam_brick"])
def test_symmetric_prisms_are_invariant_in_shape_and_texture(proxies, name):
    from PIL import Image

    root, models = proxies
    spec = proxy_spec(name)
    mesh = load_obj(root / name / "textured.obj")
    image = np.asarray(Image.open(root / name / "texture_map.png").convert("RGB"))
    half = 0.5 * np.array(spec.dims)
    key = lambda p: {tuple(q) for q in np.round(p, 6).tolist()}  # noqa: E731
    triangles = lambda tris: {tuple(sorted(map(tuple, t))) for t in np.round(tris, 6).tolist()}  # noqa: E731
    verts, tris = key(mesh.vertices), triangles(mesh.triangles)
    pts = models[name].points
    near_edge = (np.abs(pts) > half - 0.001).sum(axis=1) >= 2
    pts = pts[~near_edge][:600]
    colours = texture_colours(mesh, image, pts)
    group = prism_group(spec.symmetry_axis)
    assert len({tuple(R.ravel()) for R in group}) == 8
    for R in group:
        assert key(mesh.vertices @ R.T) == verts
        assert triangles(mesh.triangles @ R.T) == tris
        turned = texture_colours(mesh, image, pts @ R.T)
        assert np.abs(turned - colours).max() < 0.5
    # and the texture is not trivially uniform: the check above has something to compare
    assert colours.std(axis=0).max() > 3.0


def test_an_asymmetric_box_fails_the_symmetry_check(proxies):
    from PIL import Image

    root, models = proxies
    mesh = load_obj(root / "009_gelatin_box" / "textured.obj")
    image = np.asarray(Image.open(root / "009_gelatin_box" / "texture_map.png").convert("RGB"))
    half = 0.5 * np.array(proxy_spec("009_gelatin_box").dims)
    pts = models["009_gelatin_box"].points
    pts = pts[(np.abs(pts) > half - 0.001).sum(axis=1) < 2][:300]
    turned = texture_colours(mesh, image, pts @ rotation([0, 0, 1], 2).T)
    assert np.abs(turned - texture_colours(mesh, image, pts)).max() > 50


# --- textures and rendering ------------------------------------------------------------------------


def test_textures_load_back_through_trimesh(proxies):
    root, _ = proxies
    means = []
    for name in CLASS_NAMES:
        mesh = load_obj(root / name / "textured.obj")
        assert mesh.visual.kind == "texture"
        uv = mesh.visual.uv
        assert uv.shape == (len(mesh.vertices), 2) and uv.min() >= 0.0 and uv.max() <= 1.0
        image = np.asarray(mesh.visual.material.image.convert("RGB"))
        assert image.shape[0] == image.shape[1] == proxy_spec(name).texture_size
        assert image.std() > 3.0
        means.append(image.reshape(-1, 3).mean(axis=0))
    means = np.array(means)
    gaps = np.linalg.norm(means[:, None] - means[None], axis=-1) + np.eye(len(means)) * 1e9
    assert gaps.min() > 1.0  # every class's texture differs from every other's


def look_from(distance: float) -> np.ndarray:
    """Object pose in pyrender's camera frame (camera looks along -z): in front, turned to show 3 sides."""
    from scipy.spatial.transform import Rotation

    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", [-60, 0, 35], degrees=True).as_matrix()
    T[:3, 3] = [0.0, 0.0, -distance]
    return T


W, H, YFOV = 320, 240, np.pi / 4


@pytest.fixture(scope="module")
def renderer():
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    try:
        import pyrender

        r = pyrender.OffscreenRenderer(W, H)
    except Exception as e:  # no EGL/OSMesa here
        pytest.skip(f"no offscreen renderer: {e}")
    yield r
    r.delete()


def render(renderer, mesh, T: np.ndarray, flat: bool = False) -> tuple[np.ndarray, np.ndarray]:
    import pyrender

    scene = pyrender.Scene(ambient_light=[1.0] * 3 if flat else [0.4] * 3, bg_color=[0, 0, 0, 0])
    scene.add(pyrender.Mesh.from_trimesh(mesh), pose=T)
    scene.add(pyrender.PerspectiveCamera(yfov=YFOV, aspectRatio=W / H), pose=np.eye(4))
    if not flat:
        scene.add(pyrender.DirectionalLight(intensity=2.5), pose=np.eye(4))
    return renderer.render(scene, flags=pyrender.RenderFlags.FLAT if flat else pyrender.RenderFlags.NONE)


def test_every_proxy_renders_with_its_texture(proxies, renderer):
    """Unlit renders show, at each pixel, the texture colour of the surface point seen there."""
    _, models = proxies
    rng = np.random.default_rng(0)
    f = 0.5 * H / np.tan(0.5 * YFOV)
    right, flipped = [], []
    for m in models:
        T = look_from(1.6 * m.diameter)
        colour, depth = render(renderer, m.mesh, T, flat=True)
        v, u = np.nonzero(depth > 0)
        assert len(v) > 3000, m.name
        pick = rng.choice(len(v), 800, replace=False)
        v, u = v[pick], u[pick]
        z = depth[v, u]
        cam = np.stack([(u + 0.5 - 0.5 * W) / f * z, -(v + 0.5 - 0.5 * H) / f * z, -z, np.ones_like(z)], axis=1)
        points = (np.linalg.inv(T) @ cam.T).T[:, :3]
        image = np.asarray(m.mesh.visual.material.image.convert("RGB"))
        uv = surface_uv(m.mesh, points)
        seen = colour[v, u].astype(np.float64)
        err = np.abs(sample_texture(image, uv) - seen).max(axis=1)
        assert np.median(err) < 8.0, (m.name, np.median(err))
        right.append(err)
        flipped.append(np.abs(sample_texture(image[::-1], uv) - seen).max(axis=1))
    # the comparison can tell: the same texture upside down does not match
    assert np.median(np.concatenate(right)) < 3.0 < 20.0 < np.median(np.concatenate(flipped))


@pytest.mark.parametrize("name", ["036_wood_block", "061_foam_brick"])
def test_symmetric_prisms_render_identically_after_a_symmetry_turn(proxies, renderer, name):
    _, models = proxies
    mesh = models[name].mesh
    T = look_from(2.2 * models[name].diameter)
    ref, _ = render(renderer, mesh, T)
    axis = proxy_spec(name).symmetry_axis

    def turned(R: np.ndarray) -> np.ndarray:
        G = np.eye(4)
        G[:3, :3] = R
        return np.abs(render(renderer, mesh, T @ G)[0].astype(int) - ref.astype(int))

    for R in prism_group(axis)[1:]:
        diff = turned(R)  # equal up to the rasteriser's texture-filtering rounding
        assert diff.max() <= 2 and (diff > 0).mean() < 0.01
    # a quarter turn about a short axis is no symmetry: it shows
    assert (turned(rotation(np.eye(3)[(axis + 1) % 3], 1)) > 20).mean() > 0.02


# --- bad input -------------------------------------------------------------------------------------


def test_unknown_class_names_are_refused(tmp_path):
    with pytest.raises(UnknownObjectError, match="099_nothing"):
        make_proxies(tmp_path, ["099_nothing"])
    assert not any(tmp_path.iterdir())
    with pytest.raises(UnknownObjectError):
        proxy_mesh("bowl")


def test_a_subset_is_written_and_loaded_alone(tmp_path):
    models = make_proxies(tmp_path, ["061_foam_brick", "009_gelatin_box"])
    assert models.names == ["009_gelatin_box", "061_foam_brick"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["009_gelatin_box", "061_foam_brick"]
