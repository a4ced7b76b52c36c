"""Tiny simulated inputs shared by the agent and run-folder tests (built once per session).

A 3 m traverse over rock then sand (``replay``, 96 x 72 images, a frame every 4 s, 22.05 kHz
vibration) is replayed; a 2 m one over sand then rock (``supervisor``, another seed) trains the
vibration model, as the paper trains the supervisor on other data sets than the one tested.
The camera sees the ground from about 1 m ahead, so the first terrain must be longer than that
to be remembered before the wheel reaches it.
"""

from __future__ import annotations

import fcntl

SIM = dict(image_size=(96, 72), frame_period_s=4.0, vibration_fs_hz=22050.0)
THRESHOLD = 0.7  # the tiny supervisor (65 windows) is rarely 0.95 sure


def agent_inputs(tmp_path_factory) -> dict:
    from replay.cli import main
    from replay.sim import simulate_traverse

    root = tmp_path_factory.getbasetemp() / "agent-inputs"
    root.mkdir(exist_ok=True)
    with open(root / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        paths = {"replay": root / "replay", "supervisor": root / "supervisor", "vib": root / "vib.model"}
        if not paths["replay"].exists():
            simulate_traverse(paths["replay"], length_m=3.0, terrains=["rock", "sand"], seed=3, **SIM)
        if not paths["supervisor"].exists():
            simulate_traverse(paths["supervisor"], length_m=2.0, terrains=["sand", "rock"], seed=2, **SIM)
        if not paths["vib"].exists():
            assert main(["vibration", "train", str(paths["supervisor"]), "--out", str(paths["vib"])]) == 0
    return paths
