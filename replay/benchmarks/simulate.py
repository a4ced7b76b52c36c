"""Benchmark: simulating a traverse (goal: a 35 m traverse at 3 cm/s within 2 minutes on one core).

Full mode simulates the 35 m, 640x480 traverse once (about 1170 s of driving, ~590 frames,
~52 M vibration samples) and reports the total wall and CPU time with the breakdown into world
building, rendering (ray casting + shading + range corruption), vibration synthesis and writing
(PNG, FLAC, CSV). Quick mode simulates a 3 m traverse three times and reports medians. ``peak_rss_mb`` is the
process's peak resident memory (the whole run, including the benchmark's own imports). The
baseline, run side by side, is a fixed numpy workload of the same kind (a 640x480 float32
gather-and-blend repeated), so a loaded machine shows up as a lower baseline rate too.
"""

from __future__ import annotations

import resource
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

NAME = "simulate"
DESCRIPTION = "simulate a 35 m, 640x480 traverse (quick: 3 m x3); time with breakdown"


def _baseline_s(rng) -> float:
    """A fixed numpy workload: 50 frames' worth of 640x480 gathers and blends."""
    table = rng.random((1 << 20, 3), dtype=np.float32)
    idx = rng.integers(0, 1 << 20, 640 * 480)
    t = time.perf_counter()
    acc = np.zeros((640 * 480, 3), np.float32)
    for _ in range(50):
        acc += table[idx] * np.float32(0.5)
    return time.perf_counter() - t


def run(quick: bool, seed: int) -> dict:
    from replay.sim import simulate_traverse

    length_m, repeats = (3.0, 3) if quick else (35.0, 1)
    rng = np.random.default_rng(seed)
    walls, cpus, parts, baselines = [], [], [], []
    summary = {}
    with tempfile.TemporaryDirectory(prefix="tortoise-bench-sim-") as tmp:
        for i in range(repeats):
            baselines.append(_baseline_s(rng))
            tm = {}
            t_wall, t_cpu = time.perf_counter(), time.process_time()
            out = simulate_traverse(Path(tmp) / f"log{i}", length_m=length_m, terrains=["sand", "rock", "grass"],
                                    lighting="sun", seed=seed + i, timings=tm, progress=True)
            walls.append(time.perf_counter() - t_wall)
            cpus.append(time.process_time() - t_cpu)
            parts.append(tm)
            if not summary:
                import json

                summary = json.loads((out / "manifest.json").read_text())["provenance"]["summary"]
                size_mb = sum(p.stat().st_size for p in out.rglob("*") if p.is_file()) / 1e6
    med = lambda key: statistics.median(p[key] for p in parts)  # noqa: E731
    wall = statistics.median(walls)
    return {
        "length_m": length_m,
        "repeats": repeats,
        "simulated_s": round(summary["duration_s"], 1),
        "frames": summary["n_frames"],
        "vibration_samples": summary["n_vibration_samples"],
        "log_size_mb": round(size_mb, 1),
        "total_wall_s": wall,
        "total_cpu_s": statistics.median(cpus),
        "world_s": med("world_s"),
        "render_s": med("render_s"),
        "render_ms_per_frame": 1000 * med("render_s") / summary["n_frames"],
        "vibration_s": med("vibration_s"),
        "writing_s": med("writing_s"),
        "realtime_factor": summary["duration_s"] / wall,
        "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, 1),
        "baseline_s": statistics.median(baselines),
        "goal_s": 120.0 if not quick else None,
        "within_goal": (wall <= 120.0) if not quick else None,
    }
