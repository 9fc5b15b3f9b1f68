"""Your own objects, end to end, through the command line: six procedural meshes that are not YCB-Video
classes, written as PLY in millimetres (one rotationally symmetric, one with a discrete symmetry, two
instances of one object in the scene) -> ``models import`` -> ``synth-video`` -> ``annotate`` (init
2 cm / 10 degrees off) -> ``synth`` -> ``train`` (a few steps) -> ``predict`` -> ``eval``."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from ycbvideo.eval.metrics import add_and_adds
from ycbvideo.formats.open import open_dataset
from ycbvideo.models.model_set import ModelSet

pytestmark = pytest.mark.timeout(1200)

NAMES = ("bracket", "can", "cup", "plate", "tee", "wedge")
SCENE = ("bracket", "can", "cup", "plate", "tee", "wedge", "bracket")  # two brackets
CAMERA = {"fx": 533.4, "fy": 533.7, "cx": 159.5, "cy": 119.5, "width": 320, "height": 240, "name": "half-asus"}


def make_meshes(folder: Path) -> None:
    """Six shapes in millimetres: an L bracket, a can (continuous symmetry), an open cup with a handle, a
    square plate (a discrete symmetry group), a T and a wedge."""
    folder.mkdir(parents=True)
    box = trimesh.creation.box

    def shifted(mesh, t):
        mesh.apply_translation(t)
        return mesh

    shapes = {
        "bracket": trimesh.util.concatenate([box([90, 30, 20]), shifted(box([20, 30, 70]), [35, 0, 45])]),
        "can": trimesh.creation.cylinder(radius=35, height=110, sections=48),
        "cup": trimesh.util.concatenate([trimesh.creation.annulus(r_min=34, r_max=40, height=90, sections=48),
                                         shifted(trimesh.creation.cylinder(radius=40, height=6, sections=48), [0, 0, -42]),
                                         shifted(box([26, 10, 46]), [50, 0, 12])]),
        "plate": box([120, 120, 18]),
        "tee": trimesh.util.concatenate([box([100, 30, 25]), shifted(box([30, 70, 25]), [25, 50, 0])]),  # stem off-centre
        "wedge": trimesh.convex.convex_hull(np.array([[0, 0, 0], [110, 0, 0], [0, 60, 0], [110, 60, 0], [0, 0, 55], [0, 60, 55]],
                                                     dtype=float) - [40, 30, 20]),
    }
    for name, mesh in shapes.items():
        mesh.export(folder / f"{name}.ply")


def ycbv(*args: str, ok: bool = True) -> subprocess.CompletedProcess:
    r = subprocess.run([sys.executable, "-m", "cli.main", *args], capture_output=True, text=True,
                       env={**os.environ, "PYOPENGL_PLATFORM": os.environ.get("PYOPENGL_PLATFORM", "egl")})
    if ok:
        assert r.returncode == 0, f"ycbv {' '.join(args)}\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}"
    return r


def test_own_objects_end_to_end(tmp_path):
    make_meshes(tmp_path / "meshes")
    models = tmp_path / "models"
    r = ycbv("models", "import", str(tmp_path / "meshes"), str(models), "--detect-symmetry")
    assert "read as mm" in r.stdout
    objects = ModelSet.load(models).objects
    assert objects.names == list(NAMES)
    assert objects.is_symmetric("can") and objects.info("can").symmetry.continuous
    assert objects.is_symmetric("plate") and len(objects.info("plate").symmetry.discrete) >= 3
    assert not any(objects.is_symmetric(n) for n in ("bracket", "cup", "tee", "wedge"))

    (tmp_path / "camera.json").write_text(json.dumps(CAMERA))
    sim = tmp_path / "sim"
    ycbv("synth-video", "--out", str(sim), "--models", str(models), "--objects", ",".join(SCENE), "--frames", "48",
         "--camera", str(tmp_path / "camera.json"), "--seed", "3", "--quiet")

    root = tmp_path / "root"
    r = ycbv("annotate", str(sim / "data" / "0000"), "--models", str(models), "--out", str(root),
             "--truth", str(sim / "ground_truth" / "0000.npz"), "--init-from-truth", "--quiet")
    index = open_dataset(root)
    assert index.objects.names == list(NAMES)
    truth = np.load(sim / "ground_truth" / "0000.npz")
    model_set = ModelSet.load(models)
    keys = index.frames("0000")
    assert len(keys) == 48
    errors = []
    for f in (0, 23, 47):
        frame = index.read(keys[f], vertmap=False)
        assert sorted(o.name for o in frame.objects) == sorted(SCENE)  # both brackets kept apart
        assert frame.instance_label is not None and set(np.unique(frame.instance_label)) <= set(range(len(SCENE) + 1))
        T_cw = truth["T_cam_from_world"][f]
        for o in frame.objects:
            # the true instance nearest to this one (instances are told apart by their pose)
            cands = [T_cw @ T for n, T in zip(truth["names"], truth["T_world_from_obj"]) if str(n) == o.name]
            T_true = min(cands, key=lambda T: np.linalg.norm(T[:3, 3] - o.T_cam_from_obj[:3, 3]))
            add, adds = add_and_adds(o.T_cam_from_obj[None], T_true[None], model_set[o.name].points)
            errors.append((f, o.name, (adds[0] if objects.is_symmetric(o.name) else add[0]) * 1000))
    worst = max(errors, key=lambda e: e[2])
    assert worst[2] < 2.0, f"ADD(-S) above 2 mm (frame, object, mm): {[e for e in errors if e[2] >= 2.0]}"

    ycbv("synth", "--n", "24", "--out", str(root), "--models", str(models), "--camera", str(tmp_path / "camera.json"),
         "--workers", "1", "--quiet")
    run = tmp_path / "run"
    ycbv("train", "--data", str(root), "--out", str(run), "--steps", "6", "--batch-size", "2", "--val-every", "0",
         "--checkpoint-every", "6", "--quiet")
    ckpt = sorted(run.rglob("*.pt"))
    assert ckpt, "no checkpoint written"
    (root / "image_sets" / "keyframe.txt").write_text("".join(f"{k}\n" for k in keys[::12]))
    preds = tmp_path / "preds.jsonl"
    ycbv("predict", "--checkpoint", str(ckpt[-1]), "--data", str(root), "--out", str(preds), "--image-set", "keyframe", "--quiet")
    report = tmp_path / "eval"
    r = ycbv("eval", "--dataset", str(root), "--predictions", str(preds), "--out", str(report))
    table = (report / "table.md").read_text()
    for n in NAMES:
        assert n in table
    assert "can *" in table and "plate *" in table and "bracket *" not in table  # ADD-S for the symmetric ones
    rows = {line.split(",")[0]: line.split(",") for line in (report / "table.csv").read_text().splitlines()[1:]}
    assert int(rows["bracket"][-2]) == 4 * 2  # 4 keyframes x 2 instances
    config = json.loads((report / "eval_config.json").read_text())
    assert [o["name"] for o in config["objects"]["objects"]] == list(NAMES)
