"""Replay speed: a simulated traverse through the whole agent, against its real duration.

Everything a replay does is included: reading the log (FLAC, CSV, PNG), pose tracking, the
vibration supervisor, perception, features, the patch memory, retraining whenever new labelled
patches arrived (at most once per frame) and classifying every patch of every frame, plus
writing the run folder. The figure is the real-time factor: the log's duration over the
replay's CPU time (one core: OpenCV, BLAS and LIBSVM single-threaded), with the split by stage.

Side by side in the same process, two straightforward implementations on the same frames: the
patch memory it replaces, a Python dict of per-patch lists of observations stored patch by patch
(``_DictMemory``), timed on the frames' store calls; and OpenCV's PNG reader (``cv2.imread``, then
BGR to RGB) against the log reader's own decoder (:func:`replay.log.png_decode.decode_png`) on the
frames' colour and depth files, the bytes already in memory for both (medians per frame).

Full mode simulates a 35 m traverse (``tortoise simulate --length-m 35``, 640x480) into a
temporary folder first (not timed); quick mode a 3 m one at 160x120.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import numpy as np

NAME = "replay"
DESCRIPTION = "tortoise replay of a simulated traverse (35 m, 640x480): real-time factor and per-stage split"


class _DictMemory:
    """The straightforward memory: {patch id: [observation dicts]}, filled patch by patch."""

    def __init__(self, pixels_per_observation=8, range_step_m=0.5, max_obs=16, seed=0):
        self.patches = {}
        self.k = pixels_per_observation
        self.step = range_step_m
        self.max_obs = max_obs
        self.rng = np.random.default_rng(seed)

    def store(self, keys, range_m, patch_index, pixel_features, geometry):
        flat = patch_index.reshape(-1)
        width = patch_index.shape[1]
        for p, key in enumerate(keys):
            obs = self.patches.setdefault(int(key), [])
            if obs and (abs(obs[-1]["range_m"] - range_m[p]) < self.step or len(obs) >= self.max_obs):
                continue
            pixels = np.flatnonzero(flat == p)
            pick = self.rng.choice(pixels, min(self.k, pixels.size), replace=False)
            obs.append({"range_m": float(range_m[p]), "geometry": geometry[p].copy(),
                        "pixels": {m: f[pick // width, pick % width].copy() for m, f in pixel_features.items()}})


def run(quick: bool, seed: int) -> dict:
    import cv2
    from threadpoolctl import threadpool_limits

    from agent.config import AgentConfig
    from classifiers.vibration import VibrationClassifier
    from replay.log.reader import TraverseLog
    from replay.runs.runner import ReplaySettings, replay_log
    from replay.runs.folder import RunFolder
    from replay.sim import simulate_traverse

    cv2.setNumThreads(1)
    length, size = (3.0, (160, 120)) if quick else (35.0, (640, 480))
    with tempfile.TemporaryDirectory(prefix="tortoise-bench-replay-") as tmp:
        tmp = Path(tmp)
        log_path = simulate_traverse(tmp / "log", length_m=length, terrains=["sand", "rock", "grass"], seed=seed,
                                     image_size=size)
        sup_log = simulate_traverse(tmp / "sup", length_m=min(length, 9.0), terrains=["grass", "rock", "sand"],
                                    seed=seed + 1, image_size=(64, 48))
        from replay.cli import main

        import contextlib
        import io

        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
            main(["vibration", "train", str(sup_log), "--out", str(tmp / "vib.model")])
        log = TraverseLog.open(log_path)
        sup = VibrationClassifier.load(tmp / "vib.model")
        settings = ReplaySettings(log=str(log_path), vibration_model=str(tmp / "vib.model"),
                                  config=AgentConfig(seed=seed))
        with threadpool_limits(1):
            load0 = os.getloadavg()[0]  # CPU time still grows on a loaded machine (caches, memory bandwidth)
            c0, w0 = time.process_time(), time.perf_counter()
            replay_log(log, sup, settings, tmp / "run")
            cpu, wall = time.process_time() - c0, time.perf_counter() - w0
            load1 = os.getloadavg()[0]
        import json

        timing = json.loads((tmp / "run" / "timing.json").read_text())
        summary = RunFolder(tmp / "run").summary

        # the straightforward memory, side by side on the same frames' patches (stores only)
        from agent.perception import camera_ray_planes, frame_patches
        from classifiers.visual import pixel_features
        from memory.patch_memory import PatchMemory, cell_keys

        traj = RunFolder(tmp / "run").trajectory()
        rays = camera_ray_planes(log.camera)
        n_sub = min(len(log.frames), 10 if quick else 40)
        frames = []
        from agent.rover import T_world_body_from_pose

        for r in range(n_sub):
            rec = log.frames[r * (len(log.frames) // n_sub)]
            fr = log.frame(rec.index)
            row = int(np.flatnonzero(traj["frame"] == rec.index)[0])
            T = T_world_body_from_pose(*(traj[k][row] for k in ("x_m", "y_m", "z_m", "roll_rad", "pitch_rad",
                                                                 "yaw_rad")))
            fp = frame_patches(fr.depth_m, log.camera, T, 0.2, rays)
            frames.append((rec.index, fr.t, fp, pixel_features(fr.colour_rgb, ["colour", "texture"])))
        fast_mem, slow_mem = PatchMemory(seed=seed), _DictMemory(seed=seed)
        c0 = time.process_time()
        for i, t, fp, pix in frames:
            fast_mem.store(i, t, fp.cells, fp.range_m, fp.patch_index, pix, {"geometry": fp.geometry})
        fast_store = (time.process_time() - c0) / len(frames)
        c0 = time.process_time()
        for i, t, fp, pix in frames:
            slow_mem.store(cell_keys(fp.cells), fp.range_m, fp.patch_index, pix, fp.geometry)
        slow_store = (time.process_time() - c0) / len(frames)
        png = _png_side_by_side(log, list(log.frames)[:: max(1, len(log.frames) // n_sub)][:n_sub])
    n = summary["frames"]
    return {
        "traverse": f"{length:g} m, {size[0]}x{size[1]}, {n} frames, {log.duration_s:.0f} s of driving",
        "replay_cpu_s": cpu,
        "replay_wall_s": wall,
        "load_average_1min": [round(load0, 2), round(load1, 2)],  # at the replay's start and end
        "real_time_factor_cpu_x": log.duration_s / cpu,
        "cpu_per_frame_ms": 1000 * cpu / n,
        "stage_cpu_s": timing["stage_cpu_s"],
        "frame_stage_cpu_s": timing["agent_frame_stage_cpu_s"],
        "retrains": summary["retrains"],
        "retrain_cpu_s": timing["retrain_cpu_s"],
        "frames_with_model": summary["frames_with_model"],
        "labelled_patches": summary["labelled_patches"],
        "memory_store_ms": 1000 * fast_store,
        "baseline_dict_memory_store_ms": 1000 * slow_store,
        "memory_store_speedup_x": slow_store / fast_store,
        **png,
    }


def _png_side_by_side(log, records) -> dict:
    """Per-frame medians of decoding a frame's colour and depth PNGs: the log reader's decoder
    against ``cv2.imdecode`` (+ BGR to RGB for colour), the file bytes read beforehand for both."""
    import cv2

    from replay.log.png_decode import decode_png

    shape = (log.camera.height_px, log.camera.width_px)
    files = [((log.path / r.colour).read_bytes(), (log.path / r.depth).read_bytes()) for r in records if r.depth]
    fast, slow = [], []
    for colour, depth in files:
        c0 = time.process_time()
        a = decode_png(colour, "rgb8", shape), decode_png(depth, "gray16", shape)
        fast.append(time.process_time() - c0)
        c0 = time.process_time()
        bgr = cv2.imdecode(np.frombuffer(colour, np.uint8), cv2.IMREAD_COLOR)
        b = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), cv2.imdecode(np.frombuffer(depth, np.uint8), cv2.IMREAD_UNCHANGED)
        slow.append(time.process_time() - c0)
        if a[0] is None or not (np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])):
            raise RuntimeError("the log reader's PNG decoder and OpenCV disagree on a bench frame")
    if not files:
        return {}
    f, s = float(np.median(fast)), float(np.median(slow))
    return {"png_decode_ms": 1000 * f, "baseline_opencv_png_decode_ms": 1000 * s, "png_decode_speedup_x": s / f}
