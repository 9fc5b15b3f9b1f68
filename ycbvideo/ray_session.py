"""Connecting to Ray (the optional extra) for the cluster backends of synth and annotate."""

from __future__ import annotations

import contextlib
from typing import Iterator

from ycbvideo.errors import ResourceError


@contextlib.contextmanager
def ray_session(address: str) -> Iterator[object]:
    """Yield the ``ray`` module connected to ``address`` ("auto", "ray://host:10001", ... or "local" to
    start a local instance); a session started here is shut down on exit."""
    try:
        import ray
    except ImportError:
        raise ResourceError("--ray needs Ray: pip install 'ycbv[ray]'") from None
    started = not ray.is_initialized()
    if started:
        ray.init(address=None if address == "local" else address, log_to_driver=False,
                 include_dashboard=False, ignore_reinit_error=True)
    try:
        yield ray
    finally:
        if started:
            ray.shutdown()
