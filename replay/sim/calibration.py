"""How much of a hand-trained visual classifier's accuracy survives a change of day, on a simulated series.

The self-supervised paper's Table I: a colour + texture + geometry classifier trained by hand on
the same data set scores 76.6 % (mean true-positive rate), trained on a prior data set 55.2 %, a
share of 0.72. This measures the same share on a preset series (``tortoise simulate --preset
wingaersheek``), with the project's own commands, as a user would run them::

    python -m replay.sim.calibration SERIES_DIR [--train-fraction 0.3] [--frame-step 3] [--json]

For every log of the series: the labelled frames are split in time, the first ``train_fraction``
for training and the rest for testing (every ``frame_step``-th frame of each, to keep it quick).
*Same day*: ``tortoise visual train`` on the log's own first frames. *Other day*: trained on
every labelled frame of the first three-terrain log of each other day. Both are tested with
``tortoise visual evaluate --json`` on the same test frames. Reported: patch accuracy (and each
mode alone) per log and model, the means, and ``share`` = mean other-day / mean same-day.
Nothing is tuned here: the visual classifier runs with its defaults (the ``paper`` preset).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import shlex
import sys
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["day_transfer"]


def _tortoise(argv: list[str], want_json: bool = False, echo: bool = True):
    from replay.cli import build_parser

    if echo:
        print(f"$ tortoise {' '.join(shlex.quote(a) for a in argv)}", file=sys.stderr, flush=True)
    args = build_parser().parse_args(argv)
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        status = args._run(args)
    if status:
        raise ValueError(f"'tortoise {' '.join(argv[:2])}' failed with status {status}")
    return json.loads(buf.getvalue()) if want_json else None


def _spec(indices) -> str:
    return ",".join(str(int(i)) for i in indices)


def day_transfer(series_dir, *, train_fraction: float = 0.3, frame_step: int = 3, seed: int = 0,
                 models_dir=None) -> dict:
    """Same-day vs other-day patch accuracy of the hand-trained visual classifier on a series."""
    from replay.log.reader import TraverseLog

    series_dir = Path(series_dir)
    logs = sorted(p for p in series_dir.iterdir() if (p / "manifest.json").is_file())
    if not logs:
        raise ValueError(f"{series_dir}: holds no traverse logs (expected the folders of tortoise simulate --preset)")
    info = {}
    for p in logs:
        log = TraverseLog.open(p)
        prov = log.manifest["provenance"]
        labelled = [r.index for r in log.frames if r.labels]
        n_train = max(1, int(round(train_fraction * len(labelled))))
        info[p.name] = {
            "path": str(p), "day": prov.get("preset", {}).get("day"), "terrains": prov["parameters"]["terrains"],
            "camera": prov["parameters"].get("camera_response", {}).get("mode", "fixed"),
            "train": labelled[:n_train][::frame_step], "test": labelled[n_train:][::frame_step],
            "all": labelled[::frame_step],
        }
    days = sorted({v["day"] for v in info.values()})
    day_model_log = {d: next((k for k, v in info.items() if v["day"] == d and len(v["terrains"]) == 3), None) for d in days}
    with contextlib.ExitStack() as stack:
        mdir = Path(models_dir) if models_dir else Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="tortoise-cal-")))
        mdir.mkdir(parents=True, exist_ok=True)
        day_models = {}
        for d, name in day_model_log.items():
            if name is None:
                continue
            day_models[d] = mdir / f"day{d}_{name}.model"
            _tortoise(["visual", "train", "--log", info[name]["path"], "--frames", _spec(info[name]["all"]),
                       "--seed", str(seed), "--out", str(day_models[d])])
        rows = []
        for name, v in info.items():
            same_model = mdir / f"same_{name}.model"
            _tortoise(["visual", "train", "--log", v["path"], "--frames", _spec(v["train"]), "--seed", str(seed),
                       "--out", str(same_model)])
            evals = {"same_day": same_model}
            evals.update({f"day{d}": m for d, m in day_models.items() if d != v["day"]})
            for key, model in evals.items():
                r = _tortoise(["visual", "evaluate", "--model", str(model), "--log", v["path"], "--frames",
                               _spec(v["test"]), "--json"], want_json=True)
                rows.append({"log": name, "day": v["day"], "model": key, "patch_accuracy": r["patch_accuracy"],
                             "balanced_accuracy": r["balanced_accuracy"],
                             "mode_patch_accuracy": r.get("mode_patch_accuracy", {})})
    same = [r for r in rows if r["model"] == "same_day"]
    other = [r for r in rows if r["model"] != "same_day"]
    mean = lambda rs, key: float(np.mean([r[key] for r in rs]))  # noqa: E731
    modes = sorted({m for r in rows for m in r["mode_patch_accuracy"]})
    mode_mean = lambda rs: {m: float(np.mean([r["mode_patch_accuracy"][m] for r in rs if m in r["mode_patch_accuracy"]]))  # noqa: E731
                            for m in modes}
    out = {
        "series": str(series_dir), "camera": sorted({v["camera"] for v in info.values()}),
        "train_fraction": train_fraction, "frame_step": frame_step,
        "same_day_patch_accuracy": mean(same, "patch_accuracy"), "other_day_patch_accuracy": mean(other, "patch_accuracy"),
        "same_day_balanced_accuracy": mean(same, "balanced_accuracy"),
        "other_day_balanced_accuracy": mean(other, "balanced_accuracy"),
        "same_day_mode_patch_accuracy": mode_mean(same), "other_day_mode_patch_accuracy": mode_mean(other),
        "rows": rows,
    }
    out["share"] = out["other_day_patch_accuracy"] / out["same_day_patch_accuracy"]
    out["share_balanced"] = out["other_day_balanced_accuracy"] / out["same_day_balanced_accuracy"]
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m replay.sim.calibration", description=__doc__.split("\n\n")[0])
    ap.add_argument("series", help="folder of a simulated series (tortoise simulate --preset ... --out SERIES)")
    ap.add_argument("--train-fraction", type=float, default=0.3, help="first fraction of each log's frames to train on")
    ap.add_argument("--frame-step", type=int, default=3, help="use every N-th labelled frame")
    ap.add_argument("--seed", type=int, default=0, help="seed of the visual training")
    ap.add_argument("--models", help="keep the trained models in this folder")
    ap.add_argument("--json", action="store_true", help="print the full result as JSON")
    args = ap.parse_args(argv)
    r = day_transfer(args.series, train_fraction=args.train_fraction, frame_step=args.frame_step, seed=args.seed,
                     models_dir=args.models)
    if args.json:
        print(json.dumps(r, indent=2))
        return 0
    print(f"{r['series']} (camera {', '.join(r['camera'])}): patch accuracy same day {100 * r['same_day_patch_accuracy']:.1f} %, "
          f"other day {100 * r['other_day_patch_accuracy']:.1f} %, share {r['share']:.2f} "
          f"(balanced {100 * r['same_day_balanced_accuracy']:.1f} / {100 * r['other_day_balanced_accuracy']:.1f} %)")
    for key in ("same_day", "other_day"):
        modes = ", ".join(f"{m} {100 * a:.1f} %" for m, a in r[f"{key}_mode_patch_accuracy"].items())
        print(f"  {key.replace('_', ' ')}, each mode alone: {modes}")
    for row in r["rows"]:
        print(f"  {row['log']:8s} {row['model']:9s} {100 * row['patch_accuracy']:5.1f} %")
    return 0


if __name__ == "__main__":
    sys.exit(main())
