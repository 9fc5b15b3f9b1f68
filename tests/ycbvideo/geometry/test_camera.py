"""Pins the camera conventions: OpenCV pinhole projection (pixel centres at integers, skew included), K first in
every function, batched shapes, the YCB-Video cameras (their files: tests/ycbvideo/formats/test_camera_files.py)."""

from dataclasses import replace

import numpy as np
import pytest

from ycbvideo import geometry as g
from ycbvideo.errors import BadInputError
from ycbvideo.geometry.camera import YCBV_CAMERA_CMU, YCBV_CAMERA_UW, Camera, ycbv_camera_for_video


def test_projection_opencv_convention():
    K = YCBV_CAMERA_UW.K
    # the optical axis lands on the principal point; +x right -> larger u, +y down -> larger v
    uv = g.project(K, np.array([[0.0, 0.0, 1.0], [0.1, 0.0, 1.0], [0.0, 0.1, 2.0]]))
    np.testing.assert_allclose(uv[0], [K[0, 2], K[1, 2]])
    np.testing.assert_allclose(uv[1], [K[0, 2] + 0.1 * K[0, 0], K[1, 2]])
    np.testing.assert_allclose(uv[2], [K[0, 2], K[1, 2] + 0.05 * K[1, 1]])


def test_backproject_inverts_project():
    rng = np.random.default_rng(2)
    K = YCBV_CAMERA_CMU.K
    p = rng.uniform([-0.3, -0.3, 0.4], [0.3, 0.3, 1.5], size=(100, 3))
    np.testing.assert_allclose(g.backproject(K, g.project(K, p), p[:, 2]), p, atol=1e-12)


def test_depth_image_point_cloud_round_trip():
    K = Camera(500.0, 500.0, 31.5, 23.5, 64, 48).K
    depth = np.zeros((48, 64), np.float32)
    depth[10:30, 5:50] = np.linspace(0.5, 1.2, 45, dtype=np.float32)[None, :]
    pts, pix = g.depth_to_points(K, depth)
    assert pts.shape == (20 * 45, 3)
    # pixel (row 10, col 5) back-projects on the ray through its centre
    i = np.flatnonzero((pix[:, 0] == 10) & (pix[:, 1] == 5))[0]
    np.testing.assert_allclose(pts[i], [(5 - 31.5) / 500 * 0.5, (10 - 23.5) / 500 * 0.5, 0.5], atol=1e-7)
    np.testing.assert_allclose(g.points_to_depth(K, pts, 64, 48), depth, atol=1e-7)


def test_a_crops_point_cloud_is_the_images_at_its_origin():
    """depth_to_points of a crop with its origin: the whole image's points and pixels there, bit for bit."""
    K = Camera(500.0, 501.0, 31.5, 23.5, 64, 48).K
    depth = np.random.default_rng(3).uniform(0.4, 1.5, (48, 64)).astype(np.float32)
    mask = np.zeros((48, 64), bool)
    mask[12:40, 20:61] = True
    mask[15, 30] = False
    pts, pix = g.depth_to_points(K, depth, mask)
    crop_pts, crop_pix = g.depth_to_points(K, depth[9:44, 17:63], mask[9:44, 17:63], origin=(17, 9))
    assert np.array_equal(crop_pts, pts) and np.array_equal(crop_pix, pix) and len(pts) == 28 * 41 - 1


def test_ycbv_cameras():
    assert ycbv_camera_for_video(59) is YCBV_CAMERA_UW
    assert ycbv_camera_for_video(60) is YCBV_CAMERA_CMU
    assert (YCBV_CAMERA_UW.fx, YCBV_CAMERA_UW.cy) == (1066.778, 241.3109)
    assert (YCBV_CAMERA_CMU.fy, YCBV_CAMERA_CMU.cx) == (1078.189, 323.7872)


def test_pixel_rays_of_any_shape_project_back_with_skew():
    """One back-projection for every package: grid-shaped rays (tracking, the noise model) and point lists
    (ICP) of a skewed camera project back onto their pixels."""
    from ycbvideo.geometry import backproject, pixel_rays, project

    K = np.array([[600.0, 3.0, 320.5], [0.0, 610.0, 240.25], [0.0, 0.0, 1.0]])
    v, u = np.mgrid[0:4, 0:5].astype(float) * 37.0
    grid = np.stack([u, v], axis=-1)
    rays = pixel_rays(K, grid)
    assert rays.shape == (4, 5, 3) and np.all(rays[..., 2] == 1.0)
    pts = rays.reshape(-1, 3) * 0.8
    np.testing.assert_allclose(project(K, pts), grid.reshape(-1, 2), atol=1e-9)
    np.testing.assert_allclose(backproject(K, grid.reshape(-1, 2), np.full(20, 0.8)), pts, atol=1e-12)


def test_projection_is_batched_over_any_leading_shape():
    """project / backproject take ... x 3 points and ... x 2 pixels: a 2 x 3 x 3 block equals its rows."""
    K = np.array([[600.0, 2.0, 320.0], [0.0, 590.0, 240.0], [0.0, 0.0, 1.0]])
    p = np.random.default_rng(4).uniform([-0.2, -0.2, 0.5], [0.2, 0.2, 1.5], size=(2, 3, 3))
    uv = g.project(K, p)
    assert uv.shape == (2, 3, 2)
    np.testing.assert_allclose(uv.reshape(-1, 2), g.project(K, p.reshape(-1, 3)), atol=0)
    np.testing.assert_allclose(g.backproject(K, uv, p[..., 2]), p, atol=1e-12)
    with pytest.raises(BadInputError, match="points_cam"):
        g.project(K, p[..., :2])
    with pytest.raises(BadInputError, match="depth"):
        g.backproject(K, uv, p[0, :, 2])


def test_depth_to_points_takes_the_intrinsics_first():
    """All projection functions take K first; the 0.1 order (depth, K) is a shape error naming K."""
    depth = np.full((48, 64), 0.5, np.float32)
    K = Camera(500.0, 500.0, 31.5, 23.5, 64, 48).K
    with pytest.raises(BadInputError, match="K"):
        g.depth_to_points(depth, K)
    with pytest.raises(BadInputError, match="K"):
        g.points_to_depth(np.zeros((5, 3)) + [0, 0, 1], K, 64, 48)


def test_scaled_camera_keeps_pixel_centres_at_integers_and_refuses_fractional_sizes():
    from ycbvideo.geometry.camera import YCBV_CAMERA_UW, scale_intrinsics

    cam = replace(YCBV_CAMERA_UW, factor_depth=10000.0, distortion=(0.1, 0.0, 0.0, 0.0))
    half = cam.scaled(0.5, 0.5)
    assert (half.width, half.height, half.name, half.factor_depth, half.distortion) == (320, 240, "asus-uw", 10000.0,
                                                                                         (0.1, 0.0, 0.0, 0.0))
    p = np.array([[0.03, -0.02, 0.7], [-0.1, 0.05, 1.3]])
    uv, uv_half = g.project(cam.K, p), g.project(half.K, p)
    # the image's edge (u = -0.5) stays its edge: a point at full-size u is at (u + 0.5) / 2 - 0.5 half-size
    np.testing.assert_allclose(uv_half, (uv + 0.5) / 2 - 0.5, atol=1e-12)
    third = cam.scaled(3, 3)  # pixel u's centre is the middle of its 3 x 3 samples: 3 u + 1
    np.testing.assert_allclose(g.project(third.K, p), 3 * uv + 1, atol=1e-9)
    np.testing.assert_allclose(third.scaled(1 / 3, 1 / 3).K, cam.K, atol=1e-9)
    np.testing.assert_array_equal(scale_intrinsics(cam.K, 1, 1), cam.K)  # bit for bit at scale 1
    with pytest.raises(BadInputError, match=r"camera scale.*640 x 480 scaled by \(0.37, 0.37\)"):
        cam.scaled(0.37, 0.37)


def test_depth_sampler_gives_depth_to_points_of_every_stride_th_pixel_and_names_a_size_mismatch():
    from ycbvideo.geometry import DepthSampler, depth_to_points

    K = np.array([[300.0, 0.4, 80.3], [0.0, 310.0, 59.7], [0.0, 0.0, 1.0]])  # skew included
    depth = np.random.default_rng(0).uniform(0.3, 2.0, (120, 160)).astype(np.float32)
    depth[5, 6] = 0.0
    depth[9, 9] = np.nan
    depth[::7, ::5] = 0.0
    K0 = K.copy()
    K0[0, 1] = 0.0  # a Camera has no skew
    for stride in (1, 3):
        mask = np.zeros(depth.shape, dtype=bool)
        mask[::stride, ::stride] = True
        points = DepthSampler.of(K, 160, 120, stride).points(depth)
        assert len(points) == np.count_nonzero(mask & (depth > 0))  # the NaN and the zeros left out
        np.testing.assert_array_equal(points, depth_to_points(K, depth, mask)[0])  # bit for bit, row by row
        np.testing.assert_array_equal(DepthSampler.of_camera(Camera.from_K(K0, 160, 120), stride).points(depth),
                                      depth_to_points(K0, depth, mask)[0])
    with pytest.raises(BadInputError, match="depth.*a 80 x 120 image"):
        DepthSampler.of(K, 160, 120, 2).points(depth[:, :80])
    with pytest.raises(BadInputError, match="pixel stride"):
        DepthSampler.of(K, 160, 120, 0)
