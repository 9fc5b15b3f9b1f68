"""Opening a recording and reading its messages, through ``rosbags`` (pure Python: ROS 1 bags, ROS 2 bags
in SQLite or MCAP, MCAP files, RealSense .bag files, which are ROS 1 bags). A reader is rosbags'
``AnyReader``; messages are what it deserialises (bag_messages turns them into arrays)."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterable

from ycbvideo.errors import BadInputError, MissingFileError


def open_reader(path: Path) -> Any:
    """An opened rosbags reader of the recording ``path`` (close it when done). ModuleNotFoundError naming
    the extra to install where rosbags is missing; MissingFileError where ``path`` does not exist;
    BadInputError naming ``path`` where it is no recording rosbags reads."""
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ModuleNotFoundError as e:
        raise ModuleNotFoundError("rosbags is not installed: pip install 'ycbv[recording]'", name="rosbags") from e
    if not path.exists():
        raise MissingFileError(path, "recording does not exist")
    try:
        reader = AnyReader([path], default_typestore=get_typestore(Stores.LATEST))
        reader.open()
    except Exception as e:  # rosbags raises its own reader errors, struct and key errors for foreign files
        raise BadInputError(path, f"not a readable ROS 1 / ROS 2 bag or MCAP file ({type(e).__name__}: {e})") from None
    return reader


def topic_types(reader: Any) -> dict[str, str]:
    """Topic -> message type (``sensor_msgs/msg/Image``) of every connection of the recording."""
    return {c.topic: c.msgtype for c in reader.connections}


def messages(reader: Any, topics: Iterable[str]) -> Iterable[tuple[str, int, Any]]:
    """(topic, bag time ns, message) of ``topics``, in bag-time order."""
    wanted = set(topics)
    conns = [c for c in reader.connections if c.topic in wanted]
    for con, t, raw in reader.messages(connections=conns):
        yield con.topic, int(t), reader.deserialize(raw, con.msgtype)


def first_message(reader: Any, topic: str) -> Any:
    """The first message of ``topic`` in bag-time order (None: it has none)."""
    return next((m for _, _, m in messages(reader, [topic])), None)


def messages_at(reader: Any, wanted: dict[str, int]) -> dict[str, Any]:
    """Topic -> its message number ``wanted[topic]`` (0-based, in bag-time order, as a scan counts them);
    KeyError for a topic with fewer messages."""
    seen, got = dict.fromkeys(wanted, 0), {}
    for topic, _, msg in messages(reader, wanted):
        if seen[topic] == wanted[topic]:
            got[topic] = msg
            if len(got) == len(wanted):
                break
        seen[topic] += 1
    return {topic: got[topic] for topic in wanted}
