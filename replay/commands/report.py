"""``tortoise report``: the paper's evaluation (ROC per terrain, Table I, threshold sweeps,
online adaptation, belief pictures) from run folders written by ``tortoise replay``."""

from __future__ import annotations

import sys
from pathlib import Path

NAME = "report"
HELP = "evaluate replay run folders: ROC per terrain, Table I, threshold sweeps, belief pictures (HTML + JSON)"
DESCRIPTION = (
    "Evaluate run folders written by 'tortoise replay' per 20 cm patch on each data set's labelled test "
    "frames, and write OUT/index.html (opens offline; figures in OUT/figures), OUT/metrics.json (the same "
    "numbers) and OUT/table1.md. Runs of the same log form one data set; self-supervised runs at several "
    "supervisor thresholds give the threshold sweep (the one nearest 0.95 enters Table I), runs with "
    "--no-learning --visual-model M give a 'hand-trained (M)' column. See docs/report.md."
)


def add_arguments(parser):
    parser.add_argument("runs", nargs="+", type=Path, metavar="RUN", help="run folders written by 'tortoise replay'")
    parser.add_argument("--out", type=Path, required=True, help="report folder to write (built beside it, then renamed)")
    parser.add_argument("--test-frames", type=int, default=20,
                        help="labelled test frames per data set, evenly spaced (the paper: 8-25)")
    parser.add_argument("--skip-fraction", type=float, default=0.3,
                        help="leading fraction of each data set's labelled frames left out of the test frames "
                             "(where hand-trained classifiers take their training frames)")
    parser.add_argument("--belief-frames", type=int, default=3,
                        help="test frames per data set drawn with the predicted class beside the truth (needs "
                             "runs replayed with --images and their logs)")
    parser.add_argument("--subset", action="append", default=[], metavar="NAME=DATASET,DATASET",
                        help="also write Table I over only these data sets (a data set is named by its log's folder, "
                             "e.g. 'other day=day2_a,day3_a'); repeatable")
    parser.add_argument("--title", default="Tortoise evaluation report", help="title of the HTML page")
    parser.add_argument("--overwrite", action="store_true", help="replace OUT if it exists")
    parser.add_argument("--json", action="store_true", help="print the Table I summary as JSON on stdout")


def run(args) -> int:
    import json

    from replay.reports.report import write_report

    subsets = {}
    for spec in args.subset:
        name, sep, datasets = spec.partition("=")
        if not sep or not name.strip() or not datasets.strip():
            raise ValueError(f"--subset: expected NAME=DATASET,DATASET; got {spec!r}")
        subsets[name.strip()] = [d.strip() for d in datasets.split(",") if d.strip()]
    metrics = write_report(args.runs, args.out, n_test_frames=args.test_frames, skip_fraction=args.skip_fraction,
                           belief_frames=args.belief_frames, overwrite=args.overwrite, title=args.title,
                           progress=True, subsets=subsets)
    t1 = metrics["table1"]
    if args.json:
        print(json.dumps({c: {k: v for k, v in t1[c].items() if k != "rows"} for c in t1}, indent=2, sort_keys=True))
        return 0
    for column, t in t1.items():
        tp, pr = t["tp_pct"], t["precision_ratio"]
        mean = "-" if tp["mean"] is None else f"{tp['mean']:.1f} %"
        ratio = "-" if pr["mean"] is None else f"{pr['mean']:.2f}"
        print(f"{column:40s} mean %TP {mean:>8s}  %TP/(%TP+%FP) {ratio:>5s}  ({tp['n']} data set x terrain pairs)")
    for name, sub in metrics.get("table1_subsets", {}).items():
        means = ", ".join(f"{c} {t['tp_pct']['mean']:.1f} %" for c, t in sub["table"].items()
                          if t["tp_pct"]["mean"] is not None)
        print(f"  {name} ({', '.join(sub['datasets'])}): mean %TP {means}")
    print(f"wrote {args.out / 'index.html'}, metrics.json, table1.md", file=sys.stderr)
    return 0
