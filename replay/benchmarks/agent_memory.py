"""Benchmark: the agent's memory does not grow with distance (peak RSS at 100 m and at 1 km, no log written).

Issue 11's memory figure. For each length two fresh child processes run side by side, joined by
a pipe: the *simulator* process builds a ``SimulatedTraverse`` and writes every event of
``SimulatedTraverse.events()`` to its stdout in the binary event-stream format
(``replay.event_stream``: batched, no pickle; the events are those the written log would give,
and nothing is written to disk); the *agent* process reads them from its stdin and feeds them to
a learning ``TerrainAgent`` (default ``AgentConfig``: labelling and retraining as ``tortoise
replay`` does), popping the patch verdicts every frame as a recorder or a live rover would. The
agent process never imports the simulator: it holds what a rover's agent would hold, and the
simulator is only its event source, like a live rover or a log.

The figure is the agent process's peak resident memory at the two lengths; the simulator
process's peak is reported next to it. The peak is the process's ``VmHWM`` (``/proc/self/status``,
the high-water mark of its own address space): ``resource.getrusage(RUSAGE_SELF).ru_maxrss`` of
a child started by ``subprocess`` is at least the parent's peak at the start (Linux keeps the
larger of the two across ``exec``), and this parent has just trained a vibration model; it is
reported as well (``ru_maxrss_mb``), with the parent's own peak. Every ``1/SAMPLES`` of the
stream each process records its resident memory now (``/proc/self/statm``, and split into
anonymous and file-backed pages, ``RssAnon``/``RssFile``); the agent process also records its
bounded stores: patch memory bytes and patches, training-buffer samples, slip samples, pending
vibration windows and cells.

The children use glibc's default malloc (no ``MALLOC_*`` settings, no ``replay.allocator``), as
a library user's loop has it. Numba's compiler leaves tens of MB resident in the process that
compiled, so which process compiles what must be the same at both lengths (docs/agent.md,
Memory): by default (``numba_cache`` "warm") one cache per role (simulator, agent) is filled by
an unmeasured run of the shortest length first, and every measured child loads its kernels from
it; the agent calls :meth:`~agent.terrain_agent.TerrainAgent.warm_up` before the stream, as a
rover would before it drives, so that the kernels of every class count are ready (a traverse
that first labels its third terrain after 200 m would otherwise compile them then, and only the
longer run would carry that). Each agent reports how many kernels were compiled during its
stream (``kernels_compiled_during_stream``: new entries in its cache; 0 is the point). "cold"
gives every child an empty cache of its own (all compile); "shared" uses numba's usual place.
The simulator alone is not measured separately: its process is the simulator alone, over the
whole length.

The supervisor is a ``VibrationClassifier`` trained first, in the parent, on a separate short
simulated traverse (another seed and terrain order) at the same vibration rate, with the
settings ``tortoise vibration train`` would use. Full mode: 100 m and 1000 m, straight path,
64x48 images, 8 kHz vibration (the rover's nominal 3 cm/s and 2 s frame period: the 1 km is
~17,000 frames and ~2.6 M events; at 640x480 and 44.1 kHz it would take many hours). Quick mode
(a smoke run, used by a test): 0.5 m and 1 m, 32x24, 8 kHz, numba's shared cache; its figures
show the structure, not the bound.
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import tempfile
from pathlib import Path

NAME = "agent_memory"
DESCRIPTION = ("peak RSS of a learning agent fed a 100 m and a 1 km traverse streamed from a simulator process "
               "over a pipe, no log written (quick: 0.5 m / 1 m, tiny images)")

SAMPLES = 8  # growth samples along each stream
# numba_cache "cold": every child compiles its kernels into its own empty cache (NUMBA_CACHE_DIR);
# "warm": one empty cache per role for the run, filled by an unmeasured warm-up run of the shortest
# length, so every measured child loads its kernels (any it compiles anew counts against it);
# "shared": numba's usual place, the modules' __pycache__, warm or not as earlier runs left it
# warm_up: the agent calls TerrainAgent.warm_up() before the stream, as a rover would before it
# drives (every class count's kernels ready: none compiled or loaded mid-traverse)
FULL = {"lengths_m": (100.0, 1000.0), "image_size": (64, 48), "vibration_fs_hz": 8000.0, "path": "straight",
        "supervisor_m": 12.0, "numba_cache": "warm", "warm_up": True}
QUICK = {"lengths_m": (0.5, 1.0), "image_size": (32, 24), "vibration_fs_hz": 8000.0, "path": "straight",
         "supervisor_m": 1.0, "numba_cache": "shared", "warm_up": True}  # quick: fast (compiling in every child takes ~10 s)

_COMMON = r"""
import json, os, resource, sys, time

def rss_now_mb():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * resource.getpagesize() / 2**20

def peak_mb():  # this process's own high-water mark since exec (VmHWM; ru_maxrss carries the parent's, below)
    with open("/proc/self/status") as f:
        return next(int(ln.split()[1]) for ln in f if ln.startswith("VmHWM:")) / 1024.0

def ru_maxrss_mb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0

def kinds_mb():  # resident now, by kind: anonymous (heap, arrays) and file-backed (libraries' code and data)
    with open("/proc/self/status") as f:
        d = {k: int(v.split()[0]) / 1024.0 for k, v in (ln.split(":", 1) for ln in f) if k in ("RssAnon", "RssFile")}
    return {"anon_mb": round(d.get("RssAnon", 0.0), 1), "file_mb": round(d.get("RssFile", 0.0), 1)}

def huge_pages_mb():  # transparent huge pages mapped now (they make resident whole 2 MB spans)
    with open("/proc/self/smaps_rollup") as f:
        d = {k: int(v.split()[0]) / 1024.0 for k, v in (ln.split(":", 1) for ln in f if ":" in ln and " kB" in ln)}
    return {"anon_huge_mb": round(d.get("AnonHugePages", 0.0), 1), "file_huge_mb": round(d.get("FilePmdMapped", 0.0), 1)}

def compiled_kernels():  # compiled specialisations in numba's cache (NUMBA_CACHE_DIR); None when not set
    root = os.environ.get("NUMBA_CACHE_DIR")
    if not root:
        return None
    return sum(1 for d, _, files in os.walk(root) for f in files if f.endswith(".nbc"))

def row(frames):
    return {"frame": frames, "rss_mb": round(rss_now_mb(), 1), "peak_rss_mb": round(peak_mb(), 1), **kinds_mb()}
"""

# the event source: builds the traverse, writes its events to stdout (fd 1), its figures to a file
_SIMULATOR = _COMMON + r"""
length, w, h, fs, path, seed = float(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4]), \
    sys.argv[5], int(sys.argv[6])
samples, result_path = int(sys.argv[7]), sys.argv[8]
pipe = os.fdopen(os.dup(1), "wb")
os.dup2(2, 1)  # a stray print goes to stderr, not into the event stream
t0, c0 = time.perf_counter(), time.process_time()
from agent.events import StereoFrame
from replay.event_stream import EventWriter
from replay.sim import SimulatedTraverse

sim = SimulatedTraverse(length_m=length, terrains=["sand", "rock", "grass"], seed=seed, path=path,
                        image_size=(w, h), vibration_fs_hz=fs)
build_s, rss_build = time.perf_counter() - t0, peak_mb()
n_frames = int(sim.frame_times_s.size)
header = {"source": "SimulatedTraverse", "length_m": length, "seed": seed, "n_frames": n_frames,
          "rover": sim.rover.to_dict(), "camera": sim.camera.to_dict(), "terrain_names": list(sim.terrain_names)}
every = max(1, n_frames // samples)
trace, frames = [], 0
with EventWriter(pipe, header) as writer:
    for e in sim.events():
        writer.write(e)
        if isinstance(e, StereoFrame):
            frames += 1
            if frames % every == 0:
                trace.append(row(frames))
pipe.close()
trace.append(dict(row(frames), **huge_pages_mb()))
out = {"build_s": round(build_s, 1), "rss_after_build_mb": round(rss_build, 1), "frames": frames,
       "events": writer.n_events, "peak_rss_mb": peak_mb(), "ru_maxrss_mb": ru_maxrss_mb(), "wall_s": round(time.perf_counter() - t0, 1),
       "cpu_s": round(time.process_time() - c0, 1), "trace": trace}
with open(result_path, "w") as f:
    f.write(json.dumps(out))
"""

# the product: reads the events from stdin into a learning agent; prints its figures as JSON
_AGENT = _COMMON + r"""
model, samples, warm_up = sys.argv[1], int(sys.argv[2]), sys.argv[3] == "1"
t0, c0 = time.perf_counter(), time.process_time()
from agent.config import AgentConfig
from agent.events import StereoFrame
from agent.rover import CameraModel, RoverGeometry
from agent.terrain_agent import TerrainAgent
from classifiers.vibration import VibrationClassifier
from replay.event_stream import EventReader

reader = EventReader(sys.stdin.buffer, "the simulator process's pipe")
hd = reader.header
agent = TerrainAgent(RoverGeometry.from_dict(hd["rover"]), CameraModel.from_dict(hd["camera"]), hd["terrain_names"],
                     VibrationClassifier.load(model), AgentConfig())
warm_up_cpu_s = round(agent.warm_up()["cpu_s"], 2) if warm_up else None  # every class count's kernels, before the stream
compiled_before = compiled_kernels()
rss_start = peak_mb()
every = max(1, int(hd["n_frames"]) // samples)
trace, frames, accepted, mem_max = [], 0, 0, 0
def sample():
    trace.append({**row(frames), "memory_mb": round(agent.memory.nbytes() / 2**20, 2), "memory_patches": agent.memory.n_patches,
                  "buffer_samples": len(agent.buffer), "slip_samples": len(agent.slip.samples_),
                  "pending_windows": len(agent._windows), "pending_cells": len(agent._cells),
                  "retrains": agent.n_retrains})
for e in reader:
    pred = agent.observe(e)
    if pred is not None:
        accepted += sum(lab.accepted for lab in agent.pop_labels())
        mem_max = max(mem_max, agent.memory.nbytes())
    if isinstance(e, StereoFrame):
        frames += 1
        if frames % every == 0:
            sample()
sample()
trace[-1].update(huge_pages_mb())
out = {"rss_after_start_mb": round(rss_start, 1), "warm_up_cpu_s": warm_up_cpu_s,
       "kernels_compiled_during_stream": None if compiled_before is None else compiled_kernels() - compiled_before, "frames": frames, "events": reader.n_events,
       "peak_rss_mb": peak_mb(), "ru_maxrss_mb": ru_maxrss_mb(), "wall_s": round(time.perf_counter() - t0, 1),
       "cpu_s": round(time.process_time() - c0, 1), "trace": trace,
       "retrains": agent.n_retrains, "accepted_patches": accepted,
       "labelled_per_class": dict(zip(agent.classes, (int(v) for v in agent.n_labelled))),
       "largest_memory_mb": round(mem_max / 2**20, 2), "vibration_windows": agent.n_windows}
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


def _last_line(path: Path) -> str:
    lines = [ln for ln in path.read_text(errors="replace").splitlines() if ln.strip()]
    return lines[-1] if lines else "(no message)"


def _child_env(numba_cache: str, cache_dir: Path) -> dict:
    """The children's environment: the parent's, with numba's cache at ``cache_dir`` for "cold"
    (an empty cache of the child's own: it compiles) and "warm" (one cache per role for the
    run, filled by a warm-up run first: every measured child loads its kernels). Numba's
    compiler keeps ~100 MB resident in the process that compiles, so a child that finds its
    kernels compiled by an earlier child would look ~100 MB smaller than one that compiles."""
    if numba_cache not in ("cold", "warm", "shared"):
        raise ValueError(f"numba_cache must be 'cold', 'warm' or 'shared'; got {numba_cache!r}")
    env = dict(os.environ)
    if numba_cache != "shared":
        cache_dir.mkdir(exist_ok=numba_cache == "warm")
        env["NUMBA_CACHE_DIR"] = str(cache_dir)
    return env


def measure(length_m: float, cfg: dict, seed: int, model: Path, tmp: Path, tag: str | None = None) -> tuple[dict, dict]:
    """One length: a simulator process piping its events into an agent process; (agent, simulator) figures."""
    w, h = cfg["image_size"]
    tag = tag or f"{length_m:g}m"
    sim_result, sim_err, agent_err = tmp / f"simulator_{tag}.json", tmp / f"simulator_{tag}.err", tmp / f"agent_{tag}.err"
    env = {who: _child_env(cfg["numba_cache"], tmp / (f"numba_cache_{who}" if cfg["numba_cache"] == "warm" else
                                                      f"numba_cache_{who}_{tag}")) for who in ("simulator", "agent")}
    with open(sim_err, "w") as se, open(agent_err, "w") as ae:
        sim = subprocess.Popen([sys.executable, "-c", _SIMULATOR, str(length_m), str(w), str(h),
                                str(cfg["vibration_fs_hz"]), cfg["path"], str(seed), str(SAMPLES), str(sim_result)],
                               stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=se, env=env["simulator"])
        try:
            agent = subprocess.Popen([sys.executable, "-c", _AGENT, str(model), str(SAMPLES), str(int(cfg["warm_up"]))],
                                     stdin=sim.stdout, stdout=subprocess.PIPE, stderr=ae, text=True, env=env["agent"])
        finally:
            sim.stdout.close()  # the agent holds the read end now: it sees the end if the simulator dies
        out, _ = agent.communicate()
        sim.wait()
    failed = [f"{who} process failed ({_last_line(err)})" for who, p, err in
              (("simulator", sim, sim_err), ("agent", agent, agent_err)) if p.returncode != 0]
    if failed:
        raise RuntimeError(f"agent_memory, {tag}: {'; '.join(failed)}")
    return json.loads(out.strip().splitlines()[-1]), json.loads(sim_result.read_text())


def run(quick: bool, seed: int) -> dict:
    cfg = QUICK if quick else FULL
    res = {"image_size": "x".join(map(str, cfg["image_size"])), "vibration_fs_hz": cfg["vibration_fs_hz"],
           "path": cfg["path"], "layout": "simulator process | pipe | agent process", "numba_cache": cfg["numba_cache"],
           "agent_warm_up": bool(cfg["warm_up"])}
    with tempfile.TemporaryDirectory(prefix="tortoise-agent-memory-") as tmp:
        model = train_supervisor(Path(tmp), cfg["vibration_fs_hz"], cfg["supervisor_m"], seed)
        res["parent_ru_maxrss_mb"] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, 1)
        if cfg["numba_cache"] == "warm":  # fill the run's cache: the shortest length once, not measured
            a, _ = measure(min(cfg["lengths_m"]), cfg, seed, model, Path(tmp), tag="warm-up")
            res["warm_up_peak_rss_mb_agent"] = round(a["peak_rss_mb"], 1)
        for L in cfg["lengths_m"][::-1]:  # the longest first: the one that matters most
            a, s = measure(L, cfg, seed, model, Path(tmp))
            key = f"{L:g}m"
            for who, r in (("agent", a), ("simulator", s)):
                print(f"agent_memory: {who}_{key}: {json.dumps(r)}", file=sys.stderr, flush=True)
                k = f"{who}_{key}"
                res[f"peak_rss_mb_{k}"] = round(r["peak_rss_mb"], 1)
                res[f"ru_maxrss_mb_{k}"] = round(r["ru_maxrss_mb"], 1)
                res[f"frames_{k}"] = r["frames"]
                res[f"events_{k}"] = r["events"]
                res[f"cpu_s_{k}"] = r["cpu_s"]
                res[f"wall_s_{k}"] = r["wall_s"]
                res[f"rss_mb_along_{k}"] = [row["rss_mb"] for row in r["trace"]]
                res[f"anon_mb_along_{k}"] = [row["anon_mb"] for row in r["trace"]]
                res[f"file_mb_along_{k}"] = [row["file_mb"] for row in r["trace"]]
                res[f"huge_pages_mb_end_{k}"] = r["trace"][-1]["anon_huge_mb"] + r["trace"][-1]["file_huge_mb"]
            res[f"rss_after_build_mb_simulator_{key}"] = s["rss_after_build_mb"]
            res[f"rss_after_start_mb_agent_{key}"] = a["rss_after_start_mb"]
            res[f"warm_up_cpu_s_agent_{key}"] = a["warm_up_cpu_s"]
            res[f"kernels_compiled_during_stream_agent_{key}"] = a["kernels_compiled_during_stream"]
            k = f"agent_{key}"
            res[f"retrains_{k}"] = a["retrains"]
            res[f"accepted_patches_{k}"] = a["accepted_patches"]
            res[f"largest_memory_mb_{k}"] = a["largest_memory_mb"]
            res[f"memory_mb_along_{k}"] = [row["memory_mb"] for row in a["trace"]]
            last = a["trace"][-1]
            for name in ("memory_patches", "buffer_samples", "slip_samples", "pending_windows", "pending_cells"):
                res[f"{name}_end_{k}"] = last[name]
    short, long_ = (f"{L:g}m" for L in cfg["lengths_m"])
    for who in ("agent", "simulator"):
        res[f"ratio_{who}"] = round(res[f"peak_rss_mb_{who}_{long_}"] / res[f"peak_rss_mb_{who}_{short}"], 3)
    res["within_10_percent"] = res["ratio_agent"] <= 1.10
    return res
