"""One simulated traverse, end to end: world -> motion -> sensors -> a log on disk, or events.

``SimulatedTraverse`` builds the world for the path and drives the rover along it; then either
``write`` streams the log through ``replay.log.writer.LogWriter`` in time order, block by block
(vibration in ``block_s`` spans, the stereo frames that fall in each span), or ``events`` yields
the agent's sensor events (``agent.events``) directly, without touching the disk, equal field for
field to what ``TraverseLog(path).events()`` reads back from the written log of the same arguments
(the values pass through the same text, FLAC and PNG quantisation, in memory). Each pass renders
afresh from the seed, so passes are identical and can be repeated. ``simulate_traverse`` is the
one-call form that writes a log. Every random draw comes from one of a fixed list of child streams
of ``np.random.SeedSequence(seed)``, so the same arguments give byte-identical files, and the
manifest's provenance records everything needed to regenerate the log.
"""

from __future__ import annotations

import math

import sys
import time
from pathlib import Path

import numpy as np

from agent.rover import TORTOISE, RoverGeometry
from replay.sim.camera import camera_response
from replay.sim.lighting import Lighting, lighting_preset, shade_world
from replay.sim.motion import position_fixes, simulate_motion, telemetry
from replay.sim.path import make_path
from replay.sim.rangenoise import RangeNoise, corrupt_depth
from replay.sim.render import Renderer, make_camera
from replay.sim.fields import FieldSource
from replay.sim.textures import albedo_window, material_library
from replay.sim.vibration import VibrationSynth
from replay.sim.world import TERRAIN_NAMES, World, WorldSpec

__all__ = ["SIM_VERSION", "simulate_traverse", "SimulatedTraverse", "STREAMS", "STEREO_MODES"]

SIM_VERSION = "1.1.0"
STEREO_MODES = ("depth", "pair")
STEREO_BASELINE_M = 0.09  # the paper's Videre stereo head
WINDOW_M = 8.0
"""Path length per rendering window: a traverse longer than this is rendered window by window (the
world built for the stretch of path and the 21 m the camera sees beyond it, then dropped), so
memory stays bounded on any length; a shorter one is built whole."""
STREAMS = ("world", "albedo", "textures", "motion", "telemetry", "fixes", "vibration", "render", "range", "path")
"""Child streams of ``SeedSequence(seed)``, in spawn order. Never reorder (that would change every
log); "textures" is reserved (the detail textures are a fixed material library); "path" draws the
heading of gentle and curved paths (a straight path draws nothing)."""


def _check_args(length_m, terrains, image_size, frame_period_s, speed_m_s, vibration_fs_hz, path="straight",
                stereo="depth"):
    from replay.sim.path import PATH_KINDS

    if path not in PATH_KINDS:
        raise ValueError(f"path (--path) must be one of {', '.join(PATH_KINDS)}; got {path!r}")
    if stereo not in STEREO_MODES:
        raise ValueError(f"stereo (--stereo) must be one of {', '.join(STEREO_MODES)}; got {stereo!r}")
    if not (math.isfinite(float(length_m)) and 0.5 <= float(length_m) <= 1000.0):
        raise ValueError(f"length_m must be between 0.5 and 1000 m; got {length_m}")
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


_TELEMETRY_BLOCK_ROWS = 4096  # telemetry rows round-tripped at a time while streaming


def _text_roundtrip(values, fmt: str) -> np.ndarray:
    """``values`` as written to a log CSV with ``fmt`` and parsed back (what the reader yields)."""
    return np.array([float(fmt % v) for v in np.asarray(values, dtype=np.float64).ravel()]).reshape(np.shape(values))


def _flac_roundtrip(samples: np.ndarray, scale: float) -> np.ndarray:
    """Samples as written by ``LogWriter.write_vibration`` (24-bit FLAC) and read back as float32."""
    y = np.clip(np.asarray(samples, dtype=np.float64) / scale, -1.0, 1.0 - 2.0**-23)
    return (np.rint(y * 2.0**23) / 2.0**23).astype(np.float32) * np.float32(scale)


def _depth_roundtrip(depth_m: np.ndarray) -> np.ndarray:
    """z-depth as written to a 16-bit millimetre PNG and read back (NaN = no range)."""
    d = np.asarray(depth_m, dtype=np.float64)
    mm = np.where(np.isfinite(d) & (d > 0), np.round(d * 1000.0), 0).astype(np.uint16)
    return np.where(mm > 0, mm.astype(np.float32) * np.float32(0.001), np.float32(np.nan))


class SimulatedTraverse:
    """One simulated traverse (world, motion, sensors), to write as a log or to stream as events.

    Building it makes the world, the path and the whole trajectory with its telemetry, fixes and
    ground truth (seconds); the frames and the vibration are made during each pass (``write``,
    ``events``), from the seed, so every pass gives the same data. Arguments as for
    ``simulate_traverse``; ``stereo``: "depth" (colour + simulated stereo z-depth, the default) or
    "pair" (the right camera is rendered too and the log holds rectified pairs, whose depth
    comes from OpenCV SGBM, ``agent.stereo``, when read).
    """

    def __init__(self, *, length_m: float, terrains, lighting: str | Lighting = "sun", seed: int = 0,
                 path: str = "straight", camera="auto", stereo: str = "depth", image_size=(640, 480),
                 frame_period_s: float = 2.0, speed_m_s: float = 0.03, vibration_fs_hz: float = 44100.0,
                 telemetry_hz: float = 25.0, cast_stride: int | None = None, block_s: float = 10.0,
                 rover: RoverGeometry = TORTOISE, extra_provenance: dict | None = None,
                 window_m: float = WINDOW_M):
        from agent.stereo import sgbm_params

        terrains, (width, height) = _check_args(length_m, terrains, image_size, frame_period_s, speed_m_s,
                                                vibration_fs_hz, path, stereo)
        light = lighting_preset(lighting) if isinstance(lighting, str) else lighting
        self.seed = seed = int(seed)
        self.rover = rover
        self.stereo_mode = stereo
        self.vibration_fs_hz = float(vibration_fs_hz)
        self.telemetry_hz = float(telemetry_hz)
        self.frame_period_s = float(frame_period_s)
        self.block_s = float(block_s)
        self.terrain_names = list(TERRAIN_NAMES)
        rngs = self._streams()
        self.timings = {"world_s": 0.0, "render_s": 0.0, "vibration_s": 0.0, "writing_s": 0.0}
        self.cast_stride = stride = int(cast_stride) if cast_stride else (2 if width >= 320 else 1)

        t0 = time.perf_counter()
        planned = make_path(path, float(length_m), rngs["path"])
        self.spec = spec = WorldSpec(float(length_m), terrains, rngs["world"], path=planned)
        self._albedo_fields = FieldSource(int(rngs["albedo"].integers(2**62)), spec.res)
        self.light = light
        self.window_m = float(window_m)
        self.windowed = float(length_m) > self.window_m
        self.world = None if self.windowed else spec.build()
        self.response = response = camera_response(camera)
        cam = make_camera(width, height)
        if stereo == "pair":
            from dataclasses import replace

            cam = replace(cam, baseline_m=STEREO_BASELINE_M)
        self.camera = cam
        # the disparity search scales with the focal length (128 px at 640 px wide: down to 0.37 m)
        n_disp = int(max(16, 16 * round(128 * width / 640 / 16)))
        self.stereo_params = sgbm_params({"numDisparities": n_disp}) if stereo == "pair" else None
        self._noise_seed = int(rngs["render"].integers(2**31))
        self._renderer = None
        self.trajectory = traj = simulate_motion(self.world if self.world is not None else spec, rover,
                                                 float(length_m), float(speed_m_s), rngs["motion"], telemetry_hz)
        self._telemetry = telemetry(traj, len(rover.wheel_names), rngs["telemetry"])
        self._fixes = position_fixes(traj, rngs["fixes"])
        synth = VibrationSynth(vibration_fs_hz, traj, rngs["vibration"], rover.wheel_radius_m)
        self.range_noise = range_params = RangeNoise()
        self._low_texture = 1.0 + 0.8 * (1.0 - min(light.sun_irradiance, 1.0))  # flat light: less stereo texture
        self.timings["world_s"] = time.perf_counter() - t0

        self.duration_s = duration = traj.duration_s
        self.n_vibration_samples = n_vib = int(round(duration * vibration_fs_hz))
        self.frame_times_s = np.arange(0.0, duration + 1e-9, frame_period_s)
        terrain_fraction = {TERRAIN_NAMES[k]: float(np.mean(traj.terrain == k)) for k in range(len(TERRAIN_NAMES))}
        self.provenance = {
            "source": "tortoise simulate",
            "simulator_version": SIM_VERSION,
            "seed": seed,
            "parameters": {
                "length_m": float(length_m), "terrains": list(terrains), "path": planned.to_dict(),
                "lighting": light.to_dict(), "camera_response": response.to_dict(), "stereo": stereo,
                "image_size": [width, height], "frame_period_s": float(frame_period_s), "speed_m_s": float(speed_m_s),
                "vibration_fs_hz": float(vibration_fs_hz), "telemetry_hz": float(telemetry_hz), "cast_stride": stride,
                "block_s": float(block_s), "range_noise": range_params.to_dict(),
                "world": {"resolution_m": spec.res, "origin_xy_m": [c * spec.res for c in spec.full_box()[:2]],
                          "shape": list(spec.full_box()[:1:-1]), "segments": [list(s) for s in spec.segments],
                          "window_m": self.window_m if self.windowed else None},
                "vibration": {"mode_hz": [round(float(f), 3) for f in synth.mode_hz], "gain": synth.gain},
            },
            "summary": {"duration_s": duration, "n_frames": int(self.frame_times_s.size), "n_vibration_samples": n_vib,
                        "terrain_fraction": terrain_fraction},
        }
        if extra_provenance:
            self.provenance.update(extra_provenance)

    def _streams(self) -> dict:
        return dict(zip(STREAMS, (np.random.default_rng(s) for s in np.random.SeedSequence(self.seed).spawn(len(STREAMS)))))

    # -- one pass: fresh random streams and camera state, so every pass is the same ---------------
    def _pass(self):
        rngs = self._streams()
        rngs["render"].integers(2**31)  # the renderer's noise seed, drawn once at construction
        self._renderer = None
        self._window = None
        self._terrain = None
        synth = VibrationSynth(self.vibration_fs_hz, self.trajectory, rngs["vibration"], self.rover.wheel_radius_m)
        return rngs, synth

    def _vibration_blocks(self, synth):
        """(start sample, samples) in ``block_s`` blocks, as the log's FLAC is written."""
        block_n = max(int(round(self.block_s * self.vibration_fs_hz)), 1)
        done = 0
        while done < self.n_vibration_samples:
            n = min(block_n, self.n_vibration_samples - done)
            ta = time.perf_counter()
            samples = synth.block(n)
            self.timings["vibration_s"] += time.perf_counter() - ta
            yield done, samples
            done += n

    def _frames(self, rngs):
        """(index, t_s, left RGB, depth or right RGB, labels, true z-depth) for every frame, in order."""
        traj, cam = self.trajectory, self.camera
        for index, t_f in enumerate(self.frame_times_s):
            t_f = float(t_f)
            ta = time.perf_counter()
            T = traj.T_world_body(t_f)
            self._renderer_at(float(np.interp(t_f, traj.t_s, traj.s_m)))
            frame = self._renderer.render(T, rngs["render"], t_f)
            if self.stereo_mode == "pair":
                second = self._renderer.render_right(T, rngs["render"]).colour_rgb
            else:
                second = corrupt_depth(frame.depth_m, frame.labels, cam.fx_px, rngs["range"], self.range_noise,
                                       self._low_texture)
            self.timings["render_s"] += time.perf_counter() - ta
            yield index, t_f, frame.colour_rgb, second, frame.labels, frame.depth_m

    def _build_renderer(self, world: World) -> Renderer:
        light = self.light
        albedo = albedo_window(world, self._albedo_fields)
        irradiance = shade_world(world.height_m, world.normals(), world.resolution_m, light)
        return Renderer(world, albedo, irradiance, material_library(), light, self.camera, cast_stride=self.cast_stride,
                        noise_seed=self._noise_seed, response=self.response)

    def window_box(self, k: int):
        """Cells (col0, row0, cols, rows) of rendering window ``k``: the body's path from k x window_m
        to (k + 1) x window_m, 6 m behind it and 24 m beyond (the camera sees 20 m; the rest is
        margin for cast shadows), within the whole world's bounding box."""
        spec = self.spec
        a, b = k * self.window_m, (k + 1) * self.window_m
        c0, r0, cols, rows = spec.strip_box(max(a - 6.0, -spec.behind_m), min(b + 24.0, spec.length_m + spec.ahead_m))
        fc0, fr0, fcols, frows = spec.full_box()
        c1, r1 = min(c0 + cols, fc0 + fcols), min(r0 + rows, fr0 + frows)
        c0, r0 = max(c0, fc0), max(r0, fr0)
        return c0, r0, c1 - c0, r1 - r0

    def _renderer_at(self, s_m: float) -> None:
        """Make the renderer for the window holding the body at arc length ``s_m`` (the camera's
        exposure state carries over from window to window)."""
        if not self.windowed:
            if self._renderer is None:
                self._renderer = self._build_renderer(self.world)
                self._window = 0
            return
        k = max(int(np.floor(s_m / self.window_m)), 0)
        if self._window == k:
            return
        ta = time.perf_counter()
        exposure = self._renderer.exposure if self._renderer is not None else None
        self._renderer = None  # free the previous window first
        world = self.spec.build(self.window_box(k))
        self._renderer = self._build_renderer(world)
        if exposure is not None:
            self._renderer.exposure = exposure
        self._window = k
        self.timings["world_s"] += time.perf_counter() - ta
        self.timings["render_s"] -= time.perf_counter() - ta  # counted as world building, not rendering
        if self._terrain is not None:
            self._terrain.add(world)

    # -- writing ------------------------------------------------------------------------------------
    def write(self, out_dir, *, overwrite: bool = False, progress: bool = False) -> Path:
        """Write the traverse as a log folder at ``out_dir`` (atomically); return its path."""
        from tqdm import tqdm

        from replay.log.writer import LogWriter, check_destination

        out_dir = Path(out_dir)
        check_destination(out_dir, overwrite)
        rngs, synth = self._pass()
        tm, traj, tel, fixes, world = self.timings, self.trajectory, self._telemetry, self._fixes, self.world
        fs = self.vibration_fs_hz
        with LogWriter(out_dir, rover=self.rover, camera=self.camera, terrain_names=TERRAIN_NAMES, vibration_fs_hz=fs,
                       vibration_channels=("mic",), vibration_scale=1.0, telemetry_hz=self.telemetry_hz,
                       frame_period_s=self.frame_period_s, provenance=self.provenance, stereo=self.stereo_params,
                       overwrite=overwrite) as w:
            t1 = time.perf_counter()
            w.write_telemetry(tel["t_s"], tel["pitch_rad"], tel["roll_rad"], tel["yaw_rate_rad_s"], tel["omega_rad_s"])
            w.write_fixes(fixes["t_s"], fixes["xyz_m"], fixes["sigma_m"])
            w.write_ground_truth(
                traj.t_s, np.column_stack([traj.x_m, traj.y_m, traj.z_m]),
                np.column_stack([traj.roll_rad, traj.pitch_rad, traj.yaw_rad]), traj.speed_m_s, traj.slip,
                traj.slope_deg, traj.terrain,
            )
            if world is not None:
                w.write_terrain_map(world.class_map, world.height_m, world.origin_xy_m, world.resolution_m)
            self._terrain = _TerrainAssembly(self.spec) if self.windowed else None
            tm["writing_s"] += time.perf_counter() - t1

            frames = self._frames(rngs)
            pending = next(frames, None)
            bar = tqdm(total=round(self.duration_s, 1), unit="s", desc=f"simulate {out_dir.name}",
                       disable=None if progress else True, file=sys.stderr,
                       bar_format="{l_bar}{bar}| {n:.0f}/{total:.0f} s simulated [{elapsed}<{remaining}]")
            with bar:
                blocks = self._vibration_blocks(synth)
                while True:
                    block = next(blocks, None)
                    if block is not None:
                        start, samples = block
                        tb = time.perf_counter()
                        w.write_vibration(samples)
                        tm["writing_s"] += time.perf_counter() - tb
                        end = start + samples.shape[0]
                        t_block_end = end / fs if end < self.n_vibration_samples else np.inf
                    else:
                        end, t_block_end = self.n_vibration_samples, np.inf
                    while pending is not None and pending[1] < t_block_end:
                        index, t_f, left, second, labels, _ = pending
                        tb = time.perf_counter()
                        if self.stereo_mode == "pair":
                            w.write_stereo_pair(index, t_f, left, second, labels=labels)
                        else:
                            w.write_frame(index, t_f, left, second, labels=labels)
                        tm["writing_s"] += time.perf_counter() - tb
                        pending = next(frames, None)
                    bar.update(round(min(end / fs, self.duration_s) - bar.n, 3))
                    if block is None and pending is None:
                        break
            t1 = time.perf_counter()
            if self._terrain is not None:  # assembled from the rendering windows
                tmap = self._terrain
                w.write_terrain_map(tmap.class_map, tmap.height_m, tmap.origin_xy_m, self.spec.res)
                self._terrain = None
        tm["writing_s"] += time.perf_counter() - t1  # manifest + atomic rename
        return out_dir

    # -- streaming ----------------------------------------------------------------------------------
    def events(self, vibration_chunk_s: float = 1.0, on_labels=None, on_truth=None):
        """The traverse's sensor events in time order, as ``TraverseLog(path).events(vibration_chunk_s)``
        would read them from the written log, without writing it.

        ``on_labels(index, labels)``, if given, is called with each frame's per-pixel class image
        (uint8, 255 = sky) just before the frame is yielded; ``on_truth(index, depth_m)`` with its
        true z-depth (float32, NaN = sky), for measuring the stereo range.
        """
        import heapq

        from agent.events import HeadingRate, PositionFix, StereoFrame, Tilt, VibrationChunk, WheelEncoders

        if vibration_chunk_s <= 0:
            raise ValueError(f"vibration_chunk_s must be positive; got {vibration_chunk_s}")
        fs = self.vibration_fs_hz
        rngs, synth = self._pass()
        self._terrain = None
        tel, fixes = self._telemetry, self._fixes

        def telemetry_events():
            # round-tripped a block of rows at a time: the whole path's at once held ~0.15 GB per km
            # (the parsed copies and, while parsing, a Python float per value)
            for b in range(0, tel["t_s"].shape[0], _TELEMETRY_BLOCK_ROWS):
                rows = slice(b, b + _TELEMETRY_BLOCK_ROWS)
                t = _text_roundtrip(tel["t_s"][rows], "%.6f")
                cols = [_text_roundtrip(tel[k][rows], "%.9g") for k in ("pitch_rad", "roll_rad", "yaw_rate_rad_s")]
                omega = _text_roundtrip(tel["omega_rad_s"][rows], "%.9g")
                for i in range(t.size):
                    ti = float(t[i])
                    yield Tilt(t=ti, pitch_rad=float(cols[0][i]), roll_rad=float(cols[1][i]))
                    yield HeadingRate(t=ti, yaw_rate_rad_s=float(cols[2][i]))
                    yield WheelEncoders(t=ti, omega_rad_s=tuple(float(v) for v in omega[i]))

        def fix_events():
            t = _text_roundtrip(fixes["t_s"], "%.6f")
            xyz = _text_roundtrip(fixes["xyz_m"], "%.9g")
            sigma = _text_roundtrip(fixes["sigma_m"], "%.9g")
            for i in range(t.size):
                yield PositionFix(t=float(t[i]), x_m=float(xyz[i, 0]), y_m=float(xyz[i, 1]), z_m=float(xyz[i, 2]),
                                  sigma_m=float(sigma[i]))

        def vibration_events():
            n_chunk = max(int(round(vibration_chunk_s * fs)), 1)
            buf, i = [], 0
            held = 0
            for _, samples in self._vibration_blocks(synth):
                buf.append(_flac_roundtrip(samples, 1.0).reshape(-1, 1))
                held += samples.shape[0]
                while held >= n_chunk:
                    data = np.concatenate(buf) if len(buf) > 1 else buf[0]
                    yield VibrationChunk(t=i / fs, fs_hz=fs, samples=data[:n_chunk], channels=("mic",))
                    i += n_chunk
                    buf, held = [data[n_chunk:]], held - n_chunk
            if held:
                yield VibrationChunk(t=i / fs, fs_hz=fs, samples=np.concatenate(buf), channels=("mic",))

        def frame_events():
            from agent.stereo import depth_from_rectified_pair

            for index, t_f, left, second, labels, true_depth in self._frames(rngs):
                if self.stereo_mode == "pair":
                    depth = depth_from_rectified_pair(left, second, self.camera.fx_px, self.camera.baseline_m,
                                                      self.stereo_params)
                else:
                    depth = _depth_roundtrip(second)
                if on_labels is not None:
                    on_labels(index, labels)
                if on_truth is not None:
                    on_truth(index, true_depth)
                yield StereoFrame(t=float(f"{t_f:.6f}"), index=index, colour_rgb=left, depth_m=depth)

        def keyed(priority, events):
            for seq, e in enumerate(events):
                yield (e.t, priority, seq, e)

        streams = [keyed(0, telemetry_events()), keyed(1, fix_events()), keyed(2, vibration_events()),
                   keyed(3, frame_events())]
        for _, _, _, e in heapq.merge(*streams):
            yield e

    # -- ground truth, as the log reader returns it ---------------------------------------------------
    def ground_truth(self) -> dict:
        """Ground-truth columns as ``TraverseLog.ground_truth()`` returns them from the written log."""
        from replay.log.writer import GROUND_TRUTH_COLUMNS

        tr = self.trajectory
        raw = [tr.t_s, tr.x_m, tr.y_m, tr.z_m, tr.roll_rad, tr.pitch_rad, tr.yaw_rad, tr.speed_m_s, tr.slip,
               tr.slope_deg]
        out = {name: _text_roundtrip(col, "%.6f" if name == "t_s" else "%.9g") for name, col in zip(GROUND_TRUTH_COLUMNS, raw)}
        out["terrain"] = np.asarray(tr.terrain).astype(int)
        for a in out.values():
            a.setflags(write=False)
        return out

    def terrain_map(self) -> dict:
        """The ground-truth class map and heightmap, as ``TraverseLog.terrain_map()`` returns them."""
        if not self.windowed:
            w = self.world
            return {"class_map": w.class_map.astype(np.uint8), "height_m": w.height_m.astype(np.float32),
                    "origin_xy_m": np.asarray(w.origin_xy_m, dtype=np.float64), "resolution_m": float(w.resolution_m)}
        # built window by window (the ground only), as the log's map is assembled from the windows
        tmap = _TerrainAssembly(self.spec)
        for k in range(int(np.floor(float(self.trajectory.s_m[-1]) / self.window_m)) + 1):
            tmap.add(self.spec.build(self.window_box(k)))
        return {"class_map": tmap.class_map, "height_m": tmap.height_m,
                "origin_xy_m": np.asarray(tmap.origin_xy_m, dtype=np.float64), "resolution_m": float(self.spec.res)}

    @property
    def manifest(self) -> dict:
        """The manifest the written log would carry (vibration length included)."""
        from replay.log.manifest import manifest_dict

        return manifest_dict(rover=self.rover, camera=self.camera, terrain_names=TERRAIN_NAMES,
                             vibration_fs_hz=self.vibration_fs_hz, vibration_channels=("mic",), vibration_scale=1.0,
                             telemetry_hz=self.telemetry_hz, frame_period_s=self.frame_period_s,
                             provenance=self.provenance, n_vibration_samples=self.n_vibration_samples,
                             stereo=self.stereo_params)


class _TerrainAssembly:
    """The whole world's class map and heightmap (5 bytes a cell), filled from the rendering windows;
    cells no window covered (corners of a curved path's bounding box) stay 255 / NaN."""

    def __init__(self, spec: WorldSpec):
        self.c0, self.r0, cols, rows = spec.full_box()
        self.origin_xy_m = (self.c0 * spec.res, self.r0 * spec.res)
        self.class_map = np.full((rows, cols), 255, np.uint8)
        self.height_m = np.full((rows, cols), np.nan, np.float32)
        self.res = spec.res

    def add(self, world: World) -> None:
        c = int(round(world.origin_xy_m[0] / self.res)) - self.c0
        r = int(round(world.origin_xy_m[1] / self.res)) - self.r0
        h, w = world.class_map.shape
        self.class_map[r:r + h, c:c + w] = world.class_map
        self.height_m[r:r + h, c:c + w] = world.height_m


def simulate_traverse(
    out_dir,
    *,
    length_m: float,
    terrains,
    lighting: str | Lighting = "sun",
    seed: int = 0,
    path: str = "straight",
    camera="auto",
    stereo: str = "depth",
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
    8 m; see ``replay.sim.path``). ``camera``: "auto" (auto exposure and auto white balance),
    "fixed" (the Lighting's exposure, fixed 5500 K balance) or a ``replay.sim.camera.CameraResponse``
    (each loop switchable). ``stereo``: "depth" (colour + simulated stereo depth) or "pair"
    (rectified left/right pairs; depth by SGBM on reading). ``lighting``: a preset name
    ("overcast", "hazy", "sun") or a ``Lighting``. ``timings``, if given, is filled with seconds
    spent in world building, rendering, vibration synthesis and writing.
    """
    from replay.log.writer import check_destination

    check_destination(Path(out_dir), overwrite)
    sim = SimulatedTraverse(
        length_m=length_m, terrains=terrains, lighting=lighting, seed=seed, path=path, camera=camera, stereo=stereo,
        image_size=image_size, frame_period_s=frame_period_s, speed_m_s=speed_m_s, vibration_fs_hz=vibration_fs_hz,
        telemetry_hz=telemetry_hz, cast_stride=cast_stride, block_s=block_s, rover=rover,
        extra_provenance=extra_provenance,
    )
    out = sim.write(out_dir, overwrite=overwrite, progress=progress)
    if timings is not None:
        timings.update(sim.timings)
    return out
