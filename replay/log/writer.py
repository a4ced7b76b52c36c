"""Writing traverse logs, atomically.

A :class:`LogWriter` streams a traverse into a temporary sibling folder and renames it onto the
destination only when the ``with`` block exits cleanly, so an interrupted simulation or import
never leaves a half-written log and never destroys an existing one. Everything is appended as
it is produced: a 35 m traverse is never held in memory.
"""

from __future__ import annotations

import io
import json
import zipfile
from contextlib import ExitStack
from pathlib import Path

import cv2
import numpy as np
import soundfile as sf

from agent.rover import CameraModel, RoverGeometry
from classifiers.atomic_files import atomic_dir, recover
from replay.log.manifest import MANIFEST_NAME, manifest_dict

__all__ = ["LogWriter", "check_destination", "TELEMETRY_BASE_COLUMNS", "FIX_COLUMNS", "GROUND_TRUTH_COLUMNS"]

TELEMETRY_BASE_COLUMNS = ("t_s", "pitch_rad", "roll_rad", "yaw_rate_rad_s")
FIX_COLUMNS = ("t_s", "x_m", "y_m", "z_m", "sigma_m")
GROUND_TRUTH_COLUMNS = (
    "t_s", "x_m", "y_m", "z_m", "roll_rad", "pitch_rad", "yaw_rad", "speed_m_s", "slip", "slope_deg", "terrain",
)
DEPTH_FRAME_COLUMNS = ("index", "t_s", "colour", "depth", "labels")
STEREO_FRAME_COLUMNS = ("index", "t_s", "left", "right", "labels")
_FLAC_SUBTYPE = "PCM_24"
_FULL_SCALE = 1.0 - 2.0**-23


def telemetry_columns(rover: RoverGeometry) -> tuple[str, ...]:
    return TELEMETRY_BASE_COLUMNS + tuple(f"omega_{w}_rad_s" for w in rover.wheel_names)


def _rows(*columns) -> np.ndarray:
    n = {len(c) for c in columns}
    if len(n) != 1:
        raise ValueError(f"columns must have equal lengths; got {[len(c) for c in columns]}")
    return np.column_stack(columns)


def check_destination(out_dir, overwrite: bool) -> None:
    """Refuse to write a log onto an existing path unless asked, and never onto a non-log.

    Leftovers of an interrupted earlier write are tidied first: a log that a replace killed
    between its two renames had set aside is put back (:func:`classifiers.atomic_files.recover`).
    """
    out_dir = Path(out_dir)
    recover(out_dir)
    if not out_dir.exists():
        return
    if not overwrite:
        raise FileExistsError(f"{out_dir}: already exists (pass overwrite=True / --overwrite to replace it)")
    if not (out_dir / MANIFEST_NAME).is_file():
        raise FileExistsError(f"{out_dir}: exists and is not a traverse log (no {MANIFEST_NAME}); refusing to replace it")


class LogWriter:
    """Write one traverse log folder (format v1, see ``docs/log-format.md``).

    Use as a context manager; the log appears at ``out_dir`` only if the block succeeds.
    Times must not go backwards within a stream; values must be finite.
    """

    def __init__(
        self,
        out_dir,
        *,
        rover: RoverGeometry,
        camera: CameraModel,
        terrain_names,
        vibration_fs_hz: float,
        vibration_channels=("mic",),
        vibration_scale: float = 1.0,
        vibration_t0_s: float = 0.0,
        telemetry_hz: float = 25.0,
        frame_period_s: float = 2.0,
        provenance: dict | None = None,
        stereo: dict | None = None,
        overwrite: bool = False,
    ):
        self.out_dir = Path(out_dir)
        self.rover = rover
        self.camera = camera
        self.terrain_names = list(terrain_names)
        self.vibration_fs_hz = float(vibration_fs_hz)
        self.vibration_channels = tuple(vibration_channels)
        self.vibration_scale = float(vibration_scale)
        self.vibration_t0_s = float(vibration_t0_s)
        self.telemetry_hz = float(telemetry_hz)
        self.frame_period_s = float(frame_period_s)
        self.provenance = dict(provenance or {})
        self.stereo = stereo
        self.overwrite = overwrite
        self._tmp: Path | None = None
        self._files = {}
        self._last_t = {}
        self._frame_indices = set()
        self._frame_mode = None
        self._n_vib = 0

    # -- lifecycle -------------------------------------------------------------------------
    def __enter__(self) -> "LogWriter":
        check_destination(self.out_dir, self.overwrite)
        fs = self.vibration_fs_hz
        if not (np.isfinite(fs) and fs == round(fs) and 1 <= fs <= 655350):
            raise ValueError(f"vibration_fs_hz must be a whole number of Hz from 1 to 655350 (FLAC); got {fs}")
        if not (np.isfinite(self.vibration_scale) and self.vibration_scale > 0):
            raise ValueError(f"vibration_scale must be positive; got {self.vibration_scale}")
        if not self.vibration_channels:
            raise ValueError("vibration_channels must name at least one channel")
        names = self.terrain_names
        if not names or len(set(names)) != len(names) or not all(isinstance(n, str) and n for n in names) or len(names) > 255:
            raise ValueError(f"terrain_names must be 1-255 distinct non-empty names; got {names}")
        if self.stereo is not None:  # the reader applies them to every frame: refuse bad ones now
            from agent.stereo import sgbm_params

            sgbm_params(self.stereo)
        self._stack = ExitStack()
        self._tmp = self._stack.enter_context(atomic_dir(self.out_dir, replace=True))
        try:
            (self._tmp / "frames").mkdir()
            self._vib = sf.SoundFile(
                self._tmp / "vibration.flac", mode="w", samplerate=int(fs),
                channels=len(self.vibration_channels), format="FLAC", subtype=_FLAC_SUBTYPE,
            )
            self._open_csv("telemetry.csv", telemetry_columns(self.rover))
            self._open_csv("fixes.csv", FIX_COLUMNS)
        except BaseException as exc:
            for f in self._files.values():
                f.close()
            self._tmp = None
            if not self._stack.__exit__(type(exc), exc, exc.__traceback__):
                raise
        return self

    def __exit__(self, exc_type, exc, tb):
        try:
            self._finish(exc_type)
        except BaseException as error:  # finishing failed (a full disk...): the temporary goes
            self._tmp = None
            if not self._stack.__exit__(type(error), error, error.__traceback__):
                raise
            return False
        self._tmp = None
        self._stack.__exit__(exc_type, exc, tb)  # success: renamed into place; an exception: removed
        return False

    def _finish(self, exc_type) -> None:
        """Close the streams; on success write the manifest last (a log without one is no log)."""
        self._vib.close()
        for f in self._files.values():
            f.close()
        if exc_type is None:
            if "frames.csv" not in self._files:
                self._open_csv("frames.csv", DEPTH_FRAME_COLUMNS).close()
            m = manifest_dict(
                rover=self.rover, camera=self.camera, terrain_names=self.terrain_names,
                vibration_fs_hz=self.vibration_fs_hz, vibration_channels=self.vibration_channels,
                vibration_scale=self.vibration_scale, telemetry_hz=self.telemetry_hz,
                frame_period_s=self.frame_period_s, provenance=self.provenance,
                n_vibration_samples=self._n_vib, stereo=self.stereo, vibration_t0_s=self.vibration_t0_s,
            )
            if self._n_vib == 0:  # libsndfile cannot write an empty FLAC: a log without vibration has no file
                (self._tmp / "vibration.flac").unlink(missing_ok=True)
            (self._tmp / MANIFEST_NAME).write_text(json.dumps(m, indent=2, sort_keys=True) + "\n")

    # -- streams ---------------------------------------------------------------------------
    def _open_csv(self, name: str, columns):
        f = open(self._tmp / name, "w", newline="\n")
        f.write(",".join(columns) + "\n")
        self._files[name] = f
        return f

    def _check_times(self, stream: str, t_s) -> np.ndarray:
        t = np.asarray(t_s, dtype=float).ravel()
        if t.size == 0:
            return t
        if not np.all(np.isfinite(t)):
            raise ValueError(f"{stream}: times must be finite")
        last = self._last_t.get(stream, -np.inf)
        if t[0] < last or np.any(np.diff(t) < 0):
            raise ValueError(f"{stream}: time goes backwards (times must be non-decreasing)")
        self._last_t[stream] = t[-1]
        return t

    def _append(self, name: str, rows: np.ndarray, fmt):
        if rows.size and not np.all(np.isfinite(rows)):
            raise ValueError(f"{name}: values must be finite (no NaN or infinity)")
        np.savetxt(self._files[name], rows, fmt=fmt, delimiter=",")

    def write_vibration(self, samples) -> None:
        """Append vibration samples, (n,) or (n, channels), in physical units."""
        x = np.asarray(samples, dtype=np.float64)
        if x.ndim == 1:
            x = x[:, None]
        if x.ndim != 2 or x.shape[1] != len(self.vibration_channels):
            raise ValueError(
                f"vibration: expected (n, {len(self.vibration_channels)}) samples for channels "
                f"{self.vibration_channels}; got shape {np.shape(samples)}"
            )
        if not np.all(np.isfinite(x)):
            raise ValueError("vibration: samples must be finite (no NaN or infinity)")
        y = x / self.vibration_scale
        peak = float(np.max(np.abs(y))) if y.size else 0.0
        if peak > 1.0:
            raise ValueError(
                f"vibration: |sample| / vibration_scale reaches {peak:.3g} > 1; choose a larger vibration_scale"
            )
        self._vib.write(np.clip(y, -1.0, _FULL_SCALE))
        self._n_vib += x.shape[0]

    def write_telemetry(self, t_s, pitch_rad, roll_rad, yaw_rate_rad_s, omega_rad_s) -> None:
        """Append telemetry rows: tilt, heading rate and one wheel rate per rover wheel."""
        t = self._check_times("telemetry.csv", t_s)
        omega = np.asarray(omega_rad_s, dtype=float).reshape(len(t), -1)
        if omega.shape[1] != len(self.rover.wheel_names):
            raise ValueError(
                f"telemetry.csv: omega_rad_s needs one column per wheel {self.rover.wheel_names}; got {omega.shape[1]}"
            )
        rows = np.column_stack([_rows(t, np.ravel(pitch_rad), np.ravel(roll_rad), np.ravel(yaw_rate_rad_s)), omega])
        self._append("telemetry.csv", rows, ["%.6f"] + ["%.9g"] * (rows.shape[1] - 1))

    def write_fixes(self, t_s, xyz_m, sigma_m) -> None:
        """Append position fixes of the body origin in the world frame."""
        t = self._check_times("fixes.csv", t_s)
        xyz = np.asarray(xyz_m, dtype=float).reshape(len(t), 3)
        sigma = np.asarray(sigma_m, dtype=float).ravel()
        if sigma.size and not np.all(sigma > 0):
            raise ValueError("fixes.csv: sigma_m must be positive")
        rows = np.column_stack([t, xyz, sigma])
        self._append("fixes.csv", rows, ["%.6f"] + ["%.9g"] * 4)

    def write_ground_truth(self, t_s, xyz_m, rpy_rad, speed_m_s, slip, slope_deg, terrain) -> None:
        """Append ground-truth rows (true pose, speed, slip, slope, terrain under the vibration wheel)."""
        if "ground_truth.csv" not in self._files:
            self._open_csv("ground_truth.csv", GROUND_TRUTH_COLUMNS)
        t = self._check_times("ground_truth.csv", t_s)
        n = len(t)
        terrain = np.asarray(terrain).ravel()
        if terrain.size and (terrain.min() < 0 or terrain.max() >= len(self.terrain_names)):
            raise ValueError(f"ground_truth.csv: terrain must be a class index 0..{len(self.terrain_names) - 1}")
        rows = np.column_stack([
            t, np.asarray(xyz_m, float).reshape(n, 3), np.asarray(rpy_rad, float).reshape(n, 3),
            np.ravel(speed_m_s), np.ravel(slip), np.ravel(slope_deg), terrain.astype(float),
        ])
        self._append("ground_truth.csv", rows, ["%.6f"] + ["%.9g"] * 9 + ["%d"])

    def _frame_row(self, mode: str, index: int, t_s: float):
        if self._frame_mode not in (None, mode):
            raise ValueError("frames: a log holds either depth frames or stereo pairs, not both")
        if mode == "stereo" and self.camera.baseline_m is None:
            raise ValueError("frames: stereo pairs need camera.baseline_m")
        self._frame_mode = mode
        if "frames.csv" not in self._files:
            self._open_csv("frames.csv", DEPTH_FRAME_COLUMNS if mode == "depth" else STEREO_FRAME_COLUMNS)
        index = int(index)
        if index in self._frame_indices:
            raise ValueError(f"frames.csv: frame index {index} written twice")
        self._check_times("frames.csv", [t_s])
        self._frame_indices.add(index)
        return index

    def _check_image(self, what: str, image, channels: int | None):
        a = np.asarray(image)
        shape = (self.camera.height_px, self.camera.width_px)
        if a.shape[:2] != shape or (channels and (a.ndim != 3 or a.shape[2] != channels)):
            want = shape + ((channels,) if channels else ())
            raise ValueError(f"frames: {what} must have shape {want} for this camera; got {a.shape}")
        return a

    def _write_png(self, rel: str, image) -> None:
        if not cv2.imwrite(str(self._tmp / rel), image):
            raise OSError(f"{self._tmp / rel}: could not write PNG")

    def _write_labels(self, index: int, labels) -> str:
        if labels is None:
            return ""
        lab = self._check_image("labels", labels, None)
        if lab.ndim != 2:
            raise ValueError("frames: labels must be a single-channel class-index image")
        lab = lab.astype(np.uint8)
        bad = (lab != 255) & (lab >= len(self.terrain_names))
        if bad.any():
            raise ValueError(f"frames: labels hold class {int(lab[bad][0])}; classes are 0..{len(self.terrain_names) - 1} or 255")
        rel = f"frames/{index:06d}_labels.png"
        self._write_png(rel, lab)
        return rel

    def write_frame(self, index: int, t_s: float, colour_rgb, depth_m, labels=None) -> None:
        """Append a colour + z-depth frame (depth in metres, NaN or 0 = no range)."""
        index = self._frame_row("depth", index, t_s)
        colour = self._check_image("colour_rgb", colour_rgb, 3).astype(np.uint8)
        depth = np.asarray(self._check_image("depth_m", depth_m, None), dtype=np.float64)
        mm = np.where(np.isfinite(depth) & (depth > 0), np.round(depth * 1000.0), 0)
        if mm.max(initial=0) > 65535:
            raise ValueError("frames: depth beyond 65.535 m cannot be stored in 16-bit millimetres")
        c_rel, d_rel = f"frames/{index:06d}_colour.png", f"frames/{index:06d}_depth.png"
        self._write_png(c_rel, cv2.cvtColor(colour, cv2.COLOR_RGB2BGR))
        self._write_png(d_rel, mm.astype(np.uint16))
        l_rel = self._write_labels(index, labels)
        self._files["frames.csv"].write(f"{index},{float(t_s):.6f},{c_rel},{d_rel},{l_rel}\n")

    def write_stereo_pair(self, index: int, t_s: float, left_rgb, right_rgb, labels=None) -> None:
        """Append a rectified stereo pair (left = the colour image); depth is computed on read."""
        index = self._frame_row("stereo", index, t_s)
        left = self._check_image("left_rgb", left_rgb, 3).astype(np.uint8)
        right = self._check_image("right_rgb", right_rgb, 3).astype(np.uint8)
        l_rel, r_rel = f"frames/{index:06d}_left.png", f"frames/{index:06d}_right.png"
        self._write_png(l_rel, cv2.cvtColor(left, cv2.COLOR_RGB2BGR))
        self._write_png(r_rel, cv2.cvtColor(right, cv2.COLOR_RGB2BGR))
        lab_rel = self._write_labels(index, labels)
        self._files["frames.csv"].write(f"{index},{float(t_s):.6f},{l_rel},{r_rel},{lab_rel}\n")

    def write_terrain_map(self, class_map, height_m, origin_xy_m, resolution_m: float) -> None:
        """Store the ground-truth terrain class map and heightmap (rows = y, columns = x)."""
        cm = np.asarray(class_map)
        hm = np.asarray(height_m, dtype=np.float32)
        if cm.ndim != 2 or cm.shape != hm.shape:
            raise ValueError(f"terrain map: class_map and height_m must be equal 2-D shapes; got {cm.shape}, {hm.shape}")
        (self._tmp / "ground_truth").mkdir(exist_ok=True)
        _write_npz_reproducibly(
            self._tmp / "ground_truth" / "terrain_map.npz",
            class_map=cm.astype(np.uint8), height_m=hm,
            origin_xy_m=np.asarray(origin_xy_m, dtype=np.float64).reshape(2),
            resolution_m=np.float64(resolution_m),
        )


def _write_npz_reproducibly(path: Path, **arrays) -> None:
    """Like ``np.savez_compressed`` but with fixed zip timestamps, so equal arrays give equal bytes."""
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name, array in arrays.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            buf = io.BytesIO()
            np.lib.format.write_array(buf, np.asanyarray(array), allow_pickle=False)
            zf.writestr(info, buf.getvalue())
