"""Progress and warnings in logs and pipes: off a terminal a progress bar writes whole lines (start,
every few percent, end; no carriage returns), on a terminal it is tqdm's bar; warnings are one line
each through logging. Checked on the bars themselves and on a real command writing into a pipe."""

from __future__ import annotations

import io
import logging
import subprocess
import sys
import warnings
from pathlib import Path

from tqdm import tqdm

from ycbvideo.progress import LineProgress, configure_logging, progress_bar

REPO = Path(__file__).resolve().parents[2]


class FakeTerminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_off_a_terminal_one_line_per_step_of_a_short_run():
    out = io.StringIO()
    assert list(progress_bar(range(7), desc="frames", unit="frame", file=out)) == list(range(7))
    text = out.getvalue()
    assert "\r" not in text
    lines = text.splitlines()
    assert [ln.split("[")[0].split() for ln in lines] == [["frames:", f"{100 * i / 7:.0f}%", f"{i}/7"] for i in range(8)]
    assert lines[-1].startswith("frames: 100% 7/7 [") and "frame/s" in lines[-1]


def test_off_a_terminal_a_line_every_five_percent_and_the_postfix():
    out = io.StringIO()
    bar = progress_bar(total=1000, desc="synth", unit="frame", file=out, initial=100)
    assert isinstance(bar, LineProgress)
    for i in range(900):
        bar.update(1)
        if i == 400:
            bar.set_postfix(loss="0.125")
    bar.close()
    bar.close()  # a second close writes nothing
    lines = out.getvalue().splitlines()
    assert "\r" not in out.getvalue() and len(lines) == 19  # 10% (the resumed start), 15%, ..., 100%
    assert [int(ln.split("%")[0].split()[-1]) for ln in lines] == list(range(10, 101, 5))
    assert [ln.split("[")[0].split()[-1] for ln in lines][:2] == ["100/1000", "150/1000"]
    assert "loss=0.125" in lines[-1] and "loss" not in lines[8]
    # a run stopped early ends with a line at its count
    out = io.StringIO()
    bar = progress_bar(total=1000, unit="step", file=out, percent_step=10)
    bar.update(37)
    bar.close()
    assert [ln.split(" [")[0] for ln in out.getvalue().splitlines()] == ["  0% 0/1000", "  4% 37/1000"]


def test_without_a_total_lines_are_spaced_in_time_and_the_last_is_written():
    out = io.StringIO()
    bar = progress_bar(unit="scene", file=out, min_interval_s=3600)
    for _ in range(50):
        bar.update(2)
    bar.close()
    assert [ln.split(" [")[0] for ln in out.getvalue().splitlines()] == ["0", "100"]
    out = io.StringIO()
    bar = progress_bar(unit="scene", file=out, min_interval_s=0)
    for _ in range(3):
        bar.update(1)
    bar.close()
    assert [ln.split(" [")[0] for ln in out.getvalue().splitlines()] == ["0", "1", "2", "3"]


def test_on_a_terminal_it_is_tqdm_and_disabled_writes_nothing():
    term = FakeTerminal()
    bar = progress_bar(range(3), desc="x", file=term)
    assert type(bar) is tqdm
    list(bar)
    assert "\r" in term.getvalue() and "3/3" in term.getvalue()
    quiet = io.StringIO()
    assert list(progress_bar(range(3), file=quiet, disable=True)) == [0, 1, 2] and quiet.getvalue() == ""


def test_warnings_go_through_logging_one_line_each():
    out = io.StringIO()
    root = logging.getLogger()
    level, captured = root.level, logging.captureWarnings
    try:
        configure_logging(stream=out)
        configure_logging(stream=out)  # again: still one handler
        with warnings.catch_warnings():
            warnings.simplefilter("always")
            warnings.warn("a library's warning", UserWarning)
        logging.getLogger("posecnn").warning("checkpoint %s has no object set", "c.pt")
        logging.getLogger("posecnn").info("not shown")
    finally:
        for h in [h for h in root.handlers if getattr(h, "_ycbv", False)]:
            root.removeHandler(h)
        root.setLevel(level)
        logging.captureWarnings(False)
    lines = out.getvalue().splitlines()
    assert len(lines) == 2, lines
    assert lines[0].startswith("ycbv: warning: py.warnings: ") and lines[0].endswith("UserWarning: a library's warning")
    assert "test_progress.py:" in lines[0]
    assert lines[1] == "ycbv: warning: posecnn: checkpoint c.pt has no object set"


def test_a_command_writing_into_a_pipe_logs_whole_lines(tmp_path):
    """`ycbv pack` of a tiny root (7 frames) with stderr a pipe (as in `ycbv ... 2> log`): a line per frame."""
    from tests.helpers.tiny_roots import make_root

    make_root(tmp_path / "root")
    res = subprocess.run([sys.executable, "-m", "cli.main", "pack", str(tmp_path / "root"), str(tmp_path / "packed"),
                          "--workers", "1"], cwd=REPO, capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert "\r" not in res.stderr
    bar = [ln for ln in res.stderr.splitlines() if ln.startswith("pack:")]
    assert [ln.split(" [")[0] for ln in bar] == [f"pack: {100 * i / 7:3.0f}% {i}/7" for i in range(8)], res.stderr
