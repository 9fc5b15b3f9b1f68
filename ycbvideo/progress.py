"""How ycbv's commands report progress and warnings, on a terminal and in a log file or a pipe.

- ``progress_bar``: every progress bar of every command. On a terminal it is a tqdm bar (one line
  redrawn in place with carriage returns). Written to a file or a pipe (``ycbv demo out > log``,
  a batch job's log) it writes whole lines instead: one at the start, one each time another
  ``percent_step`` percent of the total is done, and one at the end; with no known total, one every
  ``min_interval_s`` seconds. A bar of 20 steps or fewer thus writes one line per step.
- ``configure_logging``: warnings of ycbv's own loggers and the Python ``warnings`` of the libraries
  underneath (trimesh, pyrender, torch, ...) go through ``logging`` to stderr, one line each, as
  ``ycbv: warning: <logger>: <message>`` (Python warnings under the logger name ``py.warnings``).
"""

from __future__ import annotations

import logging
import sys
import time
from typing import IO, Any, Iterable

from tqdm import tqdm

PERCENT_STEP = 5.0
MIN_INTERVAL_S = 10.0
LOG_FORMAT = "ycbv: %(levelname)s: %(name)s: %(message)s"


def is_terminal(stream: Any) -> bool:
    """Whether ``stream`` is an interactive terminal (a closed or odd stream is not)."""
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError, OSError):
        return False


class LineProgress(tqdm):
    """A tqdm bar that writes whole lines (no carriage returns): at the start, every ``percent_step``
    percent of ``total``, and at the end; with no total, at most one line every ``min_interval_s``
    seconds. Everything else (``update``, ``set_postfix``, iteration, ``close``) is tqdm's."""

    monitor_interval = 0  # no tqdm monitor thread: lines are written from update() only

    def __init__(self, *args: Any, percent_step: float = PERCENT_STEP, min_interval_s: float = MIN_INTERVAL_S,
                 **kwargs: Any) -> None:
        self._percent_step = float(percent_step)
        self._min_interval_s = float(min_interval_s)
        self._printed_n: float | None = None
        self._printed_slot = -1
        self._printed_t = -float("inf")
        kwargs.update(mininterval=0.0, miniters=1, delay=0.0)  # every step reaches display()
        super().__init__(*args, **kwargs)

    def line(self) -> str:
        """The current state as one line: ``desc: 45% 9/20 [00:10<00:12, 0.90frame/s, loss=1.2]``."""
        d = self.format_dict
        desc = str(d.get("prefix") or "").rstrip(": ")
        fmt = ("{percentage:3.0f}% {n_fmt}/{total_fmt} [{elapsed}<{remaining}, {rate_fmt}{postfix}]" if self.total
               else "{n_fmt} [{elapsed}, {rate_fmt}{postfix}]")
        d.update(bar_format=("{desc}: " if desc else "") + fmt, prefix=desc, ncols=None)
        return self.format_meter(**d)

    def _write_line(self) -> None:
        self.fp.write(self.line() + "\n")
        self.fp.flush()
        self._printed_n = self.n
        self._printed_t = time.monotonic()

    def display(self, msg: str | None = None, pos: int | None = None) -> bool:
        if msg is not None:  # tqdm clearing its line: there is none to clear
            return False
        if self.total:
            slot = int(100.0 * self.n / self.total // self._percent_step)
            due = slot > self._printed_slot
            if due:
                self._printed_slot = slot
        else:
            due = time.monotonic() - self._printed_t >= self._min_interval_s
        if due and self.n != self._printed_n:
            self._write_line()
        return True

    def close(self) -> None:
        if not self.disable and self._printed_n != self.n:
            self._write_line()  # the last line has the final count
        self.leave = False  # tqdm's own close then writes nothing more
        super().close()


def progress_bar(iterable: Iterable | None = None, *, desc: str | None = None, total: float | None = None,
                 unit: str = "it", disable: bool = False, file: IO[str] | None = None,
                 percent_step: float = PERCENT_STEP, min_interval_s: float = MIN_INTERVAL_S,
                 **tqdm_kwargs: Any) -> tqdm:
    """A progress bar over ``iterable`` (or updated by hand with ``update(n)``), on ``file`` (default
    stderr): tqdm's bar on a terminal, whole lines (``LineProgress``) elsewhere.

    Args:
        iterable, desc, total, unit, disable: as tqdm's (``initial``, ``smoothing`` etc. pass through).
        file: the stream written to; default ``sys.stderr`` (tqdm's default).
        percent_step: off a terminal, a line every this many percent of ``total``.
        min_interval_s: off a terminal and with no ``total``, at most a line every this many seconds.
    """
    stream = sys.stderr if file is None else file
    kwargs = dict(desc=desc, total=total, unit=unit, disable=disable, file=stream, **tqdm_kwargs)
    if disable or is_terminal(stream):
        return tqdm(iterable, **kwargs)
    return LineProgress(iterable, percent_step=percent_step, min_interval_s=min_interval_s, **kwargs)


def configure_logging(level: int = logging.WARNING, stream: IO[str] | None = None) -> None:
    """Send log records of ``level`` and above (ycbv's loggers, the libraries' loggers, and Python
    ``warnings`` through the ``py.warnings`` logger) to ``stream`` (default stderr), one line each.
    For the command line; a program that embeds ycbv configures logging itself. Calling it again
    replaces the handler it installed, so it never doubles lines."""
    root = logging.getLogger()
    for h in list(root.handlers):
        if getattr(h, "_ycbv", False):
            root.removeHandler(h)
    handler = _CurrentStderr() if stream is None else logging.StreamHandler(stream)
    handler._ycbv = True  # type: ignore[attr-defined]
    handler.setFormatter(_LowerLevelFormatter(LOG_FORMAT))
    root.addHandler(handler)
    root.setLevel(level)
    # off and on again: captureWarnings(True) does nothing while it is on, even where warnings.showwarning
    # was replaced since (as warnings.catch_warnings does on leaving), and warnings would then bypass logging
    logging.captureWarnings(False)
    logging.captureWarnings(True)


class _CurrentStderr(logging.StreamHandler):
    """A handler that writes to whatever ``sys.stderr`` is at the time of each record (as logging's
    last-resort handler does), so that a replaced stderr (a test's capture) is never written after
    it is closed."""

    @property  # type: ignore[override]
    def stream(self) -> IO[str]:
        return sys.stderr

    @stream.setter
    def stream(self, value: IO[str]) -> None:  # StreamHandler.__init__ sets it; stderr is looked up instead
        pass


class _LowerLevelFormatter(logging.Formatter):
    """``ycbv: warning: ...`` (the level in lower case, as the CLI's ``ycbv: error: ...``); a Python
    warning keeps its first line (``file:line: Category: message``), not the source line under it."""

    def format(self, record: logging.LogRecord) -> str:
        record = logging.makeLogRecord(record.__dict__)
        record.levelname = record.levelname.lower()
        if record.name == "py.warnings":
            record.msg, record.args = record.getMessage().strip().splitlines()[0], None
        return super().format(record)
