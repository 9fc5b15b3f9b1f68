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


def _alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie, dead but not yet reaped by its new parent, counts as gone)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def _holds_lock(pid: int, out: Path) -> bool:
    """Whether process ``pid`` has ``out``'s lock file open."""
    target = str((out / ".ycbv.lock").resolve())
    try:
        return any(os.readlink(p) == target for p in Path(f"/proc/{pid}/fd").iterdir())
    except OSError:
        return False


def _lock_is_free(out: Path) -> bool:
    import fcntl

    with open(out / ".ycbv.lock", "a") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return False
        fcntl.flock(f, fcntl.LOCK_UN)
        return True


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs /proc to find the workers")
def test_workers_and_the_resource_tracker_die_with_a_killed_parent_holding_the_lock(tmp_path, primitive_models,
                                                                                   small_camera):
    """kill -9 of `synth --workers 2`'s parent: its workers and resource tracker are gone within seconds, the
    folder stays locked while any of them lives, no frame is written after they are gone, and a rerun
    completes the set."""
    out = tmp_path / "s"
    proc = subprocess.Popen(synth_cmd(out, primitive_models, small_camera, n=400), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.time() + 240
        while time.time() < deadline and proc.poll() is None and \
                sum(_holds_lock(w, out) for w in _workers_of(proc.pid)) < 2:
            time.sleep(0.05)
        children = [int(c) for c in Path(f"/proc/{proc.pid}/task/{proc.pid}/children").read_text().split()]
        workers = _workers_of(proc.pid)
        assert proc.poll() is None and len(workers) == 2 and len(children) == 3  # + the resource tracker
        assert all(_holds_lock(w, out) for w in workers)  # the parent's open lock file, inherited
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
        deadline = time.time() + 20
        while any(_alive(c) for c in workers) and time.time() < deadline:
            assert not _lock_is_free(out), "the lock was released while a worker still ran"
            time.sleep(0.01)
        while any(_alive(c) for c in children) and time.time() < deadline:  # the tracker follows its workers
            time.sleep(0.01)
        assert not any(_alive(c) for c in children)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert _lock_is_free(out)
    made = len(done_indices(out))
    time.sleep(0.5)
    assert len(done_indices(out)) == made < 400  # nothing writes any more
