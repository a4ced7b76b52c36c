"""Folders of labelled vibration recordings: one sub-folder per class, one run per file.

Layout::

    DATA/
      <class name>/          e.g. SAND/, ASPHALT/
        <run>.flac | <run>.wav      audio (soundfile); rate from the header; channels "mic"
                                    (mono) or "ch0", "ch1", ...
        <run>.csv                   a header line, then rows: a time column (first; named
                                    time, t, t_s or timestamp; seconds) and one column per
                                    channel (named by the header)
        <prefix>_<run>.csv          several files per run: the same run key <run> after the
                                    last "_" (BorealTC: imu_00.csv + pro_00.csv)

When a class folder holds files with different prefixes for the same runs, the *primary* signal
is the prefix with the highest sample rate (BorealTC: ``imu`` at 100 Hz); the others are
*companions* (BorealTC: ``pro`` at 6.5 Hz, wheel current and velocity). A run without a primary
file is skipped and reported in :attr:`RecordingFolder.skipped`. Companions are loaded as
:attr:`Recording.companions` ({prefix: (t_s, values, column names)}); whether they are used is the
caller's choice (``tortoise vibration`` ignores them by default: the agent's vibration sensor has
no motor-current stream; ``--companions features`` appends their per-window means).

CSV timing is checked honestly: the rate is 1 / median(dt); time must increase strictly (else
an error naming the file and line); a step longer than 1.5 median steps is a gap and splits the
run into separate segments (no window straddles a gap); within a segment, if any step deviates
from the median by more than 1 %, the segment is resampled by linear interpolation onto a uniform
grid at the median rate and a note says so (:attr:`Recording.notes`).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import soundfile as sf

__all__ = [
    "Recording",
    "RecordingFolder",
    "RecordingFormatError",
    "load_recording_folder",
    "read_csv_signal",
    "read_audio_signal",
    "AUDIO_SUFFIXES",
]

AUDIO_SUFFIXES = (".flac", ".wav")
TIME_COLUMNS = ("time", "t", "t_s", "timestamp")
_GAP_FACTOR = 1.5
_JITTER_TOL = 0.01


class RecordingFormatError(ValueError):
    """A recording file or folder does not follow the documented layout."""


@dataclass
class Recording:
    """One continuous, uniformly sampled piece of one run."""

    source: str  # file path of the primary signal
    run: str  # run id, unique in the folder: "<class>/<run key>"
    label: str  # class name (sub-folder)
    fs_hz: float
    channels: tuple[str, ...]
    samples: np.ndarray  # (n, ch) float
    t0_s: float = 0.0  # time of the first sample (CSV time column; 0 for audio)
    companions: dict = field(default_factory=dict)  # prefix -> (t_s (m,), values (m, c), names)
    notes: list = field(default_factory=list)

    @property
    def duration_s(self) -> float:
        return self.samples.shape[0] / self.fs_hz


@dataclass
class RecordingFolder:
    root: str
    classes: list
    recordings: list  # of Recording
    skipped: list  # of str (why)
    primary_prefix: str | None
    companion_prefixes: list


def read_audio_signal(path) -> tuple[float, tuple[str, ...], np.ndarray]:
    """(fs_hz, channel names, samples (n, ch) float32) of a FLAC or WAV file."""
    path = Path(path)
    try:
        x, fs = sf.read(str(path), dtype="float32", always_2d=True)
    except (sf.LibsndfileError, RuntimeError) as exc:
        raise RecordingFormatError(f"{path}: not a readable audio file ({exc})") from exc
    channels = ("mic",) if x.shape[1] == 1 else tuple(f"ch{i}" for i in range(x.shape[1]))
    return float(fs), channels, x


def read_csv_signal(path) -> tuple[np.ndarray, tuple[str, ...], np.ndarray]:
    """(t_s (n,), channel names, values (n, ch) float64) of a CSV with a time column first."""
    path = Path(path)
    with open(path, "r", encoding="utf-8") as f:
        header = f.readline().strip()
    if not header:
        raise RecordingFormatError(f"{path}: empty file (expected a header line: time,<channels>...)")
    names = [h.strip() for h in header.split(",")]
    if names[0].lower() not in TIME_COLUMNS:
        raise RecordingFormatError(
            f"{path}: line 1: first column must be the time in seconds (named one of {', '.join(TIME_COLUMNS)}); got {names[0]!r}"
        )
    if len(names) < 2:
        raise RecordingFormatError(f"{path}: line 1: no channel column after {names[0]!r}")
    try:
        data = np.loadtxt(path, delimiter=",", skiprows=1, dtype=np.float64, ndmin=2)
    except ValueError as exc:
        msg = str(exc)
        m = re.search(r"at row (\d+)", msg)
        where = f"line {int(m.group(1)) + 2}" if m else "a data line"
        raise RecordingFormatError(f"{path}: {where}: not {len(names)} numeric fields ({msg})") from exc
    if data.shape[0] == 0:
        raise RecordingFormatError(f"{path}: no data rows after the header")
    if data.shape[1] != len(names):
        raise RecordingFormatError(f"{path}: rows have {data.shape[1]} fields; the header names {len(names)}")
    bad = ~np.isfinite(data)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise RecordingFormatError(f"{path}: line {r + 2}: field {names[c]!r} is not finite")
    return data[:, 0], tuple(names[1:]), data[:, 1:]


def _uniform_segments(path, t_s, values, min_samples=2):
    """Split at gaps, resample jittery segments: list of (t0_s, fs_hz, values, notes)."""
    if t_s.size < 2:
        raise RecordingFormatError(f"{path}: only {t_s.size} row(s); cannot infer a sample rate")
    dt = np.diff(t_s)
    if np.any(dt <= 0):
        i = int(np.flatnonzero(dt <= 0)[0])
        raise RecordingFormatError(
            f"{path}: line {i + 3}: time {t_s[i + 1]!r} does not increase (previous {t_s[i]!r})"
        )
    step = float(np.median(dt))
    fs = float(f"{1.0 / step:.9g}")  # 1 / median step, to 9 significant digits
    cut = np.flatnonzero(dt > _GAP_FACTOR * step) + 1
    bounds = np.concatenate([[0], cut, [t_s.size]])
    out = []
    for a, b in zip(bounds[:-1], bounds[1:]):
        notes = []
        if len(cut):
            notes.append(f"{path}: gap in time; segment rows {a + 2}-{b + 1} ({t_s[a]:.3f}-{t_s[b - 1]:.3f} s)")
        if b - a < min_samples:
            continue
        t, v = t_s[a:b], values[a:b]
        d = np.diff(t)
        if np.abs(d - step).max() > _JITTER_TOL * step:
            n = int(np.floor((t[-1] - t[0]) / step + 1e-9)) + 1
            grid = t[0] + np.arange(n) * step
            v = np.column_stack([np.interp(grid, t, v[:, j]) for j in range(v.shape[1])])
            notes.append(
                f"{path}: irregular timing (steps {d.min():.4g}-{d.max():.4g} s, median {step:.4g} s); "
                f"resampled linearly to {fs:.4g} Hz"
            )
        out.append((float(t[0]), fs, v, notes))
    return out


def _run_key(stem: str) -> tuple[str, str]:
    """(prefix, run key): ``imu_00`` -> ("imu", "00"); ``run3`` -> ("", "run3")."""
    if "_" in stem:
        prefix, key = stem.rsplit("_", 1)
        return prefix, key
    return "", stem


def _csv_rate(path) -> float:
    t, _, _ = read_csv_signal(path)
    if t.size < 2:
        return 0.0
    return 1.0 / float(np.median(np.diff(t)))


def load_recording_folder(root, primary_prefix: str | None = None, load_companions: bool = True) -> RecordingFolder:
    """Load every run under ``root`` (see the module docstring for the layout).

    ``primary_prefix`` forces which file prefix is the signal (default: the highest-rate one).
    Raises :class:`RecordingFormatError` naming the file for anything malformed.
    """
    root = Path(root)
    if not root.is_dir():
        raise RecordingFormatError(f"{root}: no such recording folder")
    class_dirs = sorted(p for p in root.iterdir() if p.is_dir() and not p.name.startswith("."))
    if not class_dirs:
        raise RecordingFormatError(
            f"{root}: no class sub-folders (expected {root}/<class>/<run>.flac|.wav|.csv)"
        )
    files = {}
    for d in class_dirs:
        for p in sorted(d.iterdir()):
            if p.is_file() and p.suffix.lower() in AUDIO_SUFFIXES + (".csv",):
                files.setdefault(d.name, []).append(p)
    if not files:
        raise RecordingFormatError(f"{root}: the class sub-folders hold no .flac, .wav or .csv files")
    prefixes = sorted({_run_key(p.stem)[0] for ps in files.values() for p in ps if p.suffix.lower() == ".csv"})
    csv_prefixes_multi = len(prefixes) > 1
    if csv_prefixes_multi:
        if primary_prefix is None:
            rates = {}
            for pre in prefixes:
                sample = next(p for ps in files.values() for p in ps if p.suffix.lower() == ".csv" and _run_key(p.stem)[0] == pre)
                rates[pre] = _csv_rate(sample)
            primary_prefix = max(rates, key=rates.get)
        elif primary_prefix not in prefixes:
            raise RecordingFormatError(f"{root}: no CSV file has prefix {primary_prefix!r} (found {prefixes})")
    companion_prefixes = [p for p in prefixes if csv_prefixes_multi and p != primary_prefix]

    recordings, skipped = [], []
    for label, paths in sorted(files.items()):
        runs = {}
        for p in paths:
            if p.suffix.lower() == ".csv" and csv_prefixes_multi:
                pre, key = _run_key(p.stem)
                runs.setdefault(key, {})[pre] = p
            else:
                runs.setdefault(p.stem, {})[None] = p
        for key, members in sorted(runs.items()):
            main = members.get(None) if None in members else members.get(primary_prefix)
            if main is None:
                skipped.append(
                    f"{label}/{key}: only companion file(s) {', '.join(m.name for m in members.values())}; "
                    f"no {primary_prefix}_{key}.csv signal"
                )
                continue
            run_id = f"{label}/{key}"
            companions = {}
            if load_companions:
                for pre in companion_prefixes:
                    if pre in members:
                        t_c, names_c, v_c = read_csv_signal(members[pre])
                        companions[pre] = (t_c, v_c, names_c)
            if main.suffix.lower() in AUDIO_SUFFIXES:
                fs, channels, x = read_audio_signal(main)
                if x.shape[0] == 0:
                    skipped.append(f"{main}: empty audio file")
                    continue
                recordings.append(Recording(str(main), run_id, label, fs, channels, x, 0.0, companions))
            else:
                t, channels, v = read_csv_signal(main)
                for t0, fs, seg, notes in _uniform_segments(main, t, v):
                    recordings.append(Recording(str(main), run_id, label, fs, channels, seg, t0, companions, notes))
    if not recordings:
        raise RecordingFormatError(f"{root}: no usable recording (skipped: {'; '.join(skipped) or 'none'})")
    return RecordingFolder(str(root), sorted(files), recordings, skipped, primary_prefix if csv_prefixes_multi else None, companion_prefixes)
