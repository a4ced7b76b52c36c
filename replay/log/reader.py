"""Reading traverse logs lazily, with validation that names the file, the line and the field.

``TraverseLog.open`` checks the structure (manifest, files, headers, FLAC rate, channels and
length, frame table) up front; values are checked as they stream, so a 35 m traverse is never
loaded whole and a bad row is reported the moment it is reached.
"""

from __future__ import annotations

import csv
import heapq
import math
import re
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import cv2
import numpy as np
import soundfile as sf

from agent.events import HeadingRate, PositionFix, SensorEvent, StereoFrame, Tilt, VibrationChunk, WheelEncoders
from classifiers.atomic_files import set_aside
from replay.log.manifest import LogFormatError, path_inside_log, read_manifest
from replay.log.png import imread_quietly, png_info
from replay.log.png_decode import decode_png
from replay.log.writer import (
    DEPTH_FRAME_COLUMNS, FIX_COLUMNS, GROUND_TRUTH_COLUMNS, STEREO_FRAME_COLUMNS, telemetry_columns,
)

__all__ = ["TraverseLog", "FrameRecord", "LogFormatError", "is_log"]

# Order of streams at equal timestamps: state before the measurements that use it.
_PRIORITY = {"telemetry": 0, "fixes": 1, "vibration": 2, "frames": 3}


def is_log(path) -> bool:
    """Whether ``path`` looks like a traverse log folder (holds a manifest)."""
    return (Path(path) / "manifest.json").is_file()


@dataclass(frozen=True)
class FrameRecord:
    """One row of ``frames.csv``: paths are relative to the log folder."""

    index: int
    t_s: float
    colour: str
    depth: str  # "" for a stereo log
    labels: str
    right: str = ""  # the right image of a stereo pair; "" for a depth log


_NUMBER = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")  # ASCII digits only
_INTEGER = re.compile(r"\+?[0-9]+")


def _open_text(path: Path):
    """Open a log's CSV: UTF-8 (a byte-order mark is allowed), any of LF, CRLF, CR line endings."""
    return open(path, newline="", encoding="utf-8-sig")


def _check_file(log_dir: Path, name: str) -> Path:
    """``log_dir / name``, a regular file inside the log (symlinks followed), or LogFormatError."""
    path = log_dir / name
    if not path.exists():
        raise LogFormatError(f"{path}: missing")
    if not path.is_file():
        raise LogFormatError(f"{path}: is not a file")
    path_inside_log(log_dir, name, name, path)
    return path


def _read_header(path: Path, expected: tuple[str, ...]) -> list[str]:
    """Check a CSV's header line, and that the file ends with a line break (else its last row is cut)."""
    if not path.exists():
        raise LogFormatError(f"{path}: missing")
    if not path.is_file():
        raise LogFormatError(f"{path}: is not a file")
    try:
        with _open_text(path) as f:
            header = f.readline().strip().split(",")
    except UnicodeDecodeError as exc:
        raise LogFormatError(f"{path}: line 1: byte {exc.start} is not UTF-8 text") from None
    if header != list(expected):
        shown = ",".join(header)
        shown = shown if len(shown) <= 200 else shown[:197] + "..."
        raise LogFormatError(f"{path}: line 1: header must be {','.join(expected)}; got {shown}")
    _check_complete(path)
    return header


def _check_complete(path: Path) -> None:
    with open(path, "rb") as f:
        f.seek(0, 2)
        size = f.tell()
        if size:
            f.seek(size - 1)
            last = f.read(1)
    if size and last not in (b"\n", b"\r"):
        raise LogFormatError(f"{path}: the last line ends without a line break: the file is truncated "
                             "(every row, the last one too, ends with a line break)")


def _rows(path: Path) -> Iterator[tuple[int, list[str]]]:
    """(line number, fields) of every non-blank row after the header, with one-line errors."""
    lineno = 1
    try:
        with _open_text(path) as f:
            reader = csv.reader(f, strict=True)
            next(reader, None)
            while True:
                lineno = reader.line_num + 1
                try:
                    row = next(reader)
                except StopIteration:
                    return
                if not row or row == [""]:
                    continue
                yield reader.line_num, row
    except csv.Error as exc:
        raise LogFormatError(f"{path}: line {lineno}: not valid CSV ({exc})") from None
    except UnicodeDecodeError as exc:
        raise LogFormatError(f"{path}: near line {lineno}: byte {exc.start} of the block is not UTF-8 text") from None


def _number(path: Path, lineno: int, name: str, text: str) -> float:
    """A decimal number (optional sign, fraction and exponent; spaces around allowed); finite."""
    t = text.strip()
    if t.lower().lstrip("+-") in ("nan", "inf", "infinity"):
        raise LogFormatError(f"{path}: line {lineno}: field '{name}' is {t} (values must be finite numbers)")
    if not _NUMBER.fullmatch(t):
        shown = text if len(text) <= 40 else text[:37] + "..."
        raise LogFormatError(f"{path}: line {lineno}: field '{name}' must be a number; got {shown!r}")
    v = float(t)
    if not math.isfinite(v):
        raise LogFormatError(f"{path}: line {lineno}: field '{name}' is {t} (values must be finite)")
    return v


def _stream_csv(path: Path, columns: tuple[str, ...], int_columns=()) -> Iterator[tuple[int, list[float]]]:
    """Yield (line number, values) from a numeric CSV, checking width, numbers, NaN and time order.

    A row whose fields all match the number pattern and convert to finite floats takes one
    pass of ``map`` (the same checks as :func:`_number`, without a Python call per field: the
    telemetry is most of a log's rows); any other row goes field by field through
    :func:`_number`, which names the bad field.
    """
    last_t = -math.inf
    n_columns = len(columns)
    match, isfinite = _NUMBER.fullmatch, math.isfinite
    for lineno, row in _rows(path):
        if len(row) != n_columns:
            raise LogFormatError(f"{path}: line {lineno}: expected {len(columns)} fields ({','.join(columns)}); got {len(row)}")
        texts = [t.strip() for t in row]
        values = list(map(float, texts)) if all(map(match, texts)) else None
        if values is None or not all(map(isfinite, values)):
            values = [_number(path, lineno, name, text) for name, text in zip(columns, row)]
        if values[0] < last_t:
            raise LogFormatError(
                f"{path}: line {lineno}: field 't_s' goes backwards ({values[0]} after {last_t})"
            )
        last_t = values[0]
        yield lineno, values


class TraverseLog:
    """A traverse log folder opened for reading (format v1, see ``docs/log-format.md``)."""

    def __init__(self, path):
        self.path = Path(path)
        if not self.path.is_dir():
            aside = set_aside(self.path) if not self.path.exists() else []
            if aside:
                raise LogFormatError(
                    f"{self.path}: missing; an interrupted replace left the previous log at {aside[-1]} "
                    "(the next command that writes this log puts it back, or rename it yourself)"
                )
            raise LogFormatError(f"{self.path}: not a traverse log folder (no such directory)")
        self.manifest, self.rover, self.camera = read_manifest(self.path)
        self.terrain_names = list(self.manifest["terrain_names"])
        vib = self.manifest["vibration"]
        self.vibration_fs_hz = float(vib["fs_hz"])
        self.vibration_channels = tuple(vib["channels"])
        self._vib_path = self.path / vib["file"]
        self._vib_t0 = float(vib["t0_s"])
        self._vib_scale = float(vib["scale"])
        self.n_vibration_samples = int(vib["n_samples"])
        self._check_vibration()
        self._telemetry_columns = telemetry_columns(self.rover)
        _read_header(_check_file(self.path, "telemetry.csv"), self._telemetry_columns)
        _read_header(_check_file(self.path, "fixes.csv"), FIX_COLUMNS)
        self.frames = self._read_frames()
        self._frames_by_index = {r.index: r for r in self.frames}
        gt = self.path / "ground_truth.csv"
        self.has_ground_truth = gt.exists() or gt.is_symlink()
        self._ground_truth = None
        if self.has_ground_truth:
            _read_header(_check_file(self.path, "ground_truth.csv"), GROUND_TRUTH_COLUMNS)
        tm = self.path / "ground_truth" / "terrain_map.npz"
        if tm.exists() or tm.is_symlink():
            _check_file(self.path, "ground_truth/terrain_map.npz")

    @classmethod
    def open(cls, path) -> "TraverseLog":
        return cls(path)

    def __repr__(self) -> str:
        return (f"TraverseLog({str(self.path)!r}: {self.duration_s:.1f} s, {len(self.frames)} frames, "
                f"terrains {self.terrain_names})")

    # -- vibration -------------------------------------------------------------------------
    def _check_vibration(self) -> None:
        p = self._vib_path
        if self.n_vibration_samples == 0 and not p.exists():
            return  # a log without vibration (vision-only import)
        if not p.exists():
            raise LogFormatError(f"{p}: missing (named by manifest.json field 'vibration.file')")
        if not p.is_file():
            raise LogFormatError(f"{p}: is not a file (named by manifest.json field 'vibration.file')")
        try:
            info = sf.info(str(p))
        except (sf.LibsndfileError, RuntimeError) as exc:
            raise LogFormatError(f"{p}: not a readable FLAC file ({_sf_message(exc)})") from None
        if info.format != "FLAC":
            raise LogFormatError(f"{p}: is a {info.format} file; the log format stores vibration as FLAC")
        if info.samplerate != int(round(self.vibration_fs_hz)):
            raise LogFormatError(
                f"{p}: sample rate is {info.samplerate} Hz; manifest.json field 'vibration.fs_hz' says {self.vibration_fs_hz:g}"
            )
        if info.channels != len(self.vibration_channels):
            raise LogFormatError(
                f"{p}: has {info.channels} channel(s); manifest.json field 'vibration.channels' names {len(self.vibration_channels)}"
            )
        if info.frames != self.n_vibration_samples:
            raise LogFormatError(
                f"{p}: holds {info.frames} samples; manifest.json field 'vibration.n_samples' says {self.n_vibration_samples} (truncated?)"
            )
        if info.frames:
            try:  # a truncated FLAC still reports the full length in its header: read its end
                with sf.SoundFile(str(p)) as f:
                    f.seek(max(info.frames - 4096, 0))
                    tail = f.read(4096, dtype="float32", always_2d=True)
            except (sf.LibsndfileError, RuntimeError) as exc:
                raise LogFormatError(f"{p}: cannot be read to its end ({_sf_message(exc)}); the file is truncated or corrupt") from None
            if tail.shape[0] != min(4096, info.frames):
                raise LogFormatError(f"{p}: ends early ({tail.shape[0]} of the last {min(4096, info.frames)} samples read); truncated")

    @property
    def duration_s(self) -> float:
        return self.n_vibration_samples / self.vibration_fs_hz

    def _sample_index(self, t_s: float) -> int:
        """Index of the first vibration sample at or after ``t_s``, clipped to the recording."""
        i = int(math.ceil((t_s - self._vib_t0) * self.vibration_fs_hz - 1e-9))
        return min(max(i, 0), self.n_vibration_samples)

    def vibration(self, start_s: float, end_s: float) -> tuple[float, np.ndarray]:
        """Samples from ``start_s`` to ``end_s`` (clipped to the recording): (t of first, (n, ch))."""
        i0 = self._sample_index(start_s)
        return self._vib_t0 + i0 / self.vibration_fs_hz, self.vibration_samples(i0, self._sample_index(end_s))

    def vibration_samples(self, i0: int, i1: int) -> np.ndarray:
        """Samples i0 to i1 (exclusive, clipped to the recording) as (n, ch) float32 physical values."""
        i0, i1 = max(int(i0), 0), min(int(i1), self.n_vibration_samples)
        if i1 <= i0:
            return np.zeros((0, len(self.vibration_channels)), np.float32)
        try:
            with sf.SoundFile(str(self._vib_path)) as f:
                f.seek(i0)
                x = f.read(i1 - i0, dtype="float32", always_2d=True)
        except (sf.LibsndfileError, RuntimeError) as exc:
            raise LogFormatError(f"{self._vib_path}: read failed between samples {i0} and {i1} ({_sf_message(exc)}); "
                                 "the file is corrupt") from None
        if x.shape[0] != i1 - i0:
            raise LogFormatError(f"{self._vib_path}: ends at sample {i0 + x.shape[0]}; expected {i1} (truncated or corrupt)")
        return x * np.float32(self._vib_scale)

    def _vibration_events(self, chunk_s: float, start_s, end_s) -> Iterator[VibrationChunk]:
        fs = self.vibration_fs_hz
        n_chunk = max(int(round(chunk_s * fs)), 1)
        i0 = 0 if start_s is None else self._sample_index(start_s)
        i_end = self.n_vibration_samples if end_s is None else self._sample_index(end_s)
        scale = np.float32(self._vib_scale)
        if i_end <= i0:
            return
        try:
            f = sf.SoundFile(str(self._vib_path))
            f.seek(i0)
        except (sf.LibsndfileError, RuntimeError) as exc:
            raise LogFormatError(f"{self._vib_path}: read failed at sample {i0} ({_sf_message(exc)})") from None
        with f:
            i = i0
            while i < i_end:
                n = min(n_chunk, i_end - i)
                try:
                    x = f.read(n, dtype="float32", always_2d=True)
                except (sf.LibsndfileError, RuntimeError) as exc:
                    raise LogFormatError(f"{self._vib_path}: read failed at sample {i} ({_sf_message(exc)})") from None
                if x.shape[0] == 0:
                    raise LogFormatError(f"{self._vib_path}: ends at sample {i}; expected {i_end}")
                if not np.all(np.isfinite(x)):
                    raise LogFormatError(f"{self._vib_path}: non-finite samples near sample {i}")
                yield VibrationChunk(t=self._vib_t0 + i / fs, fs_hz=fs, samples=x * scale, channels=self.vibration_channels)
                i += x.shape[0]

    # -- telemetry -------------------------------------------------------------------------
    def _telemetry_events(self) -> Iterator[SensorEvent]:
        path = self.path / "telemetry.csv"
        for _, v in _stream_csv(path, self._telemetry_columns):
            t = v[0]
            yield Tilt(t=t, pitch_rad=v[1], roll_rad=v[2])
            yield HeadingRate(t=t, yaw_rate_rad_s=v[3])
            yield WheelEncoders(t=t, omega_rad_s=tuple(v[4:]))

    def _fix_events(self) -> Iterator[PositionFix]:
        path = self.path / "fixes.csv"
        for lineno, v in _stream_csv(path, FIX_COLUMNS):
            if v[4] <= 0:
                raise LogFormatError(f"{path}: line {lineno}: field 'sigma_m' must be positive; got {v[4]}")
            yield PositionFix(t=v[0], x_m=v[1], y_m=v[2], z_m=v[3], sigma_m=v[4])

    # -- frames ----------------------------------------------------------------------------
    def _read_frames(self) -> list[FrameRecord]:
        path = _check_file(self.path, "frames.csv")
        try:
            with _open_text(path) as f:
                header = f.readline().strip().split(",")
        except UnicodeDecodeError as exc:
            raise LogFormatError(f"{path}: line 1: byte {exc.start} is not UTF-8 text") from None
        if header == list(DEPTH_FRAME_COLUMNS):
            self.is_stereo = False
        elif header == list(STEREO_FRAME_COLUMNS):
            self.is_stereo = True
            if self.camera.baseline_m is None:
                raise LogFormatError(f"{self.path / 'manifest.json'}: field 'camera.baseline_m' is needed for stereo-pair frames")
        else:
            shown = ",".join(header)
            shown = shown if len(shown) <= 200 else shown[:197] + "..."
            raise LogFormatError(
                f"{path}: line 1: header must be {','.join(DEPTH_FRAME_COLUMNS)} or {','.join(STEREO_FRAME_COLUMNS)}; "
                f"got {shown}"
            )
        _check_complete(path)
        records, seen, last_t = [], set(), -math.inf
        for lineno, row in _rows(path):
            if len(row) != 5:
                raise LogFormatError(f"{path}: line {lineno}: expected 5 fields ({','.join(header)}); got {len(row)}")
            if not _INTEGER.fullmatch(row[0].strip()):
                raise LogFormatError(f"{path}: line {lineno}: field 'index' must be a non-negative integer; got {row[0][:40]!r}")
            index = int(row[0])
            t = _number(path, lineno, "t_s", row[1])
            if t < last_t:
                raise LogFormatError(f"{path}: line {lineno}: field 't_s' goes backwards ({t} after {last_t})")
            if index in seen:
                raise LogFormatError(f"{path}: line {lineno}: frame index {index} appears twice")
            rels = []
            for name, rel in zip(header[2:], row[2:]):
                rel = rel.strip()
                if not rel:
                    if name != "labels":
                        raise LogFormatError(f"{path}: line {lineno}: field '{name}' is empty")
                    rels.append("")
                    continue
                self._check_frame_file(path, lineno, name, rel)
                rels.append(rel)
            seen.add(index)
            last_t = t
            if self.is_stereo:
                records.append(FrameRecord(index, t, rels[0], "", rels[2], right=rels[1]))
            else:
                records.append(FrameRecord(index, t, rels[0], rels[1], rels[2]))
        return records

    # what each column's PNG must hold: (bit depth, allowed colour types, description)
    _PNG_KINDS = {
        "colour": (8, (2, 6), "an 8-bit RGB(A) colour image"),
        "left": (8, (2, 6), "an 8-bit RGB(A) colour image"),
        "right": (8, (2, 6), "an 8-bit RGB(A) colour image"),
        "depth": (16, (0,), "a single-channel 16-bit depth image in millimetres"),
        "labels": (8, (0,), "a single-channel 8-bit class-index image"),
    }

    def _check_frame_file(self, table: Path, lineno: int, name: str, rel: str) -> None:
        """A frame file must be a relative path inside the log, a file, and a PNG of its column's kind and size."""
        where = f"{table}: line {lineno}: field '{name}'"
        if "\\" in rel or "\x00" in rel:
            raise LogFormatError(f"{where} must be a path relative to the log folder with '/' separators; got {rel!r}")
        if Path(rel).is_absolute():
            raise LogFormatError(f"{where} is the absolute path {rel}; frame paths must be relative to the log folder")
        target = self.path / rel
        resolved, root = target.resolve(), self.path.resolve()
        if root not in resolved.parents:
            raise LogFormatError(f"{where} names {rel}, which lies outside the log folder (a log must be self-contained)")
        if not target.exists():
            raise LogFormatError(f"{where} names {rel}, which is missing")
        if not target.is_file():
            raise LogFormatError(f"{where} names {rel}, which is not a file")
        try:
            info = png_info(target)
        except ValueError as exc:
            raise LogFormatError(f"{exc} (named by {table.name} line {lineno}, field '{name}')") from None
        depth, types, what = self._PNG_KINDS[name]
        if info.bit_depth != depth or info.colour_type not in types:
            raise LogFormatError(f"{target}: is a {info.describe()} PNG; the '{name}' field must name {what}")
        if (info.width_px, info.height_px) != (self.camera.width_px, self.camera.height_px):
            raise LogFormatError(f"{target}: is {info.width_px}x{info.height_px}; the manifest camera is "
                                 f"{self.camera.width_px}x{self.camera.height_px}")

    def _record(self, index: int) -> FrameRecord:
        try:
            return self._frames_by_index[int(index)]
        except KeyError:
            raise KeyError(f"{self.path}: no frame with index {index}") from None

    def _read_png(self, rel: str, fmt: str, what: str) -> np.ndarray:
        """The image at ``rel``, expected as ``fmt`` (``rgb8``, ``gray16`` or ``gray8``; colour in
        RGB order). A plain PNG of that format and the camera's size is decoded by
        :mod:`replay.log.png_decode` (about half of OpenCV's time); any other file is read by
        OpenCV, whose verdict on a bad file stands (the caller checks channels and depth)."""
        path = self.path / rel
        try:
            data = path.read_bytes()
        except OSError as exc:  # checked when the log was opened: gone or unreadable since
            raise LogFormatError(f"{path}: cannot be read ({what}: {exc.strerror or exc})") from None
        image = decode_png(data, fmt, (self.camera.height_px, self.camera.width_px))
        if image is not None:
            return image
        image, messages = imread_quietly(data, cv2.IMREAD_COLOR if fmt == "rgb8" else cv2.IMREAD_UNCHANGED)
        if image is None:
            raise LogFormatError(f"{path}: not a readable PNG ({what}; truncated or corrupt{': ' + messages if messages else ''})")
        want = (self.camera.height_px, self.camera.width_px)
        if image.shape[:2] != want:
            raise LogFormatError(
                f"{path}: {what} is {image.shape[1]}x{image.shape[0]}; the manifest camera is {want[1]}x{want[0]}"
            )
        return cv2.cvtColor(image, cv2.COLOR_BGR2RGB) if fmt == "rgb8" else image

    def frame(self, index: int) -> StereoFrame:
        """The stereo frame with this index: colour and z-depth in metres (NaN = no range)."""
        rec = self._record(index)
        colour = self._read_png(rec.colour, "rgb8", "colour image")
        if self.is_stereo:
            from agent.stereo import depth_from_rectified_pair

            right = self._read_png(rec.right, "rgb8", "right image")
            depth = depth_from_rectified_pair(
                colour, right, self.camera.fx_px, self.camera.baseline_m, self.manifest.get("stereo")
            )
        else:
            raw = self._read_png(rec.depth, "gray16", "depth image")
            if raw.dtype != np.uint16 or raw.ndim != 2:
                raise LogFormatError(
                    f"{self.path / rec.depth}: depth must be a single-channel 16-bit PNG in millimetres; "
                    f"got {raw.dtype} with shape {raw.shape}"
                )
            depth = raw.astype(np.float32)  # the same values as np.where(raw > 0, raw * 0.001, NaN), in place
            depth *= np.float32(0.001)
            depth[raw == 0] = np.nan
        return StereoFrame(t=rec.t_s, index=rec.index, colour_rgb=colour, depth_m=depth)

    def labels(self, index: int) -> np.ndarray | None:
        """Per-pixel class indices of a frame (255 = unlabelled), or None if it has none."""
        rec = self._record(index)
        if not rec.labels:
            return None
        lab = self._read_png(rec.labels, "gray8", "label image")
        if lab.ndim != 2 or lab.dtype != np.uint8:
            raise LogFormatError(f"{self.path / rec.labels}: labels must be a single-channel 8-bit PNG; got {lab.dtype} {lab.shape}")
        bad = (lab != 255) & (lab >= len(self.terrain_names))
        if bad.any():
            raise LogFormatError(
                f"{self.path / rec.labels}: holds class {int(lab[bad][0])}; manifest terrain_names has {len(self.terrain_names)} classes"
            )
        return lab

    def _frame_events(self, start_s, end_s, only=None) -> Iterator[StereoFrame]:
        for rec in self.frames:
            if only is not None and rec.index not in only:
                continue
            if (start_s is None or rec.t_s >= start_s) and (end_s is None or rec.t_s < end_s):
                yield self.frame(rec.index)

    # -- everything, in time order ---------------------------------------------------------
    def events(self, vibration_chunk_s: float = 1.0, start_s: float | None = None,
               end_s: float | None = None, frames=None, vibration: bool = True) -> Iterator[SensorEvent]:
        """All sensor events in time order (ties: telemetry, fixes, vibration, frames).

        ``frames`` (frame indices) keeps only those stereo frames, and ``vibration=False`` leaves
        the vibration out: a fixed classifier applied to a few test frames needs neither the
        other images nor the sound, only the pose sensors between them.
        """
        if vibration_chunk_s <= 0:
            raise ValueError(f"vibration_chunk_s must be positive; got {vibration_chunk_s}")
        only = None if frames is None else {int(i) for i in frames}

        def window(events):
            for e in events:
                if start_s is not None and e.t < start_s:
                    continue
                if end_s is not None and e.t >= end_s:
                    return
                yield e

        def keyed(name, events):
            p = _PRIORITY[name]
            for seq, e in enumerate(events):
                yield (e.t, p, seq, e)

        streams = [
            keyed("telemetry", window(self._telemetry_events())),
            keyed("fixes", window(self._fix_events())),
            keyed("vibration", self._vibration_events(vibration_chunk_s, start_s, end_s) if vibration else iter(())),
            keyed("frames", self._frame_events(start_s, end_s, only)),
        ]
        for _, _, _, e in heapq.merge(*streams):
            yield e

    # -- ground truth ----------------------------------------------------------------------
    def ground_truth(self) -> dict | None:
        """Ground-truth columns as read-only arrays (``terrain`` as int), or None when the log has none.

        Read once and kept: evaluation asks for it for every frame.
        """
        if not self.has_ground_truth:
            return None
        if self._ground_truth is None:
            self._ground_truth = self._read_ground_truth()
        return dict(self._ground_truth)

    def _read_ground_truth(self) -> dict:
        path = self.path / "ground_truth.csv"
        rows = [v for _, v in _stream_csv(path, GROUND_TRUTH_COLUMNS)]
        a = np.array(rows, dtype=float).reshape(-1, len(GROUND_TRUTH_COLUMNS))
        out = {name: a[:, i] for i, name in enumerate(GROUND_TRUTH_COLUMNS)}
        terrain = out["terrain"]
        if terrain.size and (np.any(terrain != np.round(terrain)) or terrain.min() < 0 or terrain.max() >= len(self.terrain_names)):
            raise LogFormatError(f"{path}: field 'terrain' must hold class indices 0..{len(self.terrain_names) - 1}")
        out["terrain"] = terrain.astype(int)
        for a in out.values():
            a.setflags(write=False)
        return out

    def terrain_map(self) -> dict | None:
        """The ground-truth terrain class map and heightmap, or None when the log has none."""
        path = self.path / "ground_truth" / "terrain_map.npz"
        if not (path.exists() or path.is_symlink()):
            return None
        path = _check_file(self.path, "ground_truth/terrain_map.npz")
        if not zipfile.is_zipfile(path):
            raise LogFormatError(f"{path}: not an npz archive (empty, truncated, or another kind of file)")
        keys = ("class_map", "height_m", "origin_xy_m", "resolution_m")
        try:
            with np.load(path, allow_pickle=False) as z:
                missing = [k for k in keys if k not in z.files]
                if missing:
                    raise LogFormatError(f"{path}: array(s) {missing} missing; a terrain map holds {list(keys)}")
                out = {k: z[k] for k in keys}
        except LogFormatError:
            raise
        except (ValueError, OSError, EOFError, zipfile.BadZipFile, KeyError) as exc:
            raise LogFormatError(f"{path}: not a valid terrain map ({exc.__class__.__name__}: {exc})") from None
        cm, hm = out["class_map"], out["height_m"]
        if cm.dtype != np.uint8 or cm.ndim != 2 or cm.size == 0:
            raise LogFormatError(f"{path}: 'class_map' must be a non-empty 2-D uint8 array; got {cm.dtype} {cm.shape}")
        if hm.shape != cm.shape or hm.dtype.kind != "f":
            raise LogFormatError(f"{path}: 'height_m' must be a float array of the class map's shape {cm.shape}; "
                                 f"got {hm.dtype} {hm.shape}")
        if not np.all(np.isfinite(hm[cm != 255])):
            raise LogFormatError(f"{path}: 'height_m' must be finite wherever the class is known (not 255)")
        k = len(self.terrain_names)
        bad = (cm != 255) & (cm >= k)
        if bad.any():
            raise LogFormatError(f"{path}: 'class_map' holds class {int(cm[bad][0])}; manifest terrain_names has {k} "
                                 "classes (255 = unknown)")
        origin, res = out["origin_xy_m"], out["resolution_m"]
        if origin.shape != (2,) or origin.dtype.kind not in "fiu" or not np.all(np.isfinite(origin)):
            raise LogFormatError(f"{path}: 'origin_xy_m' must be 2 finite numbers; got {origin.dtype} {origin.shape}")
        if res.shape != () or res.dtype.kind not in "fiu" or not (np.isfinite(res) and res > 0):
            raise LogFormatError(f"{path}: 'resolution_m' must be one positive number; got {res!r}")
        out["resolution_m"] = float(res)
        return out


def _sf_message(exc: Exception) -> str:
    """libsndfile's message without the Python wrapper's repetition."""
    return str(getattr(exc, "error_string", None) or exc).strip()
