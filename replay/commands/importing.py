"""``tortoise import``: bring recorded data in as traverse logs.

``tortoise import rosbag BAG --list`` shows a bag's topics (types, counts, first message,
rates) as a starting point for a topic map; ``tortoise import rosbag BAG --topics MAP.yaml --out
LOG`` writes the log. The work is done by :mod:`replay.importers.rosbag`; see ``docs/rosbag.md``.
"""

from __future__ import annotations

import json
import sys

NAME = "import"
HELP = "import recorded data (ROS 1 / ROS 2 bags) as traverse logs"
DESCRIPTION = (
    "Import recorded data as Tortoise traverse logs. 'rosbag' reads ROS 1 .bag files and ROS 2 bags "
    "(sqlite3 or MCAP) without a ROS installation; a YAML topic map says which topic is which sensor "
    "(see examples/topic_map.yaml and docs/rosbag.md)."
)


def add_arguments(parser):
    import argparse

    sub = parser.add_subparsers(dest="source", metavar="SOURCE", required=True)
    p = sub.add_parser(
        "rosbag",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
        help="import a ROS 1 .bag or a ROS 2 bag (folder, .db3 or .mcap)",
        description="Import a ROS 1 .bag or a ROS 2 bag (sqlite3 or MCAP storage) into a traverse log, or "
        "list its topics with --list. Nothing is written unless the whole bag imports cleanly.",
    )
    p.add_argument("bag", metavar="BAG", nargs="+",
                   help="ROS 1 .bag file(s) (several: the parts of one split recording), or one ROS 2 bag folder / .db3 / .mcap file")
    p.add_argument("--topics", metavar="MAP.yaml", help="topic map: which topic is which sensor (YAML)")
    p.add_argument("--out", metavar="LOG", help="traverse log folder to write")
    p.add_argument("--list", action="store_true", help="list the bag's topics, types, counts and times, and exit")
    p.add_argument("--scan", action="store_true",
                   help="with --list: read every message's record time for exact per-topic spans and rates")
    p.add_argument("--typestore", default="ros2_humble",
                   help="with --list: message definitions for bags that embed none (e.g. ros2_humble, ros2_jazzy)")
    p.add_argument("--start", type=float, metavar="S", default=None,
                   help="import only messages recorded at least S seconds after the bag's start")
    p.add_argument("--end", type=float, metavar="S", default=None,
                   help="import only messages recorded before S seconds after the bag's start")
    p.add_argument("--overwrite", action="store_true", help="replace LOG if it exists (only after a clean import)")
    p.add_argument("--json", action="store_true", help="print the listing or import summary as one JSON object")


def _print_listing(info: dict) -> None:
    print(f"{info['bag']}  [{info['storage']}]")
    print(f"  {info['message_count']} messages over {info['duration_s']:.3f} s "
          f"(record times {info['start_unix_s']:.3f} .. {info['end_unix_s']:.3f} unix s)")
    rows = [("topic", "type", "count", "first_s", "last_s", "rate_hz", "map key")]
    for t in info["topics"]:
        def fmt(key, spec):
            v = t.get(key)
            return "-" if v is None else format(v, spec)

        rows.append((t["topic"], t["type"] or "(several)", str(t["count"]), fmt("first_s", ".3f"),
                     fmt("last_s", ".3f"), fmt("rate_hz", ".2f"), t["role"] or "-"))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    for r in rows:
        print("  " + "  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip())
    if not any("rate_hz" in t for t in info["topics"]):
        print("  (first_s: first record time after the bag start; add --scan for last_s and rates)")


def _print_summary(s: dict) -> None:
    print(f"wrote {s['log']} from {s['bag']} [{s['storage']}]: {s['duration_s']:.3f} s")
    print(f"  frames {s['frames']} (unpaired colour images skipped: {s['frames_unpaired']}, "
          f"skipped by frames.period_s: {s['frames_skipped_by_period']})")
    print(f"  telemetry rows {s['telemetry_rows']}, position fixes {s['fixes']}, "
          f"vibration {s['vibration_samples']} samples ({s['vibration_s']:.3f} s from t = {s['vibration_t0_s']:.3f} s)")
    if s.get("depth_pixels_beyond_65m"):
        print(f"  depth pixels beyond 65.535 m stored as no range: {s['depth_pixels_beyond_65m']}")
    for w in s["warnings"]:
        print(f"  warning: {w}", file=sys.stderr)


def run(args) -> int:
    from replay.importers.rosbag import bag_info, import_rosbag
    from replay.importers.topic_map import load_topic_map

    if args.source != "rosbag":  # pragma: no cover - argparse restricts choices
        raise ValueError(f"unknown import source {args.source!r}")
    if args.list:
        info = bag_info(args.bag, scan=args.scan, typestore=args.typestore)
        if args.json:
            print(json.dumps(info, indent=2))
        else:
            _print_listing(info)
        return 0
    if not args.topics or not args.out:
        raise ValueError("import rosbag: give --topics MAP.yaml and --out LOG (or --list to see the bag's topics)")
    tmap = load_topic_map(args.topics)
    summary = import_rosbag(args.bag, tmap, args.out, overwrite=args.overwrite, progress=None,
                            start_s=args.start, end_s=args.end)
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        _print_summary(summary)
    return 0
