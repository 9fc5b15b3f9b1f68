"""Issue 24, item 1: a full disk ends every writer in one line naming the output and its disk's free space
(exit 5), with nothing truncated left, and a rerun after freeing space completes. A real full disk where
this process may mount a small tmpfs (root), a fake ENOSPC writer everywhere."""

from __future__ import annotations

import contextlib
import errno
import subprocess
from pathlib import Path

import numpy as np
import pytest
import trimesh

from tests.helpers.cli_runs import run
from ycbvideo.errors import ResourceError, error_from_os_error


def one_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("ycbv: error: "), err
    return lines[0]


@contextlib.contextmanager
def small_disk(folder: Path, size: str):
    """A tmpfs of ``size`` mounted at ``folder`` (skips where mounting is not allowed)."""
    folder.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(folder)], capture_output=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.decode().strip()}")
    try:
        yield folder
    finally:
        subprocess.run(["umount", "-l", str(folder)], capture_output=True)


def leftovers(folder: Path) -> list[str]:
    """Files under ``folder`` that are temporary or partial (the lock file is expected)."""
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file() and ".tmp" in p.name)


def test_os_error_without_a_file_name_names_the_output_not_the_current_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    err = error_from_os_error(OSError(errno.ENOSPC, "No space left on device"), output="/work/out")
    assert str(err).startswith("/work/out (the output being written): no space left") and err.exit_code == 5
    err = error_from_os_error(OSError(errno.ENOSPC, "No space left on device"))
    assert not str(err).startswith(".:") and "unknown free" in str(err) and "path not known" in str(err)
    long = error_from_os_error(OSError(errno.ENAMETOOLONG, "File name too long", "/x/" + "a" * 300))
    assert long.exit_code == 2 and "name is too long" in str(long)


def test_atomic_write_on_a_full_disk_names_the_final_path(tmp_path):
    from ycbvideo.atomic import write_atomic

    def full(tmp: Path) -> None:
        tmp.write_bytes(b"half")
        raise OSError(errno.ENOSPC, "No space left on device")  # as file.write() raises it: no file name

    with pytest.raises(OSError) as e:
        write_atomic(tmp_path / "index.json", full)
    assert e.value.filename == str(tmp_path / "index.json") and list(tmp_path.iterdir()) == []


def test_pack_checks_room_before_hdf5_writes(capsys, tmp_path, sample_root, monkeypatch):
    """Fake free space: too little for a frame is exit 5 naming the shard, nothing left; then it packs."""
    import ycbvideo.errors as errors

    monkeypatch.setattr(errors, "free_bytes", lambda p: 500_000)
    code, _, err = run(["pack", str(sample_root), str(tmp_path / "p"), "--quiet"], capsys)
    line = one_line(err)
    assert code == 5 and f"{tmp_path / 'p' / 'shard_00000.h5'}: no space left" in line and "(500 kB free" in line
    # nothing but the lock and the (whole) digest cache of the source files: no shard, no temporary file
    assert sorted(p.name for p in (tmp_path / "p").iterdir()) == [".ycbv-digests.json", ".ycbv.lock"]
    monkeypatch.undo()
    code, out, err = run(["pack", str(sample_root), str(tmp_path / "p"), "--quiet"], capsys)
    assert code == 0 and "packed 2 frames into 1 shards (1 written" in out, err


def test_pack_onto_a_real_full_disk_is_one_line_and_resumes(capsys, tmp_path, sample_root):
    with small_disk(tmp_path / "disk", "3m") as disk:
        code, _, err = run(["pack", str(sample_root), str(disk / "p"), "--quiet"], capsys)
        line = one_line(err)
        assert code == 5 and "shard_00000.h5: no space left on the device (" in line and "MB free" in line
        assert not (disk / "p" / "shard_00000.h5").exists() and leftovers(disk) == []
        subprocess.run(["mount", "-o", "remount,size=16m", str(disk)], check=True)
        code, out, err = run(["pack", str(sample_root), str(disk / "p"), "--quiet"], capsys)
        assert code == 0 and "packed 2 frames" in out, err
        from ycbvideo.formats.packed.reader import PackedIndex

        assert len(PackedIndex(disk / "p").keys()) == 2


def test_enospc_without_a_file_name_at_the_cli_names_the_output(capsys, tmp_path, monkeypatch):
    import ycbvideo.models.proxies as proxies

    def full(*a, **k):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(proxies, "make_proxies", full)
    monkeypatch.chdir(tmp_path)
    code, _, err = run(["models", "make-proxies", str(tmp_path / "m")], capsys)
    line = one_line(err)
    assert code == 5 and f"{tmp_path / 'm'} (the output being written): no space left on the device (" in line


def test_models_import_leaves_no_truncated_obj_on_a_full_disk(capsys, tmp_path, monkeypatch):
    meshes = tmp_path / "meshes"
    meshes.mkdir()
    trimesh.creation.box(extents=(0.05, 0.06, 0.07)).export(meshes / "box.obj")
    real_write = Path.write_bytes

    def fill(self: Path, data: bytes) -> int:
        if self.name.endswith(".tmp.obj"):
            real_write(self, data[: len(data) // 2])
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_write(self, data)

    monkeypatch.setattr(Path, "write_bytes", fill)
    out = tmp_path / "out"
    code, _, err = run(["models", "import", str(meshes), str(out), "--units", "m", "--no-preview"], capsys)
    line = one_line(err)
    assert code == 5 and f"{out / 'box' / 'textured.obj'}: no space left on the device" in line
    assert not (out / "box" / "textured.obj").exists() and leftovers(out) == []
    monkeypatch.undo()
    code, _, err = run(["models", "import", str(meshes), str(out), "--units", "m", "--no-preview"], capsys)
    assert code == 0, err
    back = trimesh.load(out / "box" / "textured.obj", force="mesh")
    assert np.allclose(back.extents, (0.05, 0.06, 0.07))


@pytest.mark.parametrize("problem, words", [("nan", "vertex 3 (0-based) has a NaN"), ("flat", "zero area")])
def test_models_import_refuses_nan_vertices_and_zero_area(capsys, tmp_path, problem, words):
    meshes = tmp_path / "meshes"
    meshes.mkdir()
    if problem == "nan":
        text = "v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv nan 0 0.1\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n"
    else:  # three collinear vertices 0.3 m apart: a diameter, but no surface
        text = "v 0 0 0\nv 0.15 0 0\nv 0.3 0 0\nf 1 2 3\n"
    (meshes / "thing.obj").write_text(text)
    code, _, err = run(["models", "import", str(meshes), str(tmp_path / "out"), "--units", "m", "--no-preview"], capsys)
    line = one_line(err)
    assert code == 2 and str(meshes / "thing.obj") in line and words in line, err
    assert not (tmp_path / "out").exists()


def test_models_import_lock_refuses_a_second_importer(capsys, tmp_path):
    from ycbvideo.resume import output_lock

    meshes = tmp_path / "meshes"
    meshes.mkdir()
    trimesh.creation.box(extents=(0.05, 0.06, 0.07)).export(meshes / "box.obj")
    with output_lock(tmp_path / "out", "test"):  # flock refuses a second open file, even in this process
        code, _, err = run(["models", "import", str(meshes), str(tmp_path / "out"), "--units", "m", "--no-preview"], capsys)
    assert code == 5 and "is writing this folder" in one_line(err)
    assert not (tmp_path / "out" / "box").exists()
