"""Benchmark: the simulator's memory is bounded on any length (peak RSS at 35 m and at 200 m).

Each length runs in a fresh process (so peaks do not mix): it builds the ``SimulatedTraverse``
(path, world spec, motion over the whole path in 10 m ground windows, telemetry, fixes) and streams
its events, 640x480 frames and 44.1 kHz vibration, until the body has driven ``stream_m`` metres
(several 8 m rendering windows), then reports its peak resident memory (``ru_maxrss``). A bounded
simulator gives about the same peak at both lengths; the simulator before 1.1 grew with the path
(0.52 GB at 35 m, 1.26 GB at 200 m, measured the same way). Quick mode: 10 m and 40 m, 160x120,
streaming 10 m.
"""

from __future__ import annotations

import json
import subprocess
import sys

NAME = "simulate_memory"
DESCRIPTION = "peak RSS of a streamed 35 m and 200 m traverse (quick: 10 m / 40 m, small images)"

_CHILD = """
import json, resource, sys, time
from agent.events import StereoFrame
from replay.sim import SimulatedTraverse
length, stream_m, w, h, seed = float(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5])
t0 = time.perf_counter()
sim = SimulatedTraverse(length_m=length, terrains=["sand", "rock", "grass"], seed=seed, path="curved",
                        image_size=(w, h))
build_s = time.perf_counter() - t0
rss_build = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
t_end = float(sim.trajectory.t_s[min(sim.trajectory.s_m.searchsorted(stream_m), sim.trajectory.t_s.size - 1)])
frames = 0
for e in sim.events():
    if e.t > t_end:
        break
    frames += isinstance(e, StereoFrame)
print(json.dumps({"build_s": build_s, "rss_after_build_mb": rss_build, "frames": frames,
                  "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
                  "wall_s": time.perf_counter() - t0}))
"""


def _measure(length_m, stream_m, size, seed) -> dict:
    out = subprocess.run([sys.executable, "-c", _CHILD, str(length_m), str(stream_m), str(size[0]), str(size[1]),
                          str(seed)], capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def run(quick: bool, seed: int) -> dict:
    lengths, stream_m, size = ((10.0, 40.0), 10.0, (160, 120)) if quick else ((35.0, 200.0), 30.0, (640, 480))
    res = {}
    for L in lengths:
        r = _measure(L, stream_m, size, seed)
        key = f"{L:g}m"
        res[f"peak_rss_mb_{key}"] = round(r["peak_rss_mb"], 1)
        res[f"rss_after_build_mb_{key}"] = round(r["rss_after_build_mb"], 1)
        res[f"build_s_{key}"] = round(r["build_s"], 1)
        res[f"frames_streamed_{key}"] = r["frames"]
    short, long_ = (f"{L:g}m" for L in lengths)
    res["stream_m"] = stream_m
    res["growth_ratio"] = round(res[f"peak_rss_mb_{long_}"] / res[f"peak_rss_mb_{short}"], 3)
    res["bounded"] = res["growth_ratio"] < 1.25
    return res
