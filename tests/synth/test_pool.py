"""`ycbv synth`'s worker pool: a worker's error reaches the command as its own class and exit code, naming
the frame; a worker that dies is reported at once (ResourceError, exit 5)."""

from __future__ import annotations

import os
import pickle
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from synth.run import _in_frame, done_indices
from ycbvideo.errors import BadInputError, MissingFileError, ResourceError, UnknownObjectError


def synth_cmd(out: Path, models: Path, camera: Path, *extra: str, n: int = 4) -> list[str]:
    return [sys.executable, "-m", "cli.main", "synth", "--n", str(n), "--out", str(out), "--models", str(models),
            "--camera", str(camera), "--workers", "2", "--quiet", *extra]


@pytest.mark.parametrize("cls, exit_code", [(BadInputError, 2), (MissingFileError, 3), (UnknownObjectError, 4)])
def test_a_workers_error_keeps_its_class_across_the_process_boundary(cls, exit_code):
    err = cls("models/025_mug/textured.obj", "the problem")
    back = pickle.loads(pickle.dumps(err))  # what the pool does with a worker's exception
    named = _in_frame(back, "OUT", 7)
    assert type(named) is cls and named.exit_code == exit_code
    assert named.where == "models/025_mug/textured.obj" and "the problem" in str(named) and "OUT (frame 7)" in str(named)
    resource = _in_frame(pickle.loads(pickle.dumps(ResourceError("disk full"))), "OUT", 3)
    assert type(resource) is ResourceError and str(resource) == "OUT (frame 3): disk full"
    bug = ValueError("a bug")
    assert _in_frame(bug, "OUT", 1) is bug  # not ours: a traceback, not a clean error line


def test_missing_background_folder_exits_3_from_the_workers(tmp_path, primitive_models, small_camera):
    """The background folder is opened by each worker's renderer (the pool's initializer): its
    MissingFileError used to arrive as "not enough resources" (exit 5)."""
    res = subprocess.run(synth_cmd(tmp_path / "s", primitive_models, small_camera, "--backgrounds", str(tmp_path / "nope")),
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 3, res.stderr
    assert "nope" in res.stderr and "does not exist" in res.stderr and "(frame " in res.stderr
    assert "Traceback" not in res.stderr


def test_undecodable_background_exits_2_naming_the_file(tmp_path, primitive_models, small_camera):
    backgrounds = tmp_path / "bg"
    backgrounds.mkdir()
    (backgrounds / "broken.png").write_bytes(b"not a png")
    res = subprocess.run(synth_cmd(tmp_path / "s", primitive_models, small_camera, "--backgrounds", str(backgrounds)),
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 2, res.stderr
    assert "broken.png" in res.stderr and "cannot decode" in res.stderr


def _workers_of(pid: int) -> list[int]:
    """The pool's worker processes among ``pid``'s children (not multiprocessing's resource tracker)."""
    children = Path(f"/proc/{pid}/task/{pid}/children").read_text().split()
    out = []
    for c in children:
        try:
            cmd = Path(f"/proc/{c}/cmdline").read_bytes().replace(b"\0", b" ")
        except FileNotFoundError:
            continue
        if b"spawn_main" in cmd:
            out.append(int(c))
    return out


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs /proc to find the workers")
def test_a_killed_worker_is_reported_as_a_resource_error(tmp_path, primitive_models, small_camera):
    out = tmp_path / "s"
    proc = subprocess.Popen(synth_cmd(out, primitive_models, small_camera, n=400), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.time() + 240
        while not done_indices(out) and time.time() < deadline and proc.poll() is None:
            time.sleep(0.05)
        workers = _workers_of(proc.pid)
        assert proc.poll() is None and len(workers) == 2
        os.kill(workers[0], signal.SIGKILL)
        _, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 5, stderr
    assert "worker died" in stderr and "rerun" in stderr
    assert len(done_indices(out)) < 400
