"""``tortoise log``: inspect and validate traverse logs."""

from __future__ import annotations

import json
import sys
from collections import Counter

import numpy as np
from tqdm import tqdm

from replay.log.reader import TraverseLog

NAME = "log"
HELP = "inspect (info) or fully validate (check) a traverse log"
DESCRIPTION = (
    "info: summarise a log (duration, sensors, frames, terrains, provenance) from its manifest "
    "and tables. check: read every row, sample, frame and label image, reporting the first problem "
    "with the file, line and field."
)


def add_arguments(parser):
    sub = parser.add_subparsers(dest="log_command", metavar="ACTION", required=True)
    for name, help_text in (("info", "summarise a log"), ("check", "read and validate everything in a log")):
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.add_argument("logs", nargs="+", metavar="LOG", help="traverse log folder(s)")
        p.add_argument("--json", action="store_true", help="print one JSON object (a list for several logs) on stdout")


def summarise(log: TraverseLog) -> dict:
    gt = log.ground_truth()
    out = {
        "path": str(log.path),
        "duration_s": log.duration_s,
        "vibration": {"fs_hz": log.vibration_fs_hz, "channels": list(log.vibration_channels),
                      "n_samples": log.n_vibration_samples},
        "frames": len(log.frames),
        "stereo_pairs": log.is_stereo,
        "labelled_frames": sum(1 for r in log.frames if r.labels),
        "camera": {"width_px": log.camera.width_px, "height_px": log.camera.height_px},
        "terrain_names": log.terrain_names,
        "ground_truth": gt is not None,
        "provenance": log.manifest.get("provenance", {}),
    }
    if gt is not None and gt["t_s"].size:
        counts = np.bincount(gt["terrain"], minlength=len(log.terrain_names))
        out["terrain_fraction_under_wheel"] = {n: float(c / counts.sum()) for n, c in zip(log.terrain_names, counts)}
        out["path_length_m"] = float(np.hypot(np.diff(gt["x_m"]), np.diff(gt["y_m"])).sum())
        out["mean_slip"] = float(gt["slip"].mean())
    return out


def check(log: TraverseLog) -> dict:
    counts = Counter()
    for e in tqdm(log.events(), desc=f"checking {log.path.name}", unit=" events", disable=None, file=sys.stderr):
        counts[type(e).__name__] += 1
    for r in log.frames:
        log.labels(r.index)
    log.ground_truth()
    log.terrain_map()
    return {"path": str(log.path), "ok": True, "events": dict(counts)}


def run(args) -> int:
    results = []
    for path in args.logs:
        log = TraverseLog.open(path)
        results.append(summarise(log) if args.log_command == "info" else check(log))
    if args.json:
        print(json.dumps(results[0] if len(results) == 1 else results, indent=2))
        return 0
    for r in results:
        if args.log_command == "check":
            print(f"{r['path']}: ok ({', '.join(f'{v} {k}' for k, v in sorted(r['events'].items()))})")
            continue
        print(f"{r['path']}")
        print(f"  duration      {r['duration_s']:.1f} s, vibration {r['vibration']['fs_hz']:g} Hz x "
              f"{len(r['vibration']['channels'])} channel(s)")
        print(f"  frames        {r['frames']} ({r['labelled_frames']} labelled), "
              f"{r['camera']['width_px']}x{r['camera']['height_px']}{' stereo pairs' if r['stereo_pairs'] else ''}")
        print(f"  terrains      {', '.join(r['terrain_names'])}")
        if "terrain_fraction_under_wheel" in r:
            fr = ", ".join(f"{k} {v:.0%}" for k, v in r["terrain_fraction_under_wheel"].items())
            print(f"  under wheel   {fr}; path {r['path_length_m']:.1f} m, mean slip {r['mean_slip']:.2f}")
        src = r["provenance"].get("source")
        if src:
            print(f"  provenance    {src}" + (f", seed {r['provenance']['seed']}" if "seed" in r["provenance"] else ""))
    return 0
