"""The recent track of the vibration wheel's contact point, placed on demand.

The agent asks where the wheel was at each vibration window's mid time, interpolating between
the tracked poses around it. The pose is recorded at every encoder reading and position fix
(25 Hz), but a window needs only the two readings around its time, so the track stores the
pose (six numbers) and turns a reading into a world point only when an interpolation uses it
(once; the point is kept). Building the body-to-world transform at every reading took about a
fifth of the pose stage. The points, and so the interpolated places, are exactly those of
placing every reading at once and calling ``np.interp`` over the whole track (tested).
"""

from __future__ import annotations

from bisect import bisect_right
from collections import deque
from typing import Callable

import numpy as np

__all__ = ["WheelTrack"]


class WheelTrack:
    """The last ``maxlen`` (t_s, pose) readings; ``place(pose) -> (x_m, y_m)`` is the wheel's
    world contact point for a recorded pose (any tuple the caller records)."""

    def __init__(self, place: Callable[[tuple], tuple[float, float]], maxlen: int = 256):
        self._place = place
        self._t = deque(maxlen=maxlen)
        self._entry = deque(maxlen=maxlen)  # a pose tuple, or [x_m, y_m] once placed

    def __len__(self) -> int:
        return len(self._t)

    def append_pose(self, t_s: float, pose: tuple) -> None:
        """Record the pose at ``t_s`` (not earlier than the last one; equal times are kept, as
        ``np.interp`` keeps them: the later reading wins at that instant)."""
        self._t.append(float(t_s))
        self._entry.append(pose)

    def extend_points(self, rows) -> None:
        """Append already placed rows (t_s, x_m, y_m) (a checkpoint's track)."""
        for t, x, y in rows:
            self._t.append(float(t))
            self._entry.append([float(x), float(y)])

    def _point(self, i: int) -> list:
        e = self._entry[i]
        if isinstance(e, tuple):
            x, y = self._place(e)
            e = [float(x), float(y)]
            self._entry[i] = e
        return e

    def points(self) -> np.ndarray:
        """(n, 3) rows (t_s, x_m, y_m), every reading placed."""
        rows = [[t, *self._point(i)] for i, t in enumerate(self._t)]
        return np.array(rows, dtype=np.float64).reshape(-1, 3)

    def at(self, t_s: float) -> tuple[float, float]:
        """The contact point at ``t_s``: ``np.interp`` over the track (the nearest end outside
        it), computed from the two readings around ``t_s`` only."""
        n = len(self._t)
        if n == 0:
            raise ValueError("WheelTrack.at: the track is empty")
        times = self._t
        j = bisect_right(times, t_s) - 1  # np.interp's interval: times[j] <= t_s < times[j + 1]
        if j < 0:
            x, y = self._point(0)
        elif j >= n - 1 or times[j] == t_s:
            x, y = self._point(min(j, n - 1))
        else:
            a, b = self._point(j), self._point(j + 1)
            xp = [times[j], times[j + 1]]
            x = float(np.interp(t_s, xp, [a[0], b[0]]))
            y = float(np.interp(t_s, xp, [a[1], b[1]]))
        return float(x), float(y)
