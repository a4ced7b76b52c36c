"""How well OpenCV SGBM recovers range from the simulator's rendered stereo pairs (``stereo="pair"``).

The same measures as ``docs/stereo.md`` on the Middlebury pair, against the renderer's true
z-depth, on the ground pixels (sky excluded) of every frame of a simulated traverse::

    python -m replay.sim.stereo_check --length-m 3 --lighting sun --seed 0 [--json]

- coverage: fraction of ground pixels (closer than ``max_range_m``) that got a disparity;
- bad1 / bad2: fraction of covered pixels whose disparity is off by > 1 / > 2 px;
- mean / median absolute disparity error (px), and median relative range error, over covered pixels;
- the same per terrain and per range band, so the matcher's real failures show where they are:
  texture-less sand, shadows, occluding edges of rock.

The disparity of the truth is ``fx * B / z``; nothing is simulated about the matcher itself.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

__all__ = ["stereo_pair_error"]

_BANDS_M = ((0.0, 3.0), (3.0, 6.0), (6.0, 12.0))


def _stats(d_true, d_est):
    covered = np.isfinite(d_est)
    n = d_true.size
    if n == 0:
        return {"pixels": 0}
    err = np.abs(d_est[covered] - d_true[covered])
    out = {"pixels": int(n), "coverage": float(covered.mean())}
    if err.size:
        z_t = 1.0 / d_true[covered]
        z_e = 1.0 / d_est[covered]
        out.update({"bad1_covered": float(np.mean(err > 1)), "bad2_covered": float(np.mean(err > 2)),
                    "mean_abs_px": float(err.mean()), "median_abs_px": float(np.median(err)),
                    "median_rel_range_error": float(np.median(np.abs(z_e - z_t) / z_t))})
    return out


def stereo_pair_error(sim, max_range_m: float = 12.0) -> dict:
    """Measures over every frame of ``sim`` (a ``SimulatedTraverse`` made with ``stereo="pair"``)."""
    from agent.events import StereoFrame

    if sim.stereo_mode != "pair":
        raise ValueError("stereo_pair_error needs a SimulatedTraverse made with stereo='pair'")
    fb = sim.camera.fx_px * sim.camera.baseline_m
    truth, labels = {}, {}
    d_t, d_e, cls, z_all = [], [], [], []
    for e in sim.events(vibration_chunk_s=60.0, on_labels=labels.__setitem__, on_truth=truth.__setitem__):
        if not isinstance(e, StereoFrame):
            continue
        z_true = truth.pop(e.index)
        lab = labels.pop(e.index)
        ground = (lab != 255) & np.isfinite(z_true) & (z_true < max_range_m)
        d_t.append(fb / z_true[ground])
        with np.errstate(divide="ignore", invalid="ignore"):
            d_e.append(np.where(np.isfinite(e.depth_m[ground]), fb / e.depth_m[ground], np.nan))
        cls.append(lab[ground])
        z_all.append(z_true[ground])
    d_t, d_e, cls, z_all = (np.concatenate(a) for a in (d_t, d_e, cls, z_all))
    out = {"frames": int(len(sim.frame_times_s)), "image_size": [sim.camera.width_px, sim.camera.height_px],
           "fx_px": sim.camera.fx_px, "baseline_m": sim.camera.baseline_m,
           "lighting": sim.provenance["parameters"]["lighting"]["name"],
           "camera": sim.provenance["parameters"]["camera_response"]["mode"],
           "all": _stats(d_t, d_e),
           "by_terrain": {name: _stats(d_t[cls == k], d_e[cls == k]) for k, name in enumerate(sim.terrain_names)
                          if np.any(cls == k)},
           "by_range_m": {f"{lo:g}-{hi:g}": _stats(d_t[(z_all >= lo) & (z_all < hi)], d_e[(z_all >= lo) & (z_all < hi)])
                          for lo, hi in _BANDS_M}}
    return out


def main(argv=None) -> int:
    from replay.sim import SimulatedTraverse
    from replay.sim.image_size import parse_image_size

    ap = argparse.ArgumentParser(prog="python -m replay.sim.stereo_check", description=__doc__.split("\n\n")[0])
    ap.add_argument("--length-m", type=float, default=3.0, help="path length (m)")
    ap.add_argument("--terrains", default="sand,rock,grass", help="terrains in path order")
    ap.add_argument("--lighting", choices=["overcast", "hazy", "sun"], default="sun", help="sky")
    ap.add_argument("--camera", choices=["auto", "fixed"], default="auto", help="camera processing")
    ap.add_argument("--image-size", default="640x480", help="WIDTHxHEIGHT")
    ap.add_argument("--seed", type=int, default=0, help="simulation seed")
    ap.add_argument("--json", action="store_true", help="print the result as JSON")
    args = ap.parse_args(argv)
    sim = SimulatedTraverse(length_m=args.length_m, terrains=args.terrains, lighting=args.lighting, seed=args.seed,
                            camera=args.camera, stereo="pair", image_size=parse_image_size(args.image_size),
                            vibration_fs_hz=8000.0)
    r = stereo_pair_error(sim)
    if args.json:
        print(json.dumps(r, indent=2))
        return 0
    fmt = lambda s: (f"coverage {100 * s['coverage']:.1f} %, bad1 {100 * s.get('bad1_covered', np.nan):.1f} %, "  # noqa: E731
                     f"bad2 {100 * s.get('bad2_covered', np.nan):.1f} %, median |err| {s.get('median_abs_px', np.nan):.2f} px, "
                     f"median range error {100 * s.get('median_rel_range_error', np.nan):.1f} %")
    print(f"SGBM on {r['frames']} simulated pairs ({r['lighting']}, camera {r['camera']}): {fmt(r['all'])}")
    for key in ("by_terrain", "by_range_m"):
        for name, s in r[key].items():
            if s.get("pixels"):
                print(f"  {name:8s} {fmt(s)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
