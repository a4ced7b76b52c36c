"""``tortoise pose LOG...``: run the pose tracker over simulated logs and grade it against their truth.

Prints the relative position and heading error over 1-10 m of travel (median and 95th
percentile, pooled over the logs), the absolute error, the speed and slip error, the fraction
of vibration windows whose label would land on ground of another terrain, and the tracker's
cost per event, for the filter with position fixes and for dead reckoning (fixes ignored).
See ``docs/pose.md``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

from replay.reports.jsonable import json_ready

NAME = "pose"
HELP = "track the pose over logs and report its error against the simulator's truth"
DESCRIPTION = (
    "Run the pose tracker (agent.pose.PoseTracker, an EKF over tilt, wheel encoders, heading rate and "
    "position fixes) over each LOG's sensors, with fixes and by dead reckoning, and report its error against "
    "the log's ground truth as a function of distance travelled, and what that error does to the labels the "
    "vibration wheel gives 20 cm patches. Needs logs with ground truth (tortoise simulate)."
)


def _distances(text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated distances in metres; got {text!r}") from None
    if not values or not all(math.isfinite(v) and v > 0 for v in values):
        raise argparse.ArgumentTypeError(f"expected positive distances in metres; got {text!r}")
    return values


def add_arguments(parser):
    parser.add_argument("logs", nargs="+", metavar="LOG", help="traverse log folder(s) with ground truth")
    parser.add_argument("--config", metavar="FILE",
                        help="agent config file (JSON or YAML, docs/agent.md) whose 'pose' section sets the filter's noise; "
                        "default: the PoseConfig defaults (docs/pose.md)")
    parser.add_argument("--distances", type=_distances, default=tuple(float(d) for d in range(1, 11)), metavar="LIST",
                        help="comma-separated distances of travel (m) to report the relative error over")
    parser.add_argument("--lookback", type=_distances, default=(2.0, 5.0), metavar="LIST",
                        help="comma-separated ranges (m) at which the memory's frames saw a patch, for the mislabel figure")
    parser.add_argument("--window-s", type=float, default=1.0, help="vibration window length (s) for the mislabel figure")
    parser.add_argument("--timing-repeats", type=int, default=3,
                        help="passes of the tracker over the first log's events to time (median); 0: skip the timing")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    parser.add_argument("--plot", metavar="FILE.png",
                        help="also draw the tracked and true path of the first log and the error against distance travelled")


def _print(report, logs, timing, config):
    print(f"pose error over {len(logs)} log(s): {', '.join(str(p) for p in logs)}")
    for mode, title in (("fused", "with position fixes"), ("dead_reckoning", "dead reckoning (no fixes)")):
        r = report[mode]
        print(f"\n{title}")
        print(f"  {'distance':>9}  {'position median':>15} {'p95':>9}   {'heading median':>14} {'p95':>8}   n")
        for d, v in r["relative"].items():
            p, h = v["position_m"], v["heading_rad"]
            if not p["n"]:
                print(f"  {d + ' m':>9}  {'(log too short)':>15}")
                continue
            print(f"  {d + ' m':>9}  {p['median'] * 100:>12.1f} cm {p['p95'] * 100:>6.1f} cm   "
                  f"{math.degrees(h['median']):>10.2f} deg {math.degrees(h['p95']):>5.2f} deg  {p['n']}")
        a = r["absolute"]
        print(f"  absolute: position median {a['position_m']['median'] * 100:.1f} cm, p95 {a['position_m']['p95'] * 100:.1f} cm; "
              f"heading median {math.degrees(a['heading_rad']['median']):.2f} deg, p95 {math.degrees(a['heading_rad']['p95']):.2f} deg")
        print(f"  speed error median {a['speed_m_s']['median'] * 1000:.2f} mm/s, p95 {a['speed_m_s']['p95'] * 1000:.2f} mm/s; "
              f"slip error median {a['slip']['median']:.3f}, p95 {a['slip']['p95']:.3f}")
        m = r["mislabel"]
        if m:
            look = ", ".join(f"seen {L} m earlier {v['mislabelled'] * 100:.1f} %" for L, v in m["lookback_m"].items())
            print(f"  vibration windows ({m['n_windows']}): tracked patch differs {m['different_patch'] * 100:.1f} %, "
                  f"mislabelled {m['absolute'] * 100:.1f} % (by absolute pose); {look}")
    if timing:
        print(f"\ntracker cost: {timing['us_per_event_cpu']:.1f} us per event (CPU; {timing['us_per_event_wall']:.1f} us wall), "
              f"{timing['n_events']} events, {timing['times_real_time_cpu']:.0f}x real time")
        u = timing["one_update_us_cpu"]
        print(f"one wheel-encoder update: filterpy ExtendedKalmanFilter.update {u['filterpy_update']:.1f} us, "
              f"the tracker's row-by-row update {u['update_scalar']:.1f} us ({u['ratio']:.1f}x faster; CPU, median)")


def run(args) -> int:
    from agent.pose import PoseConfig
    from replay.evaluation.pose import (evaluate_log, plot_pose_errors, pose_events, pooled_report, time_tracker,
                                        time_updates)
    from replay.log.reader import TraverseLog

    if not (math.isfinite(args.window_s) and args.window_s > 0):
        raise ValueError(f"--window-s must be a positive number of seconds; got {args.window_s}")
    if args.timing_repeats < 0:
        raise ValueError(f"--timing-repeats must be >= 0; got {args.timing_repeats}")
    config = PoseConfig()
    if args.config:
        from agent.config import load_config

        config = load_config(args.config).pose_config()
    from tqdm import tqdm

    results, timing = [], None
    for path in tqdm(args.logs, desc="pose", unit="log", file=sys.stderr, disable=None):
        log = TraverseLog.open(path)
        if not log.has_ground_truth:
            raise ValueError(f"{log.path}: has no ground_truth.csv; tortoise pose grades against the simulator's truth")
        events = pose_events(log)
        if not events:
            raise ValueError(f"{log.path}: holds no tilt, wheel-encoder, heading-rate or fix rows")
        results.append(evaluate_log(log, config, args.distances, args.lookback, args.window_s, events=events))
        if timing is None and args.timing_repeats:
            timing = time_tracker(events, log.rover, config, args.timing_repeats)
            timing["one_update_us_cpu"] = time_updates(log.rover, repeats=max(args.timing_repeats, 3))
    report = pooled_report(results, args.distances, args.lookback)
    if args.plot:
        plot_pose_errors(results, args.plot, args.distances)
    if args.json:
        doc = {"logs": [str(p) for p in args.logs], "config": config.to_dict(), **report, "timing": timing}
        print(json.dumps(json_ready(doc), indent=2))
    else:
        _print(report, args.logs, timing, config)
        if args.plot:
            print(f"plot: {args.plot}")
    return 0
