"""Speed benchmarks run by ``tortoise bench``; each module defines ``NAME``, ``DESCRIPTION`` and
``run(quick, seed) -> dict`` of measured figures."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

__all__ = ["Timing", "median_time"]


@dataclass(frozen=True)
class Timing:
    """Medians over repeats of one call: wall-clock and process CPU seconds, and the last result."""

    wall_s: float
    cpu_s: float
    result: object


def median_time(fn, repeats: int) -> Timing:
    """Call ``fn()`` ``repeats`` times; medians, because the machine is shared and noisy."""
    wall, cpu, out = [], [], None
    for _ in range(max(1, int(repeats))):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return Timing(float(np.median(wall)), float(np.median(cpu)), out)
