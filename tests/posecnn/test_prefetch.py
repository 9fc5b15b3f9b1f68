"""The training loader's background reading (``posecnn.training.data.prefetched``): the same batches in the
same order as reading them in the loop, read in another thread, errors raised at their item, and the
thread stopped when the loop ends early."""

from __future__ import annotations

import threading

import pytest
import torch

from posecnn.training import data as training_data
from posecnn.training.data import loader, open_data, prefetched
from posecnn.training.distributed import Distributed
from posecnn.training.run_state import resume_point
from ycbvideo.errors import BadInputError


def test_items_come_in_order_from_another_thread_and_an_error_at_its_item():
    readers = []

    def items():
        for i in range(5):
            readers.append(threading.current_thread().name)
            yield i
        raise BadInputError("frame 5", "corrupt")

    got = []
    with pytest.raises(BadInputError, match="frame 5: corrupt"):
        for i in prefetched(items()):
            got.append(i)
    assert got == [0, 1, 2, 3, 4]
    assert set(readers) == {"ycbv-prefetch"}


def test_closing_early_stops_the_reading_thread():
    def endless():
        i = 0
        while True:
            yield i
            i += 1

    it = prefetched(endless(), ahead=2)
    assert [next(it), next(it), next(it)] == [0, 1, 2]
    it.close()
    assert not [t for t in threading.enumerate() if t.name == "ycbv-prefetch"]


def test_the_loader_gives_the_batches_of_reading_in_the_loop(tiny_root, tiny_config, tmp_path, monkeypatch):
    cfg = tiny_config(tiny_root, tmp_path / "run", steps=3)
    start = resume_point(cfg, Distributed(), "cpu", False, {})
    data = open_data(start)
    overlapped = list(loader(start, data, Distributed(), 3))
    monkeypatch.setattr(training_data, "prefetched", lambda items: iter(items))
    inline = list(loader(start, data, Distributed(), 3))
    assert len(overlapped) == len(inline) == 3
    for a, b in zip(overlapped, inline):
        assert a.keys() == b.keys()
        for k in a:
            if torch.is_tensor(a[k]):
                assert torch.equal(a[k], b[k]), k
    # the steps differ from each other (a stream that repeated one batch would pass the equality above)
    assert not torch.equal(overlapped[0]["image"], overlapped[1]["image"])
