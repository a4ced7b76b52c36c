"""Corrupted traverse logs generated from a seed: the fuzz test's and ``tortoise bench fuzz``'s inputs.

:func:`write_base_log` writes a small valid log; :func:`corrupt` applies one seeded change to a
copy of it and returns a :class:`Corruption` that says which part of the log was changed and
whether ``docs/log-format.md`` forbids the result (``forbidden`` True: every command that reads
that part must refuse the log with one line; False: the change is legal and must be accepted;
None: either is right, e.g. random bytes flipped inside a compressed stream).

Every field of the manifest, every column of every CSV and every file kind (FLAC, the three PNG
kinds, the terrain-map npz) has its own mutations, drawn uniformly by kind and then by field, so
a few hundred seeds touch every one. Whether a mutated manifest value is legal is decided here,
from the documented rules (:data:`MANIFEST_RULES`), independently of the reader's own checks.
"""

from __future__ import annotations

import io
import json
import math
import os
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import soundfile as sf

from replay.log.png import PNG_SIGNATURE

__all__ = ["Corruption", "corrupt", "write_base_log", "PARTS", "FILE_KINDS", "MANIFEST_RULES"]

# What a corruption touches; commands are judged only on the parts they read.
PARTS = (
    "manifest", "structure", "flac_samples", "telemetry_rows", "fixes_rows", "ground_truth_rows",
    "frames_table", "colour", "depth", "labels", "terrain_map",
)
FILE_KINDS = ("manifest", "telemetry", "fixes", "ground_truth", "frames_table", "flac", "colour", "depth",
              "labels", "terrain_map", "files")


@dataclass(frozen=True)
class Corruption:
    """One change made to a log: what, where, and whether the format forbids the result."""

    kind: str  # one of FILE_KINDS
    part: str  # one of PARTS
    description: str
    forbidden: bool | None

    def __str__(self) -> str:
        verdict = {True: "forbidden", False: "legal", None: "either"}[self.forbidden]
        return f"{self.kind}: {self.description} ({verdict})"


# -- the base log ------------------------------------------------------------------------------
def write_base_log(path, seed: int = 0, duration_s: float = 6.0, n_frames: int = 3, stereo: bool = False) -> Path:
    """A small valid log (32x24 camera, 2 kHz two-channel vibration, labels, ground truth): colour +
    depth frames, or with ``stereo`` rectified left/right pairs (a baseline and matcher parameters)."""
    from agent.rover import TORTOISE, CameraModel, T_body_camera_from_mount
    from replay.log.writer import LogWriter

    rng = np.random.default_rng(seed)
    cam = CameraModel(width_px=32, height_px=24, fx_px=26.0, fy_px=26.0, cx_px=15.5, cy_px=11.5,
                      T_body_camera=T_body_camera_from_mount((0.25, 0.0, 0.9), pitch_down_deg=27.0),
                      baseline_m=0.09 if stereo else None)
    fs = 2000.0
    t = np.arange(0.0, duration_s, 0.04)
    speed = 0.1
    x = speed * t
    terrain = (x > 0.25).astype(int) + (x > 0.45).astype(int)
    n = int(duration_s * fs)
    ts = np.arange(n) / fs
    k = np.minimum((speed * ts > 0.25).astype(int) + (speed * ts > 0.45).astype(int), 2)
    tone = np.sin(2 * np.pi * np.array([150.0, 420.0, 800.0])[k] * ts)
    vib = np.column_stack([0.2 * tone + 0.05 * rng.normal(size=n), 0.1 * rng.normal(size=n)])
    path = Path(path)
    with LogWriter(path, rover=TORTOISE, camera=cam, terrain_names=["sand", "rock", "grass"],
                   vibration_fs_hz=fs, vibration_channels=("ax", "az"), vibration_scale=2.0,
                   provenance={"source": "replay.log.corrupt base log", "seed": seed},
                   stereo={"numDisparities": 16, "blockSize": 5} if stereo else None) as w:
        w.write_vibration(vib)
        w.write_telemetry(t, np.zeros(len(t)), np.zeros(len(t)), np.zeros(len(t)), np.full((len(t), 4), 1.0))
        fix_t = np.arange(0.0, duration_s, 1.0)
        w.write_fixes(fix_t, np.column_stack([speed * fix_t, np.zeros((len(fix_t), 2))]), np.full(len(fix_t), 0.03))
        v_px = np.arange(24)[:, None] * np.ones((1, 32))
        for i in range(n_frames):
            t_f = i * duration_s / n_frames
            colour = rng.integers(0, 256, size=(24, 32, 3), dtype=np.uint8)
            colour[v_px.astype(int) > 12] //= 2
            depth = np.where(v_px > 6, 0.9 / np.maximum(np.sin(np.radians(27.0)) + (v_px - 11.5) / 26.0 * 0.9, 0.05), 0.0)
            depth = np.clip(depth, 0.0, 12.0)
            labels = np.minimum(((v_px < 16) + (v_px < 10)).astype(np.uint8) + (i % 2), 2).astype(np.uint8)
            labels[v_px < 7] = 255
            if stereo:
                w.write_stereo_pair(i, t_f, colour, np.roll(colour, -2, axis=1), labels)
            else:
                w.write_frame(i, t_f, colour, depth, labels)
        w.write_ground_truth(t, np.column_stack([x, np.zeros((len(t), 2))]), np.zeros((len(t), 3)),
                             np.full(len(t), speed), np.full(len(t), 0.05), np.zeros(len(t)), terrain)
        w.write_terrain_map(np.minimum(np.arange(20)[None, :] // 7, 2) * np.ones((6, 1)), np.zeros((6, 20)),
                            (0.0, -0.25), 0.05)
    return path


# -- manifest rules (the oracle) ---------------------------------------------------------------
def _num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _pos(v) -> bool:
    return _num(v) and v > 0


def _int_in(lo, hi):
    return lambda v, m: isinstance(v, int) and not isinstance(v, bool) and lo <= v <= hi


def _names(v) -> bool:
    return (isinstance(v, list) and len(v) > 0 and all(isinstance(s, str) and s for s in v)
            and len(set(v)) == len(v))


def _rigid(v) -> bool:
    try:
        T = np.array(v, dtype=float)
    except (TypeError, ValueError):
        return False
    if T.shape != (4, 4) or not np.all(np.isfinite(T)) or not isinstance(v, list):
        return False
    if any(isinstance(x, bool) for row in v for x in row):
        return False
    R = T[:3, :3]
    return (np.allclose(T[3], [0, 0, 0, 1], atol=1e-9) and np.allclose(R @ R.T, np.eye(3), atol=1e-6)
            and np.linalg.det(R) > 0)


def _wheel_positions(v, m) -> bool:
    names = m.get("rover", {}).get("wheel_names")
    return (isinstance(v, list) and isinstance(names, list) and len(v) == len(names)
            and all(isinstance(p, list) and len(p) == 3 and all(_num(c) for c in p) for p in v))


def _camera(key):
    return lambda v, m: _num(v) and 0 < v < m.get("camera", {}).get(key, 0) if _num(m.get("camera", {}).get(key)) else False


MANIFEST_RULES = {
    # field: predicate(value, whole manifest) -> legal; the *value* here is the mutated one
    "format_version": lambda v, m: v == 1 and isinstance(v, int) and not isinstance(v, bool),
    "rover.wheel_radius_m": lambda v, m: _pos(v),
    "rover.length_m": lambda v, m: _pos(v),
    "rover.width_m": lambda v, m: _pos(v),
    "rover.height_m": lambda v, m: _pos(v),
    "rover.wheel_names": lambda v, m: _names(v) and m["rover"].get("vibration_wheel") in v
    and len(v) == len(m["rover"].get("wheel_positions_m", [])),
    "rover.wheel_positions_m": _wheel_positions,
    "rover.vibration_wheel": lambda v, m: isinstance(v, str) and v in m["rover"].get("wheel_names", []),
    "camera.width_px": lambda v, m: v == 32 and isinstance(v, int),  # the PNGs are 32x24
    "camera.height_px": lambda v, m: v == 24 and isinstance(v, int),
    "camera.fx_px": lambda v, m: _pos(v),
    "camera.fy_px": lambda v, m: _pos(v),
    "camera.cx_px": _camera("width_px"),
    "camera.cy_px": _camera("height_px"),
    "camera.T_body_camera": lambda v, m: _rigid(v),
    "camera.baseline_m": lambda v, m: _pos(v) if "stereo" in m else v is None or _pos(v),
    "vibration.file": lambda v, m: v == "vibration.flac",  # the only FLAC in the log
    "vibration.fs_hz": lambda v, m: _num(v) and v == 2000,
    "vibration.channels": lambda v, m: _names(v) and len(v) == 2,
    "vibration.t0_s": lambda v, m: _num(v),
    "vibration.scale": lambda v, m: _pos(v),
    "vibration.n_samples": lambda v, m: v == m["vibration"].get("_true_n") and isinstance(v, int),
    "telemetry_hz": lambda v, m: _pos(v),
    "frame_period_s": lambda v, m: _pos(v),
    "terrain_names": lambda v, m: _names(v) and len(v) == 3,  # the labels use classes 0..2
    "provenance": lambda v, m: isinstance(v, dict),
    "stereo": lambda v, m: isinstance(v, dict) and (not v or v == m.get("_true_stereo")),  # the defaults, or as written
}
_OPTIONAL = {"rover.length_m", "rover.width_m", "rover.height_m", "camera.baseline_m", "stereo"}

_BAD_VALUES = [None, "text", "1.5", "", True, [], {}, float("nan"), float("inf"), -float("inf"), 0, -1, -0.5,
               1e308, 10**40, 0.5, 7, [1, 2], {"a": 1}]


def _deep(depth: int):
    value: list = []
    for _ in range(depth - 1):
        value = [value]
    return value


def _set(m: dict, dotted: str, value) -> None:
    keys = dotted.split(".")
    d = m
    for k in keys[:-1]:
        d = d[k]
    if value is _DELETE:
        d.pop(keys[-1], None)
    else:
        d[keys[-1]] = value


def _get(m: dict, dotted: str):
    d = m
    for k in dotted.split("."):
        d = d[k]
    return d


_DELETE = object()


def _mutate_manifest(log: Path, rng) -> Corruption:
    path = log / "manifest.json"
    text = path.read_text()
    whole = int(rng.integers(0, 6))
    if whole == 0:  # the file itself
        choice = int(rng.integers(0, 9))
        if choice == 0:
            cut = int(rng.integers(0, len(text)))
            path.write_text(text[:cut])
            return Corruption("manifest", "manifest", f"truncated to {cut} of {len(text)} characters", True)
        if choice == 1:
            path.write_bytes(b"")
            return Corruption("manifest", "manifest", "empty file", True)
        if choice == 2:
            path.write_bytes(bytes(rng.integers(0, 256, size=200, dtype=np.uint8)))
            return Corruption("manifest", "manifest", "random bytes", True)
        if choice == 3:
            depth = int(rng.choice([1000, 100000]))
            path.write_text('{"format_version": 1, "rover": ' + "[" * depth + "]" * depth + "}")
            return Corruption("manifest", "manifest", "an array nested thousands deep", True)
        if choice == 4:
            path.write_text("[" * 200000)
            return Corruption("manifest", "manifest", "unclosed arrays nested 200000 deep", True)
        if choice == 5:
            path.write_bytes(b"\xef\xbb\xbf" + text.encode())
            return Corruption("manifest", "manifest", "UTF-8 byte-order mark", False)
        if choice == 6:
            path.write_text(text.replace("\n", "\r\n"))
            return Corruption("manifest", "manifest", "CRLF line endings", False)
        if choice == 7:
            path.write_bytes(text.encode()[:40] + b"\xff\xfe" + text.encode()[40:])
            return Corruption("manifest", "manifest", "bytes that are not UTF-8", True)
        m = json.loads(text)
        m["unknown_field"] = {"x": 1}
        path.write_text(json.dumps(m))
        return Corruption("manifest", "manifest", "an unknown top-level field", False)
    m = json.loads(text)
    field = str(rng.choice(sorted(MANIFEST_RULES)))
    field_desc = None
    if field == "stereo" and "stereo" not in m:
        value = {"mode": [1, 2]} if rng.random() < 0.5 else {"blockSize": float(rng.choice([2.5, -3]))}
    elif rng.random() < 0.15:
        value = _DELETE
    elif rng.random() < 0.08:
        value = _deep(int(rng.choice([50, 400])))
    elif field == "camera.T_body_camera" and rng.random() < 0.7:
        T = np.array(_get(m, field))
        c = int(rng.integers(0, 5))
        if c == 0:
            T[:3, :3] *= 2.0
            what = "scaled"
        elif c == 1:
            T[3] = [0, 0, 1, 1]
            what = "bad last row"
        elif c == 2:
            T[:3, 0] *= -1
            what = "a reflection"
        elif c == 3:
            T = T[:3]
            what = "3x4"
        else:
            T[:3, 3] = [1.0, -2.0, 0.5]
            what = "translated (still rigid)"
        value = T.tolist()
        field_desc = f"{field} {what}"
    elif field == "rover.wheel_positions_m" and rng.random() < 0.7:
        P = _get(m, field)
        c = int(rng.integers(0, 4))
        value = [P[:3], [p[:2] for p in P], [p + [0.0] for p in P], [[0.3, 0.2, 0.0]] * len(P)][c]
    elif field == "rover.wheel_names" and rng.random() < 0.6:
        names = list(_get(m, field))
        value = [names[0]] + names[:-1] if rng.random() < 0.5 else names[:-1]
    else:
        pool = list(_BAD_VALUES)
        current = _get(m, field) if _has(m, field) else None
        if _num(current):
            pool += [current * 2, current + 1, str(current)]
        value = pool[int(rng.integers(0, len(pool)))]
    if value is _DELETE:
        desc = f"{field} deleted"
    else:
        desc = field_desc or f"{field} = {_short(value)}"
    oracle = json.loads(text)
    oracle["vibration"]["_true_n"] = oracle["vibration"]["n_samples"]
    oracle["_true_stereo"] = json.loads(text).get("stereo")
    if value is _DELETE:
        legal = field in _OPTIONAL and not (field == "camera.baseline_m" and "stereo" in m)
        _set(m, field, _DELETE)
    else:
        _set(m, field, value)
        _set(oracle, field, value)
        try:
            legal = bool(MANIFEST_RULES[field](value, oracle))
        except (TypeError, KeyError, AttributeError, IndexError, ValueError):
            legal = False
    if field.startswith("provenance"):
        legal = isinstance(value, dict)
    if field == "vibration.t0_s" and legal:  # the labels still fall on the recording only if t0 is near 0
        legal = None if value != 0 else True
    if field in ("camera.fx_px", "camera.fy_px", "camera.cx_px", "camera.cy_px", "camera.T_body_camera",
                 "rover.wheel_radius_m") and legal:
        legal = None  # legal, but the geometry may no longer put labelled cells on the ground
    path.write_text(json.dumps(m, allow_nan=True))
    return Corruption("manifest", "manifest", desc, _forbid(legal))


def _forbid(legal):
    return None if legal is None else (not legal)


def _has(m, dotted) -> bool:
    try:
        _get(m, dotted)
        return True
    except (KeyError, TypeError):
        return False


def _short(value) -> str:
    s = json.dumps(value, allow_nan=True) if not isinstance(value, float) else repr(value)
    return s if len(s) <= 40 else s[:37] + "..."


# -- CSV files ---------------------------------------------------------------------------------
_CSV = {
    "telemetry": ("telemetry.csv", "telemetry_rows"),
    "fixes": ("fixes.csv", "fixes_rows"),
    "ground_truth": ("ground_truth.csv", "ground_truth_rows"),
    "frames_table": ("frames.csv", "frames_table"),
}
_BAD_NUMBERS = ["", "nan", "NaN", "inf", "-inf", "abc", "1e999", "0x10", "1_000", "\u0661", "1.5.2", "--1",
                "1e", "\x00", "1,5"]
_LEGAL_NUMBERS = ['"{v}"', " {v}", "{v} ", "{v}e0", "+{v}"]


def _mutate_csv(log: Path, kind: str, rng) -> Corruption:
    name, part = _CSV[kind]
    path = log / name
    raw = path.read_bytes()
    lines = raw.decode().split("\n")
    assert lines[-1] == ""
    header, rows = lines[0], lines[1:-1]
    columns = header.split(",")
    choice = int(rng.integers(0, 20))
    structural = part if kind == "frames_table" else "structure"

    def write(rows_, end="\n", header_=header):
        path.write_bytes((header_ + "\n" + "\n".join(rows_) + (end if rows_ else "")).encode())

    if choice < 7 and rows:  # one value
        r = int(rng.integers(0, len(rows)))
        cells = rows[r].split(",")
        c = int(rng.integers(0, len(columns)))
        col = columns[c]
        if kind == "frames_table" and col in ("colour", "depth", "left", "right", "labels"):
            return _mutate_frame_path(log, path, header, rows, r, c, rng)
        if rng.random() < 0.25:
            template = _LEGAL_NUMBERS[int(rng.integers(0, len(_LEGAL_NUMBERS)))]
            if kind == "frames_table" and col == "index":
                template = template.replace("e0", "")  # an index is an integer
            token = template.format(v=cells[c])
            legal = True
        else:
            token = _BAD_NUMBERS[int(rng.integers(0, len(_BAD_NUMBERS)))]
            legal = False
        cells[c] = token
        rows[r] = ",".join(cells)
        write(rows)
        return Corruption(kind, part, f"line {r + 2} field '{col}' = {token!r}", not legal)
    if choice == 7 and rows:
        r = int(rng.integers(1, len(rows))) if len(rows) > 1 else 0
        cells = rows[r].split(",")
        if r == 0:
            return Corruption(kind, part, "(no second row to send backwards)", False)
        cells[0] = f"{float(rows[r - 1].split(',')[0]) - 0.5:.6f}"
        rows[r] = ",".join(cells)
        write(rows)
        return Corruption(kind, part, f"line {r + 2} t_s goes backwards", True)
    if choice == 8:  # physical rules of one column
        r = int(rng.integers(0, len(rows)))
        cells = rows[r].split(",")
        if kind == "fixes":
            cells[4], desc, legal = str(rng.choice(["0", "-0.03"])), "sigma_m not positive", False
        elif kind == "ground_truth":
            cells[10], desc, legal = str(rng.choice(["3", "-1", "1.5", "255"])), "terrain not a class index", False
        elif kind == "frames_table":
            cells[0], desc, legal = str(rng.choice(["-1", "1.5", rows[(r + 1) % len(rows)].split(",")[0]])), "bad index", False
            if len(rows) == 1:
                legal = cells[0] not in ("-1", "1.5")
        else:
            cells[1], desc, legal = "3.5", "pitch_rad 3.5 (legal: the format sets no range)", True
        rows[r] = ",".join(cells)
        write(rows)
        return Corruption(kind, part if kind != "frames_table" else structural, f"line {r + 2}: {desc}", not legal)
    if choice == 9:  # cut
        body = raw[len(header) + 1:]
        cut = int(rng.integers(1, max(len(body), 2)))
        data = raw[: len(header) + 1 + cut]
        path.write_bytes(data)
        at_line_end = data.endswith(b"\n")
        return Corruption(kind, part if kind != "frames_table" else structural,
                          f"cut after {cut} of {len(body)} bytes of rows" + (" (at a line end)" if at_line_end else ""),
                          not at_line_end)
    if choice == 10:
        path.write_bytes((header + "\n").encode())
        return Corruption(kind, structural, "header only", None if kind in ("ground_truth", "frames_table") else False)
    if choice == 11:
        c = int(rng.integers(0, 5))
        if c == 0:
            path.write_bytes(b"")
            return Corruption(kind, "structure", "empty file", True)
        if c == 1:
            write(rows, header_=header.replace(columns[-1], columns[-1] + "_x"))
            return Corruption(kind, "structure", "a renamed column", True)
        if c == 2:
            path.write_bytes(("\n".join(rows) + "\n").encode())
            return Corruption(kind, "structure", "no header", True)
        if c == 3:
            swapped = columns[:]
            swapped[1], swapped[2] = swapped[2], swapped[1]
            write(rows, header_=",".join(swapped))
            return Corruption(kind, "structure", "two columns swapped in the header", True)
        write(rows, header_=header + ",extra")
        return Corruption(kind, "structure", "an extra header column", True)
    if choice == 12:
        path.write_bytes(raw.replace(b"\n", b"\r\n"))
        return Corruption(kind, "structure", "CRLF line endings", False)
    if choice == 13:
        path.write_bytes(raw.replace(b"\n", b"\r"))
        return Corruption(kind, "structure", "CR line endings", False)
    if choice == 14:
        path.write_bytes(b"\xef\xbb\xbf" + raw)
        return Corruption(kind, "structure", "UTF-8 byte-order mark", False)
    if choice == 15 and rows:
        r = int(rng.integers(0, len(rows)))
        rows.insert(r, "")
        write(rows)
        return Corruption(kind, part if kind != "frames_table" else structural, "a blank line between rows", False)
    if choice == 16 and rows:
        r = int(rng.integers(0, len(rows)))
        cells = rows[r].split(",")
        c = int(rng.integers(0, 4))
        if c == 0:
            cells.append("1")
            desc = "a row with an extra field"
        elif c == 1:
            cells = cells[:-1]
            desc = "a row with a missing field"
        elif c == 2:
            cells[int(rng.integers(0, len(cells)))] = "a" * 200_000
            desc = "a 200 kB field"
        else:
            cells[int(rng.integers(0, len(cells)))] = '"0.5'
            desc = "an unclosed quote"
        rows[r] = ",".join(cells)
        write(rows)
        return Corruption(kind, part if kind != "frames_table" else structural, f"line {r + 2}: {desc}", True)
    if choice == 17 and rows:
        r = int(rng.integers(0, len(rows)))
        data = bytearray(raw)
        start = len(header) + 1 + sum(len(x) + 1 for x in rows[:r])
        data[start] = 0xFF
        path.write_bytes(bytes(data))
        return Corruption(kind, part if kind != "frames_table" else structural, f"line {r + 2}: a byte that is not UTF-8", True)
    if choice == 18 and rows:
        r = int(rng.integers(0, len(rows)))
        rows.insert(r, rows[r])
        write(rows)
        dup_index = kind == "frames_table"
        return Corruption(kind, part if kind != "frames_table" else structural, f"line {r + 2} repeated", dup_index)
    path.unlink()
    forbidden = None if kind == "ground_truth" else True
    return Corruption(kind, "structure", "missing", forbidden)


def _mutate_frame_path(log: Path, path: Path, header, rows, r, c, rng) -> Corruption:
    cells = rows[r].split(",")
    col = header.split(",")[c]
    rel = cells[c]
    choice = int(rng.integers(0, 8))
    outside = log.parent / f"{log.name}.outside.png"
    if choice == 0:
        cells[c] = str((log / rel).resolve())
        desc, legal = "an absolute path", False
    elif choice == 1:
        os.replace(log / rel, outside)
        cells[c] = f"../{outside.name}"
        desc, legal = "a path through '..' out of the log", False
    elif choice == 2:
        os.replace(log / rel, outside)
        os.symlink(outside.resolve(), log / rel)
        desc, legal = "a symlink out of the log", False
    elif choice == 3:
        cells[c] = rel.replace(".png", "_missing.png")
        desc, legal = "a missing file", False
    elif choice == 4:
        cells[c] = "frames"
        desc, legal = "a folder", False
    elif choice == 5:
        cells[c] = ""
        desc, legal = "empty", col == "labels"
    elif choice == 6:
        cells[c] = "./" + rel
        desc, legal = "'./' prefix", True
    else:
        cells[c] = rel.replace("frames/", "frames/../frames/")
        desc, legal = "'..' that stays inside", True
    rows[r] = ",".join(cells)
    path.write_bytes((header + "\n" + "\n".join(rows) + "\n").encode())
    forbidden = None if (col == "labels" and choice == 5) else not legal
    return Corruption("frames_table", "frames_table", f"line {r + 2} field '{col}': {desc}", forbidden)


# -- FLAC --------------------------------------------------------------------------------------
def _mutate_flac(log: Path, rng) -> Corruption:
    path = log / "vibration.flac"
    raw = path.read_bytes()
    choice = int(rng.integers(0, 10))
    if choice == 0:
        cut = int(len(raw) * float(rng.choice([0.0, 0.02, 0.3, 0.7, 0.97])))
        path.write_bytes(raw[:cut])
        return Corruption("flac", "structure", f"truncated to {cut} of {len(raw)} bytes", True)
    if choice == 1:
        path.write_bytes(raw[:-int(rng.integers(1, 200))])
        return Corruption("flac", "flac_samples", "its last bytes cut", True)
    if choice == 2:
        data = bytearray(raw)
        at = int(rng.integers(len(raw) // 4, len(raw) - 64))
        data[at:at + 32] = bytes(rng.integers(0, 256, size=32, dtype=np.uint8))
        path.write_bytes(bytes(data))
        return Corruption("flac", "flac_samples", f"32 random bytes at offset {at}", None)
    if choice == 3:
        x, fs = sf.read(str(path), dtype="float32", always_2d=True)
        sf.write(str(path), x, fs, format="WAV", subtype="PCM_16")
        return Corruption("flac", "structure", "a WAV file under the FLAC name", True)
    if choice == 4:
        x, fs = sf.read(str(path), dtype="float32", always_2d=True)
        sf.write(str(path), x, fs, format="FLAC", subtype=str(rng.choice(["PCM_16", "PCM_S8"])))
        return Corruption("flac", "structure", "re-encoded with fewer bits", False)
    if choice == 5:
        x, fs = sf.read(str(path), dtype="float32", always_2d=True)
        sf.write(str(path), x, int(rng.choice([1000, 44100])), format="FLAC", subtype="PCM_24")
        return Corruption("flac", "structure", "another sample rate", True)
    if choice == 6:
        x, fs = sf.read(str(path), dtype="float32", always_2d=True)
        sf.write(str(path), x[:, :1], fs, format="FLAC", subtype="PCM_24")
        return Corruption("flac", "structure", "one channel fewer", True)
    if choice == 7:
        x, fs = sf.read(str(path), dtype="float32", always_2d=True)
        sf.write(str(path), x[: len(x) // 2], fs, format="FLAC", subtype="PCM_24")
        return Corruption("flac", "structure", "a valid but shorter FLAC", True)
    if choice == 8:
        path.write_bytes(bytes(rng.integers(0, 256, size=4000, dtype=np.uint8)))
        return Corruption("flac", "structure", "random bytes", True)
    path.unlink()
    return Corruption("flac", "structure", "missing", True)


# -- PNG ---------------------------------------------------------------------------------------
def _png_chunk(tag: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)


def bomb_png(width: int, height: int) -> bytes:
    """A tiny PNG whose header claims ``width`` x ``height`` 8-bit gray pixels (a decompression bomb)."""
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    idat = zlib.compress(b"\x00" * 1024)
    return PNG_SIGNATURE + _png_chunk(b"IHDR", ihdr) + _png_chunk(b"IDAT", idat) + _png_chunk(b"IEND", b"")


def _frame_file(log: Path, column: str, rng) -> Path:
    rows = (log / "frames.csv").read_text().splitlines()[1:]
    header = (log / "frames.csv").read_text().splitlines()[0].split(",")
    row = rows[int(rng.integers(0, len(rows)))].split(",")
    return log / row[header.index(column)]


def _mutate_png(log: Path, kind: str, rng) -> Corruption:
    header = (log / "frames.csv").read_text().splitlines()[0].split(",")
    column = kind if kind in header else {"colour": "left", "depth": "right"}[kind]  # a stereo log
    path = _frame_file(log, column, rng)
    variants_of = "colour" if column in ("left", "right") else kind
    raw = path.read_bytes()
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    h, w = img.shape[:2]
    choice = int(rng.integers(0, 11))
    if choice == 0:
        cut = int(rng.integers(8, len(raw) - 12))
        path.write_bytes(raw[:cut])
        return Corruption(kind, kind, f"{path.name} truncated to {cut} of {len(raw)} bytes", True)
    if choice == 1:
        path.write_bytes(bomb_png(int(rng.choice([50000, 200000])), int(rng.choice([50000, 100000]))))
        return Corruption(kind, kind, f"{path.name} a decompression bomb", True)
    if choice == 2:
        path.write_bytes(b"")
        return Corruption(kind, kind, f"{path.name} empty", True)
    if choice == 3:
        cv2.imwrite(str(path), cv2.resize(img, (w * 2, h), interpolation=cv2.INTER_NEAREST))
        return Corruption(kind, kind, f"{path.name} of another size", True)
    if choice == 4:
        data = bytearray(raw)
        at = int(rng.integers(40, len(raw) - 20))
        data[at:at + 8] = bytes(rng.integers(0, 256, size=8, dtype=np.uint8))
        path.write_bytes(bytes(data))
        return Corruption(kind, kind, f"{path.name} 8 random bytes at offset {at}", None)
    if choice == 5:
        ok, jpg = cv2.imencode(".jpg", img if img.dtype == np.uint8 else (img // 256).astype(np.uint8))
        path.write_bytes(jpg.tobytes())
        return Corruption(kind, kind, f"{path.name} a JPEG under the PNG name", True)
    # another kind of image under this name
    as8 = img if img.dtype == np.uint8 else (img // 256).astype(np.uint8)
    as16 = img.astype(np.uint16) * (257 if img.dtype == np.uint8 else 1)
    variants = {
        "colour": [("a 16-bit depth image", np.full((h, w), 1500, np.uint16), True),
                   ("an 8-bit single-channel label image", np.ones((h, w), np.uint8), True),
                   ("16-bit colour", as16, True),
                   ("colour with an alpha channel", np.dstack([img, np.full((h, w), 255, np.uint8)]), False),
                   ("a different but valid colour image", (255 - img).astype(np.uint8), False)],
        "depth": [("an 8-bit image", as8, True),
                  ("a three-channel 16-bit image", np.dstack([as16] * 3), True),
                  ("a colour image", np.zeros((h, w, 3), np.uint8), True),
                  ("all zero (no range anywhere)", np.zeros((h, w), np.uint16), False),
                  ("twice as far", np.minimum(img.astype(np.uint32) * 2, 65535).astype(np.uint16), False)],
        "labels": [("a 16-bit image", as16, True),
                   ("a three-channel image", np.dstack([as8, as8, as8 // 2]), True),
                   ("a class beyond terrain_names", np.where(img == 255, 255, 3).astype(np.uint8), True),
                   ("all unlabelled", np.full((h, w), 255, np.uint8), None),
                   ("every pixel class 0", np.zeros((h, w), np.uint8), False)],
    }[variants_of]
    desc, image, forbidden = variants[int(rng.integers(0, len(variants)))]
    cv2.imwrite(str(path), image)
    return Corruption(kind, kind, f"{path.name} replaced by {desc}", forbidden)


# -- terrain map -------------------------------------------------------------------------------
def _mutate_terrain_map(log: Path, rng) -> Corruption:
    path = log / "ground_truth" / "terrain_map.npz"
    raw = path.read_bytes()
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    choice = int(rng.integers(0, 12))

    def save(**a):
        buf = io.BytesIO()
        np.savez(buf, **a)
        path.write_bytes(buf.getvalue())

    if choice == 0:
        path.write_bytes(b"")
        return Corruption("terrain_map", "terrain_map", "empty file", True)
    if choice == 1:
        path.write_bytes(raw[: int(rng.integers(1, len(raw) - 1))])
        return Corruption("terrain_map", "terrain_map", "truncated", True)
    if choice == 2:
        buf = io.BytesIO()
        np.save(buf, arrays["class_map"])
        path.write_bytes(buf.getvalue())
        return Corruption("terrain_map", "terrain_map", "a plain .npy", True)
    if choice == 3:
        key = str(rng.choice(sorted(arrays)))
        save(**{k: v for k, v in arrays.items() if k != key})
        return Corruption("terrain_map", "terrain_map", f"'{key}' missing", True)
    if choice == 4:
        save(**{**arrays, "class_map": arrays["class_map"][:, :-1]})
        return Corruption("terrain_map", "terrain_map", "class_map and height_m of different shapes", True)
    if choice == 5:
        save(**{**arrays, "class_map": np.where(arrays["class_map"] == 1, 7, arrays["class_map"]).astype(np.uint8)})
        return Corruption("terrain_map", "terrain_map", "class 7 of 3", True)
    if choice == 6:
        save(**{**arrays, "class_map": arrays["class_map"].ravel()})
        return Corruption("terrain_map", "terrain_map", "a 1-D class_map", True)
    if choice == 7:
        save(**{**arrays, "resolution_m": np.float64(rng.choice([0.0, -0.05, np.nan, np.inf]))})
        return Corruption("terrain_map", "terrain_map", "resolution_m not positive and finite", True)
    if choice == 8:
        save(**{**arrays, "origin_xy_m": np.zeros(3)})
        return Corruption("terrain_map", "terrain_map", "origin_xy_m of 3 values", True)
    if choice == 9:
        h = arrays["height_m"].copy()
        h[0, 0] = np.nan
        save(**{**arrays, "height_m": h})
        return Corruption("terrain_map", "terrain_map", "a NaN height", True)
    if choice == 10:
        save(**{**arrays, "class_map": arrays["class_map"].astype(np.float64) + 0.5})
        return Corruption("terrain_map", "terrain_map", "a float class_map", True)
    save(**{**arrays, "class_map": np.where(arrays["class_map"] == 2, 255, arrays["class_map"]).astype(np.uint8)})
    return Corruption("terrain_map", "terrain_map", "class 255 (unknown) cells", False)


def _mutate_files(log: Path, rng) -> Corruption:
    choice = int(rng.integers(0, 4))
    names = ["telemetry.csv", "fixes.csv", "frames.csv", "vibration.flac", "manifest.json", "ground_truth.csv"]
    name = names[int(rng.integers(0, len(names)))]
    if choice == 0:
        (log / name).unlink()
        (log / name).mkdir()
        return Corruption("files", "structure", f"{name} is a folder", True)
    if choice == 1:
        (log / "notes.txt").write_text("extra file\n")
        return Corruption("files", "structure", "an extra file in the folder", False)
    if choice == 2:
        os.replace(log / name, log.parent / f"{log.name}.{name}")
        os.symlink((log.parent / f"{log.name}.{name}").resolve(), log / name)
        return Corruption("files", "structure", f"{name} a symlink out of the log", True)
    target = log / name
    os.replace(target, log / f"{name}.orig")
    os.symlink(f"{name}.orig", target)
    return Corruption("files", "structure", f"{name} a symlink to a file inside the log", False)


def corrupt(log_dir, seed: int) -> Corruption:
    """Apply one change chosen by ``seed`` to the log at ``log_dir`` (in place; give it a copy)."""
    log = Path(log_dir)
    rng = np.random.default_rng(seed)
    kind = FILE_KINDS[int(rng.integers(0, len(FILE_KINDS)))]
    if kind == "manifest":
        return _mutate_manifest(log, rng)
    if kind in _CSV:
        return _mutate_csv(log, kind, rng)
    if kind == "flac":
        return _mutate_flac(log, rng)
    if kind in ("colour", "depth", "labels"):
        return _mutate_png(log, kind, rng)
    if kind == "terrain_map":
        return _mutate_terrain_map(log, rng)
    return _mutate_files(log, rng)
