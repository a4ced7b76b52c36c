"""Seeded corrupted ROS bags through ``tortoise import rosbag``: truncated files, random bytes,
messages whose CDR / ROS 1 bytes are cut or garbage, and topics whose declared type does not
match their bytes. Each gives the one-line error (or, for a change that misses every mapped
message, a good log) and never a traceback or a partial log."""

import shutil

import numpy as np
import pytest
import yaml

from replay.benchmarks.fuzz import run_command
from replay.log.reader import TraverseLog
from tests.replay.importers.conftest import MAP, bag_path, store_for, traverse_messages, write_bag


def _bad_message_bag(path, kind, seed):
    """The traverse with one mapped message's bytes damaged (cut, random, or another type's)."""
    from replay.importers.rosbag import typestore_for

    rng = np.random.default_rng(seed)
    store = typestore_for("ros1_noetic" if kind == "ros1" else "ros2_humble")
    messages = traverse_messages(store_for(kind))
    serialize = store.serialize_ros1 if kind == "ros1" else store.serialize_cdr
    victim = int(rng.integers(0, len(messages)))
    how = ("cut", "random", "other type")[seed % 3]
    if kind == "ros1":
        from rosbags.rosbag1 import Writer

        writer = Writer(path)
    else:
        from rosbags.rosbag2 import StoragePlugin, Writer

        writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP if kind == "mcap" else StoragePlugin.SQLITE3)
    conns = {}
    with writer:
        for i, (topic, msgtype, t_ns, msg) in enumerate(messages):
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=store)
            raw = bytes(serialize(msg, msgtype))
            if i == victim:
                if how == "cut":
                    raw = raw[: max(1, len(raw) // 3)]
                elif how == "random":
                    raw = raw[:4] + rng.integers(0, 256, size=len(raw), dtype=np.uint8).tobytes()
                else:  # bytes of another message type under this topic's type
                    other = next(m for m in messages if m[1] != msgtype)
                    raw = bytes(serialize(other[3], other[1]))
            writer.write(conns[topic], t_ns, raw)
    return f"message {victim} ({messages[victim][0]}): {how}"


def _damage_file(bag, kind, seed):
    rng = np.random.default_rng(seed)
    target = bag if kind == "ros1" else next(p for p in bag.iterdir() if p.suffix in (".db3", ".mcap"))
    data = bytearray(target.read_bytes())
    if seed % 2:
        cut = int(len(data) * rng.uniform(0.05, 0.995))
        target.write_bytes(bytes(data[:cut]))
        return f"cut to {cut} of {len(data)} bytes"
    at = int(rng.integers(64, len(data) - 64))
    n = int(rng.integers(1, 64))
    data[at:at + n] = rng.integers(0, 256, size=n, dtype=np.uint8).tobytes()
    target.write_bytes(bytes(data))
    return f"{n} random bytes at {at}"


@pytest.mark.parametrize("kind", ["ros1", "sqlite3", "mcap"])
def test_seeded_corrupt_bags_give_one_line_or_a_good_log(tmp_path, kind):
    map_path = tmp_path / "map.yaml"
    map_path.write_text(yaml.safe_dump(MAP))
    outcomes = []
    for seed in range(6):
        work = tmp_path / f"s{seed}"
        work.mkdir()
        bag = bag_path(work, kind)
        if seed < 3:
            what = _bad_message_bag(bag, kind, seed)
        else:
            write_bag(bag, kind, traverse_messages(store_for(kind)))
            what = _damage_file(bag, kind, seed)
        out = work / "log"
        result = run_command(["import", "rosbag", str(bag), "--topics", str(map_path), "--out", str(out)])
        assert result["exception"] is None, f"seed {seed} {what}: {result['exception']}"
        lines = [line for line in result["stderr"].splitlines() if line.strip()]
        if result["rc"] == 0:
            TraverseLog.open(out)  # a change that missed every mapped message: a valid log
            outcomes.append("accepted")
        else:
            assert result["rc"] == 1 and len(lines) == 1 and lines[0].startswith("tortoise: error: "), (what, lines)
            assert not out.exists() and not [p for p in work.iterdir() if p.name.startswith(".log.")], what
            outcomes.append("refused")
        shutil.rmtree(work)
    assert "refused" in outcomes
