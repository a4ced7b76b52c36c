"""The event-stream codec: events a simulator yields come out of the byte stream equal field for
field (values, Python types, dtypes, read-only arrays), in order; a damaged stream is one clear error."""

from __future__ import annotations

import io
import re
import os
import threading
from dataclasses import fields

import numpy as np
import pytest

from agent.events import HeadingRate, PositionFix, StereoFrame, Tilt, VibrationChunk, WheelEncoders
from replay.event_stream import MAGIC, EventReader, EventStreamError, EventWriter, decode_events, encode_events

ALL_TYPES = {Tilt, HeadingRate, WheelEncoders, PositionFix, VibrationChunk, StereoFrame}


@pytest.fixture(scope="module")
def sim_events():
    """The first 4.5 s of a tiny simulated traverse: every event type, several of each."""
    from replay.sim import SimulatedTraverse

    sim = SimulatedTraverse(length_m=0.5, terrains=["sand", "rock"], seed=3, image_size=(32, 24),
                            vibration_fs_hz=8000.0)
    out = []
    for e in sim.events(vibration_chunk_s=0.5):
        if e.t > 4.5:
            break
        out.append(e)
    return out


def _assert_same(a, b):
    assert type(a) is type(b)
    for f in fields(a):
        u, v = getattr(a, f.name), getattr(b, f.name)
        if isinstance(u, np.ndarray):
            assert isinstance(v, np.ndarray) and v.dtype == u.dtype and v.shape == u.shape, f.name
            assert np.array_equal(u, v, equal_nan=True), f.name
            assert not v.flags.writeable, f.name
        else:
            assert type(v) is type(u) and v == u, f.name
            if isinstance(u, tuple):
                assert [type(x) for x in v] == [type(x) for x in u], f.name


def _roundtrip(events, header=None, **kw):
    buf = io.BytesIO()
    with EventWriter(buf, header or {}, **kw) as w:
        for e in events:
            w.write(e)
    assert w.n_events == len(events)
    buf.seek(0)
    reader = EventReader(buf, "test stream")
    return reader.header, list(reader), buf.getvalue()


@pytest.mark.parametrize("batch_bytes", [1, 4096, 1 << 20])
def test_simulated_events_round_trip_field_for_field(sim_events, batch_bytes):
    assert {type(e) for e in sim_events} == ALL_TYPES
    header = {"rover": {"wheel_radius_m": 0.1}, "terrain_names": ["sand", "rock"], "n_frames": 3}
    got_header, got, _ = _roundtrip(sim_events, header, batch_bytes=batch_bytes)
    assert got_header == header
    assert len(got) == len(sim_events)
    for a, b in zip(sim_events, got):
        _assert_same(a, b)


def test_hand_made_events_with_nan_several_channels_and_odd_names_round_trip():
    rng = np.random.default_rng(0)
    depth = rng.uniform(0.3, 9.0, size=(5, 7)).astype(np.float32)
    depth[0, :3] = np.nan
    events = [
        Tilt(t=0.0, pitch_rad=-0.0, roll_rad=1e-300),
        HeadingRate(t=0.04, yaw_rate_rad_s=-3.5),
        WheelEncoders(t=0.04, omega_rad_s=(0.1, 0.2, 0.3, 0.4, 0.5, 0.6)),
        WheelEncoders(t=0.05, omega_rad_s=()),
        PositionFix(t=1.0, x_m=1.5, y_m=-2.25, z_m=0.125, sigma_m=0.05),
        VibrationChunk(t=1.0, fs_hz=2000.0, samples=rng.normal(size=(10, 3)), channels=("ax", "ay", "mic-é")),
        VibrationChunk(t=1.5, fs_hz=2000.0, samples=np.zeros((0, 1)), channels=()),
        StereoFrame(t=2.0, index=2**40, colour_rgb=rng.integers(0, 256, (5, 7, 3), dtype=np.uint8), depth_m=depth),
    ]
    _, got, _ = _roundtrip(events)
    for a, b in zip(events, got, strict=True):
        _assert_same(a, b)


def test_through_a_real_pipe_with_short_reads(sim_events):
    """A pipe delivers what it has: the reader puts messages together from reads of a few bytes."""
    r_fd, w_fd = os.pipe()

    def produce():
        with os.fdopen(w_fd, "wb") as out, EventWriter(out, {"n": len(sim_events)}, batch_bytes=1000) as w:
            for e in sim_events:
                w.write(e)

    class Trickle:
        def __init__(self, f):
            self.f = f

        def read(self, n):
            return self.f.read(min(n, 7))

    writer = threading.Thread(target=produce)
    writer.start()
    with os.fdopen(r_fd, "rb", buffering=0) as f:
        reader = EventReader(Trickle(f), "pipe")
        got = list(reader)
    writer.join()
    assert reader.header == {"n": len(sim_events)} and reader.n_events == len(got) == len(sim_events)
    for a, b in zip(sim_events, got):
        _assert_same(a, b)


def test_batches_decode_alone_and_reject_trailing_or_unknown_bytes(sim_events):
    payload = encode_events(sim_events[:20])
    for a, b in zip(sim_events[:20], decode_events(payload)):
        _assert_same(a, b)
    with pytest.raises(EventStreamError, match="batch has 1 bytes after its 20 events"):
        decode_events(payload + b"\x00", "x")
    with pytest.raises(EventStreamError, match=r"x: event 0 has code 9 at offset 4; expected 1-6"):
        decode_events(b"\x01\x00\x00\x00\x09", "x")
    with pytest.raises(EventStreamError, match=r"x: batch ends inside event 0 \(Tilt\)"):
        decode_events(b"\x01\x00\x00\x00\x01" + b"\x00" * 10, "x")


def test_damaged_streams_are_one_clear_error(sim_events):
    _, _, good = _roundtrip(sim_events[:50], batch_bytes=200)
    cases = [
        (b"", "ended inside the stream's magic bytes after 0 of 8 bytes (empty stream"),
        (b"PNG\r\n\x1a\n" + good[8:], "does not start with the event-stream magic"),
        (good[:-5], "ended inside a message header after 0 of 5 bytes; the writer stopped before its end marker"),
        (good[:len(good) // 2], "the writer stopped before its end marker"),
        (MAGIC + b"\x07\x00\x00\x00\x00", "message of kind 7; expected 1 (header), 2 (batch) or 3 (end)"),
        (MAGIC + b"\x02\x00\x00\x00\x00", "first message is of kind 2; expected the header"),
        (MAGIC + b"\x01\x03\x00\x00\x00[1]", "header must be a JSON object; got list"),
        (MAGIC + b"\x01\x02\x00\x00\x00{x", "header is not UTF-8 JSON"),
        (MAGIC + b"\x01\x02\x00\x00\x00{}\x02\xff\xff\xff\xff", "message of 4294967295 bytes; expected at most"),
    ]
    for data, message in cases:
        with pytest.raises(EventStreamError, match="^bad: .*" + re.escape(message)):
            list(EventReader(io.BytesIO(data), "bad"))


def test_writer_refuses_what_it_cannot_encode_and_sends_no_end_marker_after_an_error():
    buf = io.BytesIO()
    with pytest.raises(EventStreamError, match="header must be a JSON object"):
        EventWriter(buf, ["not", "a", "dict"])
    with pytest.raises(EventStreamError, match="cannot encode a str: expected one of Tilt, HeadingRate"):
        with EventWriter(buf := io.BytesIO(), {}) as w:
            w.write(Tilt(t=0.0, pitch_rad=0.0, roll_rad=0.0))
            w.write("not an event")
    buf.seek(0)
    reader = EventReader(buf, "cut")
    with pytest.raises(EventStreamError, match="cut: ended inside a message header .* before its end marker"):
        list(reader)
