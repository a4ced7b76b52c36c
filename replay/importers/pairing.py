"""Pairing and resampling for the ROS bag import, streaming: colour images paired with the
nearest depth (or right) image in time, IMU vibration resampled onto a uniform clock, and the
telemetry sources (tilt, heading rate, wheel rates) resampled onto one ``telemetry_hz`` grid.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from replay.importers.bag import BagImportError
from replay.importers.topic_map import TopicMap

__all__ = ["FramePairing", "Resampler", "Series", "resample_telemetry"]


class FramePairing:
    """Pairs each colour image with the nearest partner image in time, streaming.

    Both streams arrive in stamp order; a colour image is decided once a partner at or after its
    stamp has been seen (or the stream ends). Only undecided messages are held.
    """

    def __init__(self, tolerance_ns: int, max_pending: int = 64):
        self.tol = tolerance_ns
        self.max_pending = max_pending
        self.colour: deque = deque()
        self.partner: deque = deque()
        self.unpaired = 0

    def add_colour(self, t_ns, msg):
        self.colour.append((t_ns, msg))
        return self._resolve(False)

    def add_partner(self, t_ns, msg):
        self.partner.append((t_ns, msg))
        if len(self.partner) > self.max_pending and not self.colour:
            # a dense partner stream between sparse colour images: a future colour image is at
            # or after the last one seen, so only the newest partners can still be nearest to it
            self.partner.popleft()
        return self._resolve(False)

    def finish(self):
        return self._resolve(True)

    def _resolve(self, final: bool):
        out = []
        while self.colour:
            tc, cmsg = self.colour[0]
            latest = self.partner[-1][0] if self.partner else None
            if not final and (latest is None or latest < tc) and len(self.colour) <= self.max_pending:
                break
            self.colour.popleft()
            # drop partners that a later one beats for this and every later colour image
            while len(self.partner) >= 2 and abs(self.partner[1][0] - tc) <= abs(self.partner[0][0] - tc):
                self.partner.popleft()
            if self.partner and abs(self.partner[0][0] - tc) <= self.tol:
                out.append((tc, cmsg, self.partner[0][1]))
            else:
                self.unpaired += 1
        return out


class Resampler:
    """Streams irregularly stamped samples onto a uniform grid t0 + k / fs (linear interpolation)."""

    def __init__(self, t0_s: float, fs_hz: float, topic: str, max_gap_s: float):
        self.t0, self.fs, self.topic, self.max_gap = t0_s, fs_hz, topic, max_gap_s
        self.t: list = []
        self.v: list = []
        self.k = 0  # next grid index

    def add(self, t_s: float, values) -> np.ndarray | None:
        if self.t and t_s - self.t[-1] > self.max_gap:
            raise BagImportError(
                f"topic {self.topic}: {t_s - self.t[-1]:.3f} s without samples before t = {t_s:.3f} s "
                f"(more than vibration.max_gap_s = {self.max_gap} s): dropped messages?"
            )
        self.t.append(t_s)
        self.v.append(values)
        return self._flush() if len(self.t) >= 512 else None

    def _flush(self) -> np.ndarray | None:
        if len(self.t) < 2:
            return None
        t = np.asarray(self.t)
        v = np.asarray(self.v, dtype=float)
        k_last = int(math.floor((t[-1] - self.t0) * self.fs + 1e-9))
        if k_last < self.k:
            return None
        grid = self.t0 + np.arange(self.k, k_last + 1) / self.fs
        out = np.column_stack([np.interp(grid, t, v[:, j]) for j in range(v.shape[1])])
        self.k = k_last + 1
        keep = max(0, int(np.searchsorted(t, self.t0 + self.k / self.fs)) - 1)
        self.t, self.v = self.t[keep:], self.v[keep:]
        return out

    def finish(self) -> np.ndarray | None:
        return self._flush()


@dataclass
class Series:
    """Collected (t_s, values) of one telemetry source."""

    t: list = field(default_factory=list)
    v: list = field(default_factory=list)

    def arrays(self):
        return np.asarray(self.t, dtype=float), np.asarray(self.v, dtype=float)


def resample_telemetry(tmap: TopicMap, tilt: Series, heading: Series, wheels: Series, warnings_: list):
    """The telemetry sources resampled onto t = k / telemetry_hz over their common span:
    ``(t_s, pitch_rad, roll_rad, yaw_rate_rad_s, omega_rad_s)``, or None when there is none.

    Holes in a source (more than 5 telemetry periods and 0.5 s without a message) are bridged by
    the interpolation and reported in ``warnings_``; a source without any message is an error.
    """
    sources = []
    if tmap.imu is not None and "tilt" in tmap.imu.roles:
        sources.append(("tilt", tmap.imu.topic, tilt))
    if tmap.imu is not None and "heading" in tmap.imu.roles:
        sources.append(("heading", tmap.imu.topic, heading))
    if tmap.joint_states is not None:
        sources.append(("wheels", tmap.joint_states.topic, wheels))
    if not sources:
        return None
    for name, topic, series in sources:
        if len(series.t) < 1:
            raise BagImportError(f"topic {topic}: no usable messages for {name} (after the time origin)")
        gaps = np.diff(np.asarray(series.t))
        limit = max(5.0 / tmap.telemetry_hz, 0.5)
        if gaps.size and gaps.max() > limit:
            k = int(np.argmax(gaps))
            warnings_.append(
                f"topic {topic}: {int((gaps > limit).sum())} hole(s) in {name}, the longest {gaps[k]:.3f} s after "
                f"t = {series.t[k]:.3f} s; telemetry was interpolated across"
            )
    lo = max(s.t[0] for _, _, s in sources)
    hi = min(s.t[-1] for _, _, s in sources)
    hz = tmap.telemetry_hz
    k0, k1 = math.ceil(lo * hz - 1e-6), math.floor(hi * hz + 1e-6)
    if k1 < k0:
        return None
    grid = np.arange(k0, k1 + 1) / hz
    grid = np.clip(grid, lo, hi)
    n_w = len(tmap.rover.wheel_names)
    fill = tmap.telemetry_fill
    cols = {"pitch": np.full(grid.size, fill.get("pitch_rad", 0.0)), "roll": np.full(grid.size, fill.get("roll_rad", 0.0)),
            "yaw": np.full(grid.size, fill.get("yaw_rate_rad_s", 0.0)),
            "omega": np.full((grid.size, n_w), fill.get("omega_rad_s", 0.0))}
    for name, topic, series in sources:
        t, v = series.arrays()
        interp = [np.interp(grid, t, v[:, j]) for j in range(v.shape[1])]
        if name == "tilt":
            cols["pitch"], cols["roll"] = interp
        elif name == "heading":
            cols["yaw"] = interp[0]
        else:
            cols["omega"] = np.column_stack(interp)
    return grid, cols["pitch"], cols["roll"], cols["yaw"], cols["omega"]
