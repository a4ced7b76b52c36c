"""ROS bag access: opening ROS 1 / ROS 2 bags (sqlite3, MCAP) with rosbags, the extra message
types registered, and every reading error turned into one :class:`BagImportError` naming the bag.

No ROS installation is needed. :func:`bag_info` lists a bag's topics (the starting point for a
topic map); :class:`Bag` streams raw records or deserialised messages.
"""

from __future__ import annotations

import sys
from pathlib import Path

__all__ = ["BagImportError", "AUDIO_MSG_DEFINITIONS", "ROLE_HINTS", "Bag", "bag_info", "bag_paths", "storage_name",
           "typestore_for"]


class BagImportError(ValueError):
    """A bag cannot be imported: unreadable, or its content does not fit the topic map."""


AUDIO_MSG_DEFINITIONS = {
    "audio_common_msgs/msg/AudioData": "uint8[] data\n",
    "audio_common_msgs/msg/AudioDataStamped": "std_msgs/Header header\naudio_common_msgs/AudioData audio\n",
    "audio_common_msgs/msg/AudioInfo": (
        "uint8 channels\nuint32 sample_rate\nstring sample_format\nuint32 bitrate\nstring coding_format\n"
    ),
}
"""Message definitions of ``audio_common_msgs`` (not in the rosbags typestores), registered so
that bags without embedded definitions can still be read."""


_TF_DEFINITIONS = {  # missing from the ROS 1 typestore
    "tf2_msgs/msg/TFMessage": "geometry_msgs/TransformStamped[] transforms\n",
    "tf/msg/tfMessage": "geometry_msgs/TransformStamped[] transforms\n",
}


ROLE_HINTS = {
    "sensor_msgs/msg/Image": "colour / depth / right",
    "sensor_msgs/msg/CompressedImage": "colour / depth / right",
    "sensor_msgs/msg/CameraInfo": "camera_info / right_camera_info",
    "sensor_msgs/msg/Imu": "imu / vibration",
    "audio_common_msgs/msg/AudioData": "vibration",
    "audio_common_msgs/msg/AudioDataStamped": "vibration",
    "nav_msgs/msg/Odometry": "odometry",
    "geometry_msgs/msg/PoseStamped": "pose",
    "geometry_msgs/msg/PoseWithCovarianceStamped": "pose",
    "sensor_msgs/msg/JointState": "joint_states",
}


def typestore_for(name: str = "ros2_humble"):
    """A rosbags typestore (e.g. ``ros2_humble``, ``ros1_noetic``) with ``audio_common_msgs`` added."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores[name.upper()])
    types = {}
    for msgtype, text in AUDIO_MSG_DEFINITIONS.items():
        types.update(get_types_from_msg(text, msgtype))
    for msgtype, text in _TF_DEFINITIONS.items():
        if msgtype not in store.fielddefs:
            types.update(get_types_from_msg(text, msgtype))
    store.register(types)
    return store


def bag_paths(bag) -> list[Path]:
    """One bag, or several ROS 1 .bag files (a recording split with ``rosbag record --split``)."""
    paths = [Path(b) for b in bag] if isinstance(bag, (list, tuple)) else [Path(bag)]
    if not paths:
        raise BagImportError("no bag given")
    for p in paths:
        if not p.exists():
            raise BagImportError(f"{p}: no such bag (a ROS 1 .bag file, or a ROS 2 bag folder / .db3 / .mcap file)")
    if len(paths) > 1 and any(p.suffix != ".bag" for p in paths):
        raise BagImportError(
            f"{', '.join(map(str, paths))}: several bags can only be ROS 1 .bag files (one recording split in parts); "
            "a ROS 2 bag is one folder"
        )
    return paths


def storage_name(bag: Path) -> str:
    if bag.suffix == ".bag":
        return "rosbag1"
    if bag.is_dir():
        files = {p.suffix for p in bag.iterdir()}
        return "rosbag2 (mcap)" if ".mcap" in files else "rosbag2 (sqlite3)"
    return "rosbag2 (mcap)" if bag.suffix == ".mcap" else "rosbag2 (sqlite3)"


def _unreadable(bag, exc: BaseException, topic: str | None = None) -> BagImportError:
    where = f" (while reading topic {topic})" if topic else ""
    return BagImportError(
        f"{bag}: cannot read the bag{where}: {exc.__class__.__name__}: {exc} -- is it corrupt or truncated?"
    )


class Bag:
    """An open AnyReader with the extra types registered and errors turned into BagImportError."""

    def __init__(self, bag, typestore_name: str = "ros2_humble"):
        from rosbags.highlevel import AnyReader

        self.paths = bag_paths(bag)
        self.label = ", ".join(str(p) for p in self.paths)
        self._store = typestore_for(typestore_name)
        try:
            self.reader = AnyReader(self.paths, default_typestore=self._store)
            self.reader.open()
        except BagImportError:
            raise
        except Exception as exc:  # rosbags raises many kinds on a damaged file
            raise _unreadable(self.label, exc) from None
        # types the bag did not define (e.g. a ROS 2 bag recorded before definitions were stored)
        have = self.reader.typestore.fielddefs
        missing = {k: v for k, v in self._store.fielddefs.items() if k not in have}
        if missing:
            try:
                self.reader.typestore.register(missing)
            except Exception:  # conflicting partial definitions: leave the bag's own
                pass

    def close(self):
        try:
            self.reader.close()
        except Exception:
            pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    @property
    def topics(self) -> dict:
        return self.reader.topics

    def records(self, connections=(), start_ns: int | None = None, stop_ns: int | None = None):
        """Yield (connection, record_time_ns, raw bytes); reading errors name the bag."""
        it = iter(self.reader.messages(connections=connections, start=start_ns, stop=stop_ns))
        while True:
            try:
                record = next(it)
            except StopIteration:
                return
            except Exception as exc:
                raise _unreadable(self.label, exc) from None
            yield record

    def messages(self, connections, start_ns: int | None = None, stop_ns: int | None = None):
        """Yield (connection, record_time_ns, message); reading errors name the bag and topic."""
        for conn, t_ns, raw in self.records(connections, start_ns, stop_ns):
            try:
                msg = self.reader.deserialize(raw, conn.msgtype)
            except Exception as exc:
                raise _unreadable(self.label, exc, conn.topic) from None
            yield conn, t_ns, msg


def bag_info(bag, scan: bool = False, typestore: str = "ros2_humble") -> dict:
    """Topics, types, counts and time span of a bag (the starting point for a topic map).

    With ``scan`` every message's record time is read, for each topic's exact first/last time
    and mean rate; otherwise only the first message of each topic is read.
    """
    with Bag(bag, typestore) as b:
        r = b.reader
        start_ns, end_ns = (r.start_time, r.end_time) if r.message_count else (0, 0)
        topics = []
        spans: dict[str, list] = {}
        if scan and r.message_count:
            from tqdm import tqdm

            with tqdm(total=r.message_count, disable=None, file=sys.stderr, unit="msg", desc="scan") as bar:
                for conn, t_ns, _ in b.records():
                    bar.update(1)
                    s = spans.setdefault(conn.topic, [t_ns, t_ns, 0])
                    s[0], s[1], s[2] = min(s[0], t_ns), max(s[1], t_ns), s[2] + 1
        for name, info in sorted(b.topics.items()):
            entry = {"topic": name, "type": info.msgtype, "count": int(info.msgcount),
                     "role": ROLE_HINTS.get(info.msgtype or "", "")}
            if scan:
                s = spans.get(name)
                if s:
                    entry["first_s"] = (s[0] - start_ns) * 1e-9
                    entry["last_s"] = (s[1] - start_ns) * 1e-9
                    span = (s[1] - s[0]) * 1e-9
                    entry["rate_hz"] = (s[2] - 1) / span if span > 0 and s[2] > 1 else None
            elif info.msgcount:
                try:
                    first = next(iter(r.messages(connections=info.connections)))
                except Exception as exc:
                    raise _unreadable(b.label, exc, name) from None
                entry["first_s"] = (first[1] - start_ns) * 1e-9
            topics.append(entry)
        return {
            "bag": b.label,
            "storage": storage_name(b.paths[0]),
            "start_unix_s": start_ns * 1e-9,
            "end_unix_s": end_ns * 1e-9,
            "duration_s": (end_ns - start_ns) * 1e-9,
            "message_count": int(r.message_count),
            "topics": topics,
        }
