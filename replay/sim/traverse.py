"""One simulated traverse, end to end: world -> motion -> sensors -> a log on disk.

``simulate_traverse`` builds the world for the path, drives the rover along it, and streams the
log through ``replay.log.writer.LogWriter`` in time order, block by block (vibration in
``block_s`` spans, the stereo frames that fall in each span), so memory stays bounded however
long the traverse. Every random draw comes from one of a fixed list of child streams of
``np.random.SeedSequence(seed)``, so the same arguments give byte-identical files, and the
manifest's provenance records everything needed to regenerate the log.
"""

from __future__ import annotations

import math

import sys
import time
from pathlib import Path

import numpy as np

from agent.rover import TORTOISE, RoverGeometry
from replay.sim.lighting import Lighting, lighting_preset, shade_world
from replay.sim.motion import position_fixes, simulate_motion, telemetry
from replay.sim.path import make_path
from replay.sim.rangenoise import RangeNoise, corrupt_depth
from replay.sim.render import Renderer, make_camera
from replay.sim.textures import albedo_grid, material_library
from replay.sim.vibration import VibrationSynth
from replay.sim.world import TERRAIN_NAMES, make_world

__all__ = ["SIM_VERSION", "simulate_traverse", "STREAMS"]

SIM_VERSION = "1.0.0"
STREAMS = ("world", "albedo", "textures", "motion", "telemetry", "fixes", "vibration", "render", "range", "path")
"""Child streams of ``SeedSequence(seed)``, in spawn order. Never reorder (that would change every
log); "textures" is reserved (the detail textures are a fixed material library); "path" draws the
heading of gentle and curved paths (a straight path draws nothing)."""


def _check_args(length_m, terrains, image_size, frame_period_s, speed_m_s, vibration_fs_hz, path="straight"):
    from replay.sim.path import PATH_KINDS

    if path not in PATH_KINDS:
        raise ValueError(f"path (--path) must be one of {', '.join(PATH_KINDS)}; got {path!r}")
    if not (math.isfinite(float(length_m)) and 0.5 <= float(length_m) <= 100.0):
        raise ValueError(f"length_m must be between 0.5 and 100 m; got {length_m}")
    terrains = [t.strip() for t in (terrains.split(",") if isinstance(terrains, str) else terrains)]
    bad = [t for t in terrains if t not in TERRAIN_NAMES]
    if bad or not terrains:
        raise ValueError(f"terrains must be names from {', '.join(TERRAIN_NAMES)}; got {terrains}")
    if len(set(terrains)) != len(terrains) or len(terrains) > 3:
        raise ValueError(f"terrains must be 1-3 distinct names in path order; got {terrains}")
    w, h = (int(v) for v in image_size)
    if w < 32 or h < 24 or w > 4096 or h > 4096:
        raise ValueError(f"image_size must be (width, height) between 32x24 and 4096x4096; got {image_size}")
    checks = (
        ("frame_period_s (--frame-period-s)", frame_period_s, 0.05, 3600.0, "s"),
        ("speed_m_s (--speed-m-s)", speed_m_s, 0.001, 1.0, "m/s"),
        ("vibration_fs_hz (--vibration-hz)", vibration_fs_hz, 1000.0, 192000.0, "Hz"),
    )
    for name, value, lo, hi, unit in checks:
        if not (math.isfinite(float(value)) and lo <= float(value) <= hi):
            raise ValueError(f"{name} must be from {lo:g} to {hi:g} {unit}; got {value}")
    if float(vibration_fs_hz) != round(float(vibration_fs_hz)):
        raise ValueError(f"vibration_fs_hz (--vibration-hz) must be a whole number of Hz; got {vibration_fs_hz}")
    return terrains, (w, h)


def simulate_traverse(
    out_dir,
    *,
    length_m: float,
    terrains,
    lighting: str | Lighting = "sun",
    seed: int = 0,
    path: str = "straight",
    image_size=(640, 480),
    frame_period_s: float = 2.0,
    speed_m_s: float = 0.03,
    vibration_fs_hz: float = 44100.0,
    telemetry_hz: float = 25.0,
    cast_stride: int | None = None,
    block_s: float = 10.0,
    rover: RoverGeometry = TORTOISE,
    overwrite: bool = False,
    progress: bool = False,
    extra_provenance: dict | None = None,
    timings: dict | None = None,
) -> Path:
    """Simulate one traverse and write it as a log folder at ``out_dir``; return the path.

    ``terrains``: names (or "sand,rock") in the order the path crosses them. ``path``: "straight",
    "gentle" (a real rover's small heading changes) or "curved" (arcs turning 11-18 deg over
    8 m; see ``replay.sim.path``). ``lighting``: a
    preset name ("overcast", "hazy", "sun") or a ``Lighting``. ``timings``, if given, is filled
    with seconds spent in world building, rendering, vibration synthesis and writing.
    """
    from replay.log.writer import LogWriter, check_destination

    terrains, (width, height) = _check_args(length_m, terrains, image_size, frame_period_s, speed_m_s, vibration_fs_hz,
                                            path)
    light = lighting_preset(lighting) if isinstance(lighting, str) else lighting
    out_dir = Path(out_dir)
    check_destination(out_dir, overwrite)
    seed = int(seed)
    rngs = dict(zip(STREAMS, (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(len(STREAMS)))))
    tm = {"world_s": 0.0, "render_s": 0.0, "vibration_s": 0.0, "writing_s": 0.0}
    stride = int(cast_stride) if cast_stride else (2 if width >= 320 else 1)

    t0 = time.perf_counter()
    planned = make_path(path, float(length_m), rngs["path"])
    world = make_world(float(length_m), terrains, rngs["world"], path=planned)
    albedo = albedo_grid(world.class_map, world.resolution_m, rngs["albedo"])
    textures = material_library()
    irradiance = shade_world(world.height_m, world.normals(), world.resolution_m, light)
    camera = make_camera(width, height)
    renderer = Renderer(world, albedo, irradiance, textures, light, camera, cast_stride=stride,
                        noise_seed=int(rngs["render"].integers(2**31)))
    del albedo, irradiance
    traj = simulate_motion(world, rover, float(length_m), float(speed_m_s), rngs["motion"], telemetry_hz)
    tel = telemetry(traj, len(rover.wheel_names), rngs["telemetry"])
    fixes = position_fixes(traj, rngs["fixes"])
    synth = VibrationSynth(vibration_fs_hz, traj, rngs["vibration"], rover.wheel_radius_m)
    range_params = RangeNoise()
    low_texture = 1.0 + 0.8 * (1.0 - min(light.sun_irradiance, 1.0))  # flat light: less stereo texture
    tm["world_s"] = time.perf_counter() - t0

    duration = traj.duration_s
    n_vib = int(round(duration * vibration_fs_hz))
    frame_times = np.arange(0.0, duration + 1e-9, frame_period_s)
    terrain_fraction = {TERRAIN_NAMES[k]: float(np.mean(traj.terrain == k)) for k in range(len(TERRAIN_NAMES))}
    provenance = {
        "source": "tortoise simulate",
        "simulator_version": SIM_VERSION,
        "seed": seed,
        "parameters": {
            "length_m": float(length_m), "terrains": list(terrains), "path": planned.to_dict(),
            "lighting": light.to_dict(),
            "image_size": [width, height], "frame_period_s": float(frame_period_s), "speed_m_s": float(speed_m_s),
            "vibration_fs_hz": float(vibration_fs_hz), "telemetry_hz": float(telemetry_hz), "cast_stride": stride,
            "block_s": float(block_s), "range_noise": range_params.to_dict(),
            "world": {"resolution_m": world.resolution_m, "origin_xy_m": list(world.origin_xy_m),
                      "shape": list(world.shape), "segments": [list(s) for s in world.segments]},
            "vibration": {"mode_hz": [round(float(f), 3) for f in synth.mode_hz], "gain": synth.gain},
        },
        "summary": {"duration_s": duration, "n_frames": int(frame_times.size), "n_vibration_samples": n_vib,
                    "terrain_fraction": terrain_fraction},
    }
    if extra_provenance:
        provenance.update(extra_provenance)

    from tqdm import tqdm

    with LogWriter(out_dir, rover=rover, camera=camera, terrain_names=TERRAIN_NAMES, vibration_fs_hz=vibration_fs_hz,
                   vibration_channels=("mic",), vibration_scale=1.0, telemetry_hz=telemetry_hz,
                   frame_period_s=frame_period_s, provenance=provenance, overwrite=overwrite) as w:
        t1 = time.perf_counter()
        w.write_telemetry(tel["t_s"], tel["pitch_rad"], tel["roll_rad"], tel["yaw_rate_rad_s"], tel["omega_rad_s"])
        w.write_fixes(fixes["t_s"], fixes["xyz_m"], fixes["sigma_m"])
        w.write_ground_truth(
            traj.t_s, np.column_stack([traj.x_m, traj.y_m, traj.z_m]),
            np.column_stack([traj.roll_rad, traj.pitch_rad, traj.yaw_rad]), traj.speed_m_s, traj.slip,
            traj.slope_deg, traj.terrain,
        )
        w.write_terrain_map(world.class_map, world.height_m, world.origin_xy_m, world.resolution_m)
        tm["writing_s"] += time.perf_counter() - t1

        block_n = max(int(round(block_s * vibration_fs_hz)), 1)
        done, next_frame = 0, 0
        bar = tqdm(total=round(duration, 1), unit="s", desc=f"simulate {out_dir.name}", disable=None if progress else True,
                   file=sys.stderr, bar_format="{l_bar}{bar}| {n:.0f}/{total:.0f} s simulated [{elapsed}<{remaining}]")
        with bar:
            while done < n_vib or next_frame < frame_times.size:
                n = min(block_n, n_vib - done)
                t_block_end = (done + n) / vibration_fs_hz if done + n < n_vib else np.inf
                if n > 0:
                    ta = time.perf_counter()
                    samples = synth.block(n)
                    tb = time.perf_counter()
                    w.write_vibration(samples)
                    tm["vibration_s"] += tb - ta
                    tm["writing_s"] += time.perf_counter() - tb
                    done += n
                while next_frame < frame_times.size and frame_times[next_frame] < t_block_end:
                    t_f = float(frame_times[next_frame])
                    ta = time.perf_counter()
                    frame = renderer.render(traj.T_world_body(t_f), rngs["render"])
                    depth = corrupt_depth(frame.depth_m, frame.labels, camera.fx_px, rngs["range"], range_params, low_texture)
                    tb = time.perf_counter()
                    w.write_frame(next_frame, t_f, frame.colour_rgb, depth, labels=frame.labels)
                    tm["render_s"] += tb - ta
                    tm["writing_s"] += time.perf_counter() - tb
                    next_frame += 1
                bar.update(round(min(done / vibration_fs_hz, duration) - bar.n, 3))
        t1 = time.perf_counter()
    tm["writing_s"] += time.perf_counter() - t1  # manifest + atomic rename
    if timings is not None:
        timings.update(tm)
    return out_dir
