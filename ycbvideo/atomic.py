"""Write files so that a killed process never leaves a partial file under the final name.

Each writer writes to a temporary name in the same folder and renames it into place
(``os.replace`` is atomic on POSIX file systems).
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path
from typing import Callable, Iterator


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it is renamed to ``path``, on error removed.

    The temporary name keeps ``path``'s suffix so that writers choosing a format by extension
    (cv2.imwrite, scipy.io.savemat) work.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=f".tmp{path.suffix}", dir=path.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    os.chmod(tmp_path, 0o666 & ~_current_umask())  # mkstemp makes 0600; give the usual permissions
    try:
        yield tmp_path
        os.replace(tmp_path, path)
    except BaseException as e:
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()
        if isinstance(e, OSError) and e.filename in (None, str(tmp_path), tmp_path):
            e.filename = str(path)  # a write() that failed names no file (a full disk): name the output
        raise


def copy_atomic(src: str | Path, dst: str | Path) -> Path:
    """Copy file ``src`` to ``dst`` through a temporary name, keeping its modification time (so that
    :func:`ycbvideo.resume.file_stamp` of the copy is the source's). Returns ``dst``."""
    import shutil

    return write_atomic(dst, lambda tmp: shutil.copy2(src, tmp))


def link_or_copy_atomic(src: str | Path, dst: str | Path) -> Path:
    """Make ``dst`` a hard link of file ``src`` (no bytes written: both names share one file) through a
    temporary name; where the file system refuses a link (another device, no hard links), a copy as
    :func:`copy_atomic`. Safe with this project's writers, which replace a file and never write into it:
    rewriting either name later leaves the other as it was. Returns ``dst``."""
    import shutil

    def link(tmp: Path) -> None:
        tmp.unlink()
        try:
            os.link(src, tmp)
        except OSError:
            shutil.copy2(src, tmp)

    return write_atomic(dst, link)


def _current_umask() -> int:
    """The process umask (read by setting and restoring it)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def write_atomic(path: str | Path, write: Callable[[Path], object]) -> Path:
    """Call ``write(tmp_path)`` and rename the result to ``path``. Returns ``path``."""
    with atomic_path(path) as tmp:
        write(tmp)
    return Path(path)


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    return write_atomic(path, lambda p: p.write_text(text, encoding="utf-8"))
