"""Shared tiny simulated logs (built once per test session; a few seconds each)."""

from __future__ import annotations

import numpy as np
import pytest

from replay.sim import simulate_traverse

TINY = dict(length_m=1.2, terrains=["sand", "rock"], lighting="sun", image_size=(96, 72), frame_period_s=4.0,
            vibration_fs_hz=22050.0)


@pytest.fixture(scope="session")
def tiny_logs(tmp_path_factory):
    """Two logs with seed 7 (to compare bytes) and one with seed 8."""
    root = tmp_path_factory.mktemp("sim")
    a = simulate_traverse(root / "a", seed=7, **TINY)
    b = simulate_traverse(root / "b", seed=7, **TINY)
    c = simulate_traverse(root / "c", seed=8, **TINY)
    return a, b, c


@pytest.fixture(scope="session")
def small_scene():
    """A small world with all three terrains, its lighting bakes and renderers (no files)."""
    from replay.sim.camera import camera_response
    from replay.sim.lighting import lighting_preset, shade_world
    from replay.sim.render import Renderer, make_camera
    from replay.sim.textures import albedo_grid, material_library
    from replay.sim.world import make_world

    rng = np.random.default_rng(11)
    world = make_world(6.0, ["sand", "rock", "grass"], rng, ahead_m=12.0, half_width_m=8.0)
    albedo = albedo_grid(world.class_map, world.resolution_m, rng)
    camera = make_camera(160, 120)
    renderers = {}
    for name in ("overcast", "sun"):
        light = lighting_preset(name)
        irr = shade_world(world.height_m, world.normals(), world.resolution_m, light)
        # the fixed camera: these tests look at the world and the light, not at the camera's loops
        renderers[name] = Renderer(world, albedo, irr, material_library(), light, camera, cast_stride=1, max_range_m=12.0,
                                   response=camera_response("fixed"))
    return world, camera, renderers


@pytest.fixture(scope="session")
def tiny_pair_logs(tmp_path_factory):
    """Two curved-path, stereo-pair logs with seed 5 (to compare bytes and to stream)."""
    root = tmp_path_factory.mktemp("sim_pair")
    kw = dict(TINY, path="curved", stereo="pair", camera="auto", seed=5)
    return simulate_traverse(root / "a", **kw), simulate_traverse(root / "b", **kw)
