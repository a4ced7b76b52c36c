"""Named series of traverses; ``wingaersheek`` is the self-supervised paper's experiment.

Six data sets over three days, two per day (Sec. III.B-C): nearly straight paths of 10-35 m (with
the small heading changes of a real rover, ``path="gentle"``), each over
two or three terrains in its own order, no two alike; the sky is overcast on day 1, in direct sun
on day 2 and hazy on day 3, and it shifts a little between the two runs of a day. Each log's seed
is derived from the series seed, so the series is reproducible as a whole.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from classifiers.atomic_files import atomic_path

from replay.sim.lighting import lighting_preset, vary_lighting

__all__ = ["PRESETS", "simulate_preset"]

PRESETS = {
    "wingaersheek": [
        # (name, length_m, terrains in path order, day, sky)
        ("day1_a", 24.0, ("sand", "rock", "grass"), 1, "overcast"),
        ("day1_b", 14.0, ("grass", "sand"), 1, "overcast"),
        ("day2_a", 30.0, ("rock", "sand", "grass"), 2, "sun"),
        ("day2_b", 12.0, ("sand", "rock"), 2, "sun"),
        ("day3_a", 18.0, ("grass", "rock", "sand"), 3, "hazy"),
        ("day3_b", 26.0, ("sand", "grass", "rock"), 3, "hazy"),
    ],
}


SERIES_FILE = "series.json"


def series_request(name, seed, length_scale, image_size, kwargs) -> dict:
    """What determines a series' logs, as JSON (objects such as camera responses by their repr),
    with the simulator's version: logs of an older simulator are not taken for this request's."""
    from replay.sim.traverse import SIM_VERSION

    kwargs = dict(kwargs)
    kwargs.setdefault("path", "gentle")
    return json.loads(json.dumps({"simulator_version": SIM_VERSION, "preset": name, "seed": int(seed),
                                  "length_scale": float(length_scale),
                                  "image_size": [int(v) for v in image_size],
                                  "simulate": {k: v for k, v in sorted(kwargs.items())}}, default=repr))


def same_series_request(out_dir, request: dict) -> bool:
    """Whether ``out_dir`` was written by exactly this series request (its ``series.json``)."""
    out_dir = Path(out_dir)
    try:
        return json.loads((out_dir / SERIES_FILE).read_text()) == request
    except (OSError, ValueError):
        return False


def simulate_preset(name: str, out_dir, seed: int = 0, *, length_scale: float = 1.0, image_size=(640, 480),
                    overwrite: bool = False, progress: bool = False, logs=None, **kwargs) -> list[Path]:
    """Write every log of preset ``name`` under ``out_dir`` (one sub-folder each); return their paths.

    ``length_scale`` shortens every path (e.g. 0.08 for tests); ``logs`` (names) writes only those
    logs of the series, each exactly as the whole series would have it (same seed, same light), so
    a series can be simulated in parallel, one log per worker; other keyword arguments go to
    ``simulate_traverse`` (frame_period_s, speed_m_s, vibration_fs_hz, ...).

    An interrupted series resumes: run the same request again (without ``overwrite``) and the
    complete logs are kept, the missing ones simulated; ``out_dir/series.json`` records the
    request, and a different request on an existing folder is refused.
    """
    from replay.sim.traverse import simulate_traverse

    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; expected one of {', '.join(PRESETS)}")
    if not (0.01 <= length_scale <= 1.0):
        raise ValueError(f"length_scale must be in [0.01, 1]; got {length_scale}")
    out_dir = Path(out_dir)
    kwargs.setdefault("path", "gentle")  # a real rover driving "straight" wanders by a few degrees
    request = series_request(name, seed, length_scale, image_size, kwargs)
    resume = False
    if out_dir.exists() and not overwrite:
        resume = same_series_request(out_dir, request)
        if not resume:
            raise FileExistsError(f"{out_dir}: already exists and was not written by this series request "
                                  f"({SERIES_FILE} differs or is missing); pass overwrite=True / --overwrite to replace it")
    out_dir.mkdir(parents=True, exist_ok=True)
    with atomic_path(out_dir / SERIES_FILE) as tmp:
        tmp.write_text(json.dumps(request, indent=1, sort_keys=True) + "\n")
    series = PRESETS[name]
    if logs is not None:
        unknown = sorted(set(logs) - {row[0] for row in series})
        if unknown:
            raise ValueError(f"logs {unknown} are not in preset {name!r} ({', '.join(row[0] for row in series)})")
    children = np.random.SeedSequence(int(seed)).spawn(len(series) + 3)
    day_rng = {d: np.random.default_rng(children[len(series) + d - 1]) for d in (1, 2, 3)}
    day_light = {}
    paths = []
    for i, (log_name, length_m, terrains, day, sky) in enumerate(series):
        if day not in day_light:
            day_light[day] = vary_lighting(lighting_preset(sky), day_rng[day], amount=1.0)
        light = vary_lighting(day_light[day], np.random.default_rng(children[i].spawn(1)[0]), amount=0.25)
        log_seed = int(children[i].generate_state(1)[0])
        if logs is not None and log_name not in logs:
            continue
        if resume and (out_dir / log_name / "manifest.json").is_file():
            paths.append(out_dir / log_name)  # complete: logs are renamed into place only when whole
            continue
        paths.append(simulate_traverse(
            out_dir / log_name, length_m=max(length_m * length_scale, 0.5), terrains=list(terrains), lighting=light,
            seed=log_seed, image_size=image_size, overwrite=overwrite, progress=progress,
            extra_provenance={"preset": {"name": name, "seed": int(seed), "log": log_name, "day": day, "sky": sky,
                                         "length_scale": float(length_scale)}},
            **kwargs,
        ))
    return paths
