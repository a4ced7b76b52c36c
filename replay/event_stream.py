"""Sensor events over a byte stream (a pipe, a socket): an explicit binary encoding, no pickle.

One process makes events (the simulator, a log reader, a live rover's drivers) and another runs
the agent on them; this module carries the six event types of ``agent.events`` between them.
Decoded events are equal field for field to the encoded ones (floats as IEEE doubles, images and
vibration as their raw little-endian bytes), and decoding cannot run code: the stream holds only
numbers, strings and one JSON header.

Wire format (all integers little-endian)::

    stream  = MAGIC message* end
    message = kind:uint8 length:uint32 payload[length]
    kind 1  header: a UTF-8 JSON object (first message, exactly once; what the writer says about
            the source: for the benchmark, the rover and camera geometry and the class names)
    kind 2  batch:  count:uint32, then ``count`` events in time order, each code:uint8 + fields
    kind 3  end:    empty (a stream without it was cut short: an error, not a quiet end)

    code 1 Tilt           t, pitch_rad, roll_rad                          3 x float64
    code 2 HeadingRate    t, yaw_rate_rad_s                               2 x float64
    code 3 WheelEncoders  t:float64, n:uint8, omega_rad_s: n x float64
    code 4 PositionFix    t, x_m, y_m, z_m, sigma_m                       5 x float64
    code 5 VibrationChunk t, fs_hz:float64, n_samples:uint32, n_columns:uint16, n_names:uint16,
                          n_names x (len:uint16 + UTF-8 name), samples: n_samples x n_columns float32
    code 6 StereoFrame    t:float64, index:int64, height:uint16, width:uint16,
                          colour_rgb: height x width x 3 uint8, depth_m: height x width float32

Small events are batched (:class:`EventWriter` sends a batch when it reaches ``batch_bytes``),
so that a 1 km traverse's 2.6 M telemetry events cost a few microseconds each, not a system call.
"""

from __future__ import annotations

import json
import struct

import numpy as np

from agent.events import HeadingRate, PositionFix, StereoFrame, Tilt, VibrationChunk, WheelEncoders

__all__ = ["MAGIC", "EventStreamError", "EventWriter", "EventReader", "encode_events", "decode_events"]

MAGIC = b"TRTEVT1\n"
HEADER, BATCH, END = 1, 2, 3
_MESSAGE = struct.Struct("<BI")
_COUNT = struct.Struct("<I")
_CODE = struct.Struct("<B")
_TILT = struct.Struct("<ddd")
_HEADING = struct.Struct("<dd")
_WHEELS = struct.Struct("<dB")
_FIX = struct.Struct("<ddddd")
_VIBRATION = struct.Struct("<ddIHH")
_NAME = struct.Struct("<H")
_FRAME = struct.Struct("<dqHH")
_MAX_MESSAGE = 1 << 30  # a batch is ~64 kB and one 640x480 frame ~2 MB: a larger length is corrupt


class EventStreamError(ValueError):
    """A byte stream does not follow the event-stream format, or an event cannot be encoded."""


# -- encoding -------------------------------------------------------------------------------------
def _tilt(e, out):
    out += b"\x01" + _TILT.pack(e.t, e.pitch_rad, e.roll_rad)


def _heading(e, out):
    out += b"\x02" + _HEADING.pack(e.t, e.yaw_rate_rad_s)


_FLOATS: dict[int, struct.Struct] = {}


def _floats(n: int) -> struct.Struct:
    """``n`` float64s (one Struct per wheel count, made once)."""
    s = _FLOATS.get(n)
    if s is None:
        s = _FLOATS[n] = struct.Struct(f"<{n}d")
    return s


def _wheels(e, out):
    n = len(e.omega_rad_s)
    if n > 255:
        raise EventStreamError(f"WheelEncoders.omega_rad_s at t={e.t}: at most 255 wheels can be encoded; got {n}")
    out += b"\x03" + _WHEELS.pack(e.t, n) + _floats(n).pack(*e.omega_rad_s)


def _fix(e, out):
    out += b"\x04" + _FIX.pack(e.t, e.x_m, e.y_m, e.z_m, e.sigma_m)


def _vibration(e, out):
    n, c = e.samples.shape
    if n > 0xFFFFFFFF or c > 65535 or len(e.channels) > 65535:
        raise EventStreamError(f"VibrationChunk at t={e.t}: {n} samples x {c} columns, {len(e.channels)} channel names "
                               f"is too large to encode")
    out += b"\x05" + _VIBRATION.pack(e.t, e.fs_hz, n, c, len(e.channels))
    for name in e.channels:
        raw = name.encode("utf-8")
        if len(raw) > 65535:
            raise EventStreamError(f"VibrationChunk.channels at t={e.t}: a name of {len(raw)} bytes; at most 65535")
        out += _NAME.pack(len(raw)) + raw
    out += np.ascontiguousarray(e.samples, dtype="<f4").tobytes()


def _frame(e, out):
    h, w = e.depth_m.shape
    if h > 65535 or w > 65535:
        raise EventStreamError(f"StereoFrame {e.index}: a {w}x{h} image is too large to encode (at most 65535 a side)")
    out += b"\x06" + _FRAME.pack(e.t, e.index, h, w)
    out += np.ascontiguousarray(e.colour_rgb, dtype=np.uint8).tobytes()
    out += np.ascontiguousarray(e.depth_m, dtype="<f4").tobytes()


_ENCODERS = {Tilt: _tilt, HeadingRate: _heading, WheelEncoders: _wheels, PositionFix: _fix,
             VibrationChunk: _vibration, StereoFrame: _frame}


def _encode_one(event, out: bytearray) -> None:
    try:
        encode = _ENCODERS[type(event)]
    except KeyError:
        raise EventStreamError(f"cannot encode a {type(event).__name__}: expected one of "
                               f"{', '.join(t.__name__ for t in _ENCODERS)} (agent.events)") from None
    encode(event, out)


def encode_events(events) -> bytes:
    """The payload of one batch message holding ``events`` in order."""
    events = list(events)
    out = bytearray(_COUNT.pack(len(events)))
    for e in events:
        _encode_one(e, out)
    return bytes(out)


# -- decoding -------------------------------------------------------------------------------------
class _Cursor:
    """Reads fields from one batch payload; every read names what it was reading when it runs short."""

    __slots__ = ("buf", "pos", "where")

    def __init__(self, buf, where: str):
        self.buf, self.pos, self.where = memoryview(buf), 0, where

    def take(self, n: int, what: str) -> memoryview:
        end = self.pos + n
        if end > len(self.buf):
            raise EventStreamError(f"{self.where}: batch ends inside {what} (needs {n} bytes at offset {self.pos}, "
                                   f"{len(self.buf) - self.pos} left)")
        view = self.buf[self.pos:end]
        self.pos = end
        return view

    def unpack(self, s: struct.Struct, what: str) -> tuple:
        end = self.pos + s.size
        if end > len(self.buf):
            raise EventStreamError(f"{self.where}: batch ends inside {what} (needs {s.size} bytes at offset {self.pos}, "
                                   f"{len(self.buf) - self.pos} left)")
        out = s.unpack_from(self.buf, self.pos)
        self.pos = end
        return out


def decode_events(payload, where: str = "event stream") -> list:
    """The events of one batch message's ``payload`` (as :func:`encode_events` made it)."""
    cur = _Cursor(payload, where)
    (count,) = cur.unpack(_COUNT, "the event count")
    out = []
    for k in range(count):
        (code,) = cur.unpack(_CODE, f"the code of event {k}")
        if code == 1:
            t, pitch, roll = cur.unpack(_TILT, f"event {k} (Tilt)")
            out.append(Tilt(t=t, pitch_rad=pitch, roll_rad=roll))
        elif code == 2:
            t, yaw = cur.unpack(_HEADING, f"event {k} (HeadingRate)")
            out.append(HeadingRate(t=t, yaw_rate_rad_s=yaw))
        elif code == 3:
            t, n = cur.unpack(_WHEELS, f"event {k} (WheelEncoders)")
            omega = cur.unpack(_floats(n), f"event {k} (WheelEncoders.omega_rad_s)")
            out.append(WheelEncoders(t=t, omega_rad_s=omega))
        elif code == 4:
            t, x, y, z, sigma = cur.unpack(_FIX, f"event {k} (PositionFix)")
            out.append(PositionFix(t=t, x_m=x, y_m=y, z_m=z, sigma_m=sigma))
        elif code == 5:
            t, fs, n, c, n_names = cur.unpack(_VIBRATION, f"event {k} (VibrationChunk)")
            names = []
            for j in range(n_names):
                (length,) = cur.unpack(_NAME, f"event {k} (VibrationChunk.channels[{j}])")
                raw = cur.take(length, f"event {k} (VibrationChunk.channels[{j}])")
                try:
                    names.append(str(raw, "utf-8"))
                except UnicodeDecodeError:
                    raise EventStreamError(f"{where}: event {k} (VibrationChunk.channels[{j}]) is not UTF-8 text") from None
            raw = cur.take(4 * n * c, f"event {k} (VibrationChunk.samples, {n} x {c} float32)")
            samples = np.frombuffer(raw, dtype="<f4").reshape(n, c)
            out.append(VibrationChunk(t=t, fs_hz=fs, samples=samples, channels=tuple(names)))
        elif code == 6:
            t, index, h, w = cur.unpack(_FRAME, f"event {k} (StereoFrame)")
            colour = np.frombuffer(cur.take(h * w * 3, f"event {k} (StereoFrame.colour_rgb, {w}x{h}x3 uint8)"),
                                   dtype=np.uint8).reshape(h, w, 3)
            depth = np.frombuffer(cur.take(h * w * 4, f"event {k} (StereoFrame.depth_m, {w}x{h} float32)"),
                                  dtype="<f4").reshape(h, w)
            out.append(StereoFrame(t=t, index=index, colour_rgb=colour, depth_m=depth))
        else:
            raise EventStreamError(f"{where}: event {k} has code {code} at offset {cur.pos - 1}; expected 1-6 "
                                   f"(Tilt, HeadingRate, WheelEncoders, PositionFix, VibrationChunk, StereoFrame)")
    if cur.pos != len(cur.buf):
        raise EventStreamError(f"{where}: batch has {len(cur.buf) - cur.pos} bytes after its {count} events; expected none")
    return out


# -- the stream -----------------------------------------------------------------------------------
class EventWriter:
    """Writes a header and then events to the binary file object ``stream``, in batches.

    ``close()`` sends the last batch and the end marker (and flushes; it does not close
    ``stream``). Use as a context manager to close on success; on an exception no end marker is
    sent, so the reader reports a stream cut short.
    """

    def __init__(self, stream, header: dict, batch_bytes: int = 1 << 16):
        if not isinstance(header, dict):
            raise EventStreamError(f"event stream header must be a JSON object (dict); got {type(header).__name__}")
        self.stream, self.batch_bytes = stream, int(batch_bytes)
        self.n_events = 0
        self._buf, self._count = bytearray(), 0
        stream.write(MAGIC)
        self._message(HEADER, json.dumps(header, allow_nan=False).encode("utf-8"))

    def _message(self, kind: int, payload) -> None:
        self.stream.write(_MESSAGE.pack(kind, len(payload)))
        self.stream.write(payload)

    def write(self, event) -> None:
        _encode_one(event, self._buf)
        self._count += 1
        self.n_events += 1
        if len(self._buf) >= self.batch_bytes:
            self.flush()

    def flush(self) -> None:
        if self._count:
            self._message(BATCH, _COUNT.pack(self._count) + self._buf)
            self._buf, self._count = bytearray(), 0
        self.stream.flush()

    def close(self) -> None:
        self.flush()
        self._message(END, b"")
        self.stream.flush()

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.close()


class EventReader:
    """Reads a stream written by :class:`EventWriter`: ``header`` (the JSON object), then iterate
    for the events in order. ``name`` is how errors call the stream (a path, "stdin")."""

    def __init__(self, stream, name: str = "event stream"):
        self.stream, self.name = stream, name
        self.n_events = 0
        magic = self._read(len(MAGIC), "the stream's magic bytes", at_start=True)
        if magic != MAGIC:
            raise EventStreamError(f"{name}: does not start with the event-stream magic {MAGIC!r}; got {magic!r}")
        kind, payload = self._next_message()
        if kind != HEADER:
            raise EventStreamError(f"{name}: first message is of kind {kind}; expected the header (kind {HEADER})")
        try:
            header = json.loads(str(payload, "utf-8"))
        except (UnicodeDecodeError, ValueError) as exc:
            raise EventStreamError(f"{name}: header is not UTF-8 JSON ({exc})") from None
        if not isinstance(header, dict):
            raise EventStreamError(f"{name}: header must be a JSON object; got {type(header).__name__}")
        self.header = header

    def _read(self, n: int, what: str, at_start: bool = False) -> bytes:
        parts, got = [], 0
        while got < n:
            chunk = self.stream.read(n - got)
            if not chunk:
                start = " (empty stream: did the writer start?)" if at_start and got == 0 else ""
                raise EventStreamError(f"{self.name}: ended inside {what} after {got} of {n} bytes{start}; "
                                       f"the writer stopped before its end marker")
            parts.append(chunk)
            got += len(chunk)
        return parts[0] if len(parts) == 1 else b"".join(parts)

    def _next_message(self) -> tuple[int, bytes]:
        kind, length = _MESSAGE.unpack(self._read(_MESSAGE.size, "a message header"))
        if kind not in (HEADER, BATCH, END):
            raise EventStreamError(f"{self.name}: message of kind {kind}; expected 1 (header), 2 (batch) or 3 (end)")
        if length > _MAX_MESSAGE:
            raise EventStreamError(f"{self.name}: message of {length} bytes; expected at most {_MAX_MESSAGE}")
        return kind, self._read(length, f"a message of {length} bytes") if length else b""

    def __iter__(self):
        while True:
            kind, payload = self._next_message()
            if kind == END:
                return
            if kind != BATCH:
                raise EventStreamError(f"{self.name}: a second header after {self.n_events} events; expected a batch or the end")
            events = decode_events(payload, self.name)
            self.n_events += len(events)
            yield from events
