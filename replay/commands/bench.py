"""``tortoise bench``: speed benchmarks, as medians and ratios against a baseline run side by side.

Each benchmark is a module in ``replay/benchmarks/`` defining ``NAME``, ``DESCRIPTION`` and
``run(quick: bool, seed: int) -> dict``; the dict holds the measured figures (seconds, rates,
ratios) and is printed and optionally written as JSON.
"""

from __future__ import annotations

import importlib
import json
import pkgutil
import sys

import replay.benchmarks as _benchmarks

NAME = "bench"
HELP = "run speed benchmarks and report medians and ratios against baselines"


def available() -> dict:
    found = {}
    for info in pkgutil.iter_modules(_benchmarks.__path__):
        if info.name.startswith("_"):
            continue
        module = importlib.import_module(f"replay.benchmarks.{info.name}")
        found[module.NAME] = module
    return dict(sorted(found.items()))


def add_arguments(parser):
    parser.add_argument("names", nargs="*", help="benchmarks to run (default: all); see --list")
    parser.add_argument("--list", action="store_true", help="list the benchmarks and exit")
    parser.add_argument("--quick", action="store_true", help="fewer repeats and smaller inputs (a smoke run)")
    parser.add_argument("--seed", type=int, default=0, help="seed for the generated inputs")
    parser.add_argument("--json", metavar="FILE", help="also write all figures to FILE as JSON")


def run(args) -> int:
    benches = available()
    if args.list:
        for name, module in benches.items():
            print(f"{name:20s} {module.DESCRIPTION}")
        return 0
    unknown = [n for n in args.names if n not in benches]
    if unknown:
        raise ValueError(f"unknown benchmark(s) {', '.join(unknown)}; available: {', '.join(benches)}")
    results = {}
    for name in args.names or list(benches):
        print(f"== {name}: {benches[name].DESCRIPTION}", file=sys.stderr)
        figures = benches[name].run(quick=args.quick, seed=args.seed)
        results[name] = figures
        for key, value in figures.items():
            shown = f"{value:.6g}" if isinstance(value, float) else value
            print(f"{name}.{key} = {shown}")
    if args.json:
        from classifiers.persistence import atomic_path

        with atomic_path(args.json) as tmp:
            tmp.write_text(json.dumps(results, indent=2, sort_keys=True) + "\n")
    return 0
