"""The project's error types and the exit codes the CLI maps them to."""

from __future__ import annotations

from pathlib import Path


class YcbvError(Exception):
    """Base of every error ycbv raises on purpose. ``exit_code`` is what the CLI exits with."""

    exit_code = 1


class BadInputError(YcbvError):
    """Input that is wrong: a corrupt or missing file, a wrong shape, dtype, unit or value.

    ``where`` names the file, field or argument that is wrong.
    """

    exit_code = 2

    def __init__(self, where: str | Path, problem: str) -> None:
        self.where = str(where)
        self.problem = problem
        super().__init__(f"{self.where}: {problem}")

    def __reduce__(self):  # pickle by (where, problem), so the error crosses process pools intact
        return (_rebuild_bad_input, (type(self), self.where, self.problem))


def _rebuild_bad_input(cls: type, where: str, problem: str) -> "BadInputError":
    err = cls.__new__(cls)
    BadInputError.__init__(err, where, problem)
    return err


class MissingFileError(BadInputError):
    """A file or folder that should exist does not."""

    exit_code = 3

    def __init__(self, where: str | Path, problem: str = "does not exist") -> None:
        super().__init__(where, problem)


class UnknownObjectError(BadInputError):
    """An object class name or id that is not one of the known classes."""

    exit_code = 4


class ResourceError(YcbvError):
    """The machine cannot do what was asked: not enough disk, no renderer backend, ..."""

    exit_code = 5


def format_bytes(n: float) -> str:
    """A size for messages: "850 kB", "12.3 MB", "4.2 GB" (MB below 1 GB, so that small needs never read 0.0 GB)."""
    n = float(n)
    if n >= 1e9:
        return f"{n / 1e9:.1f} GB"
    if n >= 1e6:
        return f"{n / 1e6:.1f} MB"
    return f"{max(n, 0.0) / 1e3:.0f} kB"


def free_bytes(path: str | Path) -> int | None:
    """Free space (bytes) on the disk holding ``path`` (its nearest existing parent); None where unknown."""
    import shutil

    probe = Path(path).absolute()
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    try:
        return shutil.disk_usage(probe).free
    except OSError:
        return None


def disk_full_error(path: str | Path, need: int | None = None, disk: str | Path | None = "") -> ResourceError:
    """The ResourceError of a disk that filled up while writing ``path``: names the path, the free space
    of ``disk`` (default: ``path``'s own disk; None: not known) and, where known, the space still needed
    (bytes)."""
    disk = path if disk == "" else disk
    free = None if disk is None else free_bytes(disk)
    free_txt = "unknown" if free is None else format_bytes(free)
    need_txt = f", about {format_bytes(need)} needed" if need is not None else ""
    return ResourceError(f"{path}: no space left on the device ({free_txt} free{need_txt}); free some space or "
                         "choose another output folder, then rerun (finished items are kept)")


def error_from_os_error(e: OSError, output: str | Path | None = None) -> YcbvError:
    """The project error an OSError stands for, naming its path: a missing file or folder (MissingFileError,
    exit 3), a path of the wrong kind or without permission, or a file name too long (BadInputError, exit
    2), a full disk or another failure of the machine (ResourceError, exit 5).

    An OSError without a file name (a ``write()`` on a full disk names none) is blamed on ``output``, the
    output the command was writing, and a full disk's free space is that output's disk's; never the current
    folder's, which may be another disk.
    """
    import errno

    if e.filename is None and output is not None:
        where = f"{output} (the output being written)"
    else:
        where = str(e.filename) if e.filename is not None else "(the output being written; path not known)"
    if e.filename2 is not None:
        where = f"{e.filename} -> {e.filename2}"
    reason = e.strerror or str(e) or type(e).__name__
    if isinstance(e, FileNotFoundError):
        return MissingFileError(where, f"does not exist ({reason})")
    if isinstance(e, FileExistsError):
        return BadInputError(where, f"exists and is in the way ({reason}): choose another path or remove it")
    if isinstance(e, NotADirectoryError):
        return BadInputError(where, f"a path component is a file, not a folder ({reason})")
    if isinstance(e, IsADirectoryError):
        return BadInputError(where, f"is a folder, expected a file ({reason})")
    if isinstance(e, PermissionError):
        return BadInputError(where, f"permission denied ({reason}): choose a folder you can write to")
    if e.errno == errno.ENAMETOOLONG:
        return BadInputError(where, f"a file or folder name is too long ({reason}): choose a shorter name")
    if e.errno in (errno.ENOSPC, errno.EDQUOT):
        return disk_full_error(where, disk=e.filename if e.filename is not None else output)
    if e.errno == errno.EROFS:
        return BadInputError(where, f"read-only file system ({reason})")
    return ResourceError(f"{where}: {reason}")


def check_output_dir(path: str | Path, what: str = "output folder") -> Path:
    """``path`` as a Path after checking, without writing anything, that it is a writable folder or can be
    created as one: BadInputError naming it where it is an existing file, where a parent is a file, or where
    it (or the nearest existing parent) is not writable."""
    import os

    path = Path(path)
    if path.exists() and not path.is_dir():
        raise BadInputError(path, f"the {what} is an existing file, not a folder: choose another path")
    probe = path
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir():
        raise BadInputError(path, f"cannot create the {what}: {probe} is a file, not a folder")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise BadInputError(path, f"the {what} cannot be written: {probe} is not writable")
    return path
