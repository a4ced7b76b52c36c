"""``tortoise simulate``: write simulated Wingaersheek-style traverse logs.

One log::

    tortoise simulate --length-m 20 --terrains sand,rock,grass --lighting sun --seed 0 --out DIR

The paper's series (six logs over three days, DIR/day1_a ... DIR/day3_b)::

    tortoise simulate --preset wingaersheek --seed 0 --out DIR
"""

from __future__ import annotations

import json
from pathlib import Path

NAME = "simulate"
HELP = "simulate Wingaersheek-style rover traverses and write them as logs"
DESCRIPTION = (
    "Simulate rover traverses (straight, gently wandering or curved paths) over sand, rock outcrops and beach grass (44.1 kHz vibration, "
    "stereo colour + depth with labels, tilt, wheel encoders, position fixes, slip) and write them in "
    "the traverse log format. Either --preset (a series of logs) or --length-m/--terrains (one log)."
)


def add_arguments(parser):
    parser.add_argument("--out", required=True, help="output folder (one log, or one sub-folder per log for --preset)")
    parser.add_argument("--preset", choices=["wingaersheek"], help="write a named series of logs instead of one")
    parser.add_argument("--length-m", type=float, default=20.0, help="path length in metres (one log)")
    parser.add_argument("--terrains", default="sand,rock,grass",
                        help="comma-separated terrains in the order the path crosses them (one log)")
    parser.add_argument("--lighting", choices=["overcast", "hazy", "sun"], default="sun", help="sky (one log)")
    parser.add_argument("--path", choices=["straight", "gentle", "curved"], default=None,
                        help="path shape: straight along +x, gentle (a real rover's small heading changes) or curved "
                             "(seeded arcs turning 11-18 deg over 8 m, alternating); default straight for one log, "
                             "gentle for --preset")
    parser.add_argument("--seed", type=int, default=0, help="random seed; the same seed gives identical files")
    parser.add_argument("--length-scale", type=float, default=1.0,
                        help="shorten every path of --preset by this factor (for quick trials)")
    parser.add_argument("--image-size", default="640x480", help="camera image size WIDTHxHEIGHT")
    parser.add_argument("--camera", choices=["auto", "fixed"], default="auto",
                        help="camera processing: auto (auto exposure + grey-world auto white balance, as a real "
                             "rover camera) or fixed (the sky's nominal exposure and a fixed 5500 K balance)")
    parser.add_argument("--stereo", choices=["depth", "pair"], default="depth",
                        help="depth: colour + simulated stereo z-depth; pair: render the right camera too and write "
                             "rectified pairs (depth by OpenCV SGBM when the log is read, with its real failures)")
    parser.add_argument("--auto-exposure", choices=["on", "off"], default=None,
                        help="switch the auto exposure alone (default: as --camera says)")
    parser.add_argument("--auto-white-balance", choices=["on", "off"], default=None,
                        help="switch the auto white balance alone (default: as --camera says)")
    parser.add_argument("--frame-period-s", type=float, default=2.0, help="seconds between stereo frames")
    parser.add_argument("--speed-m-s", type=float, default=0.03, help="commanded rover speed (m/s)")
    parser.add_argument("--vibration-hz", type=float, default=44100.0, help="vibration sampling rate (Hz)")
    parser.add_argument("--overwrite", action="store_true", help="replace --out if it exists")
    parser.add_argument("--json", action="store_true", help="print a JSON summary on stdout instead of text")


def _summary(path: Path) -> dict:
    from replay.log.manifest import read_manifest

    manifest, _, _ = read_manifest(path)
    prov = manifest["provenance"]
    s = prov["summary"]
    return {
        "path": str(path),
        "length_m": prov["parameters"]["length_m"],
        "terrains": prov["parameters"]["terrains"],
        "path_kind": prov["parameters"].get("path", {}).get("kind", "straight"),
        "lighting": prov["parameters"]["lighting"]["name"],
        "camera": prov["parameters"].get("camera_response", {}).get("mode", "fixed"),
        "stereo": prov["parameters"].get("stereo", "depth"),
        "seed": prov["seed"],
        "duration_s": round(s["duration_s"], 2),
        "frames": s["n_frames"],
        "vibration_samples": s["n_vibration_samples"],
        "terrain_fraction": {k: round(v, 3) for k, v in s["terrain_fraction"].items()},
    }


def run(args) -> int:
    from replay.sim import simulate_preset, simulate_traverse
    from replay.sim.camera import camera_response
    from replay.sim.image_size import parse_image_size

    size = parse_image_size(args.image_size)
    onoff = lambda v: None if v is None else v == "on"  # noqa: E731
    response = camera_response(args.camera, auto_exposure=onoff(args.auto_exposure),
                               auto_white_balance=onoff(args.auto_white_balance))
    common = dict(image_size=size, frame_period_s=args.frame_period_s, speed_m_s=args.speed_m_s,
                  vibration_fs_hz=args.vibration_hz, overwrite=args.overwrite, progress=not args.json,
                  camera=response, stereo=args.stereo)
    out = Path(args.out)
    if args.preset:
        if args.path:
            common["path"] = args.path
        paths = simulate_preset(args.preset, out, seed=args.seed, length_scale=args.length_scale, **common)
    else:
        paths = [simulate_traverse(out, length_m=args.length_m, terrains=args.terrains, lighting=args.lighting,
                                   seed=args.seed, path=args.path or "straight", **common)]
    rows = [_summary(p) for p in paths]
    if args.json:
        print(json.dumps({"logs": rows}, indent=2))
        return 0
    print(f"wrote {len(rows)} log{'s' if len(rows) != 1 else ''}:")
    for r in rows:
        fr = ", ".join(f"{k} {100 * v:.0f}%" for k, v in r["terrain_fraction"].items() if v > 0)
        print(f"  {r['path']}: {r['length_m']:.1f} m {r['path_kind']}, {r['lighting']}, camera {r['camera']}, {r['duration_s']:.0f} s, "
              f"{r['frames']} frames, {r['vibration_samples']} vibration samples; under the wheel: {fr}")
    return 0
