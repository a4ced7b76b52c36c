"""``tortoise demo``: the self-supervised paper's whole study on a simulated Wingaersheek series.

Simulates the series (six traverses over three days, light changing by day), trains the vibration
supervisor of each traverse on the other days' traverses, replays every traverse with
self-supervision (and, on the sweep traverse, at every supervisor threshold), trains the two
hand-trained baselines (start of the same traverse; previous data set) and the slip paper's
superpixel GBDT on the same frames, scores all of them on the same test frames and writes the
report (Table I, also over the data sets whose previous data set was recorded under another
day's light; ROC per terrain, threshold sweep, online adaptation, belief pictures) into
OUT/report. See docs/report.md.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

NAME = "demo"
HELP = "the paper's study on a simulated series: self-supervised vs hand-trained, Table I, ROC, report"
DESCRIPTION = __doc__.split("\n\n")[1].replace("\n", " ")

PAPER = {"self-supervised": (65.0, 0.87), "hand-trained, same traverse": (76.6, 0.91),
         "hand-trained, prior data set": (55.2, 0.68)}


def _floats(text: str) -> tuple[float, ...]:
    # ArgumentTypeError: argparse shows this message (a ValueError becomes "invalid _floats value")
    try:
        return tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be comma-separated numbers; got {text!r}") from None


def add_arguments(parser):
    parser.add_argument("--out", type=Path, default=Path("demo-out"),
                        help="study folder: logs/, models/, runs/, report/ (index.html, metrics.json, table1.md), study.json")
    parser.add_argument("--seed", type=int, default=0, help="seed of everything random; same seed, same metrics")
    parser.add_argument("--length-scale", type=float, default=1.0,
                        help="scale of the series' path lengths (1: the paper's 10-35 m, about 70 min of driving in all)")
    parser.add_argument("--image-size", default="320x240",
                        help="camera image size WIDTHxHEIGHT (the paper's camera is 640x480, which about doubles "
                             "the study's time; 320x240 keeps the demo within 15 minutes on 2 cores)")
    parser.add_argument("--thresholds", type=_floats, default=(0.75, 0.9, 0.95, 0.975, 0.995),
                        help="supervisor thresholds of the sweep (must include 0.95, the nominal one)")
    parser.add_argument("--sweep-datasets", default=None,
                        help="comma-separated data sets replayed at every threshold (default: the third, as the "
                             "paper's Fig. 8)")
    parser.add_argument("--manual-frames", type=int, default=10,
                        help="labelled frames a hand-trained classifier is trained on")
    parser.add_argument("--manual-fraction", type=float, default=0.3,
                        help="leading fraction of a traverse's labelled frames that the same-traverse hand-trained "
                             "classifier draws its frames from; test frames come after it")
    parser.add_argument("--test-frames", type=int, default=20, help="test frames per data set, evenly spaced (8-25)")
    parser.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1),
                        help="local worker processes (a Dask LocalCluster when > 1; 1: all in this process)")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="run on an existing Dask distributed cluster (e.g. tcp://host:8786) instead")
    parser.add_argument("--no-superpixel", action="store_true",
                        help="leave out the superpixel GBDT columns (the slip paper's classifier, docs/superpixel.md)")
    parser.add_argument("--overwrite", action="store_true",
                        help="simulate the series again even if OUT/logs holds it with the same settings")


def run(args) -> int:
    from replay.sim.image_size import parse_image_size
    from replay.study.parallel import Runner
    from replay.study.series import StudySettings, run_study

    sweep = None if args.sweep_datasets is None else tuple(s.strip() for s in args.sweep_datasets.split(",") if s.strip())
    settings = StudySettings(seed=args.seed, length_scale=args.length_scale, image_size=parse_image_size(args.image_size),
                             thresholds=args.thresholds, sweep_datasets=sweep, manual_frames=args.manual_frames,
                             manual_fraction=args.manual_fraction, n_test_frames=args.test_frames,
                             superpixel=not args.no_superpixel)
    t0 = time.perf_counter()
    with Runner(workers=args.workers, scheduler=args.scheduler) as runner:
        print(f"running the study in {runner.where}", file=sys.stderr)
        metrics = run_study(args.out, settings, runner, overwrite=args.overwrite)
    elapsed = time.perf_counter() - t0
    print(f"\nTortoise demo (seed {args.seed}, length scale {args.length_scale:g}), {elapsed:.0f} s")
    print(f"{'':32s} {'mean %TP [95 % CI]':>26s} {'%TP/(%TP+%FP)':>14s}   paper")
    for column, t in metrics["table1"].items():
        tp, pr = t["tp_pct"], t["precision_ratio"]
        ci = "" if tp["ci95"][0] is None else f" [{tp['ci95'][0]:.1f}-{tp['ci95'][1]:.1f}]"
        mean = "-" if tp["mean"] is None else f"{tp['mean']:.1f}{ci}"
        ratio = "-" if pr["mean"] is None else f"{pr['mean']:.2f}"
        paper = PAPER.get(column)
        ref = f"{paper[0]:.1f} % / {paper[1]:.2f}" if paper else ""
        print(f"{column:32s} {mean:>26s} {ratio:>14s}   {ref}")
    for name, sub in metrics.get("table1_subsets", {}).items():
        means = ", ".join(f"{c} {t['tp_pct']['mean']:.1f}" for c, t in sub["table"].items()
                          if t["tp_pct"]["mean"] is not None and not c.startswith("superpixel"))
        print(f"  {name} ({', '.join(sub['datasets'])}): mean %TP {means}")
    print(f"report: {args.out / 'report' / 'index.html'} (metrics.json, table1.md beside it)")
    return 0
