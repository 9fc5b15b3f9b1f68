"""Issue 16: every failure is one ``ycbv: error:`` line with the right exit code, and bad input leaves the
output as it was (annotate validates everything before its first write)."""

from __future__ import annotations

import errno
import json
from pathlib import Path

import numpy as np
import pytest

from cli.main import main
from ycbvideo.errors import BadInputError, ResourceError, error_from_os_error, format_bytes
from ycbvideo.formats.native import write_color, write_depth

W, H = 32, 24


def run_cli(capsys, *args: str) -> tuple[int, str]:
    """(exit code, stderr) of ``ycbv ARGS`` run in this process."""
    try:
        main([str(a) for a in args])
        code = 0
    except SystemExit as e:
        code = int(e.code or 0)
    return code, capsys.readouterr().err


def one_error_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.startswith("ycbv: error:") or "Error:" in ln]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


@pytest.fixture(scope="module")
def video(tmp_path_factory) -> Path:
    """A two-frame RGB-D video (32 x 24), its camera.json, a models folder and a good init.json."""
    from ycbvideo.models.proxies import make_proxies

    root = tmp_path_factory.mktemp("errvid")
    v = root / "video"
    v.mkdir()
    rng = np.random.default_rng(0)
    for f in ("000001", "000002"):
        write_color(v / f"{f}-color.png", rng.integers(0, 255, (H, W, 3), dtype=np.uint8))
        write_depth(v / f"{f}-depth.png", np.full((H, W), 0.8, np.float32))
    (v / "camera.json").write_text(json.dumps({"fx": 40.0, "fy": 40.0, "cx": 15.5, "cy": 11.5, "width": W, "height": H}))
    make_proxies(root / "models", names=["061_foam_brick"])
    write_init(root / "init.json", [0.0, 0.0, 0.8])
    return root


def write_init(path: Path, t: list[float]) -> Path:
    path.write_text(json.dumps({"format": "ycbv-init", "version": 1, "objects": [
        {"name": "061_foam_brick", "quaternion_wxyz": [1, 0, 0, 0], "translation_m": t}]}))
    return path


def annotate(capsys, video: Path, out: Path, *extra: str, init: Path | None = None, vid: Path | None = None):
    return run_cli(capsys, "annotate", vid or video / "video", "--models", video / "models",
                   "--init", init or video / "init.json", "--out", out, "--quiet", *extra)


def copy_video(video: Path, dst: Path) -> Path:
    dst.mkdir()
    for p in (video / "video").iterdir():
        (dst / p.name).write_bytes(p.read_bytes())
    return dst


def test_camera_of_another_image_size_is_refused_before_any_label(capsys, video, tmp_path):
    cam = tmp_path / "cam.json"
    cam.write_text(json.dumps({"fx": 40.0, "fy": 40.0, "cx": 15.5, "cy": 11.5, "width": 640, "height": 480}))
    code, err = annotate(capsys, video, tmp_path / "out", "--camera", cam)
    line = one_error_line(err)
    assert code == 2 and "32x24" in line and "640x480" in line and "000001-color.png" in line
    assert not (tmp_path / "out").exists()


def test_truncated_colour_png_is_an_error_not_copied(capsys, video, tmp_path):
    v = copy_video(video, tmp_path / "v")
    data = (v / "000002-color.png").read_bytes()
    (v / "000002-color.png").write_bytes(data[: len(data) // 2])
    code, err = annotate(capsys, video, tmp_path / "out", vid=v)
    line = one_error_line(err)
    assert code == 2 and "000002-color.png" in line and "truncated PNG" in line
    assert not (tmp_path / "out").exists()


def _corrupt_idat(data: bytes, fix_crc: bool) -> bytes:
    """The PNG with bytes in the middle of its first IDAT chunk's data flipped (header and IEND intact), its
    CRC recomputed where ``fix_crc`` (then only the zlib stream is broken)."""
    import zlib

    pos = data.index(b"IDAT") - 4
    length = int.from_bytes(data[pos:pos + 4], "big")
    body = bytearray(data[pos + 8:pos + 8 + length])
    for i in range(len(body) // 3, len(body) // 3 + 8):
        body[i] ^= 0x5A
    crc = zlib.crc32(b"IDAT" + bytes(body)).to_bytes(4, "big") if fix_crc else data[pos + 8 + length:pos + 12 + length]
    return data[:pos + 8] + bytes(body) + crc + data[pos + 12 + length:]


@pytest.mark.parametrize("fix_crc", [False, True])
def test_corrupt_image_data_is_refused_before_anything_is_written(capsys, video, tmp_path, fix_crc):
    v = copy_video(video, tmp_path / "v")
    (v / "000002-depth.png").write_bytes(_corrupt_idat((v / "000002-depth.png").read_bytes(), fix_crc))
    code, err = annotate(capsys, video, tmp_path / "out", vid=v)
    line = one_error_line(err)
    assert code == 2 and "000002-depth.png" in line and "corrupt PNG" in line, line
    assert ("fails its CRC" in line) != fix_crc
    assert not (tmp_path / "out").exists()


def test_depth_and_colour_of_different_sizes(capsys, video, tmp_path):
    v = copy_video(video, tmp_path / "v")
    write_depth(v / "000002-depth.png", np.full((H // 2, W // 2), 0.8, np.float32))
    code, err = annotate(capsys, video, tmp_path / "out", vid=v)
    line = one_error_line(err)
    assert code == 2 and "000002-depth.png" in line and "depth is 16x12 but colour is 32x24" in line
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("t, words", [([0.0, 0.0, -0.77], "behind the camera (z = -0.770 m"),
                                      ([5.0, 0.0, 0.8], "far outside the 32x24 image")])
def test_init_pose_behind_or_far_outside_the_camera(capsys, video, tmp_path, t, words):
    init = write_init(tmp_path / "init.json", t)
    code, err = annotate(capsys, video, tmp_path / "out", init=init)
    line = one_error_line(err)
    assert code == 2 and words in line and "objects[0] (061_foam_brick)" in line
    assert not (tmp_path / "out").exists()


def test_output_that_is_a_file_is_refused_and_left_alone(capsys, video, tmp_path):
    out = tmp_path / "out"
    out.write_text("keep me")
    code, err = annotate(capsys, video, out)
    assert code == 2 and "existing file, not a folder" in one_error_line(err)
    assert out.read_text() == "keep me"


@pytest.mark.parametrize("option, value", [("--perturb-cm", "-1"), ("--perturb-deg", "-5"), ("--key-every", "0")])
def test_option_ranges_are_checked_by_click(capsys, video, tmp_path, option, value):
    code, err = annotate(capsys, video, tmp_path / "out", option, value)
    assert code == 2 and option in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("args", [
    ("models", "make-proxies", "{file}"),
    ("synth", "--models", "{models}", "--out", "{file}", "--n", "1"),
    ("synth-video", "--models", "{models}", "--out", "{file}", "--frames", "2"),
    ("bop", "export", "{sample}", "{file}"),
])
def test_output_path_that_is_a_file_is_one_line_and_code_2(capsys, video, tmp_path, sample_root, args):
    out = tmp_path / "file"
    out.write_text("keep me")
    code, err = run_cli(capsys, *(a.format(file=out, models=video / "models", sample=sample_root) for a in args))
    line = one_error_line(err)
    assert code == 2 and str(out) in line, err
    assert out.read_text() == "keep me"


@pytest.mark.parametrize("low, high, message", [("0.2", "0.1", "specular"), ("-0.1", "0.1", "--specular")])
def test_synth_specular_range_is_checked(capsys, video, tmp_path, low, high, message):
    """A reversed or negative --specular range is one error line, code 2, and nothing is made."""
    out = tmp_path / "syn"
    code, err = run_cli(capsys, "synth", "--models", video / "models", "--out", out, "--n", "1", "--specular", low, high)
    assert code == 2 and message in err and "Traceback" not in err, err
    assert not (out / "data_syn").exists()


def test_os_errors_map_to_the_codes():
    assert error_from_os_error(FileNotFoundError(errno.ENOENT, "No such file", "/x/y")).exit_code == 3
    assert error_from_os_error(PermissionError(errno.EACCES, "Permission denied", "/ro")).exit_code == 2
    assert error_from_os_error(NotADirectoryError(errno.ENOTDIR, "Not a directory", "/f/x")).exit_code == 2
    full = error_from_os_error(OSError(errno.ENOSPC, "No space left on device", "/tmp/x.png"))
    assert isinstance(full, ResourceError) and full.exit_code == 5
    assert "/tmp/x.png: no space left on the device" in str(full) and " free" in str(full)
    assert format_bytes(3.2e6) == "3.2 MB" and format_bytes(12e9) == "12.0 GB" and format_bytes(1500) == "2 kB"


def test_disk_full_while_writing_a_png_is_exit_5(tmp_path, monkeypatch):
    """OpenCV's writer (depth, labels, and colour without numba) says only False: a disk without room is exit 5.
    (The numba colour writer's full disk: tests/ycbvideo/formats/test_png_writer.py.)"""
    import cv2

    import ycbvideo.formats.native as fmt
    from ycbvideo.formats import png_writer

    monkeypatch.setattr(png_writer, "available", lambda: False)
    monkeypatch.setattr(cv2, "imwrite", lambda *a, **k: False)
    import ycbvideo.errors as errors

    monkeypatch.setattr(fmt, "free_bytes", lambda p: 4096)
    monkeypatch.setattr(errors, "free_bytes", lambda p: 4096)
    with pytest.raises(ResourceError, match=r"no space left on the device \(4 kB free, about 2 kB needed\)") as e:
        write_color(tmp_path / "a-color.png", np.zeros((H, W, 3), np.uint8))
    assert e.value.exit_code == 5 and not list(tmp_path.iterdir())
    monkeypatch.setattr(fmt, "free_bytes", lambda p: 10**12)  # room enough: another failure, exit 2
    with pytest.raises(BadInputError, match="could not write PNG"):
        write_color(tmp_path / "a-color.png", np.zeros((H, W, 3), np.uint8))


def test_enospc_at_the_cli_boundary_is_exit_5(capsys, video, tmp_path, monkeypatch):
    import ycbvideo.models.proxies as proxies

    def full(*a, **k):
        raise OSError(errno.ENOSPC, "No space left on device", str(tmp_path / "m" / "x.obj"))

    monkeypatch.setattr(proxies, "make_proxies", full)
    code, err = run_cli(capsys, "models", "make-proxies", tmp_path / "m")
    line = one_error_line(err)
    assert code == 5 and "no space left on the device" in line and "free" in line


def test_small_preflight_need_is_in_mb(tmp_path, monkeypatch):
    import shutil

    from synth.compose import FrameConfig
    from synth.run import SynthConfig, check_disk
    from ycbvideo.geometry.camera import YCBV_CAMERA_UW

    monkeypatch.setattr(shutil, "disk_usage", lambda p: shutil._ntuple_diskusage(10**9, 10**9 - 1000, 1000))
    with pytest.raises(ResourceError) as e:
        check_disk(SynthConfig(n=3, out=str(tmp_path / "o"), frame=FrameConfig(camera=YCBV_CAMERA_UW)), 3)
    assert "0.0 GB" not in str(e.value) and " MB, but only 1 kB are free" in str(e.value)


def test_truncated_checkpoint_names_the_file(capsys, tmp_path, sample_root):
    torch = pytest.importorskip("torch")
    ck = tmp_path / "latest.pt"
    torch.save({"format": 1, "step": 3, "model": {"w": torch.zeros(1000)}}, ck)
    ck.write_bytes(ck.read_bytes()[:300])
    code, err = run_cli(capsys, "predict", "--checkpoint", ck, "--data", sample_root, "--out", tmp_path / "p.jsonl")
    line = one_error_line(err)
    assert code == 2 and str(ck) in line and "truncated or corrupt" in line
    code, err = run_cli(capsys, "train", "--data", sample_root, "--out", tmp_path / "run", "--resume-from", ck)
    line = one_error_line(err)
    assert code == 2 and str(ck) in line and "truncated or corrupt" in line


def test_duplicate_prediction_rows_name_the_key_and_class(capsys, tmp_path, sample_root):
    kf = tmp_path / "kf.txt"
    kf.write_text("0000/000001\n")
    row = "0000/000001,025_mug,1,1,0,0,0,0.01,0.02,0.8,,,,\n"
    csv = tmp_path / "p.csv"
    csv.write_text("key,class,score,qw,qx,qy,qz,tx,ty,tz,x1,y1,x2,y2\n" + row + row.replace(",1,1,", ",0.5,1,"))
    code, err = run_cli(capsys, "eval", "--dataset", sample_root, "--predictions", csv, "--keyframes", kf,
                        "--out", tmp_path / "rep")
    line = one_error_line(err)
    assert code == 2 and f"{csv}:3" in line and "frame 0000/000001: class 025_mug" in line and f"{csv}:2" in line
    assert not (tmp_path / "rep").exists()
    # two instances of one class at different poses are instances, not duplicates: the eval runs
    csv.write_text("key,class,score,qw,qx,qy,qz,tx,ty,tz,x1,y1,x2,y2\n" + row + row.replace("0.01,0.02", "0.2,0.02"))
    code, err = run_cli(capsys, "eval", "--dataset", sample_root, "--predictions", csv, "--keyframes", kf,
                        "--out", tmp_path / "rep")
    assert code == 0, err


def test_class_id_40_in_a_meta_is_exit_4(capsys, tmp_path, sample_root):
    import shutil

    import scipy.io

    root = tmp_path / "root"
    shutil.copytree(sample_root, root)
    meta = root / "data" / "0000" / "000001-meta.mat"
    m = {k: v for k, v in scipy.io.loadmat(meta).items() if not k.startswith("__")}
    m["cls_indexes"][0, 0] = 40
    scipy.io.savemat(meta, m, do_compression=True)
    (tmp_path / "kf.txt").write_text("0000/000001\n")
    (tmp_path / "p.jsonl").write_text('{"key": "0000/000001", "objects": []}\n')
    code, err = run_cli(capsys, "eval", "--dataset", root, "--predictions", tmp_path / "p.jsonl",
                        "--keyframes", tmp_path / "kf.txt")
    line = one_error_line(err)
    assert code == 4 and "class id 40" in line and "000001-meta.mat" in line


@pytest.mark.parametrize("command", [["pack", "--quiet"], ["bop", "export"], ["export-keyframes", "--every", "1"]])
def test_a_broken_zlib_stream_under_recomputed_crcs_is_one_line_of_ours(capfd, tmp_path, sample_root, command):
    """Issue 24 item 5: pack and bop export (which decode the PNG) and export-keyframes (which copies it)
    refuse a depth PNG whose IDAT CRC is right but whose zlib stream is broken: exit 2, one line naming the
    file, and no line of libpng's (captured at the file descriptor, where libpng writes)."""
    import shutil

    root = tmp_path / "root"
    shutil.copytree(sample_root, root, ignore=shutil.ignore_patterns("data_syn"))
    depth = root / "data" / "0000" / "000001-depth.png"
    depth.write_bytes(_corrupt_idat(depth.read_bytes(), fix_crc=True))
    capfd.readouterr()
    code, err = run_cli(capfd, *command, root, tmp_path / "out")
    assert code == 2, err
    lines = [ln for ln in err.splitlines() if not ln.startswith("ycbv: warning:")]  # bop: masks from hulls
    assert lines == [f"ycbv: error: {depth}: corrupt PNG (image data: Error -3 while decompressing data: "
                     "incorrect data check)"], err  # one line, no libpng
