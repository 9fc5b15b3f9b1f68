"""The `ycbv` command line: every --help works, errors are one clear line with a meaningful exit code."""

import subprocess
import sys

import click
import pytest

from cli.main import _register, ycbv


def run_ycbv(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "cli.main", *args], capture_output=True, text=True)


def all_command_paths():
    _register()
    paths = []

    def walk(cmd, prefix):
        paths.append(prefix)
        if isinstance(cmd, click.Group):
            for name, sub in cmd.commands.items():
                walk(sub, prefix + [name])

    walk(ycbv, [])
    return paths


def test_every_command_has_help():
    from click.testing import CliRunner

    runner = CliRunner()
    paths = all_command_paths()
    assert ["models", "make-proxies"] in paths and ["info"] in paths and ["bop", "export"] in paths
    for path in paths:
        res = runner.invoke(ycbv, [*path, "--help"])
        assert res.exit_code == 0, (path, res.output)
        assert "Usage:" in res.output


def test_missing_path_is_one_line_with_exit_code_3(tmp_path):
    res = run_ycbv("info", str(tmp_path / "absent"))
    assert res.returncode == 3
    assert res.stderr.strip().splitlines() == [f"ycbv: error: {tmp_path / 'absent'}: does not exist"]


def test_not_a_dataset_is_bad_input(tmp_path):
    res = run_ycbv("info", str(tmp_path))
    assert res.returncode == 2 and "neither a models folder" in res.stderr
    assert "Traceback" not in res.stderr


def test_unknown_option_is_a_usage_error():
    res = run_ycbv("info", "--frobnicate")
    assert res.returncode == 2 and res.stderr == "ycbv: error: --frobnicate: no such option\n"


@pytest.mark.parametrize("args, line", [
    (("synth", "--n", "1"), "ycbv: error: --out: missing option"),
    (("synth-video", "--out", "o", "--frames", "1"), "ycbv: error: --frames: 1 is not in the range x>=2"),
    (("pack", "a"), "ycbv: error: OUT: missing argument"),
    (("pack", "a", "b", "--compression", "zip"), "ycbv: error: --compression: 'zip' is not one of 'gzip', 'lzf', 'none'"),
    (("synth", "--bogus"), "ycbv: error: --bogus: no such option (did you mean --backgrounds, --bop, --out?)"),
    (("nonesuch",), "ycbv: error: ycbv: no such command 'nonesuch'"),
])
def test_click_usage_errors_are_one_line_exit_2(capsys, args, line):
    from tests.helpers.cli_runs import run

    code, _, err = run(list(args), capsys)
    assert code == 2 and err == line + "\n"


def test_synth_video_help_states_the_frames_it_accepts():
    res = run_ycbv("synth-video", "--help")
    assert "x>=2" in res.stdout and "x>=1" not in res.stdout


def test_too_long_file_name_is_bad_input(capsys, tmp_path):
    from tests.helpers.cli_runs import run

    code, _, err = run(["models", "make-proxies", str(tmp_path / ("m" * 300)), "--only", "061_foam_brick"], capsys)
    assert code == 2 and err.startswith("ycbv: error: ") and "name is too long" in err and err.count("\n") == 1


def test_info_on_the_sample(sample_root):
    res = run_ycbv("info", str(sample_root))
    assert res.returncode == 0
    assert "video 0000: 1 frames" in res.stdout and "image set keyframe: 2949 keys" in res.stdout


def test_bop_export_import_cli(sample_root, tmp_path):
    res = run_ycbv("bop", "export", str(sample_root), str(tmp_path / "bop"))
    assert res.returncode == 0, res.stderr
    assert "1 images, 3 object instances" in res.stdout
    res = run_ycbv("bop", "import", str(tmp_path / "bop" / "test"), str(tmp_path / "back"))
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "back" / "data" / "0000" / "000001-meta.mat").is_file()


def test_a_missing_optional_dependency_names_its_extra(tmp_path):
    """On a core-only install (here: torch blocked), a command that needs them says which
    extra to install, in one line with exit 5, instead of a traceback; other missing modules still raise."""
    def run_without(module: str, *args: str) -> subprocess.CompletedProcess:
        code = f"import sys; sys.modules[{module!r}] = None; from cli.main import main; main(sys.argv[1:])"
        return subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True)

    res = run_without("torch", "train", "--data", str(tmp_path / "none"), "--out", str(tmp_path / "run"))
    assert res.returncode == 5, res.stderr
    assert res.stderr.strip().splitlines() == [
        "ycbv: error: torch is not installed (this command needs it): pip install 'ycbv[full]' (or the extra posecnn)"]
    from cli.extras import extra_hint

    assert extra_hint(ModuleNotFoundError("x", name="open3d")).endswith("(or the extra annotate, synth or posecnn)")
    assert extra_hint(ModuleNotFoundError("No module named 'yaml'", name="yaml")) is None
    assert "ycbv[full]' (or the extra render)" in extra_hint(ModuleNotFoundError("x", name="OpenGL.EGL"))
