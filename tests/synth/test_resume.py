"""`ycbv synth` resume safety: one writer per root, changed inputs refused or redone (--force), the
temporary files of a killed run removed at the next start."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from synth.compose import FrameConfig, frame_seed
from synth.run import SynthConfig, done_indices, run_synth
from synth.scene import SceneConfig
from ycbvideo.errors import BadInputError, YcbvError
from ycbvideo.formats.camera_files import load_camera
from ycbvideo.formats.index import DatasetIndex
from ycbvideo.resume import LOCK_NAME, lock_holder


def ycbv_synth(out: Path, models: Path, camera: Path, n: int, seed: int) -> list[str]:
    return [sys.executable, "-m", "cli.main", "synth", "--n", str(n), "--out", str(out), "--models", str(models),
            "--camera", str(camera), "--workers", "1", "--seed", str(seed), "--quiet"]


def assert_complete_set(out: Path, n: int, seed: int) -> None:
    index = DatasetIndex(out)
    assert index.syn_frames() == [f"data_syn/{i:06d}" for i in range(n)]
    for key in index.syn_frames():
        f = index.read(key)  # every file decodes
        assert f.depth is not None and f.label is not None and len(f.objects) >= 1
    assert json.loads((out / "synth_config.json").read_text())["seed"] == seed
    assert (out / "seeds.csv").read_text().splitlines()[1:] == [f"{i},{frame_seed(seed, i)}" for i in range(n)]
    assert not list((out / "data_syn").glob(".*"))


def test_a_second_synth_on_the_same_root_is_refused_at_once_naming_the_first(tmp_path, primitive_models, small_camera):
    out, n = tmp_path / "set", 6
    first = subprocess.Popen(ycbv_synth(out, primitive_models, small_camera, n, seed=1),
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while lock_holder(out) != first.pid and time.time() < deadline and first.poll() is None:
        time.sleep(0.02)
    assert lock_holder(out) == first.pid and first.poll() is None
    t0 = time.time()
    second = subprocess.run(ycbv_synth(out, primitive_models, small_camera, n, seed=2), capture_output=True,
                            text=True, timeout=120)
    refused_after = time.time() - t0
    still_running = first.poll() is None
    stdout, stderr = first.communicate(timeout=300)
    assert second.returncode == 5, second.stderr
    assert second.stderr.strip().splitlines() == [
        f"ycbv: error: {out}: process {first.pid} is writing this folder (ycbv synth); wait for it to end or use "
        "another output folder"]
    assert still_running, f"the first run ended before the second was refused ({refused_after:.1f} s)"
    assert first.returncode == 0, stderr
    assert f"made {n} frames" in stdout
    assert_complete_set(out, n, seed=1)  # the first run's set, whole; nothing of the second's seed
    assert (out / LOCK_NAME).is_file()  # left behind, holding nothing: a rerun takes it
    rerun = subprocess.run(ycbv_synth(out, primitive_models, small_camera, n, seed=1), capture_output=True, text=True,
                           timeout=120)
    assert rerun.returncode == 0 and "made 0 frames" in rerun.stdout, rerun.stderr


def test_changed_models_are_refused_naming_force_and_force_redoes_the_set(tmp_path, primitive_models, small_camera):
    models = tmp_path / "models"
    shutil.copytree(primitive_models, models)
    frame = FrameConfig(load_camera(small_camera), SceneConfig(max_distractors=0), min_visible_pixels=1)
    cfg = SynthConfig(n=2, out=str(tmp_path / "set"), frame=frame, models=str(models), seed=3, workers=1)
    assert sorted(run_synth(cfg, progress=False)) == [0, 1]
    meta = Path(cfg.out) / "data_syn" / "000001-meta.mat"
    kept = meta.read_bytes()
    # a killed run's leftovers: a 0-byte temporary meta and a temporary cache file
    (Path(cfg.out) / "data_syn" / ".000002-meta.k3j_x9ab.tmp.mat").write_bytes(b"")
    (Path(cfg.out) / ".cache" / ".stable-x.q1w2e3r4.tmp.npz").write_bytes(b"")
    assert run_synth(cfg, progress=False) == []
    assert not list(Path(cfg.out).rglob(".*.tmp*"))

    points = models / "002_master_chef_can" / "points.xyz"
    points.write_text(points.read_text())  # rewritten: the set's input changed
    with pytest.raises(BadInputError) as e:
        run_synth(cfg, progress=False)
    assert str(e.value) == (f"{cfg.out}: was made from other inputs (models changed since); rerun with --force to "
                            "redo every frame, or use a new output folder")
    assert meta.read_bytes() == kept and done_indices(cfg.out) == {0, 1}  # nothing touched
    assert sorted(run_synth(cfg, progress=False, force=True)) == [0, 1]
    assert run_synth(cfg, progress=False) == []  # the new inputs are recorded
    assert_complete_set(Path(cfg.out), 2, seed=3)


def test_phong_options_change_phong_sets_only(tmp_path, primitive_models, small_camera):
    """A pbr set does not depend on the phong-only options (specular, shininess, antialias): another value
    resumes it, also where its manifest and synth_config.json were written with them (older versions);
    a phong set made with another specular range is refused."""
    from dataclasses import replace

    from ycbvideo.resume import MANIFEST_NAME, digest, read_manifest
    from ycbvideo.provenance import to_jsonable

    frame = FrameConfig(load_camera(small_camera), SceneConfig(max_distractors=0), min_visible_pixels=1, shading="pbr")
    cfg = SynthConfig(n=1, out=str(tmp_path / "pbr"), frame=frame, models=str(primitive_models), seed=4, workers=1)
    assert run_synth(cfg, progress=False) == [0]
    other = replace(cfg, n=2, frame=replace(frame, specular=(0.0, 0.2), shininess=(4.0, 8.0)))
    assert run_synth(other, progress=False) == [1]
    # as an older version left it: the full record, phong-only options included, digested and stored
    full = {k: v for k, v in to_jsonable(cfg).items() if k not in ("n", "workers", "out")}
    full["frame"]["specular"] = [0.0, 0.2]
    out = Path(cfg.out)
    manifest = json.loads((out / MANIFEST_NAME).read_text())
    manifest["inputs"]["config"] = digest(full)
    (out / MANIFEST_NAME).write_text(json.dumps(manifest))
    prov = json.loads((out / "synth_config.json").read_text())
    prov["config"]["frame"]["specular"] = [0.0, 0.2]
    (out / "synth_config.json").write_text(json.dumps(prov))
    assert run_synth(replace(cfg, n=3), progress=False) == [2]
    assert read_manifest(out)["config"] != digest(full)  # recorded anew, without the phong-only options

    phong = replace(cfg, out=str(tmp_path / "phong"), frame=replace(frame, shading="phong"))
    assert run_synth(phong, progress=False) == [0]
    with pytest.raises(BadInputError, match=r"config changed since"):
        run_synth(replace(phong, frame=replace(phong.frame, specular=(0.0, 0.2))), progress=False)


def test_a_failed_first_run_does_not_refuse_the_corrected_rerun(tmp_path, primitive_models, small_camera):
    """A first run that stops on a bad input keeps no frame; the rerun with the input corrected is not refused
    as "made from other inputs" (issue 24 item 5), for synth and synth-video."""
    from synth.video import VideoConfig, synth_video
    from ycbvideo.models.model_set import ModelSet

    frame = FrameConfig(load_camera(small_camera), SceneConfig(max_distractors=0), min_visible_pixels=1)
    cfg = SynthConfig(n=1, out=str(tmp_path / "set"), frame=frame, models=str(primitive_models), seed=3, workers=1)
    with pytest.raises(YcbvError, match="nope"):
        run_synth(SynthConfig(n=1, out=cfg.out, frame=FrameConfig(load_camera(small_camera), SceneConfig(max_distractors=0),
                                                                   min_visible_pixels=1, backgrounds=str(tmp_path / "nope")),
                              models=str(primitive_models), seed=3, workers=1), progress=False)
    assert run_synth(cfg, progress=False) == [0]
    models = ModelSet.load(primitive_models)
    video = VideoConfig(frames=2, objects=("no_such_object",), camera=load_camera(small_camera), seed=1)
    with pytest.raises(YcbvError, match="no_such_object"):
        synth_video(models, video, tmp_path / "video", progress=False)
    name = models.names[0]
    vdir = synth_video(models, VideoConfig(frames=2, objects=(name,), camera=load_camera(small_camera), seed=1),
                       tmp_path / "video", progress=False)
    assert sorted(p.name for p in vdir.glob("*-meta.mat")) == ["000001-meta.mat", "000002-meta.mat"]
