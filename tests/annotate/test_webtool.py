"""The pose tool's JSON API, driven over HTTP on a rendered two-object frame with known poses."""

from __future__ import annotations

import http.client
import io
import json
import shutil
import os
import signal
import subprocess
import sys
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from scipy import ndimage

from annotate.correspondences import read_init_json, resolve_poses
from annotate.refine import RefineConfig
from annotate.webtool import ToolConfig, model_view_cameras, nudge_pose, open_pose_tool, read_rgbd_frame
from annotate.webtool.poses import look_at
from ycbvideo.errors import BadInputError, MissingFileError
from ycbvideo.eval.metrics import add_distance
from ycbvideo.geometry import transform_points
from ycbvideo.models.classes import class_id
from ycbvideo.models.model_set import ModelSet
from ycbvideo.vis.overlay import class_color

from tests.helpers.webtool_video import OBJECTS, VIEW_SIZE, RenderedVideo, make_test_video, pick_pairs, visible_centre

BOX, BOTTLE = OBJECTS
REPO = Path(__file__).resolve().parents[2]
FAST_REFINE = RefineConfig(start_offsets=((0.0, 0.0, 0.0),), passes=1)


@pytest.fixture(scope="module")
def tv(tmp_path_factory) -> RenderedVideo:
    return make_test_video(tmp_path_factory.mktemp("webtool"))


@pytest.fixture(scope="module")
def models(tv) -> ModelSet:
    return ModelSet.load(tv.models_dir)


@pytest.fixture
def server(tv, tmp_path):
    config = ToolConfig(view_size=VIEW_SIZE, refine=FAST_REFINE, sdf_voxel_size=0.003, sdf_cache=tmp_path / "sdf")
    srv = open_pose_tool(tv.video, tv.models_dir, OBJECTS, init_path=tmp_path / "init.json", config=config, port=0)
    srv.start()
    yield srv
    srv.close()


def call(srv, path: str, body: dict | None = None, raw: bytes | None = None) -> tuple[int, object]:
    """(status, decoded JSON or PNG bytes) of a GET (body None) or POST, as the page sends them: JSON
    with the server's token."""
    data = raw if raw is not None else (None if body is None else json.dumps(body).encode())
    req = urllib.request.Request(srv.url + path.lstrip("/"), data=data,
                                 headers={"Content-Type": "application/json", "X-Ycbv-Token": srv.token})
    try:
        with urllib.request.urlopen(req, timeout=60) as r:
            payload, ctype, status = r.read(), r.headers["Content-Type"], r.status
    except urllib.error.HTTPError as e:
        payload, ctype, status = e.read(), e.headers["Content-Type"], e.code
    return status, (json.loads(payload) if ctype.startswith("application/json") else payload)


def ok(srv, path: str, body: dict | None = None):
    status, out = call(srv, path, body)
    assert status == 200, out
    return out


def png(data: bytes) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))


def click_pairs(srv, tv: RenderedVideo, name: str, n: int) -> list[dict]:
    """Click n frame points on the object and the same points on its model views, alternating."""
    answers = []
    for pair in pick_pairs(tv, name, n):
        f = ok(srv, "/api/click", {"object": name, "target": "frame", "u": pair.frame_uv[0], "v": pair.frame_uv[1]})
        m = ok(srv, "/api/click", {"object": name, "target": "model", "u": pair.view_uv[0], "v": pair.view_uv[1],
                                   "view": pair.view})
        answers.append({"frame": f, "model": m, "pair": pair})
    return answers


def state_object(state: dict, name: str) -> dict:
    return next(o for o in state["objects"] if o["name"] == name)


# ----------------------------------------------------------------------------- pure functions


def test_nudge_pose_matches_hand_built_rotations():
    R0 = look_at(np.array([0.3, -0.2, 0.5]), np.zeros(3), np.array([0.0, 0.0, 1.0]))[:3, :3]
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R0, [0.05, -0.02, 0.8]
    c = np.array([0.01, 0.02, -0.03])
    moved = nudge_pose(T, "translate", "y", -0.01, c)
    np.testing.assert_array_equal(moved[:3, :3], R0)
    np.testing.assert_allclose(moved[:3, 3] - T[:3, 3], [0.0, -0.01, 0.0], atol=1e-15)
    a = np.deg2rad(10.0)
    Rz = np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, np.cos(a), -np.sin(a)], [0.0, np.sin(a), np.cos(a)]])
    for axis, R in (("z", Rz), ("x", Rx)):
        turned = nudge_pose(T, "rotate", axis, a, c)
        np.testing.assert_allclose(turned[:3, :3], R @ R0, atol=1e-12)
        np.testing.assert_allclose(transform_points(turned, c[None]), transform_points(T, c[None]), atol=1e-12)
    with pytest.raises(BadInputError, match="axis"):
        nudge_pose(T, "rotate", "w", 0.1)
    with pytest.raises(BadInputError, match="mode"):
        nudge_pose(T, "spin", "x", 0.1)


def test_model_view_cameras_frame_the_model(models):
    """Every view sees the whole box of the model: its 8 corners project inside the image, in front."""
    lo, hi = models[BOX].mesh.bounds
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    cams = model_view_cameras(lo, hi, 100)
    assert len(cams) == 8
    for cam in cams:
        p = transform_points(cam.T_cam_from_obj, corners)
        assert np.all(p[:, 2] > cam.znear) and np.all(p[:, 2] < cam.zfar)
        uv = p[:, :2] / p[:, 2:] * cam.camera.fx + cam.camera.cx
        assert np.all((uv > 0) & (uv < 99))
        np.testing.assert_allclose(transform_points(cam.T_cam_from_obj, ((lo + hi) / 2)[None])[0, :2], 0, atol=1e-12)


def test_read_rgbd_frame_takes_k_from_meta_or_camera_file(tv, tmp_path):
    f = read_rgbd_frame(tv.video, 1)
    assert f.key == "000001" and f.rgb.shape == (240, 320, 3) and f.depth.dtype == np.float32
    from tests.helpers.webtool_video import K

    np.testing.assert_allclose(f.K, K)
    cam = tmp_path / "cam.json"
    cam.write_text(json.dumps({"fx": 500.0, "fy": 501.0, "cx": 160.0, "cy": 120.0, "width": 320, "height": 240}))
    np.testing.assert_allclose(read_rgbd_frame(tv.video, 1, camera=cam).K[0], [500.0, 0.0, 160.0])
    with pytest.raises(MissingFileError, match="000002-color.png"):
        read_rgbd_frame(tv.video, 2, camera=cam)
    with pytest.raises(BadInputError, match="no frames"):
        read_rgbd_frame(tmp_path, 1)
    bare = tmp_path / "bare"
    bare.mkdir()
    for suffix in ("color.png", "depth.png"):
        shutil.copy(tv.video / f"000001-{suffix}", bare / f"000001-{suffix}")
    with pytest.raises(BadInputError, match="no intrinsics"):
        read_rgbd_frame(bare, 1)


# ----------------------------------------------------------------------------- API


def test_state_lists_objects_and_steps(server):
    state = ok(server, "/api/state")
    assert [o["name"] for o in state["objects"]] == list(OBJECTS)
    assert state["frame"] == {"id": "000001", "width": 320, "height": 240}
    assert all(o["pose"] is None and o["views"] == 8 for o in state["objects"])
    assert state_object(state, BOX)["color"] == list(class_color(class_id(BOX)))
    assert state["steps"]["fine_translation_m"] == 0.001 and state["steps"]["coarse_rotation_deg"] == 10.0
    status, page = call(server, "/")
    assert status == 200 and b"ycbv pose tool" in page


def test_clicks_give_the_pose(server, tv, models):
    answers = click_pairs(server, tv, BOX, 4)
    truth = tv.truth[BOX]
    for a in answers:
        # the frame point is the surface point seen at the pixel (to within the median over its 5 x 5
        # window, which moves it by up to a millimetre on a crease); the model point the view's vertex map
        np.testing.assert_allclose(a["frame"]["result"]["point_m"], transform_points(truth, a["pair"].p_obj[None])[0], atol=1.5e-3)
        np.testing.assert_allclose(a["model"]["result"]["point_m"], a["pair"].view_point, atol=1e-6)
    o = state_object(answers[1]["model"]["state"], BOX)
    assert o["pairs"] == 2 and o["pose"] is None  # two pairs do not make a pose
    o = state_object(answers[-1]["model"]["state"], BOX)
    assert o["pairs"] == 4 and o["fit_error"] is None and o["fit_rms_m"] < 0.002
    assert add_distance(np.array(o["pose"]), truth, models[BOX].points)[0] < 0.002
    # undo drops the last click (the 4th model point): 3 pairs, refitted
    o = state_object(ok(server, "/api/undo", {"object": BOX})["state"], BOX)
    assert o["pairs"] == 3 and len(o["clicks"]) == 7
    assert add_distance(np.array(o["pose"]), truth, models[BOX].points)[0] < 0.003
    o = state_object(ok(server, "/api/clear", {"object": BOX})["state"], BOX)
    assert o["clicks"] == [] and o["pose"] is not None


def test_nudges_move_by_exactly_the_step(server, models):
    ok(server, "/api/place", {"object": BOTTLE, "u": 240.0, "v": 120.0})
    T0 = np.array(state_object(ok(server, "/api/state"), BOTTLE)["pose"])
    T1 = np.array(ok(server, "/api/nudge", {"object": BOTTLE, "mode": "translate", "axis": "x", "step": 0.001})["result"])
    np.testing.assert_allclose(T1[:3, 3] - T0[:3, 3], [0.001, 0.0, 0.0], atol=1e-12)
    np.testing.assert_array_equal(T1[:3, :3], T0[:3, :3])
    T2 = np.array(ok(server, "/api/nudge", {"object": BOTTLE, "mode": "translate", "axis": "z", "step": -0.01})["result"])
    np.testing.assert_allclose(T2[:3, 3] - T1[:3, 3], [0.0, 0.0, -0.01], atol=1e-12)
    out = ok(server, "/api/nudge", {"object": BOTTLE, "mode": "rotate", "axis": "y", "step": 10})
    T3 = np.array(out["result"])
    a = np.deg2rad(10.0)
    Ry = np.array([[np.cos(a), 0.0, np.sin(a)], [0.0, 1.0, 0.0], [-np.sin(a), 0.0, np.cos(a)]])
    np.testing.assert_allclose(T3[:3, :3], Ry @ T2[:3, :3], atol=1e-12)
    centre = models[BOTTLE].mesh.bounds.mean(axis=0)[None]
    np.testing.assert_allclose(transform_points(T3, centre), transform_points(T2, centre), atol=1e-12)
    assert np.array_equal(np.array(state_object(out["state"], BOTTLE)["pose"]), T3)
    T4 = np.array(ok(server, "/api/nudge", {"object": BOTTLE, "mode": "rotate", "axis": "y", "step": -10})["result"])
    np.testing.assert_allclose(T4, T2, atol=1e-12)


def test_refine_pulls_a_nudged_pose_back(server, tv, models):
    click_pairs(server, tv, BOX, 4)
    for mode, axis, step in (("translate", "x", 0.008), ("translate", "z", -0.005), ("rotate", "z", 4.0)):
        ok(server, "/api/nudge", {"object": BOX, "mode": mode, "axis": axis, "step": step})
    start = np.array(state_object(ok(server, "/api/state"), BOX)["pose"])
    before = add_distance(start, tv.truth[BOX], models[BOX].points)[0]
    out = ok(server, "/api/refine", {"objects": [BOX]})
    after = add_distance(np.array(state_object(out["state"], BOX)["pose"]), tv.truth[BOX], models[BOX].points)[0]
    assert before > 0.008 and after < 0.002, (before, after)
    r = out["result"][BOX]
    assert r["inliers"] > 500 and r["rms_m"] < 0.002 and r["centre_moved_m"] > 0.005
    assert state_object(out["state"], BOX)["refined"] == r
    assert state_object(out["state"], BOTTLE)["pose"] is None  # untouched
    assert any(server.session.config.sdf_cache.glob("003_cracker_box-*.npz"))


def test_save_writes_init_json_that_reads_back(server, tv, tmp_path):
    status, out = call(server, "/api/save", {})
    assert status == 409 and BOX in out["error"] and BOTTLE in out["error"]
    click_pairs(server, tv, BOX, 4)
    fitted = np.array(state_object(ok(server, "/api/state"), BOX)["pose"])
    ok(server, "/api/nudge", {"object": BOX, "mode": "translate", "axis": "y", "step": 0.002})
    ok(server, "/api/place", {"object": BOTTLE, "u": 240.0, "v": 120.0})
    state = ok(server, "/api/save", {})["state"]
    assert state["saved"] is True
    init = read_init_json(tmp_path / "init.json")
    assert init.names == list(OBJECTS) and init.frame == "000001"
    for o in init.objects:
        # (the reader re-orthonormalises rotations: equal to rounding)
        np.testing.assert_allclose(o.T_cam_from_obj, np.array(state_object(state, o.name)["pose"]), atol=1e-12)
    box = init.objects[0].correspondences
    clicks = state_object(state, BOX)["clicks"]
    np.testing.assert_array_equal(box.frame_pixels, [c["uv"] for c in clicks if c["target"] == "frame"])
    np.testing.assert_array_equal(box.model_points, [c["point_m"] for c in clicks if c["target"] == "model"])
    assert init.objects[1].correspondences is None
    # the saved clicks alone give back the fitted pose (before the nudge)
    box_only = type(init)([type(init.objects[0])(BOX, None, box)], init.frame)
    frame = read_rgbd_frame(tv.video, 1)
    np.testing.assert_allclose(resolve_poses(box_only, frame.depth, frame.K)[BOX], fitted, atol=1e-9)
    assert state_object(ok(server, "/api/nudge", {"object": BOX, "mode": "translate", "axis": "x", "step": 0.001})["state"], BOX)
    assert ok(server, "/api/state")["saved"] is False


def test_a_new_session_starts_from_the_saved_init_json(tv, tmp_path):
    init_path = tmp_path / "init.json"
    config = ToolConfig(view_size=VIEW_SIZE)
    with open_pose_tool(tv.video, tv.models_dir, [BOX], init_path=init_path, config=config, port=0).start() as srv:
        click_pairs(srv, tv, BOX, 3)
        status, out = call(srv, "/api/save", {})
        assert status == 200
        saved = state_object(out["state"], BOX)
    with open_pose_tool(tv.video, tv.models_dir, [], init_path=init_path, config=config, port=0).start() as srv:
        o = state_object(ok(srv, "/api/state"), BOX)
        assert [x["name"] for x in ok(srv, "/api/state")["objects"]] == [BOX]
        np.testing.assert_allclose(o["pose"], saved["pose"], atol=1e-12)
        assert o["pairs"] == 3
        np.testing.assert_allclose([c["point_m"] for c in o["clicks"]], [c["point_m"] for c in saved["clicks"]], atol=1e-12)


def test_images(server, tv):
    status, bare = call(server, "/api/overlay.png?style=none")
    assert status == 200
    np.testing.assert_array_equal(png(bare), tv.rgb)
    np.testing.assert_array_equal(png(call(server, "/api/overlay.png")[1]), tv.rgb)  # nothing posed yet
    server.call(lambda: setattr(server.session.objects[BOX], "T_cam_from_obj", tv.truth[BOX].copy()))
    edges = png(call(server, "/api/overlay.png?style=edges")[1])
    colour = np.all(edges == class_color(class_id(BOX)), axis=2) & ~np.all(tv.rgb == class_color(class_id(BOX)), axis=2)
    mask = tv.instance == 1
    near = ndimage.binary_dilation(mask, iterations=3) & ~ndimage.binary_erosion(mask, iterations=3)
    assert colour.sum() > 300 and (colour & near).sum() > 0.8 * colour.sum()  # the outline (and the name)
    sil = png(call(server, "/api/overlay.png?style=silhouette")[1])
    changed = np.any(sil != tv.rgb, axis=2)
    assert (changed & mask).sum() > 0.95 * mask.sum()
    view = png(call(server, f"/api/model_view.png?object={BOTTLE}&view=2")[1])
    inst = tv.views[BOTTLE][2][0]
    assert view.shape == (VIEW_SIZE, VIEW_SIZE, 3)
    background = view[ndimage.binary_erosion(inst == 0, iterations=2)]  # off the anti-aliased rim
    assert np.all(background == background[0]) and np.any(view[inst > 0] != background[0], axis=1).mean() > 0.9


BAD_REQUESTS = [
    ("POST", "/api/click", {"object": BOX, "target": "frame", "v": 3}, 400, "'u' is missing"),
    ("POST", "/api/click", {"object": "025_mug", "target": "frame", "u": 1, "v": 3}, 400, "not an object of this session"),
    ("POST", "/api/click", {"object": BOX, "target": "frame", "u": 500, "v": 3}, 400, "outside the 320x240 image"),
    ("POST", "/api/click", {"object": BOX, "target": "frame", "u": "1", "v": 3}, 400, "'u' must be int or float"),
    ("POST", "/api/click", {"object": BOX, "target": "nose", "u": 1, "v": 3}, 400, "'frame' or 'model'"),
    ("POST", "/api/click", {"object": BOX, "target": "model", "u": 0, "v": 0, "view": 1}, 400, "shows no model surface"),
    ("POST", "/api/click", {"object": BOX, "target": "model", "u": 80, "v": 80, "view": 8}, 400, "view index 0..7"),
    ("POST", "/api/click", {"object": BOX, "target": "model", "u": 80, "v": 80}, 400, "view index"),
    ("POST", "/api/nudge", {"object": BOX, "mode": "translate", "axis": "x", "step": 0.001}, 409, "no pose yet"),
    ("POST", "/api/undo", {"object": BOX}, 409, "no clicks to undo"),
    ("POST", "/api/refine", {}, 409, "no object has a pose"),
    ("POST", "/api/refine", {"objects": "all"}, 400, "'objects' must be list"),
    ("POST", "/api/nope", {}, 404, "no such API call"),
    ("GET", "/api/nope", None, 404, "no such page"),
    ("GET", "/api/click", None, 405, "takes POST"),
    ("POST", "/api/state", {}, 405, "takes GET"),
    ("GET", "/api/model_view.png?object=003_cracker_box", None, 400, "view=INDEX"),
    ("GET", "/api/model_view.png?object=003_cracker_box&view=x", None, 400, "must be an integer"),
    ("GET", "/api/overlay.png?style=cartoon", None, 400, "style"),
]


def test_bad_requests_get_clear_errors(server):
    for method, path, body, status, words in BAD_REQUESTS:
        got, out = call(server, path, body if method == "POST" else None)
        assert got == status and words in out["error"], (method, path, body, got, out)
    assert ok(server, "/api/state")["version"] == 0  # none of them changed anything


def raw_request(srv, method: str, path: str, headers: dict[str, str], body: bytes = b"") -> tuple[int, bytes]:
    """(status, body) of one request with exactly these headers (Host included), over a fresh connection."""
    conn = http.client.HTTPConnection("127.0.0.1", srv.port, timeout=60)
    try:
        conn.putrequest(method, path, skip_host=True, skip_accept_encoding=True)
        for k, v in {**headers, "Content-Length": str(len(body))}.items():
            conn.putheader(k, v)
        conn.endheaders(body)
        r = conn.getresponse()
        return r.status, r.read()
    finally:
        conn.close()


def test_cross_site_requests_are_refused(server, tv, tmp_path):
    """What a foreign web page can send to localhost: a text/plain POST (a 'simple' request, no CORS
    preflight), and any request after DNS rebinding (a foreign name, so a foreign Host header). Both are
    refused with 403 and change nothing; so are a POST without the token or with a wrong one, and a
    foreign Origin. The page the tool serves carries the token, and requests like the page's pass."""
    host = f"localhost:{server.port}"
    good = {"Host": host, "Content-Type": "application/json", "X-Ycbv-Token": server.token}
    place = json.dumps({"object": BOX, "u": 100.0, "v": 100.0}).encode()
    refused = [
        # a cross-site form / fetch: text/plain, no token (and with it: the type alone is enough to refuse)
        ("POST", "/api/place", {"Host": host, "Content-Type": "text/plain;charset=UTF-8"}, "Content-Type"),
        ("POST", "/api/place", {**good, "Content-Type": "text/plain"}, "Content-Type"),
        ("POST", "/api/place", {**good, "Content-Type": "application/x-www-form-urlencoded"}, "Content-Type"),
        ("POST", "/api/place", {k: v for k, v in good.items() if k != "Content-Type"}, "Content-Type"),
        # DNS rebinding: evil.example resolved to 127.0.0.1; the page (and its token) is not given out either
        ("POST", "/api/place", {**good, "Host": f"evil.example:{server.port}"}, "Host"),
        ("GET", "/", {"Host": f"evil.example:{server.port}"}, "Host"),
        ("GET", "/api/state", {"Host": f"evil.example:{server.port}"}, "Host"),
        ("GET", "/", {"Host": "localhost"}, "Host"),  # the port is part of it
        ("GET", "/", {}, "Host"),
        # a JSON POST without the page's token, or with another
        ("POST", "/api/place", {k: v for k, v in good.items() if k != "X-Ycbv-Token"}, "X-Ycbv-Token"),
        ("POST", "/api/place", {**good, "X-Ycbv-Token": server.token[:-1] + ("y" if server.token.endswith("x") else "x")},
         "X-Ycbv-Token"),
        ("POST", "/api/place", {**good, "Origin": "http://evil.example"}, "Origin"),
    ]
    for method, path, headers, words in refused:
        status, out = raw_request(server, method, path, headers, place if method == "POST" else b"")
        assert status == 403 and words in json.loads(out)["error"], (method, headers, status, out)
        assert server.token.encode() not in out
    # the save route too: nothing written
    status, _ = raw_request(server, "POST", "/api/save", {"Host": host, "Content-Type": "text/plain"}, b"{}")
    assert status == 403 and not (tmp_path / "init.json").exists()
    assert ok(server, "/api/state")["version"] == 0  # none of them changed anything
    # the page carries the token; requests like the page's are served under every loopback name
    status, page = raw_request(server, "GET", "/", {"Host": host})
    assert status == 200 and f'<meta name="ycbv-token" content="{server.token}">'.encode() in page
    assert len(server.token) >= 32 and b"__YCBV_TOKEN__" not in page
    for name in ("localhost", "127.0.0.1", "[::1]", "LOCALHOST"):
        status, out = raw_request(server, "POST", "/api/place", {**good, "Host": f"{name}:{server.port}",
                                                                  "Origin": f"http://{name}:{server.port}"}, place)
        assert status == 200, out
    status, out = raw_request(server, "POST", "/api/place", {**good, "Content-Type": "application/json; charset=utf-8"}, place)
    assert status == 200 and json.loads(out)["state"]["version"] == 5


def test_each_server_has_its_own_token(tv, tmp_path):
    config = ToolConfig(view_size=VIEW_SIZE)
    with open_pose_tool(tv.video, tv.models_dir, [BOX], init_path=tmp_path / "a.json", config=config, port=0) as a, \
            open_pose_tool(tv.video, tv.models_dir, [BOX], init_path=tmp_path / "b.json", config=config, port=0) as b:
        assert a.token != b.token
        assert a.allowed_hosts == {f"localhost:{a.port}", f"127.0.0.1:{a.port}", f"[::1]:{a.port}"}


def test_malformed_bodies(server, tv):
    assert call(server, "/api/click", raw=b"{not json") [0] == 400
    assert "JSON object" in call(server, "/api/click", raw=b"[1, 2]")[1]["error"]
    assert call(server, "/api/click", raw=b" " * 70000)[0] == 413
    # a point where the depth has a hole is refused, naming the pixel
    server.call(lambda: server.session.frame.depth.__setitem__((slice(0, 20), slice(0, 20)), 0.0))
    status, out = call(server, "/api/click", {"object": BOX, "target": "frame", "u": 5, "v": 5})
    assert status == 400 and "no depth near pixel (5, 5)" in out["error"]
    assert ok(server, "/api/state")["objects"][0]["clicks"] == []


def test_nudge_limits_and_degenerate_clicks(server, tv):
    ok(server, "/api/place", {"object": BOX, "u": 100.0, "v": 100.0})
    status, out = call(server, "/api/nudge", {"object": BOX, "mode": "translate", "axis": "x", "step": 2.0})
    assert status == 400 and "largest nudge" in out["error"]
    status, out = call(server, "/api/nudge", {"object": BOX, "mode": "rotate", "axis": "q", "step": 1.0})
    assert status == 400 and "axis" in out["error"]
    # three clicks on one model pixel cannot fix a rotation: the pose stays, the state says why
    placed = state_object(ok(server, "/api/state"), BOX)["pose"]
    inst = tv.views[BOX][0][0]
    vv, uu = np.argwhere(inst > 0)[len(np.argwhere(inst > 0)) // 2]
    for u in (90.0, 100.0, 110.0):
        ok(server, "/api/click", {"object": BOX, "target": "frame", "u": u, "v": 100.0})
        last = ok(server, "/api/click", {"object": BOX, "target": "model", "u": int(uu), "v": int(vv), "view": 0})
    o = state_object(last["state"], BOX)
    assert o["pairs"] == 3 and "collinear or coincident" in o["fit_error"] and o["pose"] == placed


def test_open_pose_tool_needs_objects(tv, tmp_path):
    with pytest.raises(BadInputError, match="no objects given"):
        open_pose_tool(tv.video, tv.models_dir, [], init_path=tmp_path / "none.json", port=0)
    (tmp_path / "video").mkdir()
    with pytest.raises(BadInputError, match="no frames"):
        open_pose_tool(tmp_path / "video", tv.models_dir, [BOX], port=0)
    with pytest.raises(MissingFileError, match="025_mug"):
        open_pose_tool(tv.video, tv.models_dir, [BOX, "025_mug"], port=0)


def test_cli_serves_until_interrupted(tv, tmp_path):
    """`ycbv annotate-tool` prints the URL and the ssh -L hint, answers the API, and stops on Ctrl-C."""
    wait_s = 300  # bounds on waits only: the first request opens the session, slow on a loaded 2-core machine
    (tv.video / "objects.txt").write_text(f"{BOX}\n")
    try:
        env = {**os.environ, "PYTHONUNBUFFERED": "1", "PYOPENGL_PLATFORM": "egl"}
        code = "import sys; from cli.annotate_tool_cmd import annotate_tool; annotate_tool(sys.argv[1:])"
        proc = subprocess.Popen(
            [sys.executable, "-c", code, str(tv.video), "--models", str(tv.models_dir), "--port", "0",
             "--init", str(tmp_path / "init.json")],
            cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            first, second = proc.stdout.readline(), proc.stdout.readline()
            assert first.startswith("pose tool: http://localhost:"), (first, proc.stderr.read() if proc.poll() else "")
            port = int(first.split(":")[-1].strip(" /\n"))
            assert f"ssh -L {port}:localhost:{port} " in second
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/api/state", timeout=wait_s) as r:
                assert [o["name"] for o in json.loads(r.read())["objects"]] == [BOX]
            # the printed token lets a script POST
            third = proc.stdout.readline()
            token = third.rsplit("X-Ycbv-Token: ", 1)[1].strip(" '\n")
            req = urllib.request.Request(f"http://127.0.0.1:{port}/api/clear", data=json.dumps({"object": BOX}).encode(),
                                         headers={"Content-Type": "application/json", "X-Ycbv-Token": token})
            with urllib.request.urlopen(req, timeout=wait_s) as r:
                assert r.status == 200
            proc.send_signal(signal.SIGINT)
            out, err = proc.communicate(timeout=wait_s)
        finally:
            if proc.poll() is None:
                proc.kill()
        assert proc.returncode == 0, err
        assert "pose tool stopped" in out
    finally:
        (tv.video / "objects.txt").unlink()


def test_real_frame_from_a_perturbed_init_json_refines_to_the_annotation(shared_data, real_models, tmp_path):
    """The real YCB-Video frame 0000/000001 (K and depth factor from its meta.mat, the YCB scans as
    meshes): start from an init.json 1 cm and 5 degrees off the annotated poses, refine through the API."""
    from annotate.correspondences import InitObject, InitPoses, write_init_json
    from annotate.webtool import ToolServer, ToolSession
    from ycbvideo.formats.native import read_meta
    from ycbvideo.geometry import axis_angle_to_matrix
    from ycbvideo.models.classes import class_name

    video = shared_data / "ycbv_sample" / "data" / "0000"
    meta = read_meta(video / "000001-meta.mat", vertmap=False)
    truth = {class_name(int(c)): T for c, T in zip(meta["cls_indexes"], meta["poses"])}
    off = np.eye(4)
    off[:3, :3], off[:3, 3] = axis_angle_to_matrix(np.deg2rad(5.0) * np.array([0.6, 0.0, 0.8])), [0.0, 0.01, 0.0]
    init_path = write_init_json(tmp_path / "init.json", InitPoses([InitObject(n, off @ T) for n, T in truth.items()], "000001"))
    frame = read_rgbd_frame(video, 1)
    config = ToolConfig(refine=FAST_REFINE, sdf_voxel_size=0.003)
    names = list(truth)
    init = read_init_json(init_path)
    with ToolServer(lambda: ToolSession.open(frame, real_models, names, init_path, config, init), port=0).start() as srv:
        state = ok(srv, "/api/state")
        for n in names:
            start = np.array(state_object(state, n)["pose"])
            assert add_distance(start, truth[n], real_models[n].points)[0] > 0.008
        state = ok(srv, "/api/refine", {})["state"]
    for n in names:
        assert add_distance(np.array(state_object(state, n)["pose"]), truth[n], real_models[n].points)[0] < 0.003, n


# ----------------------------------------------------------------------------- one click per object


def centre_of(tv: RenderedVideo, name: str) -> tuple[float, float]:
    """The pixel of ``name``'s visible mask nearest the mask's centroid."""
    return visible_centre(tv.instance == OBJECTS.index(name) + 1)


def test_one_click_proposes_the_pose_to_accept_or_reject(server, tv, models, tmp_path):
    """A click at the box's visible centre: the global search proposes a pose within 5 mm ADD-S of the
    truth (the 180-degree turn of the box that its depth cannot tell is 3.2 mm); Save waits for the person's word; Accept keeps it (init.json has it); the bottle's
    capture then has the box owning its pixels. Reject brings back the pose before the capture (none),
    and a click on the bare table finds nothing supported and changes nothing."""
    from ycbvideo.eval.metrics import adds_distance

    out = ok(server, "/api/capture", {"object": BOX, "u": centre_of(tv, BOX)[0], "v": centre_of(tv, BOX)[1]})
    r, o = out["result"], state_object(out["state"], BOX)
    assert r["found"] and r["status"] == "supported" and r["others"] == [] and "pose proposed" in r["message"]
    assert r["hypotheses"] > 1000 and o["proposal"] == r
    assert adds_distance(np.array(o["pose"]), tv.truth[BOX], models[BOX].points)[0] < 0.005
    o = state_object(ok(server, "/api/accept", {"object": BOX})["state"], BOX)
    assert o["proposal"] is None and o["captured"] == r
    assert call(server, "/api/accept", {"object": BOX})[0] == 409  # nothing left to accept
    accepted = np.array(o["pose"])
    r2 = ok(server, "/api/capture", {"object": BOTTLE, "u": centre_of(tv, BOTTLE)[0], "v": centre_of(tv, BOTTLE)[1]})
    assert r2["result"]["found"] and r2["result"]["others"] == [BOX]
    assert adds_distance(np.array(state_object(r2["state"], BOTTLE)["pose"]), tv.truth[BOTTLE], models[BOTTLE].points)[0] < 0.005
    status, err = call(server, "/api/save", {})
    assert status == 409 and "not yet accepted for 006_mustard_bottle" in err["error"]
    assert not (tmp_path / "init.json").exists()
    o = state_object(ok(server, "/api/reject", {"object": BOTTLE})["state"], BOTTLE)
    assert o["pose"] is None and o["proposal"] is None and o["captured"] is None
    version = ok(server, "/api/state")["version"]
    miss = ok(server, "/api/capture", {"object": BOTTLE, "u": 20.0, "v": 225.0})
    assert not miss["result"]["found"] and "no supported pose found at pixel (20, 225)" in miss["result"]["message"]
    assert miss["result"]["status"] == "unsupported" and miss["result"]["reasons"]
    assert miss["state"]["version"] == version and state_object(miss["state"], BOTTLE)["pose"] is None
    ok(server, "/api/place", {"object": BOTTLE, "u": 240.0, "v": 120.0})
    ok(server, "/api/save", {})
    np.testing.assert_allclose(read_init_json(tmp_path / "init.json").objects[0].T_cam_from_obj, accepted, atol=1e-9)
    # a pixel without depth is bad input, as for point clicks
    server.call(lambda: server.session.frame.depth.__setitem__((slice(0, 20), slice(0, 20)), 0.0))
    status, err = call(server, "/api/capture", {"object": BOX, "u": 5, "v": 5})
    assert status == 400 and "no measured depth" in err["error"]


# ----------------------------------------------------------------------------- the connection


def test_deeply_nested_json_is_a_bad_request(server):
    for raw in (b"[" * 30000 + b"]" * 30000, b'{"a":' * 10000 + b"1" + b"}" * 10000):
        status, out = call(server, "/api/click", raw=raw)
        assert status == 400 and "nested too deeply" in out["error"], (status, out)
    assert ok(server, "/api/state")["version"] == 0


@pytest.fixture
def quick_server(tv, tmp_path):
    """A server that closes connections idle for 0.3 s."""
    with open_pose_tool(tv.video, tv.models_dir, [BOX], init_path=tmp_path / "init.json",
                        config=ToolConfig(view_size=VIEW_SIZE), port=0, idle_timeout=0.3).start() as srv:
        yield srv


def test_idle_connections_are_closed(quick_server):
    import socket

    srv = quick_server
    with socket.create_connection(("127.0.0.1", srv.port), timeout=30) as idle:
        assert idle.recv(1) == b""  # closed by the server, nothing sent
    # a body that stops arriving: answered 408, then closed
    with socket.create_connection(("127.0.0.1", srv.port), timeout=30) as slow:
        slow.sendall(f"POST /api/clear HTTP/1.1\r\nHost: localhost:{srv.port}\r\nContent-Type: application/json\r\n"
                     f"X-Ycbv-Token: {srv.token}\r\nContent-Length: 100\r\n\r\n{{\"obj".encode())
        answer = b""
        while chunk := slow.recv(4096):
            answer += chunk
    assert answer.startswith(b"HTTP/1.1 408") and b"did not arrive" in answer
    # a kept-alive connection serves requests, then closes when idle
    conn = http.client.HTTPConnection("127.0.0.1", srv.port, timeout=30)
    conn.request("GET", "/api/state", headers={"Host": f"localhost:{srv.port}"})
    assert conn.getresponse().read() and conn.sock is not None
    assert conn.sock.recv(1) == b""
    conn.close()


def test_clients_that_leave_end_quietly(quick_server, capfd):
    """Clients that reset the connection before, during or after their request: no traceback, and the
    server keeps serving."""
    import socket
    import struct

    srv = quick_server
    host = f"localhost:{srv.port}"
    requests = [f"GET /api/overlay.png HTTP/1.1\r\nHost: {host}\r\n\r\n".encode(),  # reset before the answer
                f"GET /api/st".encode(),  # reset inside the request line
                f"POST /api/clear HTTP/1.1\r\nHost: {host}\r\nContent-Length: 50\r\n\r\n{{".encode()]  # inside the body
    capfd.readouterr()
    for _ in range(5):
        for req in requests:
            s = socket.create_connection(("127.0.0.1", srv.port), timeout=30)
            s.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))  # close = RST
            s.sendall(req)
            s.close()
    status, state = call(srv, "/api/state")
    assert status == 200 and state["objects"][0]["name"] == BOX
    err = capfd.readouterr().err
    assert "Traceback" not in err and "Exception occurred" not in err, err
