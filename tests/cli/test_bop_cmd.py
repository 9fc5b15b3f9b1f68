"""``ycbv bop export|import`` end to end on a synthetic root of non-YCB objects: BOP frame out, names and
poses back, and clear errors with their exit codes."""

import json
import subprocess
import sys

import numpy as np


from ycbvideo.formats.index import DatasetIndex

from tests.helpers import bop_scenes


def ycbv(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "cli.main", *args], capture_output=True, text=True, timeout=300)


def test_export_in_bop_frame_and_import_back(tmp_path):
    objects, keys = bop_scenes.write_root(tmp_path / "root")
    res = ycbv("bop", "export", str(tmp_path / "root"), str(tmp_path / "bop"), "--frame", "bop", "--delta-mm", "10")
    assert res.returncode == 0, res.stderr
    assert "wrote 2 images, 6 object instances" in res.stdout and "model frame: bop; 6 test targets" in res.stdout
    meta = json.loads((tmp_path / "bop" / "ycbv_bop.json").read_text())
    assert meta["model_frame"] == "bop" and meta["delta_mm"] == 10.0
    np.testing.assert_allclose(meta["frame_offsets_mm"]["2"], [0, 0, 40], atol=1e-6)  # the can's box centre
    res = ycbv("bop", "import", str(tmp_path / "bop" / "test"), str(tmp_path / "back"))
    assert res.returncode == 0, res.stderr
    assert "3 objects, 3 models; model frame of the poses: ycbv" in res.stdout
    a, b = DatasetIndex(tmp_path / "root"), DatasetIndex(tmp_path / "back")
    for k in keys:
        for oa, ob in zip(a.read(k, vertmap=False).objects, b.read(k, vertmap=False).objects):
            assert oa.name == ob.name and np.abs(oa.T_cam_from_obj - ob.T_cam_from_obj).max() < 1e-6


def test_errors_name_the_problem(tmp_path):
    res = ycbv("bop", "import", str(tmp_path / "absent"), str(tmp_path / "out"))
    assert res.returncode == 3 and "BOP split folder does not exist" in res.stderr
    res = ycbv("bop", "export", str(tmp_path), str(tmp_path / "bop"), "--frame", "opengl")
    assert res.returncode == 2


def test_import_of_rounded_ground_truth_says_so_once(tmp_path):
    bop_scenes.write_plain_bop(tmp_path / "ds", decimals=2)
    res = ycbv("bop", "import", str(tmp_path / "ds" / "test"), str(tmp_path / "root"))
    assert res.returncode == 0, res.stderr
    rec = json.loads((tmp_path / "root" / "bop_import.json").read_text())["rotations"]
    assert rec["read"] == 6 and rec["projected"] >= 5
    assert (res.stdout + res.stderr).count("rotations projected onto the nearest rotation") == 1
    assert f"{rec['projected']} of 6 rotations projected" in res.stdout
    assert (tmp_path / "root" / "image_sets" / "classes.txt").read_text().split() == [
        "obj_000001", "obj_000002", "obj_000003", "obj_000004", "obj_000005"]
