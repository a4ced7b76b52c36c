"""Wingaersheek-style traverse simulator: the embedded default data for every command and test.

Function API (documented in ``docs/simulator.md``)::

    from replay.sim import simulate_traverse, simulate_preset
    path = simulate_traverse("out/log", length_m=1.5, terrains=["sand", "rock"], lighting="sun",
                             seed=0, image_size=(160, 120))
    paths = simulate_preset("wingaersheek", "out/series", seed=0)
    sim = SimulatedTraverse(length_m=1000, terrains=["sand", "rock", "grass"], seed=0, path="curved")
    for event in sim.events():      # agent.events, as TraverseLog(path).events() would read them
        ...

Modules, one job each: ``fields`` (smooth random fields, position-addressed), ``path`` (straight,
gentle or curved centre lines), ``world`` (heightmap + terrain map, whole or any window),
``camera`` (auto exposure, auto white balance),
``textures`` (albedo and detail), ``lighting`` (sky/sun, shadows), ``render`` (ray-cast colour,
depth, labels), ``rangenoise`` (stereo noise, outliers, holes), ``slip`` (slip-vs-slope laws),
``motion`` (pose on the ground, speed control, tilt/encoder/heading/fix sensors), ``vibration``
(44.1 kHz synthesis), ``traverse`` (one log), ``presets`` (the six-log Wingaersheek series),
``figures`` (the pictures in the docs), ``calibration`` (hand-trained classifier across days),
``stereo_check`` (SGBM on rendered pairs against the true range).
"""

from replay.sim.presets import PRESETS, simulate_preset
from replay.sim.traverse import SIM_VERSION, SimulatedTraverse, simulate_traverse
from replay.sim.world import TERRAIN_NAMES

__all__ = ["simulate_traverse", "SimulatedTraverse", "simulate_preset", "PRESETS", "SIM_VERSION", "TERRAIN_NAMES"]
