"""Helpers shared by the replay tests (pytest loads this file before the tests below it)."""

import numpy as np

from agent.rover import TORTOISE, CameraModel
from replay.log.writer import LogWriter

CAM = CameraModel(width_px=32, height_px=24, fx_px=30.0, fy_px=30.0, cx_px=16.0, cy_px=12.0)
FS = 2000.0


def write_log(path, seed=0, duration_s=4.0, fs=FS, n_frames=2, fail_after=False, overwrite=False):
    """A small synthetic log; returns what was written so tests can compare."""
    rng = np.random.default_rng(seed)
    vib = rng.uniform(-0.4, 0.4, size=(int(duration_s * fs), 2))
    t = np.arange(0.0, duration_s, 0.04)
    tele = rng.normal(size=(len(t), 3)) * 0.1
    omega = 0.3 + 0.01 * rng.normal(size=(len(t), 4))
    fix_t = np.arange(0.0, duration_s, 1.0)
    fix_xyz = rng.normal(size=(len(fix_t), 3))
    frames = []
    with LogWriter(path, rover=TORTOISE, camera=CAM, terrain_names=["sand", "rock", "grass"],
                   vibration_fs_hz=fs, vibration_channels=("ax", "az"), vibration_scale=2.0,
                   provenance={"source": "test", "seed": seed}, overwrite=overwrite) as w:
        w.write_vibration(vib[: len(vib) // 2])
        w.write_vibration(vib[len(vib) // 2:])
        w.write_telemetry(t, tele[:, 0], tele[:, 1], tele[:, 2], omega)
        w.write_fixes(fix_t, fix_xyz, np.full(len(fix_t), 0.05))
        for i in range(n_frames):
            colour = rng.integers(0, 256, size=(24, 32, 3), dtype=np.uint8)
            depth = rng.uniform(0.5, 8.0, size=(24, 32))
            depth[0, :5] = np.nan
            labels = rng.integers(0, 3, size=(24, 32)).astype(np.uint8)
            labels[0, 0] = 255
            w.write_frame(i, 2.0 * i, colour, depth, labels)
            frames.append((colour, depth, labels))
        w.write_ground_truth(t, np.zeros((len(t), 3)), np.zeros((len(t), 3)), np.full(len(t), 0.03),
                             np.full(len(t), 0.1), np.zeros(len(t)), (t > 2).astype(int))
        w.write_terrain_map(np.ones((4, 5)), np.zeros((4, 5)), (0.0, -1.0), 0.2)
        if fail_after:
            raise RuntimeError("simulated crash")
    return {"vib": vib, "t": t, "tele": tele, "omega": omega, "fix_t": fix_t, "fix_xyz": fix_xyz, "frames": frames}
