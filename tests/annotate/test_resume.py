"""`ycbv annotate` reruns: a new --init is refused naming it and --force, or (with --force) used; the
temporary files of a killed run are removed at the next start."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from annotate.correspondences import read_init_json, write_init_json
from annotate.pipeline import AnnotateConfig, run_annotate
from ycbvideo.geometry.camera import Camera

from tests.helpers.annotate_videos import annotate_simulated, simulated_video

OBJECTS = ("003_cracker_box", "004_sugar_box")


@pytest.fixture(scope="module")
def annotated(tmp_path_factory):
    from ycbvideo.models.proxies import make_proxies

    root = tmp_path_factory.mktemp("annot_resume")
    models = make_proxies(root / "models", names=list(OBJECTS))
    cam = Camera(266.7, 266.9, 78.1, 60.2, 160, 120, "quarter-uw")
    sim = simulated_video(root, models, OBJECTS, cam, frames=4, seed=3, offsets=(0.01, 5.0), init_seed=1)
    cfg, _ = annotate_simulated(sim, truth=False, sdf_voxel=0.004, key_every=2)
    return root, cfg


def snapshot(folder) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file() and p.name != ".ycbv.lock"}


def ycbv_annotate(cfg: AnnotateConfig, init, *extra: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "cli.main", "annotate", cfg.video, "--models", cfg.models, "--init",
                           str(init), "--out", cfg.out, "--key-every", "2", "--quiet", *extra],
                          capture_output=True, text=True, timeout=600)


def test_a_new_init_is_refused_naming_force_and_force_uses_it(annotated, tmp_path):
    root, cfg = annotated
    out = root / "out"
    new = read_init_json(cfg.init)
    moved = new.objects[0].T_cam_from_obj.copy()
    moved[:3, 3] += [0.004, -0.003, 0.005]
    new.objects[0].T_cam_from_obj = moved
    write_init_json(tmp_path / "new_init.json", new)
    before = snapshot(out)
    refused = ycbv_annotate(cfg, tmp_path / "new_init.json")  # the CLI's default sdf voxel: the sdf changed too
    assert refused.returncode == 2, refused.stderr
    assert refused.stderr.strip().splitlines() == [
        f"ycbv: error: {out / 'stages'}: was made from other inputs (init, sdf changed since); rerun with --force to "
        "redo the stages from 1_init on, or use a new output folder"]
    assert snapshot(out) == before  # nothing written, not even annotate_config.json

    from dataclasses import replace

    new_cfg = replace(cfg, init=str(tmp_path / "new_init.json"))
    with pytest.raises(Exception, match=r"\(init changed since\); rerun with --force"):
        run_annotate(new_cfg, progress=False)
    res = run_annotate(new_cfg, progress=False, force=True)
    kept = read_init_json(out / "stages" / "1_init" / "init.json")
    np.testing.assert_allclose(kept.objects[0].T_cam_from_obj, moved, atol=1e-12)  # the new init is used
    assert json.loads((out / "annotate_config.json").read_text())["config"]["init"] == str(tmp_path / "new_init.json")
    assert len(res.T_world_from_cam) == 4
    again = run_annotate(new_cfg, progress=False)  # recorded: a plain rerun resumes
    np.testing.assert_allclose(again.T_world_from_obj, res.T_world_from_obj, atol=1e-12)


def test_a_killed_runs_temporary_meta_is_removed_at_the_next_start(annotated):
    from dataclasses import replace

    root, cfg = annotated
    # the init the kept stages were made with (another test of this module may have forced a new one)
    cfg = replace(cfg, init=json.loads((root / "out" / "annotate_config.json").read_text())["config"]["init"])
    before = {p.name: p.read_bytes() for p in (root / "out" / "data" / "0000").glob("*-meta.mat")}
    frames = root / "out" / "data" / "0000"
    leftover = frames / ".000002-meta.x7_k2pq9.tmp.mat"  # 0 bytes: killed while writing the labels
    leftover.write_bytes(b"")
    (root / "out" / "stages" / "4_track" / ".000003.ab12cd34.tmp.json").write_text("{")
    run_annotate(cfg, progress=False)
    assert not leftover.exists()
    assert not list((root / "out").rglob(".*.tmp*"))
    assert {p.name: p.read_bytes() for p in frames.glob("*-meta.mat")} == before  # resumed: kept, complete
    assert sorted(before) == [f"{i:06d}-meta.mat" for i in range(1, 5)]
