"""ycbvideo.atomic's hard link (or copy) through a temporary name."""

import errno
import os

import pytest

from ycbvideo.atomic import link_or_copy_atomic, write_text_atomic


def test_link_shares_the_file_and_a_later_rewrite_of_either_name_leaves_the_other(tmp_path):
    src, dst = tmp_path / "latest.pt", tmp_path / "best.pt"
    src.write_bytes(b"state after 1000 steps")
    dst.write_bytes(b"an older best")
    assert link_or_copy_atomic(src, dst) == dst
    assert os.stat(dst).st_ino == os.stat(src).st_ino and os.stat(src).st_nlink == 2
    write_text_atomic(src, "state after 1100 steps")  # the writers replace, never write into a file
    assert dst.read_bytes() == b"state after 1000 steps"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["best.pt", "latest.pt"]  # no temporary left


def test_a_refused_link_falls_back_to_a_copy(tmp_path, monkeypatch):
    src, dst = tmp_path / "a.png", tmp_path / "sub" / "a.png"
    src.write_bytes(b"\x89PNG pixels")

    def refuse(*_a, **_k):
        raise OSError(errno.EXDEV, "Invalid cross-device link")

    monkeypatch.setattr(os, "link", refuse)
    link_or_copy_atomic(src, dst)
    assert dst.read_bytes() == src.read_bytes() and os.stat(dst).st_ino != os.stat(src).st_ino
    assert os.stat(dst).st_mtime_ns == os.stat(src).st_mtime_ns  # copied as copy_atomic: the stamp kept


def test_a_missing_source_is_an_error_and_writes_nothing(tmp_path):
    with pytest.raises(FileNotFoundError):
        link_or_copy_atomic(tmp_path / "missing.pt", tmp_path / "best.pt")
    assert list(tmp_path.iterdir()) == []
