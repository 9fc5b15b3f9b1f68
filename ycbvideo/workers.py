"""Worker processes that die with their parent and hold its output lock until they are gone.

A pool's parent killed with SIGKILL runs no cleanup: its spawned workers would go on writing frames into
an output folder whose lock (a ``flock`` of :func:`ycbvideo.resume.output_lock`, released when the last
descriptor of its open file closes) was released with the parent, so a second run could take the folder
while they write. A :class:`Tether`, passed to each worker (pool initializer arguments) and tied there with
:func:`tie_to_parent`, prevents both:

- the worker asks the kernel for SIGKILL when its parent dies (Linux ``prctl(PR_SET_PDEATHSIG)``), and
  exits at once where the parent is already gone; multiprocessing's resource tracker then sees its pipe
  close and exits too;
- the worker inherits the parent's descriptor of the lock file (the same open file), so the flock is
  held until the last worker has died, not only until the parent has.
"""

from __future__ import annotations

import os
import signal
from dataclasses import dataclass
from pathlib import Path

PR_SET_PDEATHSIG = 1  # from <linux/prctl.h>


class InheritedFd:
    """A file descriptor of the parent, duplicated into a spawned child when pickled for its start
    (multiprocessing's ``DupFd``); unpickled in the child it is the child's descriptor number."""

    def __init__(self, fd: int) -> None:
        self.fd = fd

    def __reduce__(self):
        from multiprocessing.reduction import DupFd

        return (_detach, (DupFd(self.fd),))


def _detach(dup) -> int:
    return dup.detach()


@dataclass(frozen=True)
class Tether:
    """What ties a worker to its parent: the parent's PID and (optionally) its output-lock descriptor."""

    parent_pid: int
    lock_fd: InheritedFd | int | None = None


def tether_for(folder: str | Path | None) -> Tether:
    """A Tether to this process, carrying its descriptor of ``folder``'s output lock where it holds one."""
    return Tether(os.getpid(), None if folder is None else _lock_fd(Path(folder)))


def _lock_fd(folder: Path) -> InheritedFd | None:
    """This process's descriptor of ``folder``'s lock file (``/proc/self/fd``), None where there is none."""
    from ycbvideo.resume import LOCK_NAME

    target = str((folder / LOCK_NAME).resolve())
    try:
        fds = os.listdir("/proc/self/fd")
    except OSError:
        return None
    for name in fds:
        try:
            if os.readlink(f"/proc/self/fd/{name}") == target:
                return InheritedFd(int(name))
        except OSError:
            continue
    return None


def tie_to_parent(tether: Tether) -> None:
    """Call first in a worker: SIGKILL when the parent dies (Linux; elsewhere only the check below), and
    exit at once where the parent died before this call. The inherited lock descriptor stays open for the
    worker's life (nothing to do: it was duplicated into this process when it started)."""
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    except (OSError, AttributeError):
        pass
    if os.getppid() != tether.parent_pid:  # the parent died before the request took effect
        os._exit(1)
