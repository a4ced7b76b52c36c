"""The traverse log's manifest: format version, geometry, rates, class names, provenance.

See ``docs/log-format.md``. Validation happens here, once, with errors that name the file and
the field and say what was expected.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from agent.rover import CameraModel, RoverGeometry

__all__ = ["FORMAT_VERSION", "LogFormatError", "MANIFEST_NAME", "read_manifest", "manifest_dict", "path_inside_log"]

FORMAT_VERSION = 1
MANIFEST_NAME = "manifest.json"


class LogFormatError(ValueError):
    """A traverse log on disk does not follow the documented format."""


def manifest_dict(
    *,
    rover: RoverGeometry,
    camera: CameraModel,
    terrain_names,
    vibration_fs_hz: float,
    vibration_channels,
    vibration_scale: float,
    telemetry_hz: float,
    frame_period_s: float,
    provenance: dict | None,
    n_vibration_samples: int = 0,
    stereo: dict | None = None,
    vibration_t0_s: float = 0.0,
) -> dict:
    """The manifest as written to ``manifest.json`` (plain JSON types only)."""
    d = {
        "format_version": FORMAT_VERSION,
        "rover": rover.to_dict(),
        "camera": camera.to_dict(),
        "vibration": {
            "file": "vibration.flac",
            "fs_hz": float(vibration_fs_hz),
            "channels": list(vibration_channels),
            "t0_s": float(vibration_t0_s),
            "scale": float(vibration_scale),
            "n_samples": int(n_vibration_samples),
        },
        "telemetry_hz": float(telemetry_hz),
        "frame_period_s": float(frame_period_s),
        "terrain_names": list(terrain_names),
        "provenance": dict(provenance or {}),
    }
    if stereo is not None:
        d["stereo"] = dict(stereo)
    return d


def _require(d: dict, key: str, kind, where: str, path: Path):
    if not isinstance(d, dict) or key not in d:
        raise LogFormatError(f"{path}: field '{where}{key}' is missing")
    value = d[key]
    if kind is float:
        ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    elif kind is int:
        ok = isinstance(value, int) and not isinstance(value, bool)
    else:
        ok = isinstance(value, kind)
    if not ok:
        name = {float: "finite number", int: "integer", str: "string", list: "list", dict: "JSON object"}.get(
            kind, getattr(kind, "__name__", str(kind)))
        shown = repr(value)
        shown = shown if len(shown) <= 60 else shown[:57] + "..."
        raise LogFormatError(f"{path}: field '{where}{key}' must be a {name}; got {shown}")
    return value


def _no_constant(name: str):
    raise ValueError(f"{name} is not a JSON value (write numbers as numbers; NaN and infinity are not allowed)")


def _load_json(path: Path):
    """Parse ``path`` as JSON: UTF-8 (a byte-order mark is allowed), no NaN/Infinity; too deep is an error."""
    try:
        text = path.read_bytes().decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise LogFormatError(f"{path}: byte {exc.start} is not UTF-8 text") from None
    try:
        return json.loads(text, parse_constant=_no_constant)
    except json.JSONDecodeError as exc:
        raise LogFormatError(f"{path}: line {exc.lineno}: not valid JSON ({exc.msg})") from None
    except RecursionError:
        raise LogFormatError(f"{path}: JSON nested too deep to be a manifest") from None
    except ValueError as exc:
        raise LogFormatError(f"{path}: not valid JSON ({exc})") from None


def path_inside_log(log_dir: Path, rel, what: str, path: Path) -> Path:
    """``log_dir / rel`` if ``rel`` is a relative path that stays inside the log (symlinks followed)."""
    if not isinstance(rel, str) or not rel or "\x00" in rel or "\\" in rel:
        raise LogFormatError(f"{path}: field '{what}' must be a path relative to the log folder; got {rel!r}")
    if Path(rel).is_absolute():
        raise LogFormatError(f"{path}: field '{what}' is the absolute path {rel}; paths must be relative to the log folder")
    target = log_dir / rel
    root = log_dir.resolve()
    resolved = target.resolve()
    if resolved != root and root not in resolved.parents:
        raise LogFormatError(
            f"{path}: field '{what}' names {rel}, which lies outside the log folder (a log must be self-contained)"
        )
    return target


def read_manifest(log_dir: Path) -> tuple[dict, RoverGeometry, CameraModel]:
    """Read and validate ``manifest.json``; return it with the parsed rover and camera."""
    log_dir = Path(log_dir)
    path = log_dir / MANIFEST_NAME
    if path.exists() and not path.is_file():
        raise LogFormatError(f"{path}: is not a file")
    if not path.is_file():
        raise LogFormatError(f"{path}: missing (a traverse log folder must hold {MANIFEST_NAME})")
    path_inside_log(log_dir, MANIFEST_NAME, MANIFEST_NAME, path)
    m = _load_json(path)
    if not isinstance(m, dict):
        raise LogFormatError(f"{path}: must hold a JSON object")
    version = m.get("format_version")
    if version != FORMAT_VERSION or isinstance(version, bool) or not isinstance(version, int):
        raise LogFormatError(
            f"{path}: field 'format_version' is {version!r}; this reader supports {FORMAT_VERSION}"
        )
    rover_d = _require(m, "rover", dict, "", path)
    camera_d = _require(m, "camera", dict, "", path)
    try:
        rover = RoverGeometry.from_dict(rover_d, where="rover.")
    except ValueError as exc:
        raise LogFormatError(f"{path}: field {_quote_field(exc)}") from None
    try:
        camera = CameraModel.from_dict(camera_d, where="camera.")
    except ValueError as exc:
        raise LogFormatError(f"{path}: field {_quote_field(exc)}") from None
    vib = _require(m, "vibration", dict, "", path)
    _require(vib, "file", str, "vibration.", path)
    path_inside_log(log_dir, vib["file"], "vibration.file", path)
    fs = _require(vib, "fs_hz", float, "vibration.", path)
    if fs <= 0:
        raise LogFormatError(f"{path}: field 'vibration.fs_hz' must be positive; got {fs}")
    channels = _require(vib, "channels", list, "vibration.", path)
    if not channels or not all(isinstance(c, str) and c for c in channels) or len(set(channels)) != len(channels):
        raise LogFormatError(f"{path}: field 'vibration.channels' must be a non-empty list of distinct names; got {channels!r:.60}")
    _require(vib, "t0_s", float, "vibration.", path)
    scale = _require(vib, "scale", float, "vibration.", path)
    if scale <= 0:
        raise LogFormatError(f"{path}: field 'vibration.scale' must be positive; got {scale}")
    n = _require(vib, "n_samples", int, "vibration.", path)
    if n < 0:
        raise LogFormatError(f"{path}: field 'vibration.n_samples' must be >= 0; got {n}")
    for key in ("telemetry_hz", "frame_period_s"):
        if _require(m, key, float, "", path) <= 0:
            raise LogFormatError(f"{path}: field '{key}' must be positive; got {m[key]}")
    names = _require(m, "terrain_names", list, "", path)
    if not names or not all(isinstance(t, str) and t for t in names) or len(set(names)) != len(names):
        raise LogFormatError(f"{path}: field 'terrain_names' must be a non-empty list of distinct names")
    if len(names) > 255:
        raise LogFormatError(f"{path}: field 'terrain_names' has {len(names)} names; at most 255 (255 = unlabelled)")
    _require(m, "provenance", dict, "", path)
    if "stereo" in m:
        _require(m, "stereo", dict, "", path)
        from agent.stereo import sgbm_params

        try:
            sgbm_params(m["stereo"])
        except (TypeError, ValueError) as exc:
            raise LogFormatError(f"{path}: field 'stereo' is invalid ({exc})") from None
    return m, rover, camera


def _quote_field(exc: Exception) -> str:
    """``camera.fx_px must be ...`` -> ``'camera.fx_px' must be ...``."""
    name, _, rest = str(exc).partition(" ")
    return f"'{name}' {rest}"
