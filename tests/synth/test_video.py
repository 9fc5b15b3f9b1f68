"""`ycbv synth-video`: a YCB-Video video whose meta agrees with the ground truth kept apart; smooth camera."""

import numpy as np
import pytest

from synth.noise import DepthNoise
from synth.video import VideoConfig, read_truth, synth_video
from ycbvideo.formats.camera_files import load_camera
from ycbvideo.formats.index import DatasetIndex
from ycbvideo.geometry import inverse, rotation_angle
from ycbvideo.models.model_set import ModelSet

OBJECTS = ("002_master_chef_can", "003_cracker_box", "004_sugar_box", "005_tomato_soup_can")


@pytest.fixture(scope="module")
def video(tmp_path_factory, primitive_models, small_camera):
    out = tmp_path_factory.mktemp("video")
    cfg = VideoConfig(frames=12, objects=OBJECTS, video_id=3, camera=load_camera(small_camera), seed=5)
    synth_video(ModelSet.load(primitive_models), cfg, out, progress=False)
    return out, cfg


def test_video_frames_and_truth(video):
    out, cfg = video
    index = DatasetIndex(out)
    assert index.frames("0003") == [f"0003/{i:06d}" for i in range(1, 13)]  # frames from 1
    truth = read_truth(out, 3)
    assert sorted(truth["names"]) == sorted(OBJECTS)
    for f_idx, key in enumerate(index.frames("0003")):
        frame = index.read(key)
        np.testing.assert_allclose(frame.T_cam_from_world, truth["T_cam_from_world"][f_idx], atol=1e-12)
        for o in frame.objects:
            T = truth["T_cam_from_world"][f_idx] @ truth["T_world_from_obj"][truth["names"].index(o.name)]
            np.testing.assert_allclose(o.T_cam_from_obj, T, atol=1e-12)
        assert frame.vertmap is not None and frame.label.max() > 0
    assert (out / "data" / "0003" / "camera.json").is_file()
    assert (out / "data" / "0003" / "objects.txt").read_text().split() == truth["names"]


def test_camera_moves_smoothly_at_30_fps(video):
    out, cfg = video
    T = read_truth(out, 3)["T_cam_from_world"]
    centres = np.stack([inverse(t)[:3, 3] for t in T])
    steps = np.linalg.norm(np.diff(centres, axis=0), axis=1)
    assert steps.max() < 0.02 and steps.min() > 0  # moving, under 2 cm a frame
    turns = [np.rad2deg(rotation_angle(T[i + 1][:3, :3] @ T[i][:3, :3].T)) for i in range(len(T) - 1)]
    assert max(turns) < 3.0


def test_video_depth_carries_noise(video, primitive_models):
    from ycbvideo.render import Renderer

    out, cfg = video
    frame = DatasetIndex(out).read("0003/000005")
    with Renderer(ModelSet.load(primitive_models), width=160, height=120) as r:
        clean = r.render(frame.camera, frame.objects, depth=True).depth
    both = (clean > 0) & (frame.depth > 0) & (frame.label > 0)
    err = frame.depth[both] - clean[both]
    z = clean[both]
    # zero-mean noise of about the model's sigma(z), plus disparity quantisation
    assert abs(np.median(err)) < 0.001
    assert 0.5 * DepthNoise().sigma(z).mean() < np.std(err) < 4 * DepthNoise().sigma(z).mean() + 0.002


def test_a_rerun_with_other_inputs_is_refused_or_redone_with_force(tmp_path, primitive_models, small_camera):
    from ycbvideo.errors import BadInputError

    models = ModelSet.load(primitive_models)
    cfg = VideoConfig(frames=3, objects=OBJECTS[:2], camera=load_camera(small_camera), seed=1)
    vdir = synth_video(models, cfg, tmp_path, progress=False)
    leftover = vdir / ".000002-meta.a1b2c3d4.tmp.mat"  # a killed run's 0-byte temporary meta
    leftover.write_bytes(b"")
    synth_video(models, cfg, tmp_path, progress=False)
    assert not leftover.exists()
    kept = {p.name: p.read_bytes() for p in vdir.glob("0*")}
    other = VideoConfig(frames=3, objects=OBJECTS[:2], camera=load_camera(small_camera), seed=2)
    with pytest.raises(BadInputError) as e:
        synth_video(models, other, tmp_path, progress=False)
    assert str(e.value) == (f"{vdir}: was made from other inputs (config changed since); rerun with --force to redo "
                            "the video, or use a new output folder")
    assert {p.name: p.read_bytes() for p in vdir.glob("0*")} == kept  # nothing touched
    synth_video(models, other, tmp_path, progress=False, force=True)
    truth = read_truth(tmp_path, 0)
    for f_idx, key in enumerate(DatasetIndex(tmp_path).frames("0000")):  # every frame is the new seed's
        np.testing.assert_allclose(DatasetIndex(tmp_path).read(key).T_cam_from_world, truth["T_cam_from_world"][f_idx],
                                   atol=1e-12)
    assert {p.name: p.read_bytes() for p in vdir.glob("0*-meta.mat")} != {k: v for k, v in kept.items() if "meta" in k}


def test_depth_is_written_at_the_factor_camera_json_records(tmp_path, primitive_models, small_camera, video):
    """A BOP camera.json (depth_scale 1.0: millimetres) gives depth PNGs in mm, and camera.json and meta.mat
    say 1000; a camera without a factor gives YCB-Video's 10000, recorded too."""
    import json

    import cv2

    bop_cam = tmp_path / "bop_camera.json"
    bop_cam.write_text(json.dumps({**json.loads(small_camera.read_text()), "depth_scale": 1.0}))
    cfg = VideoConfig(frames=2, objects=OBJECTS[:2], camera=load_camera(bop_cam), depth_noise=None, seed=1)
    vdir = synth_video(ModelSet.load(primitive_models), cfg, tmp_path / "out", progress=False)
    for folder, factor in ((vdir, 1000.0), (video[0] / "data" / "0003", 10000.0)):
        assert json.loads((folder / "camera.json").read_text())["factor_depth"] == factor
        meta = DatasetIndex(folder.parent.parent).read_meta(f"{folder.name}/000001")
        assert float(np.ravel(meta["factor_depth"])[0]) == factor
    raw = cv2.imread(str(vdir / "000001-depth.png"), cv2.IMREAD_UNCHANGED)
    depth = DatasetIndex(tmp_path / "out").read("0000/000001").depth  # metres, read with meta's factor
    assert raw.max() > 300 and 0.3 < depth[raw > 0].min() < 2.0  # a table scene 0.3-2 m away, in mm
    np.testing.assert_allclose(depth, raw / 1000.0, atol=1e-9)


def test_video_without_vertmaps_is_the_same_video_less_the_field(video, primitive_models, small_camera, tmp_path):
    """``vertmap=False`` (the demo's setting) writes the same colour, depth, label and meta fields, only
    without ``vertmap``, and smaller meta.mat files."""
    import scipy.io

    from ycbvideo.formats.native import frame_file

    out, cfg = video
    cfg2 = VideoConfig(frames=12, objects=OBJECTS, video_id=3, camera=load_camera(small_camera), seed=5, vertmap=False)
    synth_video(ModelSet.load(primitive_models), cfg2, tmp_path, progress=False)
    a, b = DatasetIndex(out).read("0003/000002"), DatasetIndex(tmp_path).read("0003/000002")
    assert a.vertmap is not None and b.vertmap is None
    for name in ("rgb", "depth", "label"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    ma, mb = (scipy.io.loadmat(frame_file(root / "data" / "0003" / "000002", "meta.mat")) for root in (out, tmp_path))
    assert set(ma) - set(mb) == {"vertmap"} and set(mb) <= set(ma)
    for k in set(mb) - {"__header__", "__version__", "__globals__"}:
        np.testing.assert_array_equal(ma[k], mb[k], err_msg=k)
    sizes = [frame_file(root / "data" / "0003" / "000002", "meta.mat").stat().st_size for root in (out, tmp_path)]
    assert sizes[1] < 0.2 * sizes[0]
