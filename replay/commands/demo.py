"""``tortoise demo``: the end-to-end demonstration on simulated data.

Simulates three Wingaersheek-style traverses, two on a sunny day and one on an overcast day,
trains the vibration supervisor on the sunny day's and tests it on the overcast one (as in the
paper, the supervisor is trained on data sets other than the one tested), then trains the
visual classifier by hand the way the self-supervised paper's baselines are trained — on
labelled frames from the start of the same traverse ("manual"), and on the previous day's
traverse ("manual on prior data set") — and tests both on the rest of the overcast traverse.
Every step is an ordinary ``tortoise`` command, printed as it runs so that it can be
repeated by hand; the results go to ``OUT/report.json`` and ``OUT/report.html``.
"""

from __future__ import annotations

import contextlib
import html
import io
import json
import shlex
import sys
import time
from pathlib import Path

from classifiers.persistence import atomic_path

NAME = "demo"
HELP = "simulate three traverses, train and test the vibration and visual classifiers, write a report"
DESCRIPTION = __doc__.split("\n\n")[1].replace("\n", " ")


def add_arguments(parser):
    parser.add_argument("--out", type=Path, default=Path("demo-out"),
                        help="output folder: logs/, models/, plots/, report.json, report.html")
    parser.add_argument("--seed", type=int, default=0, help="seed of everything random; same seed, same report")
    parser.add_argument("--length-m", type=float, default=6.0,
                        help="length of each simulated traverse in metres (the paper's are 10-35 m)")
    parser.add_argument("--image-size", default="640x480", help="camera image size WIDTHxHEIGHT")
    parser.add_argument("--manual-fraction", type=float, default=0.3,
                        help="fraction of the second traverse's labelled frames, from its start, used to train "
                             "the manual classifier; the rest are the test frames")
    parser.add_argument("--overwrite", action="store_true", help="re-simulate logs that already exist in --out")


def _cli(argv: list[str], want_json: bool = False):
    """Run one tortoise command as a user would, echoing it; return its JSON output if asked."""
    from replay.cli import build_parser

    print(f"$ tortoise {' '.join(shlex.quote(a) for a in argv)}", file=sys.stderr, flush=True)
    args = build_parser().parse_args(argv)
    if not want_json:
        status = args._run(args)
        if status:
            raise ValueError(f"'tortoise {argv[0]}' failed with status {status}")
        return None
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        status = args._run(args)
    if status:
        raise ValueError(f"'tortoise {argv[0]}' failed with status {status}")
    return json.loads(buf.getvalue())


def _made_as(log, wanted: dict) -> bool:
    """Whether a log was simulated with exactly these settings (so the report describes it truly)."""
    prov = log.manifest.get("provenance", {})
    params = prov.get("parameters", {})
    found = {"seed": prov.get("seed"), "length_m": params.get("length_m"), "terrains": params.get("terrains"),
             "lighting": (params.get("lighting") or {}).get("name"), "image_size": params.get("image_size")}
    return prov.get("source") == "tortoise simulate" and found == wanted


def _frames_spec(indices) -> str:
    return ",".join(str(i) for i in indices)


def run(args) -> int:
    from replay.log.reader import TraverseLog
    from replay.sim.image_size import parse_image_size

    if not 0.0 < args.manual_fraction < 1.0:
        raise ValueError(f"--manual-fraction must be between 0 and 1; got {args.manual_fraction}")
    out: Path = args.out
    t_start = time.perf_counter()
    logs = {
        "day1_a_sun": ("sand,rock,grass", "sun", args.seed),
        "day1_b_sun": ("rock,grass,sand", "sun", args.seed + 1),
        "day2_overcast": ("grass,sand,rock", "overcast", args.seed + 2),
    }
    paths = {}
    for name, (terrains, lighting, seed) in logs.items():
        paths[name] = out / "logs" / name
        wanted = {"seed": seed, "length_m": float(args.length_m), "terrains": terrains.split(","),
                  "lighting": lighting, "image_size": list(parse_image_size(args.image_size))}
        if paths[name].exists() and not args.overwrite and _made_as(TraverseLog.open(paths[name]), wanted):
            print(f"reusing {paths[name]}, simulated with the same settings (--overwrite simulates it again)",
                  file=sys.stderr)
            continue
        if paths[name].exists() and not args.overwrite:
            print(f"simulating {paths[name]} again: it was made with other settings", file=sys.stderr)
        _cli(["simulate", "--length-m", f"{args.length_m:g}", "--terrains", terrains, "--lighting", lighting,
              "--seed", str(seed), "--image-size", args.image_size, "--out", str(paths[name]), "--overwrite"])
    day1, day1_b, day2 = (str(paths[k]) for k in ("day1_a_sun", "day1_b_sun", "day2_overcast"))
    models, plots = out / "models", out / "plots"

    # 1. the supervisor: vibration, trained on day 1's traverses, tested on day 2
    _cli(["vibration", "train", day1, day1_b, "--seed", str(args.seed), "--out", str(models / "vibration.model")])
    vib = _cli(["vibration", "evaluate", "--model", str(models / "vibration.model"), day2, "--json",
                "--plots", str(plots / "vibration")], want_json=True)

    # 2. the eyes, trained by hand: from the start of day 2, and from day 1 (prior data set)
    log2 = TraverseLog.open(day2)
    labelled = [r.index for r in log2.frames if r.labels]
    n_train = max(1, int(round(args.manual_fraction * len(labelled))))
    train_frames, test_frames = labelled[:n_train], labelled[n_train:]
    if not test_frames:
        raise ValueError(f"{day2}: too few labelled frames ({len(labelled)}) to split; use a longer --length-m")
    _cli(["visual", "train", "--log", day2, "--frames", _frames_spec(train_frames), "--seed", str(args.seed),
          "--out", str(models / "visual_manual.model")])
    _cli(["visual", "train", "--log", day1, "--seed", str(args.seed), "--out", str(models / "visual_prior_day.model")])
    visual = {}
    for key, model in (("manual", "visual_manual.model"), ("manual_prior_data_set", "visual_prior_day.model")):
        visual[key] = _cli(["visual", "evaluate", "--model", str(models / model), "--log", day2,
                            "--frames", _frames_spec(test_frames), "--json", "--plots", str(plots / f"visual_{key}")],
                           want_json=True)

    report = {
        "seed": args.seed,
        "logs": {name: str(p) for name, p in paths.items()},
        "vibration_trained_on": [day1, day1_b],
        "vibration_on_day2": vib,
        "visual_test_frames": test_frames,
        "visual_manual_train_frames": train_frames,
        "visual": visual,
    }
    with atomic_path(out / "report.json") as tmp:
        tmp.write_text(json.dumps(report, indent=2, sort_keys=True) + "\n")
    with atomic_path(out / "report.html") as tmp:
        tmp.write_text(_html(report, out))
    _print_summary(report, out, time.perf_counter() - t_start)
    return 0


def _pct(x) -> str:
    return "-" if x is None else f"{100 * x:.1f} %"


def _print_summary(report: dict, out: Path, elapsed_s: float) -> None:
    vib = report["vibration_on_day2"]
    print(f"\nTortoise demo (seed {report['seed']}), {elapsed_s:.0f} s")
    print("  vibration classifier, trained on day 1's two traverses (sun), tested on day 2 (overcast), 1 s windows:")
    print(f"    accuracy {_pct(vib['accuracy'])}, balanced accuracy {_pct(vib['balanced_accuracy'])}")
    print(f"  visual classifier on day 2's last {len(report['visual_test_frames'])} labelled frames (per patch):")
    for key, label in (("manual", "trained on the start of day 2"), ("manual_prior_data_set", "trained on day 1 (a)")):
        r = report["visual"][key]
        print(f"    {label:32s} accuracy {_pct(r['patch_accuracy'])}, balanced accuracy {_pct(r['balanced_accuracy'])}")
        modes = ", ".join(f"{m} {_pct(a)}" for m, a in sorted(r.get("mode_patch_accuracy", {}).items()))
        if modes:
            print(f"    {'':32s} each mode alone: {modes}")
    print(f"  report: {out / 'report.html'} and {out / 'report.json'}")


def _table(rows, header) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table><tr>{head}</tr>{body}</table>"


def _html(report: dict, out: Path) -> str:
    vib = report["vibration_on_day2"]
    classes = vib["classes"]
    parts = [
        "<!doctype html><html><head><meta charset='utf-8'><title>Tortoise demo report</title>",
        "<style>body{font-family:sans-serif;max-width:60em;margin:2em auto}table{border-collapse:collapse;margin:1em 0}"
        "td,th{border:1px solid #ccc;padding:.3em .6em;text-align:right}img{max-width:48%;margin:.5%}</style></head><body>",
        f"<h1>Tortoise demo report</h1><p>Seed {report['seed']}; logs: "
        + ", ".join(html.escape(v) for v in report["logs"].values()) + ".</p>",
        "<h2>Vibration classifier</h2><p>Trained on day 1's two traverses (direct sun), tested on day 2 (overcast); 1 s windows.</p>",
        _table([["accuracy", _pct(vib["accuracy"])], ["balanced accuracy", _pct(vib["balanced_accuracy"])]]
               + [[f"ROC AUC {c}", "-" if vib["roc_auc"].get(c) is None else f"{vib['roc_auc'][c]:.3f}"] for c in classes],
               ["metric", "value"]),
        "<p><img src='plots/vibration/roc.png'><img src='plots/vibration/confusion.png'></p>",
        "<h2>Visual classifier, trained by hand</h2>",
        f"<p>Tested per 20 cm patch on day 2's last {len(report['visual_test_frames'])} labelled frames. "
        "'Manual' is trained on the first labelled frames of the same traverse; 'prior data set' on day 1, "
        "under different light (Table I of the self-supervised paper).</p>",
    ]
    rows = []
    for key, label in (("manual", "manual (start of day 2)"), ("manual_prior_data_set", "manual on prior data set (day 1, a)")):
        r = report["visual"][key]
        rows.append([label, _pct(r["patch_accuracy"]), _pct(r["balanced_accuracy"])]
                    + ["-" if r["roc_auc"].get(c) is None else f"{r['roc_auc'][c]:.3f}" for c in classes])
    parts.append(_table(rows, ["classifier", "patch accuracy", "balanced accuracy"] + [f"AUC {c}" for c in classes]))
    mode_names = sorted(report["visual"]["manual"].get("mode_patch_accuracy", {}))
    if mode_names:
        parts.append("<p>Patch accuracy of each mode alone (colour is the mode that suffers most from a change of light):</p>")
        parts.append(_table(
            [[key.replace("_", " ")] + [_pct(report["visual"][key]["mode_patch_accuracy"].get(m)) for m in mode_names]
             for key in ("manual", "manual_prior_data_set")],
            ["classifier"] + mode_names))
    parts.append("<p>For context only (a different measure on real data): Table I of the self-supervised paper "
                 "reports a mean true-positive rate of 76.6 % for the manually trained classifier and 55.2 % for "
                 "the manual classifier trained on a prior data set.</p>")
    for key in ("manual", "manual_prior_data_set"):
        parts.append(f"<h3>{html.escape(key.replace('_', ' '))}</h3><p><img src='plots/visual_{key}/roc_fused.png'>"
                     f"<img src='plots/visual_{key}/confusion_fused.png'></p>")
    parts.append("</body></html>\n")
    return "\n".join(parts)
