"""ycbvideo.resume.ContentStamps: images keyed on size and mtime, other files on their content, the
digests cached by size, mtime, ctime and inode (issue 24 item 4)."""

from __future__ import annotations

import hashlib
import json
import os

from ycbvideo.resume import DIGESTS_NAME, ContentStamps


def test_content_stamps_see_a_rewrite_with_mtime_restored_and_reuse_the_cache_otherwise(tmp_path):
    meta, image = tmp_path / "000001-meta.mat", tmp_path / "000001-color.png"
    meta.write_bytes(b"pose 1")
    image.write_bytes(b"pixels")
    cache = tmp_path / "out" / DIGESTS_NAME
    cache.parent.mkdir()
    stamps = ContentStamps(cache)
    assert stamps.stamp(meta) == [6, hashlib.sha256(b"pose 1").hexdigest()]
    assert stamps.stamp(image) == [6, os.stat(image).st_mtime_ns]
    assert stamps.stamp(tmp_path / "missing.txt") is None
    stamps.save()
    files = json.loads(cache.read_text())["files"]
    assert list(files) == [str(meta)]  # images are never read, so never cached

    # an unchanged file is not read again: the cached digest is what the stamp gives
    files[str(meta)][4] = "from the cache"
    cache.write_text(json.dumps({"format": "ycbv-digests", "version": 1, "files": files}))
    assert ContentStamps(cache).stamp(meta) == [6, "from the cache"]

    # rewritten, size and mtime restored: ctime moved, so it is read and the new content seen
    st = os.stat(meta)
    meta.write_bytes(b"pose 2")
    os.utime(meta, ns=(st.st_atime_ns, st.st_mtime_ns))
    assert ContentStamps(cache).stamp(meta) == [6, hashlib.sha256(b"pose 2").hexdigest()]
    assert ContentStamps(None).folder(tmp_path) == {meta.name: [6, hashlib.sha256(b"pose 2").hexdigest()],
                                                    image.name: [6, os.stat(image).st_mtime_ns]}
