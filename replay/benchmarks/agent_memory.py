"""Benchmark: the agent's memory does not grow with distance (peak RSS at 100 m and at 1 km, no log written).

Issue 11's memory figure. Each length runs in a fresh child process (so peaks do not mix): it
builds a ``SimulatedTraverse`` and streams its events straight into a learning
``TerrainAgent`` (the simulator's events are those the written log would give; nothing is
written), popping the patch verdicts every frame as a recorder or a live rover would. The agent
learns and retrains as ``tortoise replay`` does (default ``AgentConfig``). Every
``1/SAMPLES`` of the stream the child records its resident memory now (``/proc/self/statm``)
and the agent's bounded stores: patch memory bytes and patches, training-buffer samples, slip
samples, pending vibration windows and cells. At the end: peak resident memory
(``resource.getrusage(RUSAGE_SELF).ru_maxrss``), frames, retrains, labelled patches.

The same is measured with the simulator alone (events streamed and dropped), because the
simulator holds what grows with the path (the trajectory and telemetry at 25 Hz, the rendering
windows): ``agent_over_simulator_mb`` is the agent's share of the peak.

The supervisor is a ``VibrationClassifier`` trained first, in the parent, on a separate short
simulated traverse (another seed and terrain order) at the same vibration rate, with the
settings ``tortoise vibration train`` would use. Full mode: 100 m and 1000 m, straight path,
64x48 images, 8 kHz vibration (the rover's nominal 3 cm/s and 2 s frame period: the 1 km is
~16,700 frames and ~2.5 M pose events; at 640x480 and 44.1 kHz it would take many hours).
Quick mode (a smoke run, used by a test): 0.5 m and 1 m, 32x24, 8 kHz, and no simulator-alone
runs (they would double its time); its figures show the structure, not the bound.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

NAME = "agent_memory"
DESCRIPTION = ("peak RSS of a learning agent fed a streamed 100 m and 1 km traverse, no log written "
               "(quick: 0.5 m / 1 m, tiny images, agent only)")

SAMPLES = 8  # growth samples along each stream
FULL = {"lengths_m": (100.0, 1000.0), "image_size": (64, 48), "vibration_fs_hz": 8000.0, "path": "straight",
        "supervisor_m": 12.0, "simulator_stream_m": 20.0}
QUICK = {"lengths_m": (0.5, 1.0), "image_size": (32, 24), "vibration_fs_hz": 8000.0, "path": "straight",
         "supervisor_m": 1.0, "simulator_stream_m": 0.0}

_CHILD = r"""
import json, resource, sys, time
from agent.events import StereoFrame
from replay.sim import SimulatedTraverse

def rss_now_mb():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * resource.getpagesize() / 2**20

mode, length, w, h, fs, path, seed, model = sys.argv[1], float(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]), \
    float(sys.argv[5]), sys.argv[6], int(sys.argv[7]), sys.argv[8]
samples, stream_m = int(sys.argv[9]), float(sys.argv[10])
t0, c0 = time.perf_counter(), time.process_time()
sim = SimulatedTraverse(length_m=length, terrains=["sand", "rock", "grass"], seed=seed, path=path,
                        image_size=(w, h), vibration_fs_hz=fs)
build_s = time.perf_counter() - t0
rss_build = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
n_frames_total = int(sim.frame_times_s.size)
agent = None
if mode == "agent":
    from agent.config import AgentConfig
    from agent.terrain_agent import TerrainAgent
    from classifiers.vibration import VibrationClassifier
    agent = TerrainAgent(sim.rover, sim.camera, sim.terrain_names, VibrationClassifier.load(model), AgentConfig())
t_end = float("inf")
if stream_m > 0:  # only the first stream_m metres of the path
    t_end = float(sim.trajectory.t_s[min(sim.trajectory.s_m.searchsorted(stream_m), sim.trajectory.t_s.size - 1)])
    n_frames_total = int((sim.frame_times_s <= t_end).sum())
every = max(1, n_frames_total // samples)
trace, frames, events, accepted, mem_max = [], 0, 0, 0, 0
def sample():
    row = {"frame": frames, "rss_mb": round(rss_now_mb(), 1),
           "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, 1)}
    if agent is not None:
        row.update({"memory_mb": round(agent.memory.nbytes() / 2**20, 2), "memory_patches": agent.memory.n_patches,
                    "buffer_samples": len(agent.buffer), "slip_samples": len(agent.slip.samples_),
                    "pending_windows": len(agent._windows), "pending_cells": len(agent._cells),
                    "retrains": agent.n_retrains})
    trace.append(row)
for e in sim.events():
    if e.t > t_end:
        break
    events += 1
    if agent is not None:
        pred = agent.observe(e)
        if pred is not None:
            accepted += sum(lab.accepted for lab in agent.pop_labels())
            mem_max = max(mem_max, agent.memory.nbytes())
    if isinstance(e, StereoFrame):
        frames += 1
        if frames % every == 0:
            sample()
sample()
out = {"build_s": round(build_s, 1), "rss_after_build_mb": round(rss_build, 1), "frames": frames, "events": events,
       "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
       "wall_s": round(time.perf_counter() - t0, 1), "cpu_s": round(time.process_time() - c0, 1), "trace": trace}
if agent is not None:
    out.update({"retrains": agent.n_retrains, "accepted_patches": accepted,
                "labelled_per_class": dict(zip(agent.classes, (int(v) for v in agent.n_labelled))),
                "largest_memory_mb": round(mem_max / 2**20, 2), "vibration_windows": agent.n_windows})
print(json.dumps(out))
"""


def train_supervisor(out_dir: Path, fs_hz: float, length_m: float, seed: int) -> Path:
    """A vibration model trained on a separate short traverse (another seed and terrain order),
    as ``tortoise simulate`` + ``tortoise vibration train`` would make it; returns its path."""
    from replay.sim import simulate_traverse
    from replay.study.training import train_supervisor as train

    log = simulate_traverse(out_dir / "supervisor_log", length_m=length_m, terrains=["grass", "sand", "rock"],
                            seed=seed + 1000, image_size=(32, 24), vibration_fs_hz=fs_hz)
    path = out_dir / "supervisor.model"
    train([log], path, seed=seed)
    return path


def measure(mode: str, length_m: float, cfg: dict, seed: int, model: Path) -> dict:
    """One fresh child process: ``mode`` "agent" (simulator + agent) or "simulator" (alone)."""
    w, h = cfg["image_size"]
    out = subprocess.run([sys.executable, "-c", _CHILD, mode, str(length_m), str(w), str(h), str(cfg["vibration_fs_hz"]),
                          cfg["path"], str(seed), str(model), str(SAMPLES),
                          str(cfg["simulator_stream_m"] if mode == "simulator" else 0.0)], capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(f"agent_memory child ({mode}, {length_m:g} m) failed: {out.stderr.strip().splitlines()[-1:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def run(quick: bool, seed: int) -> dict:
    cfg = QUICK if quick else FULL
    modes = ("agent",) if quick else ("agent", "simulator")
    res = {"image_size": "x".join(map(str, cfg["image_size"])), "vibration_fs_hz": cfg["vibration_fs_hz"],
           "path": cfg["path"]}
    with tempfile.TemporaryDirectory(prefix="tortoise-agent-memory-") as tmp:
        model = train_supervisor(Path(tmp), cfg["vibration_fs_hz"], cfg["supervisor_m"], seed)
        for mode in modes:
            for L in cfg["lengths_m"][::-1]:  # the longest first: the one that matters most
                r = measure(mode, L, cfg, seed, model)
                key = f"{mode}_{L:g}m"
                print(f"agent_memory: {key}: {json.dumps(r)}", file=sys.stderr, flush=True)
                res[f"peak_rss_mb_{key}"] = round(r["peak_rss_mb"], 1)
                res[f"rss_after_build_mb_{key}"] = r["rss_after_build_mb"]
                res[f"frames_{key}"] = r["frames"]
                res[f"cpu_s_{key}"] = r["cpu_s"]
                res[f"rss_mb_along_{key}"] = [row["rss_mb"] for row in r["trace"]]
                if mode == "agent":
                    last = r["trace"][-1]
                    res[f"retrains_{key}"] = r["retrains"]
                    res[f"accepted_patches_{key}"] = r["accepted_patches"]
                    res[f"largest_memory_mb_{key}"] = r["largest_memory_mb"]
                    res[f"memory_mb_along_{key}"] = [row["memory_mb"] for row in r["trace"]]
                    for name in ("memory_patches", "buffer_samples", "slip_samples", "pending_windows", "pending_cells"):
                        res[f"{name}_end_{key}"] = last[name]
    short, long_ = (f"{L:g}m" for L in cfg["lengths_m"])
    for mode in modes:
        res[f"ratio_{mode}"] = round(res[f"peak_rss_mb_{mode}_{long_}"] / res[f"peak_rss_mb_{mode}_{short}"], 3)
    for L in (short, long_) if "simulator" in modes else ():
        res[f"agent_over_simulator_mb_{L}"] = round(res[f"peak_rss_mb_agent_{L}"] - res[f"peak_rss_mb_simulator_{L}"], 1)
    res["within_10_percent"] = res["ratio_agent"] <= 1.10
    return res
