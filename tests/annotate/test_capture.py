"""The global stage in the pipeline (annotate.capture through annotate.pipeline.stage_refine): a simulated video
of thin, hollow and partly hidden proxies annotated from first-frame poses exactly 5 cm / 25 degrees off, where
the local refinement alone is refused; and a capture from one click."""

from __future__ import annotations

import json

import numpy as np
import pytest

from annotate.capture import CaptureScene, capture
from annotate.simulated_init import write_perturbed_init
from annotate.support import Observed
from ycbvideo.errors import BadInputError
from ycbvideo.geometry import project
from ycbvideo.geometry.camera import Camera

from tests.helpers.annotate_videos import annotate_simulated, simulated_video

OBJECTS = ("037_scissors", "024_bowl", "051_large_clamp", "006_mustard_bottle")
NARROW = Camera(380.0, 380.0, 159.5, 119.5, 320, 240, "narrow-320")


@pytest.fixture(scope="module")
def far_start(tmp_path_factory):
    from ycbvideo.models.proxies import make_proxies

    root = tmp_path_factory.mktemp("capture")
    models = make_proxies(root / "models", names=list(OBJECTS))
    sim = simulated_video(root, models, OBJECTS, NARROW, frames=3, seed=11)
    write_perturbed_init(sim.init, sim.truth, 0.05, np.deg2rad(25), seed=4, exact=True)
    cfg, res = annotate_simulated(sim, key_every=2)
    return sim, models, cfg, res


def test_objects_5cm_25deg_off_are_captured_and_end_below_3mm(far_start):
    sim, models, cfg, res = far_start
    per = res.errors["global"]["per_object"]
    assert all(res.errors["init"]["per_object"][k]["adds_mm"] > 10 for k in res.names)
    assert all(per[k]["adds_mm"] < 3.0 for k in res.names), {k: per[k]["adds_mm"] for k in res.names}
    assert not res.flagged
    refine = json.loads((sim.root / "out" / "stages" / "3_refine" / "refine.json").read_text())["objects"]
    searched = [k for k, r in refine.items() if r["how"] == "search"]
    assert searched, {k: r["how"] for k, r in refine.items()}
    for k in searched:  # captured where the local fit was refused, with a record of the search
        r = refine[k]
        assert r["accepted"] and r["local_reason"] and r["search"]["found"] and r["search"]["hypotheses"] > 1000
        assert r["support"]["status"] == "supported"
    report = json.loads((sim.root / "out" / "report" / "report.json").read_text())
    assert all(not o["flagged"] for o in report["per_object"].values())


def test_one_click_captures_the_clicked_object(far_start):
    from annotate.refine import frame_plane
    from annotate.truth import read_truth, surface_distances, surface_scene
    from annotate.video import open_video
    from ycbvideo.models.sdf import model_sdf
    from ycbvideo.render import Renderer

    sim, models, cfg, _ = far_start
    video = open_video(str(sim.video))
    f0 = video.frame_ids[0]
    depth = video.depth(f0)
    plane = frame_plane(depth, NARROW.K)
    truth = read_truth(sim.truth)
    j = truth["names"].index("006_mustard_bottle")
    T = truth["T_cam_from_world"][0] @ truth["T_world_from_obj"][j]
    m = models["006_mustard_bottle"]
    grid = model_sdf(m, sim.root / "sdf", voxel_size=0.002)
    with Renderer(models, width=NARROW.width, height=NARROW.height) as renderer:
        seen = renderer.render(NARROW, [("006_mustard_bottle", T)], visible_masks=True)
        v, u = np.nonzero(seen.visible_masks[0])
        c = project(NARROW.K, T[:3, 3])
        i = int(np.argmin((u - c[0]) ** 2 + (v - c[1]) ** 2))  # the visible pixel nearest the projected centre
        found = capture(CaptureScene(Observed(depth, plane, video.rgb(f0)), NARROW, renderer), "006_mustard_bottle",
                        grid, m.diameter, click=(float(u[i]), float(v[i])), symmetry=m.info.symmetry)
    assert found.best is not None and found.best.support.supported
    err = surface_distances(found.best.T_cam_from_obj[None], T[None], m.points, surface_scene(m.mesh))[0]
    assert err < 0.003, err
    assert json.loads(json.dumps(found.to_json()))["found"] is True
    with pytest.raises(BadInputError, match="either a start pose or a click"):
        capture(CaptureScene(Observed(depth, plane), NARROW, None), "006_mustard_bottle", grid, m.diameter)
