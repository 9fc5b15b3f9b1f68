"""`ycbv annotate` end to end on a small simulated video: every stage's output, accuracy against the
truth, the report, resuming, and clear errors."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from annotate.pipeline import AnnotateConfig, run_annotate
from annotate.simulated_init import write_perturbed_init
from ycbvideo.errors import BadInputError, MissingFileError
from ycbvideo.formats.index import DatasetIndex
from ycbvideo.geometry.camera import Camera

from tests.helpers.annotate_videos import SimulatedVideo, annotate_simulated, simulated_video

OBJECTS = ("003_cracker_box", "004_sugar_box", "008_pudding_box", "010_potted_meat_can")
HALF_UW = Camera(533.4, 533.7, 156.5, 120.2, 320, 240, "half-uw")


@pytest.fixture(scope="module")
def sim_video(tmp_path_factory) -> SimulatedVideo:
    from ycbvideo.models.proxies import make_proxies

    root = tmp_path_factory.mktemp("annot")
    models = make_proxies(root / "models", names=list(OBJECTS))
    return simulated_video(root, models, OBJECTS, HALF_UW, frames=24, seed=3, offsets=(0.02, 10.0), init_seed=1)


@pytest.fixture(scope="module")
def annotated(sim_video):
    return annotate_simulated(sim_video)


def test_every_frame_annotated_in_the_ycbv_layout(annotated, sim_video):
    cfg, res = annotated
    index = DatasetIndex(sim_video.root / "out")
    assert index.frames("0000") == [f"0000/{i:06d}" for i in range(1, 25)]
    f = index.read("0000/000010")
    assert sorted(o.name for o in f.objects) == sorted(OBJECTS)
    assert f.vertmap is not None and f.label.max() > 0 and f.T_cam_from_world is not None
    # meta poses are the final ones: T_cam_from_obj = T_world_from_cam^-1 T_world_from_obj
    j = res.names.index(f.objects[0].name)
    np.testing.assert_allclose(f.objects[0].T_cam_from_obj, np.linalg.inv(res.T_world_from_cam[9]) @ res.T_world_from_obj[j], atol=1e-9)


def test_accuracy_after_each_stage(annotated):
    cfg, res = annotated
    e = res.errors
    assert set(e) == {"init", "refine", "tracking", "global"}
    assert e["init"]["mean_add_mm"] > 5  # the perturbed start
    assert e["refine"]["mean_add_mm"] < 3.0
    assert e["global"]["mean_add_mm"] < 3.0 and e["global"]["p99_add_mm"] < 8.0
    assert e["global"]["poses"] == 24 * len(OBJECTS)


def test_report_files(annotated, sim_video):
    report = sim_video.root / "out" / "report"
    data = json.loads((report / "report.json").read_text())
    assert data["frames"] == 24 and set(data["errors_vs_truth"]) == {"init", "refine", "tracking", "global"}
    for name in ("fit.png", "errors.png", "poor_frames.txt"):
        assert (report / name).is_file(), name
    overlays = sorted((report / "overlays").glob("*.png"))
    assert 1 <= len(overlays) <= 6
    import cv2

    assert cv2.imread(str(overlays[0])).shape == (240, 320, 3)


def test_rerun_resumes_after_the_last_finished_frame(annotated, sim_video):
    cfg, res = annotated
    track = sim_video.root / "out" / "stages" / "4_track"
    kept = {p.name: p.stat().st_mtime_ns for p in track.glob("*.json")}
    for f in ("000020", "000021", "000022", "000023", "000024"):
        (track / f"{f}.json").unlink()
    again = run_annotate(cfg, progress=False)
    assert {p.name for p in track.glob("*.json")} == set(kept)
    for name, t in kept.items():
        if name < "000020":
            assert (track / name).stat().st_mtime_ns == t  # untouched
    np.testing.assert_allclose(again.T_world_from_cam, res.T_world_from_cam, atol=1e-9)


def test_missing_init_and_bad_video(sim_video, tmp_path):
    cfg = AnnotateConfig(video=str(sim_video.video), models=str(sim_video.models),
                         out=str(tmp_path / "o"), init=str(tmp_path / "none.json"))
    with pytest.raises(MissingFileError, match="none.json"):
        run_annotate(cfg, progress=False)
    (tmp_path / "empty").mkdir()
    with pytest.raises(BadInputError, match="no frames"):
        run_annotate(AnnotateConfig(video=str(tmp_path / "empty"), models="m", out=str(tmp_path / "o2"), init="x"), progress=False)


def test_cli_prints_the_errors_per_stage(sim_video, tmp_path):
    truth = sim_video.truth
    res = subprocess.run([sys.executable, "-m", "cli.main", "annotate", str(sim_video.video),
                          "--models", str(sim_video.models), "--truth", str(truth), "--init-from-truth",
                          "--seed", "1", "--out", str(sim_video.root / "out"), "--quiet"], capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    assert "annotated 24 frames of 4 objects" in res.stdout
    for metric in ("ADD", "ADD-S", "ADD(-S)"):
        assert re.search(rf"^  {re.escape(metric)} +after global +mean +\d+\.\d\d mm", res.stdout, re.M), res.stdout


def test_many_videos_locally_and_on_ray(sim_video, tmp_path):
    from annotate.batch import parse_videos
    from synth.video import VideoConfig, synth_video
    from ycbvideo.models.model_set import ModelSet

    assert parse_videos("0000-0002,7") == ["0000", "0001", "0002", "0007"]
    with pytest.raises(BadInputError):
        parse_videos("0003-0001")
    root = tmp_path / "root"
    for vid in (0, 1):
        synth_video(ModelSet.load(sim_video.models), VideoConfig(frames=8, objects=OBJECTS, camera=HALF_UW, seed=10 + vid,
                                                                     video_id=vid), root, progress=False)
    cmd = [sys.executable, "-m", "cli.main", "annotate", str(root), "--videos", "0000-0001", "--models", str(sim_video.models),
           "--truth", str(root / "ground_truth"), "--init-from-truth", "--quiet"]
    res = subprocess.run(cmd + ["--out", str(tmp_path / "local"), "--workers", "2"], capture_output=True, text=True, timeout=900)
    assert res.returncode == 0, res.stderr[-2000:]
    assert "2 of 2 videos annotated" in res.stdout
    summary = (tmp_path / "local" / "summary.csv").read_text().splitlines()
    assert summary[0].startswith("video,status") and len(summary) == 3 and all(",ok," in line for line in summary[1:])
    index = DatasetIndex(tmp_path / "local")
    assert index.videos == ["0000", "0001"] and len(index.frames("0001")) == 8
    pytest.importorskip("ray")
    res = subprocess.run(cmd + ["--out", str(tmp_path / "ray"), "--ray", "local"], capture_output=True, text=True, timeout=900)
    assert res.returncode == 0, res.stderr[-2000:]
    assert DatasetIndex(tmp_path / "ray").videos == ["0000", "0001"]


def test_report_has_support_per_object_and_stage_and_the_object_set(annotated, sim_video):
    cfg, res = annotated
    data = json.loads((sim_video.root / "out" / "report" / "report.json").read_text())
    assert res.flagged == {} and data["flagged"] == [] and data["init_frame"] == "000001"
    for name in OBJECTS:
        o = data["per_object"][name]
        assert o["refine"]["accepted"] and o["refine"]["inliers"] > 100 and o["refine"]["support"]["status"] == "supported"
        assert o["global"]["accepted"] and o["tracking"]["median_inliers"] > 50
        assert o["final"]["supported_frames"] == 24 and o["final"]["unsupported_frames"] == []
        assert o["final"]["median_silhouette_iou"] > 0.7 and o["final"]["median_depth_rms_mm"] < 4
    assert data["camera"]["factor_depth_used"] == 10000 and 0.9 < data["depth_units_check"]["ratio"] < 1.1
    root = sim_video.root / "out"
    assert (root / "image_sets" / "classes.txt").read_text().split()[0] == "002_master_chef_can"
    assert (root / "models").resolve() == sim_video.models.resolve()
    f = DatasetIndex(root).read("0000/000005")
    assert f.instance_label is not None and set(np.unique(f.instance_label)) <= set(range(len(OBJECTS) + 1))
    assert {o.class_id for o in f.objects} == {2, 3, 7, 9}  # YCB-Video ids (classes.txt order)


def _mm_copy(src, dst):
    """The video with its depth PNGs in millimetres (as most RGB-D cameras write them)."""
    import shutil

    from ycbvideo.formats.native import read_depth, write_depth

    dst.mkdir(parents=True)
    shutil.copyfile(src / "camera.json", dst / "camera.json")  # intrinsics only: no factor_depth in it
    for p in sorted(src.glob("*-color.png")):
        shutil.copyfile(p, dst / p.name)
        d = p.name.replace("color", "depth")
        write_depth(dst / d, np.round(read_depth(src / d, 10000) * 1000) / 1000, 1000)
    return dst


def test_millimetre_depth_with_camera_factor_gives_the_same_poses(annotated, sim_video, tmp_path):
    cfg, res = annotated
    mm = _mm_copy(sim_video.video, tmp_path / "mm" / "0000")
    cam = json.loads((sim_video.video / "camera.json").read_text())
    (tmp_path / "cam_mm.json").write_text(json.dumps({**cam, "factor_depth": 1000}))
    with pytest.raises(BadInputError, match=r"depth units disagree.*factor_depth 10000.*--depth-scale 1000"):
        run_annotate(AnnotateConfig(video=str(mm), models=cfg.models, out=str(tmp_path / "wrong"), init=cfg.init), progress=False)
    again = run_annotate(AnnotateConfig(video=str(mm), models=cfg.models, out=str(tmp_path / "o"), init=cfg.init,
                                        camera=str(tmp_path / "cam_mm.json")), progress=False)
    from ycbvideo.eval.metrics import add_distance as add_errors
    from ycbvideo.models.model_set import ModelSet

    models = ModelSet.load(cfg.models)
    for j, name in enumerate(res.names):
        T_a = np.linalg.inv(res.T_world_from_cam) @ res.T_world_from_obj[j]
        T_b = np.linalg.inv(again.T_world_from_cam) @ again.T_world_from_obj[j]
        assert add_errors(T_b, T_a, models[name].points).max() < 1e-4, name  # 0.1 mm in every frame


def test_unsupported_object_keeps_its_pose_is_flagged_and_strict_fails(annotated, sim_video, tmp_path):
    from annotate.correspondences import read_init_json, write_init_json

    cfg, res = annotated
    init = read_init_json(cfg.init)
    lost = init.objects[1]
    lost.T_cam_from_obj = lost.T_cam_from_obj.copy()
    lost.T_cam_from_obj[:3, 3] *= 0.75  # floating in front of the scene, where the sensor sees through
    write_init_json(tmp_path / "init.json", init)
    cmd = [sys.executable, "-m", "cli.main", "annotate", cfg.video, "--models", cfg.models, "--init", str(tmp_path / "init.json"),
           "--out", str(tmp_path / "o"), "--quiet", "--strict"]
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
    assert run.returncode == 1, run.stderr[-3000:]
    last = run.stdout.strip().splitlines()[-1]
    assert last.startswith("flagged objects: ") and lost.name in last and "refinement refused" in last
    assert all(n not in last for n in OBJECTS if n != lost.name), last
    assert re.search(rf"^  {lost.name} .*REFUSED.*FLAGGED$", run.stdout, re.M), run.stdout
    data = json.loads((tmp_path / "o" / "report" / "report.json").read_text())
    assert data["flagged"] == [lost.name]
    r = data["per_object"][lost.name]["refine"]
    assert not r["accepted"] and r["inliers"] < 30
    np.testing.assert_allclose(r["T_cam_from_obj"], lost.T_cam_from_obj, atol=1e-9)  # kept the manual pose
    assert (tmp_path / "o" / "report" / "unsupported_frames.txt").read_text().count(lost.name) >= 1
    run = subprocess.run([c for c in cmd if c != "--strict"], capture_output=True, text=True, timeout=900)
    assert run.returncode == 0 and run.stdout.strip().splitlines()[-1] == last  # resumed; same flags


def test_any_init_frame_tracks_forward_and_backward(annotated, sim_video, tmp_path):
    cfg, _ = annotated
    truth = sim_video.truth
    init = write_perturbed_init(tmp_path / "init.json", truth, 0.02, np.deg2rad(10), seed=2, frame=13)
    assert json.loads(init.read_text())["frame"] == "000014"
    res = run_annotate(AnnotateConfig(video=cfg.video, models=cfg.models, out=str(tmp_path / "o"), init=str(init),
                                      truth=str(truth)), progress=False)
    assert res.init_frame == "000014" and res.flagged == {}
    np.testing.assert_allclose(res.T_world_from_cam[13], np.eye(4), atol=2e-3)  # the world is the init camera
    assert res.errors["init"]["poses"] == len(OBJECTS)  # scored in frame 14
    assert res.errors["refine"]["mean_add_mm"] < 3.0
    assert res.errors["global"]["mean_add_mm"] < 3.0 and res.errors["global"]["poses"] == 24 * len(OBJECTS)
    per_frame = np.array(res.errors["global"]["per_frame_mean_mm"])
    assert per_frame[:13].max() < 5.0 and per_frame[13:].max() < 5.0  # backward and forward alike


def test_a_run_follows_the_stage_table_and_its_hook_sees_every_stage(annotated):
    from contextlib import contextmanager

    from annotate.pipeline import check_inputs, stage_inputs
    from annotate.stages import FIRST_STAGE, STAGES, TABLE

    cfg, res = annotated
    seen: list[tuple[str, str]] = []

    @contextmanager
    def hook(name: str):
        seen.append(("enter", name))
        yield
        seen.append(("exit", name))

    again = run_annotate(cfg, progress=False, hook=hook)  # a resumed run: every stage kept, each still entered once
    names = ("1_init", "2_sdf", "3_refine", "4_track", "5_global", "6_final", "7_support")
    assert STAGES == names == tuple(st.name for st in TABLE)
    assert seen == [(e, n) for n in (*names, "scoring", "8_report") for e in ("enter", "exit")]
    assert {p.name for p in (Path(cfg.out) / "stages").iterdir() if p.is_dir()} == set(names)  # a folder per stage
    video, objects = check_inputs(cfg)
    assert set(stage_inputs(cfg, video, objects)) == set(FIRST_STAGE)  # every input redoes some stage
    assert FIRST_STAGE == {"frames": "1_init", "camera": "1_init", "init": "1_init", "models": "2_sdf", "sdf": "2_sdf",
                           "refine": "3_refine", "tracking": "4_track", "global": "5_global", "labels": "7_support"}
    np.testing.assert_array_equal(again.T_world_from_obj, res.T_world_from_obj)


def test_refinement_and_global_refinement_show_named_progress(annotated, tmp_path, capsys):
    """Rerun from the refinement (its record and the global stage's removed, in a copy of the output): both
    stages show a named bar (whole lines off a terminal), and the poses come out as before."""
    import shutil
    from dataclasses import replace

    cfg, res = annotated
    out = tmp_path / "out"
    shutil.copytree(cfg.out, out)
    (out / "stages" / "3_refine" / "refine.json").unlink()
    shutil.rmtree(out / "stages" / "5_global")
    capsys.readouterr()
    again = run_annotate(replace(cfg, out=str(out)), progress=True)
    err = capsys.readouterr().err.splitlines()
    refine = [ln for ln in err if re.match(r"refine(: global search)?: \d+% ", ln)]
    assert refine and re.match(r"refine(: global search)?: 100% ", refine[-1]), err
    assert any(ln.startswith("global refinement: 100% ") for ln in err), err
    np.testing.assert_allclose(again.T_world_from_obj, res.T_world_from_obj, atol=1e-9)


def test_colour_and_depth_are_the_videos_own_files(annotated):
    """On one file system the annotation's colour and depth are hard links of the video's (no bytes twice)."""
    cfg, _ = annotated
    video = Path(cfg.video)
    for frame in ("000001", "000024"):
        for kind in ("color.png", "depth.png"):
            made = next(Path(cfg.out).rglob(f"{frame}-{kind}"))
            assert made.stat().st_ino == (video / f"{frame}-{kind}").stat().st_ino, made
