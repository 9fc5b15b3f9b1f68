"""`ycbv synth`: frames that read back and agree with re-renders, per-frame seeds, resume after kill -9."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from synth.collision import CollisionShape, penetration
from synth.compose import FrameConfig, frame_seed
from synth.run import SynthConfig, done_indices, estimate_bytes, run_synth
from synth.scene import SceneConfig
from ycbvideo.errors import BadInputError, ResourceError
from ycbvideo.formats.camera_files import load_camera
from ycbvideo.formats.index import DatasetIndex
from ycbvideo.geometry import inverse, project
from ycbvideo.models.model_set import ModelSet

N = 6


@pytest.fixture(scope="module")
def synth_set(tmp_path_factory, primitive_models, small_camera):
    out = tmp_path_factory.mktemp("synth")
    frame = FrameConfig(load_camera(small_camera), SceneConfig(max_distractors=0), min_visible_pixels=1)
    cfg = SynthConfig(n=N, out=str(out), frame=frame, models=str(primitive_models), seed=7, workers=2)
    made = run_synth(cfg, progress=False)
    assert sorted(made) == list(range(N))
    return cfg


def test_frames_read_back_and_agree_with_a_re_render(synth_set, primitive_models):
    from ycbvideo.render import Renderer

    index = DatasetIndex(synth_set.out)
    keys = index.syn_frames()
    assert keys == [f"data_syn/{i:06d}" for i in range(N)]
    models = ModelSet.load(primitive_models)
    slab = __import__("synth.scenery", fromlist=["table_library"]).table_library(0, count=1)[0]
    from synth.compose import ZFAR, ZNEAR

    with Renderer(models, scenery={"table": slab}, width=160, height=120, znear=ZNEAR, zfar=ZFAR,
                  shading=synth_set.frame.shading) as r:
        for key in keys:
            f = index.read(key)
            assert 1 <= len(f.objects) <= 8  # 5-8 in the scene; those out of view are left out
            assert f.background_mask is not None and np.array_equal(f.background_mask, f.label == 0)
            res = r.render(f.camera, f.objects, scenery=[("table", f.T_cam_from_world)], depth=True, label=True)
            for o in f.objects:
                a, b = f.label == o.class_id, res.label == o.class_id
                assert (a & b).sum() / (a | b).sum() >= 0.99, (key, o.name)
                np.testing.assert_allclose(project(f.K, o.T_cam_from_obj[None, :3, 3])[0], o.center, atol=1e-6)
            # exact depth (noise off), up to the PNG's 0.1 mm steps
            assert np.abs(f.depth - res.depth).max() <= 0.5e-4 + 1e-6


def test_no_two_objects_interpenetrate(synth_set, primitive_models):
    models = ModelSet.load(primitive_models)
    shapes = {m.name: CollisionShape.from_trimesh(m.mesh, n_samples=2000, seed=1) for m in models}
    index = DatasetIndex(synth_set.out)
    for key in index.syn_frames():
        f = index.read(key, vertmap=False)
        T_wc = inverse(f.T_cam_from_world)
        world = [(o.name, T_wc @ o.T_cam_from_obj) for o in f.objects]
        for i, (na, Ta) in enumerate(world):
            assert Ta[2, 3] > 0  # above the table
            for nb, Tb in world[i + 1:]:
                assert penetration(shapes[na], Ta, shapes[nb], Tb) <= 0.002, (key, na, nb)


def test_only_regenerates_exactly_that_frame(synth_set, tmp_path):
    import shutil

    prefix = os.path.join(synth_set.out, "data_syn", "000003")
    before = {s: open(f"{prefix}-{s}", "rb").read() for s in ("color.png", "depth.png", "label.png", "meta.mat")}
    os.remove(f"{prefix}-meta.mat")
    assert run_synth(synth_set, only=3, progress=False) == [3]
    for s, data in before.items():
        if s == "meta.mat":  # the MAT header holds a creation time; compare the fields
            from scipy.io import loadmat

            a, b = loadmat(f"{prefix}-meta.mat"), loadmat(__import__("io").BytesIO(data))
            for k in ("poses", "cls_indexes", "center", "intrinsic_matrix", "rotation_translation_matrix"):
                np.testing.assert_array_equal(a[k], b[k])
        else:
            assert open(f"{prefix}-{s}", "rb").read() == data, s
    assert frame_seed(7, 3) != frame_seed(7, 4) and frame_seed(7, 3) == frame_seed(7, 3)


def test_the_run_cached_every_shape_once_before_its_workers(synth_set, primitive_models, monkeypatch):
    """run_synth computed each class's and distractor's grid and stable poses into OUT/.cache; a renderer
    built on that cache (as each worker is) reads them and computes none again."""
    from synth.compose import collision_shapes
    from synth.run import cache_dir

    shapes, distractors, _ = collision_shapes(ModelSet.load(str(primitive_models)), synth_set.frame, str(cache_dir(synth_set.out)))
    n = len(shapes) + len(distractors)
    assert len(list(cache_dir(synth_set.out).glob("stable-*.npz"))) == n
    assert len(list(cache_dir(synth_set.out).glob("shape-*.npz"))) == n

    def no_compute(*args, **kwargs):
        raise AssertionError("computed again instead of read from the cache")

    monkeypatch.setattr(CollisionShape, "_compute_stable_poses", no_compute)
    monkeypatch.setattr("ycbvideo.models.sdf.compute_sdf_grid", no_compute)
    for shape in [*shapes.values(), *distractors]:
        assert len(shape.stable_poses[1]) >= 1 and shape.grid.values.size > 0


def test_rerun_makes_nothing_and_a_different_config_is_refused(synth_set):
    assert run_synth(synth_set, progress=False) == []
    other = SynthConfig(n=N, out=synth_set.out, frame=synth_set.frame, models=synth_set.models, seed=8)
    with pytest.raises(BadInputError, match=r"other inputs \(config changed since\); rerun with --force"):
        run_synth(other, progress=False)


def test_disk_estimate_refuses_a_set_that_cannot_fit(tmp_path, primitive_models, small_camera):
    frame = FrameConfig(load_camera(small_camera), vertmap=True)
    cfg = SynthConfig(n=10**9, out=str(tmp_path / "huge"), frame=frame, models=str(primitive_models))
    assert estimate_bytes(cfg, 80000) > 80000 * 160 * 120 * 3  # the vertmap dominates
    with pytest.raises(ResourceError, match="GB"):
        run_synth(cfg, progress=False)
    assert not (tmp_path / "huge").exists()  # refused before writing anything


def test_unreadable_model_is_a_clear_error(tmp_path, small_camera):
    bad = tmp_path / "models" / "025_mug"
    bad.mkdir(parents=True)
    (bad / "textured.obj").write_text("this is not an obj\n")
    frame = FrameConfig(load_camera(small_camera))
    cfg = SynthConfig(n=2, out=str(tmp_path / "o"), frame=frame, models=str(tmp_path / "models"), workers=1)
    with pytest.raises(BadInputError, match="textured.obj"):
        run_synth(cfg, progress=False)


def test_killed_run_resumes_to_a_complete_valid_set(tmp_path, primitive_models, small_camera):
    out = tmp_path / "killed"
    n = 10
    cmd = [sys.executable, "-m", "cli.main", "synth", "--n", str(n), "--out", str(out), "--models", str(primitive_models),
           "--camera", str(small_camera), "--workers", "2", "--quiet"]
    proc = subprocess.Popen(cmd, start_new_session=True)
    deadline = time.time() + 120
    while len(done_indices(out)) < 3 and time.time() < deadline and proc.poll() is None:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)  # the command and its workers, mid-write
    proc.wait()
    first = done_indices(out)
    assert 3 <= len(first) < n
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert f"made {n - len(first)} frames" in res.stdout  # only the missing ones
    index = DatasetIndex(out)
    assert index.syn_frames() == [f"data_syn/{i:06d}" for i in range(n)]
    for key in index.syn_frames():
        f = index.read(key)  # every file decodes
        assert f.depth is not None and f.label is not None and len(f.objects) >= 1
    assert not list((out / "data_syn").glob(".*"))  # no temporary files left


def test_ray_backend_on_a_local_instance(tmp_path, primitive_models, small_camera):
    pytest.importorskip("ray")
    frame = FrameConfig(load_camera(small_camera), SceneConfig(max_distractors=0))
    cfg = SynthConfig(n=4, out=str(tmp_path / "ray"), frame=frame, models=str(primitive_models), seed=7, workers=2)
    assert sorted(run_synth(cfg, progress=False, ray_address="local")) == [0, 1, 2, 3]
    # the same frames as the local backend makes (per-frame seeds)
    local = SynthConfig(n=4, out=str(tmp_path / "local"), frame=frame, models=str(primitive_models), seed=7, workers=1)
    run_synth(local, only=2, progress=False)
    a = DatasetIndex(cfg.out).read("data_syn/000002")
    b = DatasetIndex(local.out).read("data_syn/000002")
    np.testing.assert_array_equal(a.label, b.label)
    assert [o.name for o in a.objects] == [o.name for o in b.objects]


def test_cli_bop_output(tmp_path, primitive_models, small_camera):
    res = subprocess.run([sys.executable, "-m", "cli.main", "synth", "--n", "2", "--out", str(tmp_path / "s"), "--models",
                          str(primitive_models), "--camera", str(small_camera), "--workers", "1", "--quiet",
                          "--bop", str(tmp_path / "bop")], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    import json

    gt = json.loads((tmp_path / "bop" / "train_synt" / "000000" / "scene_gt.json").read_text())
    f = DatasetIndex(tmp_path / "s").read("data_syn/000001", vertmap=False)
    assert [g["obj_id"] for g in gt["1"]] == [o.class_id for o in f.objects]
    assert (tmp_path / "bop" / "models" / "models_info.json").is_file()


def test_duplicates_place_second_instances_and_leave_other_scenes_alone(synth_set, primitive_models):
    """SceneConfig.duplicates: repeated objects in a scene; 0 draws exactly the scenes made without it."""
    from dataclasses import replace

    from synth.compose import collision_shapes
    from synth.run import cache_dir
    from synth.scene import sample_scene
    from ycbvideo.models.model_set import ModelSet

    shapes, distractors, _ = collision_shapes(ModelSet.load(str(primitive_models)), synth_set.frame, str(cache_dir(synth_set.out)))
    names = sorted(shapes)
    base = synth_set.frame.scene
    for seed in range(3):
        a = sample_scene(seed, names, shapes, distractors, base)
        b = sample_scene(seed, names, shapes, distractors, replace(base, duplicates=0.0))
        assert [o.name for o in a.objects] == [o.name for o in b.objects]
        np.testing.assert_array_equal(a.T_cam_from_world, b.T_cam_from_world)
    repeated = 0
    for seed in range(6):
        scene = sample_scene(seed, names, shapes, distractors, replace(base, duplicates=1.0, min_objects=2, max_objects=3))
        placed = [o.name for o in scene.objects]
        repeated += len(placed) - len(set(placed))
        centres = [o.T_world_from_obj[:3, 3] for o in scene.objects]
        for i in range(len(centres)):  # two instances never share a place
            for j in range(i):
                assert np.linalg.norm(centres[i] - centres[j]) > 0.01
    assert repeated >= 6
    with pytest.raises(ValueError, match="duplicates"):
        replace(base, duplicates=1.5)


def test_distractors_from_another_object_set(tmp_path, primitive_models, small_camera):
    """--distractors DIR: another set's meshes join the distractor library, drawn but never labelled; a folder
    sharing a target's name is refused before anything is made."""
    from synth.compose import SceneRenderer
    from synth.scene import SceneConfig
    from tests.synth.conftest import write_primitive_models
    from ycbvideo.models.model_set import ModelSet

    others = write_primitive_models(tmp_path / "others", ["spare_box", "spare_can"])
    models = ModelSet.load(primitive_models)
    frame = FrameConfig(load_camera(small_camera), SceneConfig(max_distractors=14, min_objects=1, max_objects=2),
                        distractor_models=str(others))
    sr = SceneRenderer(models, frame)
    try:
        assert len(sr.distractors) == 12 + 2  # the procedural library, then the other set's two meshes
        seen_other = 0
        for seed in range(8):
            scene = sr.scene(seed)
            seen_other += sum(d.distractor >= 12 for d in scene.distractors)
            f = sr.render_scene(scene, np.random.default_rng([seed, 1]))
            assert set(np.unique(f.label)) <= {0, *models.objects.ids}  # distractors are background in labels
        assert seen_other > 0
    finally:
        sr.close()
    clash = write_primitive_models(tmp_path / "clash", [models.names[0]])
    with pytest.raises(BadInputError, match="hold target objects"):
        run_synth(SynthConfig(n=1, out=str(tmp_path / "o"), frame=FrameConfig(load_camera(small_camera), distractor_models=str(clash)),
                              models=str(primitive_models), workers=1), progress=False)
    assert not (tmp_path / "o" / "synth_config.json").exists() and not (tmp_path / "o" / "data_syn").exists()


def _same_frame_files(a_prefix: str, b_prefix: str) -> None:
    """The frame files of two prefixes agree: images and boxes byte for byte, meta.mat field by field (its
    header holds a creation time)."""
    from scipy.io import loadmat

    for s in ("color.png", "depth.png", "label.png", "box.txt"):
        assert open(f"{a_prefix}-{s}", "rb").read() == open(f"{b_prefix}-{s}", "rb").read(), s
    a, b = loadmat(f"{a_prefix}-meta.mat"), loadmat(f"{b_prefix}-meta.mat")
    assert sorted(k for k in a if not k.startswith("__")) == sorted(k for k in b if not k.startswith("__"))
    for k in a:
        if not k.startswith("__"):
            np.testing.assert_array_equal(a[k], b[k])


def test_writer_thread_writes_the_frames_the_pool_wrote(synth_set, tmp_path):
    """make_and_write (a writer thread writes each frame while the next is made) writes, for frames 1, 2, 4
    in one task, the files the pool's workers wrote one frame per task; a frame that fails names its index
    (frame_index) after the frame before it was written whole."""
    from synth.compose import SceneRenderer
    from synth.run import cache_dir, make_and_write

    out = tmp_path / "w"
    (out / "data_syn").mkdir(parents=True)
    cfg = SynthConfig(n=N, out=str(out), frame=synth_set.frame, models=synth_set.models, seed=7, workers=1)
    renderer = SceneRenderer(ModelSet.load(synth_set.models), synth_set.frame, cache_dir=str(cache_dir(synth_set.out)))
    try:
        assert make_and_write(renderer, cfg, [1, 2, 4]) == [1, 2, 4]
        for i in (1, 2, 4):
            _same_frame_files(f"{out}/data_syn/{i:06d}", f"{synth_set.out}/data_syn/{i:06d}")
        assert sorted(done_indices(out)) == [1, 2, 4]

        class FailsOnSeed:
            """The renderer, refusing frame 5's seed."""

            def make_frame(self, seed):
                if seed == frame_seed(7, 5):
                    raise ResourceError("no frame 5")
                return renderer.make_frame(seed)

        with pytest.raises(ResourceError, match="no frame 5") as err:
            make_and_write(FailsOnSeed(), cfg, [3, 5, 0])
        assert err.value.frame_index == 5
        _same_frame_files(f"{out}/data_syn/000003", f"{synth_set.out}/data_syn/000003")
        assert sorted(done_indices(out)) == [1, 2, 3, 4]  # 0 never started
    finally:
        renderer.close()
